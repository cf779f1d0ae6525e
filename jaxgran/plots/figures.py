"""Figures of runs, sweeps and switching curves, and the drawing helpers every
jaxgran figure uses (the paper's own figures are in `jaxgran.paper.figures`).

Drawn with matplotlib's object-oriented API only: every figure is a
`matplotlib.figure.Figure` made here, never through pyplot, and no backend is
chosen or changed (saving renders through matplotlib's Agg/PDF/SVG canvases
directly). So nothing here opens a window, and nothing changes the plotting
set-up of a notebook that imports it. Each drawing function writes its files
atomically (`jaxgran.io.files.atomic_path`) and returns its figure, which Jupyter
shows inline (`InlineFigure`).

Text follows the paper's physical names: "steel" and "PTFE" for the two chains,
forces in N, times in µs (ms for Fig. 3), displacements in µm.
"""

from __future__ import annotations

import io
import os

import numpy as np
from matplotlib.figure import Figure

from ..io.files import atomic_path

#: Formats `sweep_map` writes, by the extension of its output path.
FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}

PNG_DPI = 110

#: How segment names appear in text a user reads.
SEGMENT_NAMES = {"steel": "steel", "ptfe": "PTFE", "magnet": "magnetic"}

#: The exact energy partition is defined in this document.
PHYSICS_DOC = "docs/physics.md"


class InlineFigure(Figure):
    """A `Figure` that Jupyter displays inline as a PNG, also when pyplot (and
    with it IPython's inline backend) was never imported. Where the inline
    backend is active, its own formatter takes precedence; either way the
    figure is shown once."""

    def _repr_png_(self):
        buf = io.BytesIO()
        self.savefig(buf, format="png", dpi=96, bbox_inches="tight")
        return buf.getvalue()


def new_figure(**kwargs) -> InlineFigure:
    """A new figure with constrained layout (kwargs go to `Figure`), not
    registered with pyplot: it is freed when no longer referenced.

    Example:
        ```python
        setup = jg.presets.fig2()
        sol = jg.simulate(setup, 3e-4)
        fig = jg.plots.new_figure(figsize=(5.0, 3.0))  # constrained layout, not registered with pyplot
        ax = fig.subplots()
        for side, energy in sol.side_energy().items():
            ax.plot(sol.ts * 1e6, energy / sol.input_energy, label=side)
        ax.set_xlabel("time (µs)")
        ax.set_ylabel("share of the input energy")
        ax.legend(fontsize=7)
        fig.savefig("energy.png", dpi=100)
        print(f"{len(ax.lines)} curves, {sol.ts.size} saves up to {float(sol.ts[-1]) * 1e6:.0f} us")
        ```
    """
    kwargs.setdefault("layout", "constrained")
    return InlineFigure(**kwargs)


def plain_log_ticks(ax, axes="xy"):
    """Label the log-scaled `axes` ("x", "y" or "xy") of `ax` at 1, 2 and 5 per
    decade as plain numbers (0.2, 0.5, 1, 2) rather than as 2×10^-1."""
    from matplotlib.ticker import LogLocator, NullFormatter

    for name in axes:
        axis = ax.xaxis if name == "x" else ax.yaxis
        axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter("{x:g}")
        axis.set_minor_formatter(NullFormatter())


def segment_name(name: str) -> str:
    """A segment's name as text shows it ("ptfe" -> "PTFE")."""
    return SEGMENT_NAMES.get(name, name)


def save_figure(fig, out, name, pdf, written):
    """Write `fig` as OUT/NAME.png (and .pdf), atomically; append the names."""
    path = os.path.join(out, name + ".png")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=PNG_DPI, format="png")
    written.append(os.path.basename(path))
    if pdf:
        with atomic_path(os.path.join(out, name + ".pdf")) as tmp:
            fig.savefig(tmp, format="pdf")
        written.append(name + ".pdf")
    return fig


def nice(x):
    """The smallest of 1, 2, 5 times a power of ten that is >= x."""
    e = 10 ** np.floor(np.log10(x))
    for m in (1, 2, 5, 10):
        if m * e >= x:
            return m * e
    return 10 * e


# ---- sweeps ---------------------------------------------------------------------

