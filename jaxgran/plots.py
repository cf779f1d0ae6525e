"""Figures of the paper reproduction. matplotlib is imported lazily, with the
non-interactive Agg backend: nothing here ever opens a window."""

from __future__ import annotations

import os

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out, name, pdf, written):
    path = os.path.join(out, name + ".png")
    from .io import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    written.append(os.path.basename(path))
    if pdf:
        with atomic_path(os.path.join(out, name + ".pdf")) as tmp:
            fig.savefig(tmp, format="pdf")
        written.append(name + ".pdf")
    _plt().close(fig)


GAUGE_LABELS = {
    "incident_8": "8th {inc} bead above interface",
    "incident_4": "4th {inc} bead above interface",
    "transmitted_4": "4th {tr} bead below interface",
    "transmitted_8": "8th {tr} bead below interface",
}


def gauge_panel(ax, sol, an, inc="steel", tr="PTFE", mark_reflected=False):
    """Stacked, offset dynamic gauge traces with a force scale bar and I/T/R marks."""
    t = np.asarray(sol.ts) * 1e6
    g = np.asarray(sol.gauge)
    order = ["incident_8", "incident_4", "transmitted_4", "transmitted_8"]
    traces = {k: g[:, an["gauges"][k] - 1] - g[0, an["gauges"][k] - 1] for k in order}
    span = max(np.ptp(x) for x in traces.values())
    step = 0.8 * span
    for j, k in enumerate(order):
        off = -j * step
        ax.plot(t, traces[k] + off, lw=1.1, label=GAUGE_LABELS[k].format(inc=inc, tr=tr))
        ti, amp = an["incident"][k]["time"], an["incident"][k]["amplitude"]
        letter = "I" if k.startswith("incident") else "T"
        ax.annotate(letter, (ti * 1e6, amp + off), xytext=(4, 2), textcoords="offset points", fontsize=9, weight="bold")
        if mark_reflected and k in an["reflected"] and an["reflected"][k]["time"] is not None:
            tr_ = an["reflected"][k]["time"] * 1e6
            y = np.interp(tr_, t, traces[k]) + off
            ax.annotate("R", (tr_, y), xytext=(4, 2), textcoords="offset points", fontsize=9, weight="bold", color="C3")
    bar = _nice(span / 4)
    x0 = -0.04 * t[-1]
    y0 = -(len(order) - 1) * step
    ax.plot([x0, x0], [y0, y0 + bar], color="k", lw=2.5)
    ax.text(x0, y0 + bar / 2, f"{bar:g} N  ", va="center", ha="right", fontsize=8)
    ax.set_xlim(-0.12 * t[-1], t[-1])
    ax.set_xlabel("time (µs)")
    ax.set_ylabel("gauge reading minus static reading (N), traces offset")
    ax.set_yticks([])
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)


def _nice(x):
    e = 10 ** np.floor(np.log10(x))
    for m in (1, 2, 5, 10):
        if m * e >= x:
            return m * e
    return 10 * e


def displacement_panel(ax, sol, inc_seg="steel", tr_seg="ptfe", n_inc=5):
    t = np.asarray(sol.ts) * 1e6
    u = np.asarray(sol.u)
    s = sol.setup
    ords = ["1st", "2nd", "3rd", "4th", "5th"]
    for k in range(1, n_inc + 1):
        i = s.bead(inc_seg, k, from_end=True)
        ax.plot(t, u[:, i] * 1e6, lw=1.1, label=f"{ords[k - 1]} {inc_seg} bead above interface")
    i = s.bead(tr_seg, 1)
    ax.plot(t, u[:, i] * 1e6, lw=1.4, color="k", ls="--", label=f"1st {tr_seg} bead below interface")
    ax.set_xlabel("time (µs)")
    ax.set_ylabel("displacement from zero-field touching position (µm)")
    ax.legend(fontsize=7)


def diagram_panel(ax, sol, t_at, inc_seg="steel", tr_seg="ptfe", n_inc=6, n_tr=3):
    """Bead positions near the interface at `t_at`, with overlaps and gaps
    magnified so they can be seen (magnification stated)."""
    from matplotlib.patches import Circle

    s = sol.setup
    t = np.asarray(sol.ts)
    k = int(np.argmin(np.abs(t - t_at)))
    u = np.asarray(sol.u)[k]
    bodies = [s.bead(inc_seg, j, from_end=True) for j in range(n_inc, 0, -1)] + [s.bead(tr_seg, j) for j in range(1, n_tr + 1)]
    d = 4.76  # mm, drawn diameter
    gaps = np.array([u[b] - u[b + 1] for b in bodies[:-1]])  # overlap (m), negative = gap
    widest = max(-gaps.min(), 1e-9)
    mag = _nice(0.3 * d * 1e-3 / widest)
    y = [0.0]
    for ov in gaps:
        # gaps to scale (x mag); overlaps too, but clipped at 30 % of a diameter
        y.append(y[-1] - (d - min(mag * ov * 1e3, 0.3 * d)))
    for j, (b, yc) in enumerate(zip(bodies, y)):
        steel = j < n_inc
        ax.add_patch(Circle((0, yc), d / 2, fc="#9aa7b5" if steel else "#f3e3b5", ec="k"))
        if j < len(gaps):
            ax.text(d * 0.75, yc - d / 2, f"{-gaps[j] * 1e6:+.2f} µm", fontsize=7, va="center")
    ax.set_aspect("equal")
    ax.set_xlim(-d, 2.2 * d)
    ax.set_ylim(y[-1] - d, d)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"t = {t[k] * 1e6:.0f} µs\ngaps (+) and overlaps (−)\nmagnified ×{mag:g}", fontsize=8)
    ax.axhline(np.mean(y[n_inc - 1 : n_inc + 1]), color="r", lw=0.8, ls=":")


