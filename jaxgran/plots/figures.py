"""Figures of the paper reproduction and of sweeps.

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
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from ..io.files import atomic_path
from ..observe.signals import dynamic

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
    registered with pyplot: it is freed when no longer referenced."""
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


def _save(fig, out, name, pdf, written):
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


def _nice(x):
    """The smallest of 1, 2, 5 times a power of ten that is >= x."""
    e = 10 ** np.floor(np.log10(x))
    for m in (1, 2, 5, 10):
        if m * e >= x:
            return m * e
    return 10 * e


# ---- columns of two chains (Figs. 1, 2 and the reversed columns) ---------------

GAUGE_LABELS = {
    "incident_8": "8th {inc} bead above interface",
    "incident_4": "4th {inc} bead above interface",
    "transmitted_4": "4th {tr} bead below interface",
    "transmitted_8": "8th {tr} bead below interface",
}

_MARK = {"I": ("k", "incident pulse"), "T": ("k", "transmitted pulse"), "R": ("C3", "reflected pulse")}


def _letter(letter):
    """A legend handle that shows a bold letter, as the traces are marked."""
    color, label = _MARK[letter]
    return Line2D([], [], ls="none", marker=rf"$\mathbf{{{letter}}}$", markersize=8, color=color, label=label)


def gauge_panel(ax, sol, an, inc="steel", tr="PTFE", mark_reflected=False):
    """Stacked, offset dynamic gauge traces with a force scale bar, the I/T/R
    marks and a key to them."""
    t = np.asarray(sol.ts) * 1e6
    order = ["incident_8", "incident_4", "transmitted_4", "transmitted_8"]
    traces = {k: np.asarray(dynamic(sol.gauge_at(an["gauges"][k]))) for k in order}
    span = max(np.ptp(x) for x in traces.values())
    step = 0.8 * span
    lines = []
    marked = set()
    for j, k in enumerate(order):
        off = -j * step
        lines += ax.plot(t, traces[k] + off, lw=1.1, label=GAUGE_LABELS[k].format(inc=inc, tr=tr))
        ti, amp = an["incident"][k]["time"], an["incident"][k]["amplitude"]
        letter = "I" if k.startswith("incident") else "T"
        marked.add(letter)
        ax.annotate(letter, (ti * 1e6, amp + off), xytext=(4, 2), textcoords="offset points", fontsize=9, weight="bold")
        if mark_reflected and k in an["reflected"] and an["reflected"][k]["time"] is not None:
            tr_ = an["reflected"][k]["time"] * 1e6
            y = np.interp(tr_, t, traces[k]) + off
            ax.annotate("R", (tr_, y), xytext=(4, 2), textcoords="offset points", fontsize=9, weight="bold",
                        color=_MARK["R"][0])
            marked.add("R")
    bar = _nice(span / 4)
    x0 = -0.04 * t[-1]
    y0 = -(len(order) - 1) * step
    ax.plot([x0, x0], [y0, y0 + bar], color="k", lw=2.5)
    ax.text(x0, y0 + bar / 2, f"{bar:g} N  ", va="center", ha="right", fontsize=8)
    ax.set_xlim(-0.12 * t[-1], t[-1])
    ax.set_xlabel("time (µs)")
    ax.set_ylabel("gauge force minus static force (N), traces offset")
    ax.set_yticks([])
    traces_key = ax.legend(handles=lines, fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.11), ncol=2,
                           frameon=False, title="gauge in the", title_fontsize=7, alignment="left")
    ax.add_artist(traces_key)
    ax.legend(handles=[_letter(m) for m in "ITR" if m in marked], fontsize=7, loc="upper right",
              bbox_to_anchor=(1.0, -0.11), frameon=False, title="marks", title_fontsize=7, alignment="left")


