"""Figures of the linear spectrum (`jaxgran.modes`): the frequencies with the
segments' bulk bands, and the shapes of the localised modes; and the
transmission spectrum of a driven chain (`jaxgran.transmission`) against them.

Drawn like `jaxgran.plots.figures`: matplotlib's object-oriented API only, the
file written atomically, the figure returned. Frequencies in kHz, shapes as the
mass-normalised displacement of each bead (docs/physics.md, "Linear spectrum").
"""

from __future__ import annotations

import numpy as np

from ..io.files import atomic_path
from .figures import PNG_DPI, format_of, new_figure, segment_name


def modes_figure(result, out=None, *, localised_below: float = 5.0, bands=None, max_shapes: int = 6,
                 title: str = ""):
    """Two panels: left, each mode's frequency against its number, coloured by
    its participation ratio P (beads), with the top 2 sqrt(K/m) of each
    segment's bulk band as dashed lines (`bands`: {segment name: (low, high)
    band top, Hz}); right, the shapes of the modes with P < `localised_below`
    against the bead number (the `max_shapes` most localised of them). Writes `out` by its extension (.png, .pdf,
    .svg; None: nothing). Returns the Figure.

    Example:
        ```python
        steel, d = jg.materials.ss316(), 4.76e-3  # m
        segs = [jg.Segment(steel, 15, d, 0.45e-3, name="upper"), jg.Segment(steel, 1, d, 0.2e-3, name="light"),
                jg.Segment(steel, 15, d, 0.45e-3, name="lower")]  # a 0.2 g bead among 0.45 g ones, kg
        setup = jg.Setup(jg.Striker(0.47e-3, 0.44, steel), segs, jg.Wall(steel), magnetic_force=1.0)  # N
        m = jg.modes(setup)
        fig = jg.plots.modes_figure(m, "modes.png")  # the defect's mode, above the band, over ~1.5 beads
        print(len(fig.axes), "panels,", len(m.localised()), "localised mode(s) drawn")
        import os
        assert os.path.getsize("modes.png") > 0
        ```
    """
    if out is not None:
        format_of(out)  # a bad extension is refused before drawing
    f_khz = np.asarray(result.frequencies_hz) / 1e3
    P = np.asarray(result.participation)
    fig = new_figure(figsize=(9.0, 3.6))
    ax, ax2 = fig.subplots(1, 2)
    sc = ax.scatter(np.arange(1, f_khz.size + 1), f_khz, c=P, s=9, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="participation ratio P (beads)")
    for i, (name, (lo, hi)) in enumerate((bands or {}).items()):
        color = f"C{i + 1}"
        ax.axhline(hi / 1e3, ls="--", lw=0.9, color=color, label=f"{segment_name(name)} band top 2√(K/m)")
        if not np.isclose(lo, hi, rtol=1e-3):  # K varies along the segment (gravity): the top's range
            ax.axhspan(lo / 1e3, hi / 1e3, color=color, alpha=0.15, lw=0)
    if bands:
        ax.legend(fontsize=7, loc="upper left")
    ax.set_xlabel("mode number")
    ax.set_ylabel("frequency (kHz)")
    chosen = np.flatnonzero(P < localised_below)
    drawn = chosen[np.argsort(P[chosen])][:max_shapes]
    beads = np.arange(1, P.size + 1)
    shapes = np.asarray(result.shapes)
    for j in drawn:
        ax2.plot(beads, shapes[:, j] / np.max(np.abs(shapes[:, j])), ".-", ms=3, lw=0.8,
                 label=f"{f_khz[j]:.3g} kHz, P = {P[j]:.2f}")
    if chosen.size:
        ax2.legend(fontsize=7)
    else:
        ax2.text(0.5, 0.5, f"no mode with P < {localised_below:g} beads", ha="center", va="center",
                 transform=ax2.transAxes)
    ax2.set_xlabel("bead (1 = the impacted end)")
    ax2.set_ylabel("displacement / its largest")
    more = f", the {drawn.size} most localised of {chosen.size}" if chosen.size > drawn.size else ""
    ax2.set_title(f"localised modes (P < {localised_below:g}{more})", fontsize=9)
    fig.suptitle(title or "normal modes of the loaded static state", fontsize=9)
    if out is not None:
        fmt = format_of(out)
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format=fmt, **({"dpi": PNG_DPI} if fmt == "png" else {}))
    return fig


def transmission_figure(result, out=None, *, title: str = ""):
    """The transmission spectrum of a `jaxgran.transmission` result: the wall
    force amplitude at the drive frequency over the drive amplitude against
    the drive frequency (kHz), log scale, one curve per amplitude (failed
    lanes left out), with the top 2 sqrt(K/m) of each segment's bulk band
    (`segment_bands`, dashed; a shaded range where it varies along the
    segment) and the chain's highest linear mode (`modes`, dotted). Writes
    `out` by its extension (.png, .pdf, .svg; None: nothing). Returns the
    Figure. Source of the set-up: Boechler, Theocharis and Daraio, Nature
    Materials 10, 665 (2011).

    Example:
        ```python
        steel, d, m = jg.materials.ss316(), 4.76e-3, 0.45e-3  # m, kg
        setup = jg.Setup(jg.Striker(m, 0.0, steel), [jg.Segment(steel, 8, d, m)], jg.Wall(steel),
                         magnetic_force=1.0, drives=(jg.Force(1e-4, 6e3, ramp_cycles=20.0, body=1),))
        res = jg.transmission(setup, np.linspace(4e3, 40e3, 7), t_end=8e-3, transient=4e-3,
                              progress_meter=jg.NoProgressMeter())
        fig = jg.plots.transmission_figure(res, "transmission.png")
        print(fig.axes[0].get_yscale(), fig.axes[0].get_ylabel())
        ```
    """
    if out is not None:
        format_of(out)  # a bad extension is refused before drawing
    f_khz = np.asarray(result.frequencies) / 1e3
    T = np.where(np.asarray(result.failed), np.nan, np.asarray(result.transmission, dtype=float))
    fig = new_figure(figsize=(6.0, 3.8))
    ax = fig.subplots()
    for j, a in enumerate(np.asarray(result.amplitudes)):
        y = T[:, j]
        ok = np.isfinite(y) & (y > 0)
        ax.plot(f_khz[ok], y[ok], ".-", lw=1.0, ms=4, label=f"amplitude {a:.3g} {result.amplitude_unit}")
    for i, (name, (lo, hi)) in enumerate((result.band_tops_hz or {}).items()):
        color = f"C{i + 3}"
        ax.axvline(hi / 1e3, ls="--", lw=0.9, color=color, label=f"{segment_name(name)} band top 2√(K/m)")
        if not np.isclose(lo, hi, rtol=1e-3):
            ax.axvspan(lo / 1e3, hi / 1e3, color=color, alpha=0.15, lw=0)
    if result.highest_mode_hz is not None:
        ax.axvline(result.highest_mode_hz / 1e3, ls=":", lw=0.9, color="k", label="highest linear mode")
    ax.set_yscale("log")
    ax.set_xlabel("drive frequency (kHz)")
    unit = "" if result.transmission_unit == "1" else f" ({result.transmission_unit})"
    ax.set_ylabel(f"wall force amplitude / drive amplitude{unit}")
    ax.legend(fontsize=7)
    t0, t1 = result.window
    ax.set_title(title or f"transmission at the drive frequency (whole periods in {t0 * 1e3:.3g}-{t1 * 1e3:.3g} ms)",
                 fontsize=9)
    if out is not None:
        fmt = format_of(out)
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format=fmt, **({"dpi": PNG_DPI} if fmt == "png" else {}))
    return fig
