"""Figures as a physicist reads them (issue 13, section 6) and the files
`jaxgran plot` writes (section 5), on the real drawing code paths.

The column figures come from `paper_figures.draw_all`, the function `reproduce`
calls, on the 1 ms Fig. 1 and Fig. 2 runs of conftest.py (shared with the
rest of the suite, so they cost one compile there), analysed by
`reproduce.analyse_column` as `reproduce` does. Every figure is rendered
through matplotlib's Agg canvas before its text is measured: only after a
draw do the text extents hold the laid-out positions.
"""

import re

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.text import Annotation, Text

import jaxgran as jg
from jaxgran.paper import figures as paper_figures
from jaxgran.plots import figures as plots
from jaxgran.cli import main
from jaxgran.paper.analysis import analyse_column
from jaxgran.io.results import save_solution
from jaxgran.workflows.sweep import SweepResult

PNG = b"\x89PNG\r\n\x1a\n"
#: What each mark on the gauge traces stands for, as a physicist would read it.
MARK_MEANS = {"I": "incident", "T": "transmitted", "R": "reflected"}
#: Names from the code that must never reach a figure: preset and registry names.
INTERNAL = ("fig1", "fig2", "_reversed", "reflected_fraction", "magnetic_force", "ss316", "(1)")


# ---- reading a drawn figure ------------------------------------------------------------


def rendered(fig):
    """`fig` drawn on an Agg canvas (layout done), and its renderer."""
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def _undrawn_tick_labels(fig):
    """Tick labels matplotlib keeps but does not draw: those of ticks outside
    the axis' view interval."""
    out = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            tol = 1e-9 * max(abs(lo), abs(hi), 1e-300)
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                if not lo - tol <= tick.get_loc() <= hi + tol:
                    out |= {id(tick.label1), id(tick.label2)}
    return out


def texts(artist, fig):
    """The drawn, non-empty Text artists under `artist` (a figure or an axes)."""
    hidden = _undrawn_tick_labels(fig)
    return [t for t in artist.findobj(Text)
            if t.get_text().strip() and t.get_visible() and id(t) not in hidden]


def strip_math(s):
    """Text with its $...$ mathtext removed (E_\\mathrm{in} is notation, not a name)."""
    return re.sub(r"\$[^$]*\$", "", s)


def inside(box, outer, tol=1.0):
    return (box.x0 >= outer.x0 - tol and box.x1 <= outer.x1 + tol
            and box.y0 >= outer.y0 - tol and box.y1 <= outer.y1 + tol)


def overlap_area(a, b):
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return max(w, 0) * max(h, 0)


def check_readable(name, fig):
    """The checks every figure passes: all text inside the figure, no text of
    one panel over another panel's plotting area, no signed zero, no internal
    name, the PTFE chain spelled PTFE."""
    r = rendered(fig)
    everything = texts(fig, fig)
    assert everything, f"{name}: no text drawn"
    for t in everything:
        s = t.get_text()
        box = t.get_window_extent(r)
        assert inside(box, fig.bbox), f"{name}: {s!r} is cut off: {box} outside the figure {fig.bbox}"
        assert not re.search(r"(?<![\w.])[-−+]0(\.0+)?(?![\w.])", s), f"{name}: a signed zero in {s!r}"
        plain = strip_math(s)
        assert "_" not in plain and not any(w in plain for w in INTERNAL), f"{name}: an internal name in {s!r}"
        assert "ptfe" not in s, f"{name}: {s!r} spells the material in lower case (PTFE)"
    for ax in fig.axes:
        for t in texts(ax, fig):
            box = t.get_window_extent(r)
            for other in fig.axes:
                if other is not ax:
                    assert overlap_area(box, other.bbox) < 1.0, (
                        f"{name}: {t.get_text()!r} of the panel titled {ax.get_title()!r} runs over the panel "
                        f"titled {other.get_title()!r}")
    return r


# ---- the reproduction's figures ----------------------------------------------------------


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


# ---- jaxgran plot ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def saved(tmp_path_factory, fig2_run):
    """A small saved sweep (reflected fraction over preload x velocity, with
    the units a real sweep records: the registry's and the parameters') and a
    saved single run (the fig2 run), in their own folder."""
    d = tmp_path_factory.mktemp("plot")
    setup = jg.presets.fig2()
    units = {a: jg.model.params.resolve(setup, a).unit for a in ("magnetic_force", "velocity")}
    units["reflected_fraction"] = jg.observe.observables.REGISTRY["reflected_fraction"].unit
    F, v = np.array([0.0, 1.0, 2.38]), np.array([0.3, 0.44])
    res = SweepResult(axes=("magnetic_force", "velocity"), coords={"magnetic_force": F, "velocity": v},
                      grid="product", observables={"reflected_fraction": 0.1 + 0.2 * F[:, None] - 0.2 * v[None, :]},
                      result=np.zeros((3, 2), dtype=int), units=units, timings={}, metadata={})
    res.save(d / "sweep.npz")
    save_solution(d / "run.npz", fig2_run)
    return d