def displacement_panel(ax, sol, inc_seg="steel", tr_seg="ptfe", n_inc=5):
    t = np.asarray(sol.ts) * 1e6
    u = np.asarray(sol.u)
    s = sol.setup
    ords = ["1st", "2nd", "3rd", "4th", "5th"]
    for k in range(1, n_inc + 1):
        i = s.bead(inc_seg, k, from_end=True)
        ax.plot(t, u[:, i] * 1e6, lw=1.1, label=f"{ords[k - 1]} {segment_name(inc_seg)} bead above interface")
    i = s.bead(tr_seg, 1)
    ax.plot(t, u[:, i] * 1e6, lw=1.4, color="k", ls="--", label=f"1st {segment_name(tr_seg)} bead below interface")
    ax.set_xlabel("time (µs)")
    ax.set_ylabel("displacement from the touching, force-free position (µm)")
    ax.legend(fontsize=7)


def _gap_text(gap_um: float) -> str:
    """'gap 0.35 µm' / 'overlap 1.03 µm', never a signed zero."""
    word = "gap" if gap_um > 0 else "overlap"
    return f"{word} {abs(gap_um):.2f} µm"


def diagram_panel(ax, sol, t_at, inc_seg="steel", tr_seg="ptfe", n_inc=6, n_tr=3):
    """Bead positions near the interface at `t_at`, with overlaps and gaps
    magnified so they can be seen (magnification stated)."""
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
    colors = {inc_seg: "#9aa7b5", tr_seg: "#f3e3b5"}
    for j, (b, yc) in enumerate(zip(bodies, y)):
        ax.add_patch(Circle((0, yc), d / 2, fc=colors[inc_seg if j < n_inc else tr_seg], ec="k"))
        if j < len(gaps):
            ax.text(0.72 * d, yc - d / 2, _gap_text(-gaps[j] * 1e6), fontsize=7, va="center")
    y_iface = float(np.mean(y[n_inc - 1 : n_inc + 1]))
    ax.plot([-0.6 * d, 0.6 * d], [y_iface, y_iface], color="r", lw=0.9, ls=":")
    ax.set_aspect("equal")
    ax.set_xlim(-0.7 * d, 3.4 * d)
    ax.set_ylim(y[-1] - 0.7 * d, 0.7 * d)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"(d) beads next to the interface\nat t = {t[k] * 1e6:.0f} µs", fontsize=10)
    ax.legend(handles=[Patch(fc=colors[inc_seg], ec="k", label=segment_name(inc_seg)),
                       Patch(fc=colors[tr_seg], ec="k", label=segment_name(tr_seg)),
                       Line2D([], [], color="r", lw=0.9, ls=":", label="interface")],
              fontsize=7, loc="upper left", bbox_to_anchor=(0.0, 0.0), frameon=False, ncol=1,
              title=f"gaps and overlaps drawn ×{mag:g}\n(overlaps at most 30 % of a diameter)", title_fontsize=7,
              alignment="left")


def column_figure(sol, an, title, t_diagram, mark_reflected, out, name, pdf, written, inc="steel", tr="PTFE",
                  inc_seg="steel", tr_seg="ptfe"):
    fig = new_figure(figsize=(14, 6.6))
    a, b, c = fig.subplots(1, 3, width_ratios=[3, 3, 1.25])
    gauge_panel(a, sol, an, inc=inc, tr=tr, mark_reflected=mark_reflected)
    a.set_title("(b) gauge forces")
    displacement_panel(b, sol, inc_seg, tr_seg)
    b.set_title("(c) displacements")
    diagram_panel(c, sol, t_diagram, inc_seg, tr_seg)
    fig.suptitle(title)
    return _save(fig, out, name, pdf, written)


def _column_title(fig_label, sol, what):
    s = sol.setup
    gravity = "gravity on" if float(s.gravity) else "no gravity"
    return f"{fig_label}: {what}, {gravity}, striker at {float(s.striker.velocity):g} m/s"


def _preload_text(force):
    force = float(force)
    return f"{force:g} N magnetic preload" if force else "no magnetic preload"


