"""Figures of a fit (`jaxgran.fit`): the data against the fitted traces,
gauge by gauge; confidence ellipses; the identifiability diagnostics.

Drawn like `jaxgran.plots.figures`: matplotlib's object-oriented API only, files
written atomically, figures returned (Jupyter shows them inline). Times in µs
on the data's clock, forces in N (static load included, as the gauges read).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.patches import Ellipse

from ..io.files import atomic_path
from .figures import PNG_DPI, format_of, new_figure


def _write(fig, out):
    if out is not None:
        fmt = format_of(out)
        with atomic_path(out) as tmp:
            fig.savefig(tmp, format=fmt, **({"dpi": PNG_DPI} if fmt == "png" else {}))
    return fig


def fit_traces(result, out=None, title: str = ""):
    """The measured readings (dots) against the fitted model (line) of each
    gauge, one panel per gauge, with the residual RMS. Writes `out` by its
    extension (.png, .pdf, .svg; None: nothing). Returns the Figure.

    Example:
        ```python
        # a short steel-on-PTFE column (5 + 5 beads) under gravity and a 2 N magnet
        steel = jg.Segment(jg.materials.ss316(), 5, 4.76e-3, 0.45e-3, name="steel")
        ptfe = jg.Segment(jg.materials.ptfe(), 5, 4.76e-3, 0.123e-3, name="ptfe")
        setup = jg.Setup(jg.Striker(0.47e-3, 0.44, jg.materials.alumina()), [steel, ptfe],
                         jg.Wall(jg.materials.ss316()), gravity=9.81, magnetic_force=2.0)
        # "measured" gauges: beads 4 (steel) and 7 (PTFE) every 1 us over 100 us, 0.05 N noise
        sol = jg.simulate(setup, 1e-4, fields=("gauge",))
        t = np.arange(0.0, 1e-4, 1e-6)
        rng = np.random.default_rng(0)
        data = jg.Traces(t, {f"bead:{b}": np.interp(t, sol.ts, sol.gauge_at(b)) + 0.05 * rng.standard_normal(t.size)
                             for b in (4, 7)})
        res = jg.fit(setup, data, {"ptfe.E": 1.2e9, "velocity": 0.5}, noise=0.05)
        fig = jg.plots.fit_traces(res, "fit.png")  # data (dots) and fitted model (line), one panel per gauge
        print(len(fig.axes), "panels; RMS residuals (N):", {g: round(v, 4) for g, v in res.rms_residual.items()})
        import os
        assert os.path.getsize("fit.png") > 0
        ```
    """
    if out is not None:
        format_of(out)  # a bad extension is refused before drawing
    gauges = list(result.traces)
    fig = new_figure(figsize=(7.5, 1.9 * len(gauges) + 0.8))
    axes = np.atleast_1d(fig.subplots(len(gauges), 1, sharex=True))
    t_model = np.asarray(result.model_t) * 1e6
    for ax, g in zip(axes, gauges):
        tr = result.traces[g]
        ax.plot(tr["t"] * 1e6, tr["data"], ".", ms=2.0, color="0.55", label="data")
        ax.plot(t_model, result.model[g], lw=1.2, color="C0", label="fitted model")
        ax.set_ylabel(f"{g} (N)")
        ax.text(0.99, 0.92, f"RMS residual {result.rms_residual[g]:.3g} N, {result.n_points[g]} points",
                transform=ax.transAxes, ha="right", va="top", fontsize=7)
    axes[0].legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("time on the data's clock (µs); the impact at t0 = "
                        f"{result.t0 * 1e6:.4g} µs")
    est = ", ".join(f"{n} = {result.estimates[n]:.5g} ± {result.stderr[n]:.2g} {result.units.get(n, '')}".rstrip()
                    for n in result.names)
    fig.suptitle(title or f"gauge readings against the fit: {est}", fontsize=8)
    return _write(fig, out)


def confidence_ellipse(ax, result, x: str, y: str, n_sigma=(1, 2), scale=None, **kwargs):
    """Draw the n-sigma ellipses of parameters `x` and `y` on `ax`: the
    curves delta^T C^-1 delta = n^2 of their 2 x 2 covariance C, whose shadows
    on each axis are +- n standard errors (the joint probability inside is
    1 - exp(-n^2 / 2): 39 % for 1, 86 % for 2). `scale` = (sx, sy) divides
    the coordinates (e.g. to plot in GPa). Returns the ellipses."""
    i, j = result.names.index(x), result.names.index(y)
    sx, sy = (1.0, 1.0) if scale is None else scale
    C = np.asarray(result.covariance)[np.ix_([i, j], [i, j])] / np.outer([sx, sy], [sx, sy])
    if not np.all(np.isfinite(C)):
        raise ValueError(f"the covariance of {x!r} and {y!r} is not finite: a parameter is not identifiable")
    vals, vecs = np.linalg.eigh(C)
    angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
    centre = (result.estimates[x] / sx, result.estimates[y] / sy)
    out = []
    for k, n in enumerate(n_sigma):
        e = Ellipse(centre, 2 * n * math.sqrt(vals[1]), 2 * n * math.sqrt(vals[0]), angle=angle, fill=False,
                    lw=1.2, ls="-" if k == 0 else "--", **kwargs)
        ax.add_patch(e)
        out.append(e)
    ax.plot(*centre, "+", color=kwargs.get("color", "C0"))
    return out


def ellipse_figure(result, x: str, y: str, truth=None, scale=None, labels=None, out=None):
    """The 1- and 2-sigma ellipses of `x` and `y` (`confidence_ellipse`),
    with the true values ({name: value}) when known; `scale` = (sx, sy)
    divides the coordinates, `labels` = (x label, y label) names the axes.
    Returns the Figure.

    Example:
        ```python
        # a short steel-on-PTFE column (5 + 5 beads) under gravity and a 2 N magnet
        steel = jg.Segment(jg.materials.ss316(), 5, 4.76e-3, 0.45e-3, name="steel")
        ptfe = jg.Segment(jg.materials.ptfe(), 5, 4.76e-3, 0.123e-3, name="ptfe")
        setup = jg.Setup(jg.Striker(0.47e-3, 0.44, jg.materials.alumina()), [steel, ptfe],
                         jg.Wall(jg.materials.ss316()), gravity=9.81, magnetic_force=2.0)
        # "measured" gauges: beads 4 (steel) and 7 (PTFE) every 1 us over 100 us, 0.05 N noise
        sol = jg.simulate(setup, 1e-4, fields=("gauge",))
        t = np.arange(0.0, 1e-4, 1e-6)
        rng = np.random.default_rng(0)
        data = jg.Traces(t, {f"bead:{b}": np.interp(t, sol.ts, sol.gauge_at(b)) + 0.05 * rng.standard_normal(t.size)
                             for b in (4, 7)})
        res = jg.fit(setup, data, {"ptfe.E": 1.2e9, "velocity": 0.5}, noise=0.05)
        # 1- and 2-sigma ellipses of (E, v), E shown in GPa, with the values the data were made with
        fig = jg.plots.ellipse_figure(res, "ptfe.E", "velocity", truth={"ptfe.E": 1.46e9, "velocity": 0.44},
                                      scale=(1e9, 1.0), labels=("PTFE E (GPa)", "impact velocity (m/s)"),
                                      out="ellipse.png")
        d = np.array([1.46e9 - res.estimates["ptfe.E"], 0.44 - res.estimates["velocity"]])
        n_sigma = float(np.sqrt(d @ np.linalg.solve(res.covariance, d)))
        print(fig.axes[0].get_title(), f"- the truth lies on the {n_sigma:.2f}-sigma ellipse")
        assert n_sigma < 2
        ```
    """
    fig = new_figure(figsize=(5.0, 4.2))
    ax = fig.subplots()
    sx, sy = (1.0, 1.0) if scale is None else scale
    confidence_ellipse(ax, result, x, y, scale=scale, color="C0")
    if truth is not None:
        ax.plot(truth[x] / sx, truth[y] / sy, "x", color="C3", ms=8, label="true value")
        ax.legend(fontsize=7)
    se_x, se_y = result.stderr[x] / sx, result.stderr[y] / sy
    cx, cy = result.estimates[x] / sx, result.estimates[y] / sy
    ax.set_xlim(cx - 3 * se_x, cx + 3 * se_x)
    ax.set_ylim(cy - 3 * se_y, cy + 3 * se_y)
    if labels is None:
        labels = [f"{n} ({result.units.get(n, '')}" + (f" / {k:g}" if k != 1 else "") + ")"
                  for n, k in ((x, sx), (y, sy))]
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    i, j = result.names.index(x), result.names.index(y)
    ax.set_title(f"1- and 2-sigma ellipses (correlation {result.correlation[i, j]:+.2f})", fontsize=9)
    return _write(fig, out)


def identifiability_figure(result, out=None):
    """The singular values of the scaled Jacobian (1 / relative standard error
    along each direction; below 1 a direction is not identifiable), and each
    parameter's relative standard error. Returns the Figure.

    Example:
        ```python
        # a short steel-on-PTFE column (5 + 5 beads) under gravity and a 2 N magnet
        steel = jg.Segment(jg.materials.ss316(), 5, 4.76e-3, 0.45e-3, name="steel")
        ptfe = jg.Segment(jg.materials.ptfe(), 5, 4.76e-3, 0.123e-3, name="ptfe")
        setup = jg.Setup(jg.Striker(0.47e-3, 0.44, jg.materials.alumina()), [steel, ptfe],
                         jg.Wall(jg.materials.ss316()), gravity=9.81, magnetic_force=2.0)
        # "measured" gauges: beads 4 (steel) and 7 (PTFE) every 1 us over 100 us, 0.05 N noise
        sol = jg.simulate(setup, 1e-4, fields=("gauge",))
        t = np.arange(0.0, 1e-4, 1e-6)
        rng = np.random.default_rng(0)
        data = jg.Traces(t, {f"bead:{b}": np.interp(t, sol.ts, sol.gauge_at(b)) + 0.05 * rng.standard_normal(t.size)
                             for b in (4, 7)})
        res = jg.fit(setup, data, {"ptfe.E": 1.2e9, "velocity": 0.5}, noise=0.05)
        fig = jg.plots.identifiability_figure(res, out="identifiability.png")
        # singular values above 1: every direction of (E, v) is fixed by the data to better than 100 %
        print("singular values:", np.round(res.singular_values, 1), "identifiable:", res.identifiable)
        assert np.all(res.singular_values > 1)
        ```
    """
    fig = new_figure(figsize=(8.0, 3.2))
    a, b = fig.subplots(1, 2)
    S = np.asarray(result.singular_values)
    a.bar(range(1, S.size + 1), np.where(S > 0, S, np.nan), color="C0")
    a.axhline(1.0, color="C3", lw=1, ls="--", label="identifiable above")
    a.set_yscale("log")
    a.set_xticks(range(1, S.size + 1))
    a.set_xlabel("direction (right singular vector)")
    a.set_ylabel("singular value")
    a.legend(fontsize=7)
    a.set_title("scaled Jacobian J diag(c) / noise", fontsize=9)
    rel = [result.stderr[n] / result.scales[n] for n in result.names]
    rel = [x if math.isfinite(x) else np.nan for x in rel]  # not determined at all: no bar
    b.barh(range(len(rel)), rel, color=["C0" if result.identifiable[n] else "C3" for n in result.names])
    b.axvline(1.0, color="C3", lw=1, ls="--")
    b.set_xscale("log")
    b.set_yticks(range(len(rel)), list(result.names))
    b.set_xlabel("standard error / scale")
    b.set_title("relative standard errors", fontsize=9)
    return _write(fig, out)
