"""The reproduction's figures (`jaxgran.paper.figures`) as a physicist reads
them (issue 13, section 6), on the real drawing code paths.

The column figures come from `paper_figures.draw_all`, the function `reproduce`
calls, on the 1 ms Fig. 1 and Fig. 2 runs of conftest.py (shared with the
rest of the suite, so they cost one compile there), analysed by
`reproduce.analyse_column` as `reproduce` does. Every figure is rendered
through matplotlib's Agg canvas before its text is measured (tests/figure_checks.py):
only after a draw do the text extents hold the laid-out positions.
"""

import re

import numpy as np
import pytest
from figure_checks import check_readable, inside, rendered, texts
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.text import Annotation

import jaxgran as jg
from jaxgran.paper import figures as paper_figures
from jaxgran.paper.analysis import analyse_column

#: What each mark on the gauge traces stands for, as a physicist would read it.
MARK_MEANS = {"I": "incident", "T": "transmitted", "R": "reflected"}


def _threshold_result():
    """What `reproduce.gap_threshold` returns (the keys `threshold_figure` reads),
    with a coarse pass and one refinement round; the static interface force is
    the fig2 column's, computed as `reproduce` does."""
    from jaxgran.paper.analysis import _interface_force

    vs = np.geomspace(0.003, 0.44, 8)
    fine = np.linspace(vs[4], vs[5], 6)[1:-1]
    history = [{"velocity": v.tolist(), "opened": (v > edge).tolist(), "amplitude": (30 * v).tolist()}
               for v, edge in ((vs, vs[4]), (fine, fine[1]))]  # the incident amplitude grows with the velocity
    return {"found": True, "amplitude": float(30 * fine[2]),
            "interface_static_force": _interface_force(jg.presets.fig2()), "history": history}


@pytest.fixture(scope="module")
def columns(fig1_run, fig2_run):
    return {"fig1": (fig1_run, analyse_column(fig1_run, "steel", "ptfe")),
            "fig2": (fig2_run, analyse_column(fig2_run, "steel", "ptfe"))}


@pytest.fixture(scope="module")
def drawn(columns, tmp_path_factory):
    """{figure name: Figure} as `draw_all` draws them for `reproduce`."""
    out = tmp_path_factory.mktemp("figs")
    names, figures = paper_figures.draw_all({**columns, "threshold": _threshold_result()}, str(out), return_figures=True)
    assert set(names) == {"fig1.png", "fig2.png", "energy.png", "threshold.png"}
    return figures


@pytest.mark.parametrize("name", ["fig1", "fig2", "energy", "threshold"])
def test_reproduction_figures_read_well(drawn, name):
    """Every text of fig1, fig2, energy and threshold lies inside the figure
    (the panel (d) captions were cut off at the right edge), none runs over
    another panel, none shows a signed zero ("-0.00 µm"), an internal name
    ("fig1_reversed: ...", "(1)") or "ptfe"."""
    check_readable(name, drawn[name])


def _diagram(fig):
    (ax,) = [ax for ax in fig.axes if ax.get_title().startswith("(d)")]
    return ax


@pytest.mark.parametrize("name", ["fig1", "fig2"])
def test_panel_d_labels_stay_in_their_box(drawn, name):
    """Panel (d): each gap/overlap label lies inside the panel's box (fig1's ran
    over it), reads "gap X µm" or "overlap X µm" with X >= 0, and the caption
    states the magnification."""
    fig = drawn[name]
    r = rendered(fig)
    ax = _diagram(fig)
    labels = [t for t in ax.texts if "µm" in t.get_text()]
    assert len(labels) == 8  # 6 steel + 3 PTFE beads: 8 contacts
    for t in labels:
        assert re.fullmatch(r"(gap|overlap) \d+\.\d\d µm", t.get_text()), t.get_text()
        assert inside(t.get_window_extent(r), ax.bbox), f"{name}(d): {t.get_text()!r} runs over the box"
    caption = " ".join(t.get_text() for t in texts(ax, fig))
    assert re.search(r"drawn ×\d", caption), caption