def energy_figure(res, out, pdf, written):
    names = [n for n in ("fig1", "fig2") if n in res]
    fig = new_figure(figsize=(6.5 * len(names), 4.6))
    axes = fig.subplots(1, len(names), squeeze=False)
    for ax, n in zip(axes[0], names):
        sol, an = res[n]
        t = np.asarray(sol.ts) * 1e6
        ser = an["series"]
        for key, label in (("exact_near", "steel side (reflected)"), ("exact_transmitted", "PTFE side + wall"),
                           ("exact_striker", "striker"), ("exact_interface", "interface contact")):
            ax.plot(t, ser[key], label=label)
        ax.plot(t, ser["kinetic_incident"], ls=":", color="C0", label="steel side, kinetic energy only")
        ax.set_xlabel("time (µs)")
        ax.set_ylabel(r"share of the striker's kinetic energy $E_\mathrm{in}$")
        ax.set_title(f"Fig. {n[-1]} column, {_preload_text(sol.setup.magnetic_force)}", fontsize=10)
        ax.legend(fontsize=7)
    fig.suptitle(f"Where the striker's energy goes (exact partition, {PHYSICS_DOC})", fontsize=11)
    return _save(fig, out, "energy", pdf, written)


def fig3_figure(sol, an, out, pdf, written):
    s = sol.setup
    F = np.asarray(sol.contact_force)
    t = np.asarray(sol.ts)
    iface = s.interface_contact()
    fig = new_figure(figsize=(15, 4.8))
    axes = fig.subplots(1, 3)
    for ax, k, lab in ((axes[0], an["k_approach"], "(a) incident wave approaching the interface"),
                       (axes[1], an["k_200"], "(b) reflected signal reaches the 200th steel bead")):
        idx = np.arange(F.shape[1])
        ax.plot(idx - iface, F[k], lw=0.9)
        ax.axvline(0, color="r", ls=":", lw=0.8)
        ax.set_xlabel("contact index from the interface (negative: steel, positive: PTFE)")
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
    axes[2].plot(t[sl] * 1e3, u[sl, i] * 1e6, "k--", label="1st PTFE bead below interface")
    axes[2].set_xlabel("time (ms)")
    axes[2].set_ylabel("displacement from the touching, force-free position (µm)", fontsize=9)
    axes[2].set_title("(c) displacements next to the interface", fontsize=9)
    axes[2].legend(fontsize=7)
    n_steel = sum(seg.count for seg in s.segments[: s.interface])
    n_ptfe = s.n_beads - n_steel
    fig.suptitle(f"Fig. 3: {n_steel} steel + {n_ptfe} PTFE beads, no gravity, "
                 f"{_preload_text(s.magnetic_force)}")
    return _save(fig, out, "fig3", pdf, written)


def reverse_figure(res, out, pdf, written):
    names = [n for n in ("fig1_reversed", "fig2_reversed") if n in res]
    fig = new_figure(figsize=(6.8 * len(names), 5.2))
    axes = fig.subplots(1, len(names), squeeze=False)
    for ax, n in zip(axes[0], names):
        sol, an = res[n]
        gauge_panel(ax, sol, an, inc="PTFE", tr="steel", mark_reflected=True)
        force = float(sol.setup.magnetic_force)
        pre = f"{force:g} N preload on the struck PTFE bead" if force else "no preload"
        ax.set_title(f"Fig. {n[3]} column struck from the PTFE end, {pre}", fontsize=9)
    fig.suptitle("The diode run backwards: gauge forces when the PTFE end is struck", fontsize=11)
    return _save(fig, out, "reverse", pdf, written)


def threshold_figure(th, out, pdf, written):
    fig = new_figure(figsize=(6.4, 4.6))
    ax = fig.subplots()
    for h in th["history"]:
        a = np.asarray(h["amplitude"])
        o = np.asarray(h["opened"], dtype=bool)
        ax.plot(a[o], np.asarray(h["velocity"])[o], "o", color="C3")
        ax.plot(a[~o], np.asarray(h["velocity"])[~o], "o", color="C0")
    ax.plot([], [], "o", color="C3", label="gap opens between the 1st and 2nd steel beads above the interface")
    ax.plot([], [], "o", color="C0", label="no gap opens")
    if th.get("found"):
        ax.axvline(th["amplitude"], color="k", ls=":", label=f"threshold amplitude {th['amplitude']:.2f} N")
        ax.axvline(th["interface_static_force"], color="C2", ls="--",
                   label=f"static force on the interface {th['interface_static_force']:.3f} N")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("incident pulse amplitude at the 8th steel gauge (N, dynamic part)")
    ax.set_ylabel("striker impact velocity (m/s)")
    ax.set_title("Threshold of gap opening next to the interface\n"
                 "Fig. 2 column (2.38 N preload), striker velocity varied", fontsize=10)
    ax.legend(fontsize=7)
    return _save(fig, out, "threshold", pdf, written)