#: The paper's operating points (magnetic force N, impact velocity m/s).
PAPER_POINTS = {"Fig. 1": (0.0, 0.44), "Fig. 2": (2.38, 0.44)}

#: Units shown in a friendlier scale: SI unit -> (shown unit, factor).
_DISPLAY_UNITS = {"s": ("µs", 1e6), "Pa": ("GPa", 1e-9), "m": ("mm", 1e3), "kg": ("g", 1e3)}


def quantity_name(name: str) -> str:
    """Readable name of an observable (`observables.LABELS`, beside the
    registry) or a parameter (`params.label`), the raw name if unknown."""
    from ..model.params import label
    from ..observe.observables import LABELS

    if name in LABELS:
        return LABELS[name]
    return label(name, segment_name)


def _display_unit(unit: str):
    """(unit as shown, factor to multiply SI values by); '' for dimensionless."""
    if unit in ("", "1", "?", None):
        return "", 1.0
    return _DISPLAY_UNITS.get(unit, (unit, 1.0))


def quantity_label(name: str, unit: str) -> str:
    """'readable name (unit)', the unit left out for dimensionless or unknown."""
    shown, _ = _display_unit(unit)
    return f"{quantity_name(name)} ({shown})" if shown else quantity_name(name)


def _wrap(text: str, width: int = 48) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text


def format_of(out) -> str:
    ext = os.path.splitext(os.fspath(out))[1].lower()
    if ext not in FORMATS:
        what = f"extension {ext!r}" if ext else "no extension"
        raise ValueError(f"{os.fspath(out)!r}: cannot write a figure with {what}; use one of {', '.join(FORMATS)}")
    return FORMATS[ext]


def sweep_map(res, out, observable=None):
    """A map of `observable` (default: the first) over a 2-D sweep, with contour
    lines and the paper's operating points; a curve for a 1-D sweep.

    `out` is the file to write, as PNG, PDF or SVG by its extension (None: write
    nothing). Returns the Figure.

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        res = jg.sweep(setup, {"magnetic_force": [0.0, 1.5, 3.0], "velocity": [0.3, 0.44]},
                       [reflected, "peak_gauge_steel8"], t_end=3e-4, progress_meter=jg.NoProgressMeter())
        fig = jg.plots.sweep_map(res, "preload_map.png")  # colour map with contours and the paper's operating points
        print(fig.axes[0].get_xlabel(), "|", fig.axes[0].get_ylabel())
        ```
    """
    fmt = None if out is None else format_of(out)
    name = observable or next(iter(res.observables))
    if name not in res.observables:
        raise ValueError(f"unknown observable {name!r}; the file has {', '.join(res.observables)}")
    arrays = [a for a in res.axes if np.ndim(res.coords[a]) > 1]
    if arrays:
        raise ValueError(f"axis {arrays[0]!r} holds a whole per-bead array per value; sweep_map draws axes of "
                         "single values (sweep one bead, e.g. steel.mass[3], or plot the Dataset yourself)")
    z_unit, z_scale = _display_unit(res.units.get(name, ""))
    z = np.where(res.failed, np.nan, np.asarray(res.observables[name], dtype=float) * z_scale)
    z_label = quantity_label(name, res.units.get(name, ""))

    def coord(a):
        _, scale = _display_unit(res.units.get(a, ""))
        return np.asarray(res.coords[a], dtype=float) * scale

    def axis_label(a):
        return quantity_label(a, res.units.get(a, ""))

    fig = new_figure(figsize=(6.6, 5.0))
    ax = fig.subplots()
    if res.grid == "zip" or len(res.axes) == 1:
        a = res.axes[0]
        x = coord(a)
        ax.plot(x, z if z.ndim == 1 else z.ravel(), "o-")
        ax.set_xlabel(axis_label(a))
        ax.set_ylabel(_wrap(z_label, 40))
        if res.failed.any():
            ax.plot(x[res.failed.ravel()], np.zeros(int(res.failed.sum())), "rx", label="failed simulation")
            ax.legend(fontsize=7)
    elif len(res.axes) == 2:
        a, b = res.axes
        x, y = coord(a), coord(b)
        mesh = ax.pcolormesh(x, y, z.T, shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=_wrap(z_label, 40))
        values = np.unique(z[np.isfinite(z)])
        if len(x) > 1 and len(y) > 1 and np.isfinite(z).sum() > 3 and values.size > 1:
            if values.size == 2:  # a yes/no observable: only the boundary between the two
                ax.contour(x, y, z.T, levels=[values.mean()], colors="w", linewidths=1.2)
            else:
                cs = ax.contour(x, y, z.T, colors="w", linewidths=0.8)
                ax.clabel(cs, fontsize=7, fmt="%.3g")
        ax.set_xlabel(axis_label(a))
        ax.set_ylabel(axis_label(b))
        if {a, b} == {"magnetic_force", "velocity"}:
            for label, (F, v) in PAPER_POINTS.items():
                px, py = (F, v) if a == "magnetic_force" else (v, F)
                ax.plot(px, py, "r*", ms=12, zorder=5)
                ax.annotate(f"paper's {label}", (px, py), xytext=(6, 6), textcoords="offset points", color="r",
                            fontsize=8, zorder=5, bbox={"fc": "white", "alpha": 0.8, "lw": 0, "pad": 1})
        if res.failed.any():
            X, Y = np.meshgrid(x, y, indexing="ij")
            ax.plot(X[res.failed], Y[res.failed], "rx", label="failed simulation")
            ax.legend(fontsize=7)
    else:
        raise ValueError(f"can draw 1-D or 2-D sweeps, this one has {len(res.axes)} axes")
    kind = {"product": "grid", "zip": "paired"}.get(res.grid, res.grid)
    ax.set_title(f"{_wrap(quantity_name(name), 60)}\n{kind} sweep of {res.result.size} simulations", fontsize=9)
    if fmt is not None:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format=fmt, **({"dpi": PNG_DPI} if fmt == "png" else {}))
    return fig