def test_gap_text_never_shows_a_signed_zero():
    """fig2(d) showed "-0.00 µm" for a contact a hair open: a value that rounds
    to zero reads without a sign, whichever side of zero it is."""
    for gap_um in (-0.004, -0.0, 0.0, 0.004):
        s = paper_figures._gap_text(gap_um)
        assert s in ("gap 0.00 µm", "overlap 0.00 µm"), s
    assert paper_figures._gap_text(0.35) == "gap 0.35 µm" and paper_figures._gap_text(-1.03) == "overlap 1.03 µm"


def _marks_and_key(ax):
    """(letters marked on the traces of `ax`, {letter: label} of its legends'
    entries drawn as a letter)."""
    letters = {a.get_text() for a in ax.texts if isinstance(a, Annotation) and a.get_text() in MARK_MEANS}
    key = {}
    for legend in [c for c in ax.get_children() if isinstance(c, Legend)]:
        for handle, text in zip(legend.legend_handles, legend.get_texts()):
            m = re.fullmatch(r"\$\\mathbf\{(\w)\}\$", str(handle.get_marker())) if isinstance(handle, Line2D) else None
            if m:
                key[m.group(1)] = text.get_text()
    return letters, key


@pytest.mark.parametrize("name, marks", [("fig1", "IT"), ("fig2", "ITR")])
def test_a_key_explains_the_marks(drawn, name, marks):
    """Panel (b) marks the pulses I, T (and in fig2 R) and has a key that shows
    each letter as drawn with what it stands for."""
    (ax,) = [ax for ax in drawn[name].axes if ax.get_title().startswith("(b)")]
    letters, key = _marks_and_key(ax)
    assert letters == set(marks)
    assert set(key) == letters, key
    for letter, label in key.items():
        assert MARK_MEANS[letter] in label, (letter, label)


def test_titles_are_physical(drawn):
    """Each figure has a title that says what it shows in the paper's terms:
    threshold.png had none; the column figures name the paper's figure and
    the preload."""
    th = drawn["threshold"]
    assert "threshold" in th.axes[0].get_title().lower()
    for name, fig_label, preload in (("fig1", "Fig. 1", "no magnetic preload"),
                                     ("fig2", "Fig. 2", "2.38 N magnetic preload")):
        title = drawn[name].get_suptitle()
        assert title.startswith(fig_label) and preload in title, title
    assert "energy" in drawn["energy"].get_suptitle()


@pytest.mark.slow  # reproduce --fast of the reversed columns and the threshold search (~30 s): run by .ci/run
def test_reversed_and_threshold_figures_of_reproduce(tmp_path, monkeypatch):
    """reverse.png and threshold.png as `reproduce` draws them (the figures
    `draw_all` returns to it): titles named "fig1_reversed: ..." before, and
    threshold.png had none; both read well; the reversed panels key their
    I/T/R marks."""
    from jaxgran.paper.reproduce import reproduce

    kept = {}
    original = paper_figures.draw_all

    def keep(res, out, pdf=False):
        names, figures = original(res, out, pdf, return_figures=True)
        kept.update(figures)
        return names

    monkeypatch.setattr(paper_figures, "draw_all", keep)
    reproduce(str(tmp_path), only=("reverse", "threshold"), fast=True, progress_meter=jg.NoProgressMeter())
    assert set(kept) == {"reverse", "threshold"}
    for name, fig in kept.items():
        check_readable(name, fig)
    titles = [ax.get_title() for ax in kept["reverse"].axes]
    assert [t[:34] for t in titles] == ["Fig. 1 column struck from the PTFE", "Fig. 2 column struck from the PTFE"]
    assert "no preload" in titles[0] and "2.38 N preload" in titles[1], titles
    for ax in kept["reverse"].axes:
        letters, key = _marks_and_key(ax)
        assert {"I", "T"} <= letters and set(key) == letters, (ax.get_title(), letters, key)
        assert all(MARK_MEANS[k] in v for k, v in key.items()), key
    assert "threshold" in kept["threshold"].axes[0].get_title().lower()
