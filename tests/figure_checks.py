"""Reading a drawn figure as a physicist would (shared by tests/paper/test_figures.py
and tests/plots/test_figures.py): the figure is drawn on matplotlib's Agg canvas
first (only after a draw do the text extents hold the laid-out positions), then
every drawn text must lie inside the figure and off the other panels, show no
signed zero and no internal name, and spell PTFE so."""

import re

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.text import Text

#: Names from the code that must never reach a figure: preset and registry names.
INTERNAL = ("fig1", "fig2", "_reversed", "reflected_fraction", "magnetic_force", "ss316", "(1)")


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