def dissipation_figure(dis, out, pdf, written):
    """Fig. 2 against the viscoelastic coefficient eta (`reproduce.revisit_dissipation`):
    the reflected pulse ratio, the energy split at 500 µs, the 4th steel gauge at
    three eta values, and the calibration of eta by the incident pulse's loss."""
    from ..paper.reproduce import PAPER_REFLECTED, dissipation_table

    tab = dissipation_table(dis)
    cal = dis["calibration"]
    unit = 1e8
    eta = np.array([t["eta_per_m_s"] for t in tab]) / unit
    xlab = r"viscoelastic coefficient $\eta$ ($10^8$ 1/(m s)), the same on every contact"

    def nan(x):
        return np.nan if x is None else x

    def levels(ax):
        for share, e in zip(cal["shares"], cal["eta"]):
            ax.axvline(e / unit, color="0.6", ls=":", lw=0.9)
            ax.annotate(f"{share:.0%} loss", (e / unit, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -10),
                        textcoords="offset points", fontsize=7, color="0.4")

    fig = new_figure(figsize=(12, 8.6))
    (a, b), (c, d) = fig.subplots(2, 2)
    for key, label, mk in (("ratio_4th_gauge", "4th steel gauge above the interface", "o"),
                           ("ratio_8th_gauge", "8th steel gauge above the interface", "s")):
        a.plot(eta, [nan(t[key]) for t in tab], marker=mk, label=label)
    a.axhline(PAPER_REFLECTED, color="k", ls="--", lw=0.9, label=f"paper: ≈ {PAPER_REFLECTED} of the incident")
    levels(a)
    a.set_ylim(0, 0.6)
    a.set_xlabel(xlab)
    a.set_ylabel("leading reflected compression pulse / incident pulse")
    a.set_title("(a) reflected compression pulse (dynamic gauge readings)", fontsize=10)
    a.legend(fontsize=7, loc="lower left")

    for key, label, style in (("near_500us", "steel side (reflected)", "-o"),
                              ("transmitted_500us", "PTFE side + wall (transmitted)", "-s"),
                              ("transmitted_paper_accounting_500us", "PTFE side, paper's accounting", "--s"),
                              ("dissipated_500us", "dissipated", "-^"),
                              ("interface_500us", "interface contact", "-v")):
        b.plot(eta, [nan(t[key]) for t in tab], style, ms=4, label=label)
    b.axhline(0.86, color="k", ls="--", lw=0.9, label="paper: ≈ 0.86 into the PTFE (its accounting)")
    levels(b)
    b.set_ylim(0, 1)
    b.set_xlabel(xlab)
    b.set_ylabel(r"share of the striker's kinetic energy $E_\mathrm{in}$ at 500 µs")
    b.set_title(f"(b) where the energy is at 500 µs (exact partition, {PHYSICS_DOC})", fontsize=10)
    b.legend(fontsize=7, loc="center right")

    show = [0] + [i for i, t in enumerate(tab) if t["eta_per_m_s"] in cal["eta"]]
    for i in show:
        _, sol, an = dis["lanes"][i]
        t = np.asarray(sol.ts) * 1e6
        y = np.asarray(dynamic(sol.gauge_at(an["gauges"]["incident_4"])))
        e = tab[i]["eta_per_m_s"]
        label = "elastic (η = 0)" if e == 0 else f"η = {e:.3g} 1/(m s), {tab[i]['loss_over_20_beads']:.0%} loss over 20 beads"
        (line,) = c.plot(t, y, lw=1.0, label=label)
        tr = an["reflected"]["incident_4"]["time"]
        if tr is not None:
            c.annotate("R", (tr * 1e6, np.interp(tr * 1e6, t, y)), xytext=(3, 3), textcoords="offset points",
                       fontsize=9, weight="bold", color=line.get_color())
    c.set_xlim(0, 600)
    c.set_xlabel("time (µs)")
    c.set_ylabel("4th steel gauge above the interface, minus static force (N)")
    c.set_title("(c) gauge force; R: leading reflected compression pulse", fontsize=10)
    c.legend(fontsize=7)

    ev = cal["evaluated"]
    d.plot(np.asarray(ev["eta"]) / unit, ev["loss"], "o", color="C0", ms=4, label="measured (root-find evaluations)")
    for share, e, L in zip(cal["shares"], cal["eta"], cal["loss"]):
        d.axhline(share, color="0.6", ls=":", lw=0.9)
        d.plot([e / unit], [L], "*", color="C3", ms=10)
    d.plot([], [], "*", color="C3", ms=10, label="chosen: loss = stated share")
    k0, k1 = cal["beads"]
    d.set_xlabel(r"viscoelastic coefficient $\eta$ ($10^8$ 1/(m s))")
    d.set_ylabel(f"1 - peak at steel bead {k1} / peak at bead {k0}")
    d.set_title("(d) calibration: loss of the incident pulse over 20 beads\n"
                "in a uniform steel chain (fig2's striker, magnet and gravity)", fontsize=10)
    d.legend(fontsize=7, loc="lower right")
    fig.suptitle("Fig. 2 column (2.38 N preload) with viscoelastic (Kuwabara-Kono) damping", fontsize=11)
    return _save(fig, out, "dissipation", pdf, written)