def run_gauges(setup) -> dict:
    """{label: body} of the gauges a single-run plot shows: the paper's (8th
    and 4th beads above the interface, 4th and 8th below), as far as the
    segments are long enough; four evenly spaced beads without an interface."""
    k = setup.interface
    if setup.interface_contact() is not None:
        near, far = setup.segments[k - 1], setup.segments[k]
        out = {}
        for j in (8, 4):
            if j <= near.count:
                out[f"{_ORDINALS.get(j, f'{j}th')} {segment_name(near.name)} bead above interface"] = setup.bead(
                    near.name, j, from_end=True)
        for j in (4, 8):
            if j <= far.count:
                out[f"{_ORDINALS.get(j, f'{j}th')} {segment_name(far.name)} bead below interface"] = setup.bead(far.name, j)
        if out:
            return out
    beads = sorted({int(round(x)) for x in np.linspace(1, setup.n_beads, min(4, setup.n_beads))})
    return {f"bead {b} from the impacted end": b for b in beads}


_ORDINALS = {4: "4th", 8: "8th"}


def run_traces(ts, gauge, setup, out, title: str = ""):
    """Gauge traces of a single run (`jaxgran plot RUN`): the dynamic reading
    (reading minus static reading) of each gauge of `run_gauges`, offset for
    legibility, against time in µs. `gauge[time, bead]` in N, bead 1..N as
    columns 0..N-1. Writes `out` by its extension (None: nothing). Returns the Figure.

    Example:
        ```python
        setup = jg.presets.fig2()
        sol = jg.simulate(setup, 3e-4, fields=("gauge",))
        # the paper's gauges (8th and 4th steel beads above the interface, 4th and 8th PTFE below), N against µs
        fig = jg.plots.run_traces(sol.ts, sol.gauge, setup, "gauges.png", title="fig2, first 300 µs")
        print([line.get_label() for line in fig.axes[0].lines[:4]])
        import os
        assert os.path.getsize("gauges.png") > 0
        ```
    """
    fmt = None if out is None else format_of(out)
    fig = new_figure(figsize=(7.5, 4.8))
    ax = fig.subplots()
    t = np.asarray(ts) * 1e6
    g = np.asarray(gauge)
    traces = {label: g[:, body - 1] - g[0, body - 1] for label, body in run_gauges(setup).items()}
    span = max(float(np.ptp(x)) for x in traces.values()) or 1.0
    for j, (label, y) in enumerate(traces.items()):
        ax.plot(t, y - 0.8 * span * j, lw=1.0, label=label)
    # offset traces: a force scale bar instead of tick values that would mislead
    bar = nice(span / 4)
    y0 = -0.8 * span * (len(traces) - 1)
    ax.plot([t[0] - 0.03 * t[-1]] * 2, [y0, y0 + bar], color="k", lw=2.5)
    ax.text(t[0] - 0.04 * t[-1], y0 + bar / 2, f"{bar:g} N ", va="center", ha="right", fontsize=8)
    ax.set_xlim(t[0] - 0.12 * t[-1], t[-1])
    ax.set_yticks([])
    ax.set_xlabel("time (µs)")
    ax.set_ylabel("gauge force minus static force (N), traces offset")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(title or f"gauge forces, {setup.n_beads} beads", fontsize=9)
    if fmt is not None:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format=fmt, **({"dpi": PNG_DPI} if fmt == "png" else {}))
    return fig