def _capture(monkeypatch, fn_name):
    """Wrap `plots.<fn_name>` so the figures `jaxgran plot` draws are kept."""
    figures = []
    original = getattr(plots, fn_name)

    def keep(*a, **k):
        figures.append(original(*a, **k))
        return figures[-1]

    monkeypatch.setattr(plots, fn_name, keep)
    return figures


HEADS = {".png": PNG, ".pdf": b"%PDF", ".svg": b"<?xml"}


@pytest.mark.parametrize("kind", ["sweep", "run"])
def test_plot_writes_the_format_its_name_says(saved, tmp_path, kind, capsys):
    """`jaxgran plot --out map.pdf` writes a PDF (it wrote a PNG), .svg an SVG,
    .png a PNG, each only under the name given."""
    src = saved / f"{kind}.npz"
    for ext, head in HEADS.items():
        out = tmp_path / f"map{ext}"
        assert main(["plot", str(src), "--out", str(out)]) == 0
        assert out.read_bytes().startswith(head), ext
        assert f"wrote {out}" in capsys.readouterr().out
    assert b"<svg" in (tmp_path / "map.svg").read_bytes()[:2000]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.pdf", "map.png", "map.svg"]


@pytest.mark.parametrize("kind", ["sweep", "run"])
@pytest.mark.parametrize("bad", ["p8", "map.gif"])
def test_plot_refuses_an_unknown_extension(saved, tmp_path, kind, bad):
    """`--out p8` wrote p8.png; an unknown extension or none is refused with a
    message that names --out and the formats, and nothing is written."""
    with pytest.raises(SystemExit, match=r"--out.*\.png.*\.pdf.*\.svg") as e:
        main(["plot", str(saved / f"{kind}.npz"), "--out", str(tmp_path / bad)])
    assert bad in str(e.value)
    assert list(tmp_path.iterdir()) == []


def test_sweep_map_reads_well(saved, tmp_path, monkeypatch):
    """The map `jaxgran plot` draws of a sweep: physical names and units on the
    axes, the colour bar and the title ("reflected_fraction (1)" was the label),
    all text inside the figure."""
    figures = _capture(monkeypatch, "sweep_map")
    assert main(["plot", str(saved / "sweep.npz"), "--out", str(tmp_path / "map.png")]) == 0
    (fig,) = figures
    check_readable("sweep map", fig)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "magnetic preload on the top bead (N)"
    assert ax.get_ylabel() == "striker impact velocity (m/s)"
    assert ax.get_title().startswith("reflected energy fraction")
    assert "reflected energy fraction" in fig.axes[1].get_ylabel()  # the colour bar


def test_plot_draws_a_run_s_gauge_traces(saved, tmp_path, monkeypatch, fig2_run):
    """`jaxgran plot RUN` draws the run's four gauges (8th and 4th steel beads
    above the interface, 4th and 8th PTFE below) as lines over the whole run,
    each the gauge's dynamic reading (offset traces: its range is the
    reading's), in a figure that reads well."""
    figures = _capture(monkeypatch, "run_traces")
    assert main(["plot", str(saved / "run.npz"), "--out", str(tmp_path / "run.png")]) == 0
    (fig,) = figures
    check_readable("run", fig)
    (ax,) = fig.axes
    s = fig2_run.setup
    gauges = {"8th steel bead above interface": s.bead("steel", 8, from_end=True),
              "4th steel bead above interface": s.bead("steel", 4, from_end=True),
              "4th PTFE bead below interface": s.bead("ptfe", 4),
              "8th PTFE bead below interface": s.bead("ptfe", 8)}
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert set(gauges) <= set(lines), sorted(lines)
    t_us = np.asarray(fig2_run.ts) * 1e6
    for label, body in gauges.items():
        line = lines[label]
        reading = np.asarray(fig2_run.gauge_at(body))
        np.testing.assert_allclose(line.get_xdata(), t_us)
        np.testing.assert_allclose(np.ptp(line.get_ydata()), np.ptp(reading - reading[0]), rtol=1e-9)
        assert np.ptp(reading) > 0.1  # a pulse passed this gauge: a trace, not a flat line


# ---- the rest of the reproduction, through reproduce itself --------------------------------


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