def draw_all(res, out, pdf=False, *, return_figures=False):
    """Draw every figure whose runs are in `res` into the folder `out`.

    Returns the written file names; with `return_figures=True`,
    (names, {figure name: Figure})."""
    written = []
    figures = {}
    if "fig1" in res:
        sol = res["fig1"][0]
        title = _column_title("Fig. 1", sol, f"struck from the steel end, {_preload_text(sol.setup.magnetic_force)}")
        figures["fig1"] = column_figure(*res["fig1"], title, 600e-6, False, out, "fig1", pdf, written)
    if "fig2" in res:
        sol = res["fig2"][0]
        title = _column_title("Fig. 2", sol, f"struck from the steel end, {_preload_text(sol.setup.magnetic_force)}")
        figures["fig2"] = column_figure(*res["fig2"], title, 200e-6, True, out, "fig2", pdf, written)
    if "fig1" in res or "fig2" in res:
        figures["energy"] = energy_figure(res, out, pdf, written)
    if "fig3" in res:
        figures["fig3"] = fig3_figure(*res["fig3"], out, pdf, written)
    if "fig1_reversed" in res:
        figures["reverse"] = reverse_figure(res, out, pdf, written)
    if "threshold" in res:
        figures["threshold"] = threshold_figure(res["threshold"], out, pdf, written)
    if "dissipation" in res:
        figures["dissipation"] = dissipation_figure(res["dissipation"], out, pdf, written)
    return (written, figures) if return_figures else written


# ---- sweeps ---------------------------------------------------------------------

#: The paper's operating points (magnetic force N, impact velocity m/s).
PAPER_POINTS = {"Fig. 1": (0.0, 0.44), "Fig. 2": (2.38, 0.44)}

_WINDOW = "mean over 400-600 µs"

#: Readable names of the registry observables (`jaxgran.observe.observables.REGISTRY`).
OBSERVABLE_LABELS = {
    "reflected_fraction": f"reflected energy fraction ({_WINDOW})",
    "transmitted_fraction": f"transmitted energy fraction ({_WINDOW})",
    "reflected_fraction_500us": "reflected energy fraction at 500 µs",
    "reflected_kinetic_fraction": f"reflected kinetic-energy fraction ({_WINDOW})",
    "transmitted_kinetic_fraction": f"transmitted kinetic-energy fraction ({_WINDOW})",
    "peak_gauge_steel8": "peak dynamic force at the 8th steel gauge above the interface",
    "peak_gauge_ptfe4": "peak dynamic force at the 4th PTFE gauge below the interface",
    "reflected_pulse_ratio": "reflected / incident pulse amplitude, 4th steel gauge",
    "arrival_steel4": "incident pulse arrival at the 4th steel gauge",
    "arrival_ptfe4": "transmitted pulse arrival at the 4th PTFE gauge",
    "gap_opened_interface": "gap opened between the 1st and 2nd steel beads above the interface (1: yes)",
    "energy_error": "largest relative energy error |H(t) - H(0)| / E_in",
    "smooth_peak_gauge_steel4": "smoothed peak dynamic force at the 4th steel gauge",
    "arrival_centroid_ptfe4": "pulse arrival centroid at the 4th PTFE gauge (100-500 µs)",
}