# ---- switching curves (`jaxgran threshold` with several velocities) -------------


def switching_curve_figure(curve, out, *, param: str, unit: str, observable: str = "reflected_fraction"):
    """F*(v): the threshold of `param` (SI `unit`) against the striker's impact
    velocity (m/s), from a `jaxgran.workflows.threshold.SwitchingCurve`, with the fitted
    power law C v^p over the found points, and the velocities without a
    threshold in the bracket marked along the bottom edge (never drawn as a
    value).

    `observable` names the observable whose crossing of `curve.level` defines
    the threshold (a registry name or an observable's `name`). `out` is the
    file to write, PNG, PDF or SVG by its extension (None: write nothing).
    Returns the Figure.

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        curve = jg.switching_curve(setup, [0.3, 0.44, 0.6], 0.5, bracket=(0.0, 5.0), window=(2e-4, 3e-4), n_coarse=8)
        fig = jg.plots.switching_curve_figure(curve, "switching.png", param="magnetic_force", unit="N",
                                              observable=reflected.name)
        print(fig.axes[0].get_title())
        ```
    """
    fmt = None if out is None else format_of(out)
    shown, scale = _display_unit(unit)
    v = np.asarray(curve.velocities, dtype=float)
    y = np.asarray(curve.thresholds, dtype=float)
    found = np.asarray(curve.found, dtype=bool) & np.isfinite(y)
    fig = new_figure(figsize=(6.4, 4.8))
    ax = fig.subplots()
    # linear axes: with a few velocities over a narrow range, log axes would
    # carry one tick label or none; the fit line shows the power law
    ax.plot(v[found], y[found] * scale, "o", color="C0", label="threshold found (safeguarded Newton)")
    C, p = curve.power_law
    if found.sum() >= 2 and np.isfinite(C) and np.isfinite(p):
        vv = np.linspace(v[found].min(), v[found].max(), 200)
        unit_text = f" {unit}" if shown else ""
        ax.plot(vv, C * vv**p * scale, "--", color="C1", lw=1.0,
                label=f"fit: {C:.4g}{unit_text} × (v / 1 m/s)$^{{{p:.4g}}}$")
    if (~found).any():
        # blended transform: x in data (m/s), y at the bottom edge of the axes
        ax.plot(v[~found], np.zeros(int((~found).sum())), "x", color="C3", ms=9, clip_on=False,
                transform=ax.get_xaxis_transform(), label="no threshold found in the bracket")
    ax.set_xlabel("striker impact velocity (m/s)")
    ax.set_ylabel(_wrap(f"threshold {quantity_label(param, unit)}", 56))
    ax.set_title(_wrap(f"Switching curve: {quantity_name(param)} at which the {quantity_name(observable)} "
                       f"crosses {curve.level:.4g}", 64) + f"\n{int(found.sum())} of {v.size} velocities, "
                 f"{curve.n_solves} simulations", fontsize=9)
    ax.legend(fontsize=7)
    if fmt is not None:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format=fmt, **({"dpi": PNG_DPI} if fmt == "png" else {}))
    return fig