def column_figure(sol, an, title, t_diagram, mark_reflected, out, name, pdf, written, inc="steel", tr="PTFE",
                  inc_seg="steel", tr_seg="ptfe"):
    plt = _plt()
    fig = plt.figure(figsize=(13, 6))
    gs = fig.add_gridspec(1, 3, width_ratios=[3, 3, 1.2])
    a, b, c = (fig.add_subplot(gs[0, j]) for j in range(3))
    gauge_panel(a, sol, an, inc=inc, tr=tr, mark_reflected=mark_reflected)
    a.set_title("(b) gauge forces")
    displacement_panel(b, sol, inc_seg, tr_seg)
    b.set_title("(c) displacements")
    diagram_panel(c, sol, t_diagram, inc_seg, tr_seg)
    c.set_xlabel("(d) positions near the interface")
    fig.suptitle(title)
    fig.tight_layout()
    _save(fig, out, name, pdf, written)


def energy_figure(res, out, pdf, written):
    plt = _plt()
    names = [n for n in ("fig1", "fig2") if n in res]
    fig, axes = plt.subplots(1, len(names), figsize=(6.5 * len(names), 4.2), squeeze=False)
    for ax, n in zip(axes[0], names):
        sol, an = res[n]
        t = np.asarray(sol.ts) * 1e6
        ser = an["series"]
        for key, label in (("exact_near", "steel side (reflected)"), ("exact_transmitted", "PTFE side + wall"),
                           ("exact_striker", "striker"), ("exact_interface", "interface contact")):
            ax.plot(t, ser[key], label=label)
        ax.plot(t, ser["kinetic_incident"], ls=":", color="C0", label="steel side, kinetic only")
        ax.set_xlabel("time (µs)")
        ax.set_ylabel("share of striker kinetic energy E_in")
        ax.set_title(f"{n}: energy partition (exact, physics.md)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, out, "energy", pdf, written)


def fig3_figure(sol, an, out, pdf, written):
    plt = _plt()
    s = sol.setup
    F = np.asarray(sol.contact_force)
    t = np.asarray(sol.ts)
    iface = s.interface_contact()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for ax, k, lab in ((axes[0], an["k_approach"], "(a) incident wave approaching the interface"),
                       (axes[1], an["k_200"], "(b) reflected signal reaches the 200th steel bead")):
        idx = np.arange(F.shape[1])
        ax.plot(idx - iface, F[k], lw=0.9)
        ax.axvline(0, color="r", ls=":", lw=0.8)
        ax.set_xlabel("contact index relative to the interface (negative = steel)")
        ax.set_ylabel("contact force (N)")
        ax.set_title(f"{lab}\nt = {t[k] * 1e3:.3f} ms", fontsize=9)
        ax.set_xlim(-450, 100)
    u = np.asarray(sol.u)
    k0 = max(int(np.argmin(np.abs(t - an["t_hit"]))) - 40, 0)
    sl = slice(k0, min(k0 + 200, len(t)))
    ords = ["1st", "2nd", "3rd", "4th", "5th"]
    for j in range(1, 6):
        i = s.bead("steel", j, from_end=True)
        axes[2].plot(t[sl] * 1e3, u[sl, i] * 1e6, label=f"{ords[j - 1]} steel bead above interface")
    i = s.bead("ptfe", 1)
    axes[2].plot(t[sl] * 1e3, u[sl, i] * 1e6, "k--", label="1st PTFE bead")
    axes[2].set_xlabel("time (ms)")
    axes[2].set_ylabel("displacement (µm)")
    axes[2].set_title("(c) displacements next to the interface", fontsize=9)
    axes[2].legend(fontsize=7)
    n_steel = sum(seg.count for seg in s.segments[: s.interface])
    n_ptfe = s.n_beads - n_steel
    fig.suptitle(f"Fig. 3: {n_steel} steel + {n_ptfe} PTFE beads, no gravity, {float(s.magnetic_force):g} N preload")
    fig.tight_layout()
    _save(fig, out, "fig3", pdf, written)


def reverse_figure(res, out, pdf, written):
    plt = _plt()
    names = [n for n in ("fig1_reversed", "fig2_reversed") if n in res]
    fig, axes = plt.subplots(1, len(names), figsize=(6.5 * len(names), 4.5), squeeze=False)
    for ax, n in zip(axes[0], names):
        sol, an = res[n]
        gauge_panel(ax, sol, an, inc="PTFE", tr="steel", mark_reflected=True)
        ax.set_title(f"{n}: struck from the PTFE end, preload {float(sol.setup.magnetic_force):g} N", fontsize=9)
    fig.tight_layout()
    _save(fig, out, "reverse", pdf, written)


def threshold_figure(th, out, pdf, written):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for h in th["history"]:
        a = np.asarray(h["amplitude"])
        o = np.asarray(h["opened"])
        ax.plot(a[o], np.asarray(h["velocity"])[o], "o", color="C3")
        ax.plot(a[~o], np.asarray(h["velocity"])[~o], "o", color="C0")
    ax.plot([], [], "o", color="C3", label="gap opens (interfacial | 2nd steel bead)")
    ax.plot([], [], "o", color="C0", label="no gap")
    if th.get("found"):
        ax.axvline(th["amplitude"], color="k", ls=":", label=f"threshold {th['amplitude']:.2f} N")
        ax.axvline(th["interface_static_force"], color="C2", ls="--",
                   label=f"interface preload {th['interface_static_force']:.3f} N")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("incident amplitude at the 8th steel gauge (N, dynamic)")
    ax.set_ylabel("striker velocity (m/s)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, out, "threshold", pdf, written)


def draw_all(res, out, pdf=False):
    """Draw every figure whose runs are in `res`; returns the file names."""
    written = []
    if "fig1" in res:
        column_figure(*res["fig1"], "Fig. 1: no magnetic preload, gravity on", 600e-6, False, out, "fig1", pdf, written)
    if "fig2" in res:
        column_figure(*res["fig2"], "Fig. 2: 2.38 N magnetic preload, gravity on", 200e-6, True, out, "fig2", pdf, written)
    if "fig1" in res or "fig2" in res:
        energy_figure(res, out, pdf, written)
    if "fig3" in res:
        fig3_figure(*res["fig3"], out, pdf, written)
    if "fig1_reversed" in res:
        reverse_figure(res, out, pdf, written)
    if "threshold" in res:
        threshold_figure(res["threshold"], out, pdf, written)
    return written


#: The paper's operating points (magnetic force N, impact velocity m/s).
PAPER_POINTS = {"Fig. 1": (0.0, 0.44), "Fig. 2": (2.38, 0.44)}


def sweep_map(res, out, observable=None):
    """A map of `observable` (default: the first) over a 2-D sweep, with contour
    lines and the paper's operating points; a curve for a 1-D sweep."""
    plt = _plt()
    name = observable or next(iter(res.observables))
    if name not in res.observables:
        raise ValueError(f"unknown observable {name!r}; the file has {', '.join(res.observables)}")
    z = np.where(res.failed, np.nan, np.asarray(res.observables[name], dtype=float))
    unit = res.units.get(name, "")
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    if res.mode == "zip" or len(res.axes) == 1:
        a = res.axes[0]
        x = np.asarray(res.coords[a])
        ax.plot(x, z if z.ndim == 1 else z.ravel(), "o-")
        ax.set_xlabel(f"{a} ({res.units.get(a, '')})")
        ax.set_ylabel(f"{name} ({unit})")
        if res.failed.any():
            ax.plot(x[res.failed.ravel()], np.zeros(int(res.failed.sum())), "rx", label="failed lane")
            ax.legend()
    elif len(res.axes) == 2:
        a, b = res.axes
        x, y = np.asarray(res.coords[a]), np.asarray(res.coords[b])
        mesh = ax.pcolormesh(x, y, z.T, shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=f"{name} ({unit})")
        if len(x) > 1 and len(y) > 1 and np.isfinite(z).sum() > 3:
            cs = ax.contour(x, y, z.T, colors="w", linewidths=0.8)
            ax.clabel(cs, fontsize=7)
        ax.set_xlabel(f"{a} ({res.units.get(a, '')})")
        ax.set_ylabel(f"{b} ({res.units.get(b, '')})")
        if {a, b} == {"magnetic_force", "velocity"}:
            for label, (F, v) in PAPER_POINTS.items():
                px, py = (F, v) if a == "magnetic_force" else (v, F)
                ax.plot(px, py, "r*", ms=12)
                ax.annotate(label, (px, py), xytext=(5, 5), textcoords="offset points", color="r")
        if res.failed.any():
            X, Y = np.meshgrid(x, y, indexing="ij")
            ax.plot(X[res.failed], Y[res.failed], "rx", label="failed lane")
            ax.legend(fontsize=7)
    else:
        raise ValueError(f"can draw 1-D or 2-D sweeps, this one has {len(res.axes)} axes")
    ax.set_title(f"{name} ({res.mode} sweep, {res.result.size} lanes)", fontsize=9)
    fig.tight_layout()
    written = []
    _save(fig, os.path.dirname(os.path.abspath(out)), os.path.splitext(os.path.basename(out))[0], False, written)
    return out