#: Readable names of the sweep parameters (`jaxgran.integrate.batch`); SEGMENT.attr
#: parameters are named from `_SEGMENT_ATTRS`.
PARAMETER_LABELS = {
    "magnetic_force": "magnetic preload on the top bead",
    "velocity": "striker impact velocity",
    "striker.velocity": "striker impact velocity",
    "striker.mass": "striker mass",
    "striker.E": "striker Young's modulus",
    "striker.nu": "striker Poisson's ratio",
    "wall.E": "wall Young's modulus",
    "wall.nu": "wall Poisson's ratio",
    "gravity": "gravitational acceleration",
    "damping": "contact damping coefficient",
    "eta": "viscoelastic (Kuwabara-Kono) damping coefficient",
    "alpha": "Hunt-Crossley damping coefficient",
}
_SEGMENT_ATTRS = {"E": "{} Young's modulus", "nu": "{} Poisson's ratio", "density": "{} density",
                  "mass": "mass of one {} bead", "diameter": "{} bead diameter"}

#: Units shown in a friendlier scale: SI unit -> (shown unit, factor).
_DISPLAY_UNITS = {"s": ("µs", 1e6), "Pa": ("GPa", 1e-9), "m": ("mm", 1e3), "kg": ("g", 1e3)}


def quantity_name(name: str) -> str:
    """Readable name of an observable or a sweep parameter (the raw name if unknown)."""
    if name in OBSERVABLE_LABELS:
        return OBSERVABLE_LABELS[name]
    if name in PARAMETER_LABELS:
        return PARAMETER_LABELS[name]
    seg, _, attr = name.rpartition(".")
    if seg and attr in _SEGMENT_ATTRS:
        return _SEGMENT_ATTRS[attr].format(segment_name(seg))
    return name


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


def _format_of(out) -> str:
    ext = os.path.splitext(os.fspath(out))[1].lower()
    if ext not in FORMATS:
        what = f"extension {ext!r}" if ext else "no extension"
        raise ValueError(f"{os.fspath(out)!r}: cannot write a figure with {what}; use one of {', '.join(FORMATS)}")
    return FORMATS[ext]


def sweep_map(res, out, observable=None):
    """A map of `observable` (default: the first) over a 2-D sweep, with contour
    lines and the paper's operating points; a curve for a 1-D sweep.

    `out` is the file to write, as PNG, PDF or SVG by its extension (None: write
    nothing). Returns the Figure."""
    fmt = None if out is None else _format_of(out)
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
    if res.mode == "zip" or len(res.axes) == 1:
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
    kind = {"product": "grid", "zip": "paired"}.get(res.mode, res.mode)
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
    columns 0..N-1. Writes `out` by its extension (None: nothing). Returns the Figure."""
    fmt = None if out is None else _format_of(out)
    fig = new_figure(figsize=(7.5, 4.8))
    ax = fig.subplots()
    t = np.asarray(ts) * 1e6
    g = np.asarray(gauge)
    traces = {label: g[:, body - 1] - g[0, body - 1] for label, body in run_gauges(setup).items()}
    span = max(float(np.ptp(x)) for x in traces.values()) or 1.0
    for j, (label, y) in enumerate(traces.items()):
        ax.plot(t, y - 0.8 * span * j, lw=1.0, label=label)
    # offset traces: a force scale bar instead of tick values that would mislead
    bar = _nice(span / 4)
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
    Returns the Figure."""
    fmt = None if out is None else _format_of(out)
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
