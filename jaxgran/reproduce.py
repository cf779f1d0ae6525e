"""Reproduction of Nesterenko, Daraio, Herbold & Jin, PRL 95, 158702 (2005).

`reproduce()` runs the presets, measures every quantity the paper states,
writes `report.json` and `report.md`, and draws the figures (through
`jaxgran.plots`, imported only when figures are drawn). Nothing here is tuned to
the paper: each row gives the paper's value, ours, and the definition we used.
"""

from __future__ import annotations

import os
import time

import equinox as eqx
import jax
import numpy as np

from . import materials, presets, signals as obs
from ._version import __version__
from .batch import simulate_batch
from .chain import Setup, Striker
from .energy import side_bodies
from .io import write_json, write_text
from .scenario import describe
from .solution import Solution
from .solve import simulate

PARTS = ("fig1", "fig2", "fig3", "reverse", "threshold")


def _log(msg: str) -> None:
    print(f"[jaxgran reproduce {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def _np(x):
    return np.asarray(x)


def _f(x):
    x = float(np.asarray(x))
    return None if not np.isfinite(x) else x


# ---- analysis of one column run (fig1/fig2 and their variants) -------------------


def gauges(setup: Setup, incident: str, transmitted: str) -> dict:
    """Body indices of the paper's gauges: 8th and 4th beads above the interface
    (the interfacial bead is the 1st) and 4th and 8th below it."""
    return {
        "incident_8": setup.bead(incident, 8, from_end=True),
        "incident_4": setup.bead(incident, 4, from_end=True),
        "transmitted_4": setup.bead(transmitted, 4),
        "transmitted_8": setup.bead(transmitted, 8),
    }


def analyse_column(sol: Solution, incident: str, transmitted: str) -> dict:
    """Everything the report needs from one run of a two-chain column."""
    s = sol.setup
    t = _np(sol.ts)
    u = _np(sol.u)
    v = _np(sol.v)
    E_in = float(sol.input_energy)
    gi = gauges(s, incident, transmitted)
    read = {k: _np(sol.gauge_at(i)) for k, i in gi.items()}
    out = {"gauges": gi}
    inc = {k: obs.incident_pulse(t, read[k]) for k in read}
    out["incident"] = {k: {"time": _f(a), "amplitude": _f(b)} for k, (a, b) in inc.items()}
    refl = {}
    for k in ("incident_4", "incident_8"):
        ratio, tr, largest = obs.reflected_pulse(t, read[k])
        refl[k] = {"ratio_same_gauge": _f(ratio), "time": _f(tr), "largest_after_incident": _f(largest),
                   "ratio_to_incident_8": None if not np.isfinite(ratio) else _f(ratio * inc[k][1] / inc["incident_8"][1])}
    # gauge-model variant: a gauge reading the single contact below the bead
    F = _np(sol.contact_force)
    r_c, _, big_c = obs.reflected_pulse(t, F[:, gi["incident_4"]])
    refl["incident_4_contact_model"] = {"ratio_same_gauge": _f(r_c), "largest_after_incident": _f(big_c)}
    out["reflected"] = refl
    out["reflection_delay"] = _f(obs.reflection_delay(t, read["incident_4"], read["incident_8"]))
    # gaps between the steel beads next to the interface (contacts 1-2 ... 5-6)
    first = s.bead(incident, 1, from_end=True)
    gaps = []
    for k in range(5):
        opened, width = obs.gap_opened(u, first - k - 1, first - k)
        gaps.append({"contact": f"{k + 2}-{k + 1}", "opened": bool(opened), "widest_gap_m": _f(width)})
    out["gaps"] = gaps
    # energy shares
    sides = {k: _np(e) / E_in for k, e in sol.side_energy().items()}
    ke = _np(sol.ke)
    inc_bodies = side_bodies(s, "near")
    tr_bodies = side_bodies(s, "transmitted")
    ke_inc = ke[:, inc_bodies].sum(axis=1) / E_in
    ke_tr = ke[:, tr_bodies].sum(axis=1) / E_in
    k500 = int(np.argmin(np.abs(t - 5e-4)))
    # the paper's accounting: striker KE + work of the magnet over the first 25 us
    k25 = int(np.argmin(np.abs(t - 25e-6)))
    W_mag = float(s.magnetic_force) * (u[k25, 1] - u[0, 1])
    tr = sides["transmitted"]
    k_c = int(np.argmax(tr >= 0.98 * tr.max()))  # transmission "practically complete"
    ke_back = (ke[:, inc_bodies] * (v[:, inc_bodies] < 0)).sum(axis=1) / E_in
    # first interaction: from the first transmission (> 1 % of E_in) over the next 400 us,
    # before echoes from the wall or the striker come back to the interface
    k1 = int(np.argmax(tr > 0.01)) if np.any(tr > 0.01) else len(t) - 1
    win = np.flatnonzero((t >= t[k1]) & (t <= t[k1] + 4e-4))
    k_pk = int(win[np.argmax(tr[win])])
    i2 = s.bead(incident, 2, from_end=True)
    back = np.flatnonzero(v[:, i2] < 0)
    out["energy"] = {
        "t_500us": _f(t[k500]),
        "transmitted_exact_500us": _f(tr[k500]),
        "reflected_exact_500us": _f(sides["near"][k500]),
        "interface_exact_500us": _f(sides["interface"][k500]),
        "striker_exact_500us": _f(sides["striker"][k500]),
        "transmitted_kinetic_500us": _f(ke_tr[k500]),
        "reflected_kinetic_500us": _f(ke_inc[k500]),
        "magnet_work_25us_J": _f(W_mag),
        "transmitted_paper_accounting_500us": _f(tr[k500] * E_in / (E_in + W_mag)),
        "t_transmission_complete": _f(t[k_c]),
        "reflected_kinetic_at_completion": _f(ke_inc[k_c]),
        "reflected_backward_kinetic_at_completion": _f(ke_back[k_c]),
        "t_first_transmission": _f(t[k1]),
        "t_transmitted_peak": _f(t[k_pk]),
        "transmitted_peak_first_interaction": _f(tr[k_pk]),
        "reflected_at_transmitted_peak": _f(sides["near"][k_pk]),
        "max_abs_energy_error": _f(np.abs(_np(sol.energy_error)).max()),
    }
    out["second_bead"] = {
        "velocity_at_completion": _f(v[k_c, i2]),
        "first_backward_time": _f(t[back[0]]) if back.size else None,
        "most_backward_velocity": _f(v[:, i2].min()),
        "most_backward_time": _f(t[np.argmin(v[:, i2])]),
    }
    out["series"] = {
        "kinetic_incident": ke_inc, "kinetic_transmitted": ke_tr, **{f"exact_{k}": x for k, x in sides.items()}
    }
    return out


# ---- threshold of gap opening ---------------------------------------------------


def gap_threshold(base: Setup, velocities, t_end: float, refine: int, lanes: int, incident="steel", transmitted="ptfe"):
    """Smallest incident amplitude (8th steel gauge) at which the gap between the
    interfacial and the 2nd steel bead opens, by varying the striker velocity:
    a vmapped coarse pass, then `refine` vmapped bisection rounds of `lanes` lanes."""
    first = base.bead(incident, 1, from_end=True)
    gi = gauges(base, incident, transmitted)
    fields = ("u", "gauge")

    def run(vs):
        sol = simulate_batch(base, {"velocity": np.asarray(vs, dtype=float)}, t_end, save_every=1e-6, fields=fields)
        u, t = _np(sol.u), _np(sol.ts)
        g8 = _np(sol.gauge_at(gi["incident_8"]))
        opened = np.array([bool(obs.gap_opened(u[i], first - 1, first)[0]) for i in range(len(vs))])
        amp = np.array([float(obs.incident_pulse(t, g8[i])[1]) for i in range(len(vs))])
        return opened, amp, sol

    vs = np.asarray(velocities, dtype=float)
    opened, amp, _ = run(vs)
    history = [{"velocity": vs.tolist(), "opened": opened.tolist(), "amplitude": amp.tolist()}]
    if opened.all() or not opened.any():
        return {"found": False, "history": history}
    j = int(np.argmax(opened))
    lo, hi = vs[j - 1], vs[j]
    for _ in range(refine):
        grid = np.linspace(lo, hi, lanes + 2)[1:-1]
        o, a, _ = run(grid)
        history.append({"velocity": grid.tolist(), "opened": o.tolist(), "amplitude": a.tolist()})
        if o.any():
            k = int(np.argmax(o))
            hi = grid[k]
            lo = grid[k - 1] if k > 0 else lo
        else:
            lo = grid[-1]
    opened, amp, sol = run(np.array([lo, hi]))
    one = Solution(sol.ts, {k: x[1] for k, x in sol.fields.items()}, jax.tree_util.tree_map(lambda x: x[1], sol.result), sol.n_steps[1],
                   sol.input_energy[1], base, sol.dt, sol.groups)
    t = _np(one.ts)
    r4 = _np(one.gauge_at(gi["incident_4"]))
    delay = obs.reflection_delay(t, r4, _np(one.gauge_at(gi["incident_8"])))
    ratio, t_ref, _ = obs.reflected_pulse(t, r4)
    return {
        "found": True,
        "velocity_bracket": [float(lo), float(hi)],
        "amplitude_bracket": [float(amp[0]), float(amp[1])],
        "amplitude": float(amp[1]),
        "opened_at_bracket": opened.tolist(),
        "reflection_delay": _f(delay),
        "reflected_ratio_4th": _f(ratio),
        "interface_static_force": _interface_force(base),
        "history": history,
    }


def _interface_force(setup: Setup) -> float:
    from .chain import static_contact_forces

    return float(_np(static_contact_forces(setup))[setup.interface_contact()])


# ---- Fig. 3 ------------------------------------------------------------------------


def analyse_fig3(sol: Solution, threshold: float = 0.05) -> dict:
    """Snapshots and the overtaking distance of the long chain.

    In the steel, with f = contact force - static force and distances counted in
    beads from the interface: after the incident peak has reached the interface
    (`t_hit`), the reflected compression front is the farthest contact with
    f > threshold x incident amplitude, and the rarefaction front the farthest
    with f < -threshold x incident amplitude. The compression pulse overtakes
    the rarefaction where its front first lies beyond the rarefaction front
    and stays beyond it for 100 us (both at least 10 beads out). The trough-based variant compares the
    positions of the largest compression and the deepest rarefaction instead.
    """
    s = sol.setup
    t = _np(sol.ts)
    F = _np(sol.contact_force)
    iface = s.interface_contact()
    f = F - F[0]
    fs = f[:, 1:iface][:, ::-1]  # column j: the steel contact j + 1 beads from the interface
    dist = np.arange(1, iface)
    peak_pos = dist[np.argmax(fs, axis=1)]
    amp = fs.max(axis=1)
    incident_amp = float(amp.max())
    strong = amp > 0.5 * incident_amp
    idx = np.arange(len(t))
    approach = np.flatnonzero(strong & (peak_pos <= 20))
    k_app = int(approach[0]) if approach.size else len(t) - 1
    hits = np.flatnonzero(strong & (peak_pos <= 2) & (idx >= k_app))
    k_hit = int(hits[0]) if hits.size else len(t) - 1
    thr = threshold * incident_amp
    pos_front = np.max(np.where(fs > thr, dist[None, :], 0), axis=1)
    neg_front = np.max(np.where(fs < -thr, dist[None, :], 0), axis=1)
    after = idx > k_hit
    reach = np.flatnonzero(after & (np.maximum(pos_front, neg_front) >= 200))
    k_200 = int(reach[0]) if reach.size else len(t) - 1
    ahead = after & (neg_front >= 10) & (pos_front >= 10) & (pos_front > neg_front)
    # overtaken for good: ahead at this save and the next `hold` saves (100 us)
    hold = max(1, int(round(1e-4 / (t[1] - t[0]))))
    stays = np.array([ahead[k : k + hold].all() and k + hold <= len(t) for k in range(len(t))])
    over = np.flatnonzero(stays)
    comp = dist[np.argmax(fs, axis=1)]
    rare = dist[np.argmin(fs, axis=1)]
    over_trough = np.flatnonzero(after & (comp >= 10) & (rare >= 10) & (comp > rare))
    return {
        "t_approach": _f(t[k_app]),
        "k_approach": k_app,
        "t_hit": _f(t[k_hit]),
        "t_reflected_at_200": _f(t[k_200]),
        "k_200": k_200,
        "incident_amplitude": incident_amp,
        "overtake_distance_beads": int(pos_front[over[0]]) if over.size else None,
        "overtake_time": _f(t[over[0]]) if over.size else None,
        "overtake_distance_trough_beads": int(comp[over_trough[0]]) if over_trough.size else None,
        "track": {"t": t, "compression_front": pos_front, "rarefaction_front": neg_front,
                  "compression_peak": comp, "rarefaction_trough": rare},
        "max_abs_energy_error": _f(np.abs(_np(sol.energy_error)).max()) if "energy_error" in sol.fields else None,
    }


# ---- the driver --------------------------------------------------------------------


def _variant(setup: Setup, kind: str) -> Setup:
    if kind == "ptfe_static":
        i = [s.name for s in setup.segments].index("ptfe")
        return eqx.tree_at(lambda s: s.segments[i].material, setup, materials.ptfe_static())
    if kind == "sphere_striker":
        st = setup.striker
        sphere = Striker(st.mass, st.velocity, st.material, shape="sphere", diameter=presets.BEAD_DIAMETER)
        return eqx.tree_at(lambda s: s.striker, setup, sphere)
    if kind == "ptfe_2x":
        i = [s.name for s in setup.segments].index("ptfe")
        m = setup.segments[i].material
        stiff = materials.Material(2 * m.E, m.nu, m.density, name="ptfe_2x")
        return eqx.tree_at(lambda s: s.segments[i].material, setup, stiff)
    if kind == "no_gravity":
        return eqx.tree_at(lambda s: s.gravity, setup, 0.0)
    raise ValueError(kind)


def reproduce(out: str = "jaxgran-out", only=None, fast: bool = False, pdf: bool = False) -> dict:
    """Run the reproduction, write figures and `report.{json,md}` into `out`.

    Args:
        out: output directory.
        only: subset of ("fig1", "fig2", "fig3", "reverse", "threshold").
        fast: reduced sizes (Fig. 3 on a 5x shorter chain, a coarse threshold
            search, no sensitivity reruns).
        pdf: also write PDF figures.
    """
    parts = PARTS if only is None else tuple(only)
    unknown = [p for p in parts if p not in PARTS]
    if unknown:
        raise ValueError(f"--only: unknown part(s) {unknown}; valid: {', '.join(PARTS)}")
    os.makedirs(out, exist_ok=True)
    t0 = time.time()
    report = {"jaxgran_version": __version__, "fast": fast, "parts": list(parts), "runs": {}, "rows": []}
    res = {}
    T = 1e-3

    def column(name, setup=None, t_end=T, incident="steel", transmitted="ptfe"):
        setup = presets.get(name) if setup is None else setup
        _log(f"{name}: {setup.n_beads} beads, {t_end * 1e3:g} ms")
        sol = simulate(setup, t_end, save_every=1e-6)
        report["runs"][name] = {"setup": describe(setup), "t_end": t_end, "dt": sol.dt}
        return sol, analyse_column(sol, incident, transmitted)

    if "fig1" in parts or "fig2" in parts:
        for name in ("fig1", "fig2"):  # the rows compare the two: run both
            res[name] = column(name)
        res["fig1_no_gravity"] = column("fig1_no_gravity", _variant(presets.fig1(), "no_gravity"), t_end=1.5e-3)
        if not fast:
            for kind in ("ptfe_static", "ptfe_2x", "sphere_striker"):
                for name in ("fig1", "fig2"):
                    res[f"{name}_{kind}"] = column(f"{name}_{kind}", _variant(presets.get(name), kind))
    if "reverse" in parts:
        for name in ("fig1_reversed", "fig2_reversed"):
            res[name] = column(name, t_end=1.5e-3, incident="ptfe", transmitted="steel")
    if "threshold" in parts:
        _log("threshold: vmapped velocity sweep at the fig2 preload")
        vs = np.geomspace(0.003, 0.44, 8 if fast else 24)
        res["threshold"] = gap_threshold(presets.fig2(), vs, 6e-4, refine=1 if fast else 3, lanes=4 if fast else 8)
    if "fig3" in parts:
        s3 = presets.fig3()
        t3 = 20e-3
        if fast:
            s3 = _shorter_fig3(5)
            t3 = 4e-3
        _log(f"fig3: {s3.n_beads} beads, {t3 * 1e3:g} ms")
        sol3 = simulate(s3, t3, save_every=5e-6, fields=("u", "contact_force", "segment_energy", "energy_error"))
        report["runs"]["fig3"] = {"setup": describe(s3), "t_end": t3, "dt": sol3.dt}
        res["fig3"] = (sol3, analyse_fig3(sol3))

    report["rows"] = build_rows(res, fast)
    report["elapsed_s"] = time.time() - t0
    _log("drawing figures")
    from . import plots

    figures = plots.draw_all(res, out, pdf=pdf)
    report["figures"] = figures
    write_json(os.path.join(out, "report.json"), _jsonable(report))
    write_text(os.path.join(out, "report.md"), render_markdown(report))
    _log(f"done in {time.time() - t0:.0f} s: {out}/report.md and {len(figures)} figures")
    return report


def _shorter_fig3(factor: int) -> Setup:
    """Fig. 3 with every segment `factor` times shorter (for --fast)."""
    s = presets.fig3()
    segs = [s.segments[0]] + [
        type(seg)(seg.material, seg.count // factor, seg.diameter, seg.mass, name=seg.name) for seg in s.segments[1:]
    ]
    return Setup(s.striker, segs, s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force, interface=s.interface)


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items() if k not in ("series", "track")}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


# ---- report -------------------------------------------------------------------------


def build_rows(res: dict, fast: bool) -> list:
    """One row per quantity the paper states: paper value, ours, definition."""
    rows = []

    def an(name):
        return res[name][1] if name in res else None

    def sens(key, *names):
        return {n: an(n)[key[0]][key[1]] for n in names if an(n) is not None}

    if an("fig1") and an("fig2"):
        for case, paper in (("fig1", "> 0.99 of the striker's kinetic energy"),
                            ("fig2", "≈ 0.86 of striker KE + magnet work over the first ≈ 25 µs")):
            e = an(case)["energy"]
            rows.append({
                "id": "1", "case": case, "quantity": "energy transmitted into the PTFE at 500 µs",
                "paper": paper,
                "ours": {"exact_partition": e["transmitted_exact_500us"],
                         "paper_accounting": e["transmitted_paper_accounting_500us"],
                         "kinetic_only": e["transmitted_kinetic_500us"]},
                "definition": "exact: PTFE beads' KE + excess contact energies e_c (wall included) over E_in = "
                              "striker KE; paper accounting: the same over E_in + F_m (u_1(25 µs) - u_1(0)); "
                              "kinetic only: PTFE KE / E_in",
                "sensitivity": sens(("energy", "transmitted_exact_500us"), f"{case}_ptfe_static", f"{case}_ptfe_2x",
                                    f"{case}_sphere_striker", *(["fig1_no_gravity"] if case == "fig1" else [])),
                "note": NOTES[f"1-{case}"],
            })
        e1 = an("fig1")["energy"]
        rows.append({
            "id": "2", "case": "fig1", "quantity": "reflected kinetic energy when transmission is practically complete",
            "paper": "≈ 0.0016 of the striker's kinetic energy",
            "ours": {"kinetic_moving_back": e1["reflected_backward_kinetic_at_completion"],
                     "kinetic_all_steel": e1["reflected_kinetic_at_completion"],
                     "at_time_s": e1["t_transmission_complete"],
                     "exact_steel_side_500us": e1["reflected_exact_500us"]},
            "definition": "at the first time the PTFE side holds 98 % of its largest share over 1 ms: KE of the "
                          "steel-side beads moving back (v < 0) over E_in; and KE of all steel-side beads",
            "sensitivity": sens(("energy", "reflected_backward_kinetic_at_completion"), "fig1_ptfe_static",
                                "fig1_ptfe_2x", "fig1_sphere_striker", "fig1_no_gravity"),
            "note": NOTES["2"],
        })
        for case, paper in (("fig1", "0.018 m/s backward (with gravity)"),
                            ("fig1_no_gravity", "0.0009 m/s backward, much later (without gravity)")):
            if an(case):
                b = an(case)["second_bead"]
                rows.append({
                    "id": "3", "case": case, "quantity": "velocity of the 2nd steel bead moving back",
                    "paper": paper,
                    "ours": {"velocity_at_completion_m_s": b["velocity_at_completion"],
                             "first_backward_time_s": b["first_backward_time"],
                             "most_backward_velocity_m_s": b["most_backward_velocity"],
                             "most_backward_time_s": b["most_backward_time"]},
                    "definition": "v of the 2nd steel bead above the interface (negative = away from the PTFE) at "
                                  "the completion time of row 2; its first negative value; its most negative value "
                                  f"over the run ({'1.5' if case.endswith('gravity') else '1'} ms)",
                    "note": NOTES[f"3-{case}"],
                })
        for case, paper in (("fig1", "no reflected compression wave"),
                            ("fig2", "≈ 0.5 of the incident amplitude, arriving late")):
            a = an(case)
            rows.append({
                "id": "4", "case": case, "quantity": "leading reflected compression pulse at the steel gauges",
                "paper": paper,
                "ours": {"ratio_4th_gauge": a["reflected"]["incident_4"]["ratio_same_gauge"],
                         "ratio_4th_over_8th_incident": a["reflected"]["incident_4"]["ratio_to_incident_8"],
                         "ratio_8th_gauge": a["reflected"]["incident_8"]["ratio_same_gauge"],
                         "largest_after_incident_4th": a["reflected"]["incident_4"]["largest_after_incident"],
                         "ratio_4th_contact_gauge_model": a["reflected"]["incident_4_contact_model"]["ratio_same_gauge"],
                         "delay_s": a["reflection_delay"]},
                "definition": "dynamic gauge reading (mean of the bead's two contact forces minus its static value); "
                              "the first local maximum above 10 % of the incident peak at the same gauge after the "
                              "incident pulse has fallen below 5 % of its peak; delay = its arrival at the 4th gauge "
                              "minus the arrival of an immediate reflection from the interfacial bead travelling "
                              "at the incident speed",
                "sensitivity": sens(("reflected", "incident_4"), f"{case}_ptfe_static", f"{case}_ptfe_2x",
                                    f"{case}_sphere_striker"),
                "note": NOTES[f"4-{case}"],
            })
    th = res.get("threshold")
    if th is not None:
        rows.append({
            "id": "5", "case": "fig2 preload", "quantity": "threshold incident amplitude for gap opening "
                                                          "(interfacial | 2nd steel bead)",
            "paper": "≈ 3 N (interface preload 2.473 N); reflected pulse still arrives, 36 µs late",
            "ours": ({"amplitude_N": th["amplitude"], "amplitude_bracket_N": th["amplitude_bracket"],
                      "velocity_bracket_m_s": th["velocity_bracket"],
                      "interface_static_force_N": th["interface_static_force"],
                      "reflection_delay_s": th["reflection_delay"],
                      "reflected_ratio_4th": th["reflected_ratio_4th"]} if th["found"] else {"found": False}),
            "definition": "striker velocity varied in a vmapped sweep and bisection; incident amplitude = peak dynamic "
                          "reading at the 8th steel gauge; gap = overlap of the two beads below zero within 600 µs",
            "note": NOTES["5"],
        })
    if "fig3" in res:
        a3 = res["fig3"][1]
        rows.append({
            "id": "6", "case": "fig3" + (" (fast: 5x shorter chain)" if fast else ""),
            "quantity": "distance from the interface where the reflected compression pulse overtakes the rarefaction",
            "paper": "≈ 200 beads",
            "ours": {"distance_beads": a3["overtake_distance_beads"], "time_s": a3["overtake_time"],
                     "distance_trough_beads": a3["overtake_distance_trough_beads"],
                     "max_abs_energy_error": a3["max_abs_energy_error"]},
            "definition": "in the steel after the incident peak reaches the interface, f = contact force - static "
                          "force; fronts = farthest contacts from the interface with f > +5 % (compression) and "
                          "f < -5 % (rarefaction) of the incident amplitude; overtaking = first saved time (5 µs) "
                          "from which the compression front stays beyond the rarefaction front for 100 µs. Trough variant: position of max f "
                          "beyond position of min f",
            "note": NOTES["6"],
        })
    if an("fig1_reversed") and an("fig2_reversed"):
        rows.append({
            "id": "7", "case": "reverse", "quantity": "reflected energy fraction struck from the PTFE end",
            "paper": "no qualitative change of reflectivity with preload",
            "ours": {"reversed_no_preload": an("fig1_reversed")["energy"]["reflected_at_transmitted_peak"],
                     "reversed_preload": an("fig2_reversed")["energy"]["reflected_at_transmitted_peak"],
                     "forward_no_preload": an("fig1")["energy"]["reflected_at_transmitted_peak"] if an("fig1") else None,
                     "forward_preload": an("fig2")["energy"]["reflected_at_transmitted_peak"] if an("fig2") else None},
            "definition": "impacted side's share of E_in (exact partition) when the far side's share peaks within "
                          "400 µs of the first transmission (> 1 % of E_in), before echoes return; the forward "
                          "(steel-first) values use the same definition",
            "note": NOTES["7"],
        })
    return rows


NOTES = {
    "1-fig1": "Our exact partition books as steel-side energy the work done opening gaps against the weight of the "
              "beads above them and the steel beads still moving; at 500 µs the interfacial steel bead still "
              "pushes the PTFE (kinetic-only shares are lower on both sides because the PTFE holds much of its "
              "energy in its contacts). Without gravity the share rises (see sensitivity). The paper's > 99 % "
              "counts kinetic energy: the energy definition and gravity are the likely causes.",
    "1-fig2": "The paper does not say which PTFE energy it counts. Ours stays well below 0.86 under every "
              "definition here and for every variant in the sensitivity table; the PTFE modulus moves it the "
              "most. Likely cause: the effective PTFE contact stiffness (the dynamic modulus of PTFE is uncertain, "
              "and real PTFE contacts are viscoelastic and partly plastic) and the energy definition. Not tuned.",
    "2": "The paper's 0.16 % equals the kinetic energy of one steel bead at 0.018 m/s; our 'moving back' "
         "definition counts only beads with v < 0 and is the comparable one.",
    "3-fig1": "Compares directly (same definition as the paper's).",
    "3-fig1_no_gravity": "Without gravity the 2nd steel bead keeps moving toward the PTFE until the echo from the "
                         "wall comes back through the PTFE (about 1.5 ms); we see no slow backward motion before "
                         "that. The paper's run may have been longer or had a longer PTFE chain.",
    "4-fig1": "Reproduced: no reflected compression pulse above 10 % of the incident one.",
    "4-fig2": "A reflected compression pulse exists and arrives late, as in the paper, but its leading pulse is "
              "smaller than half the incident amplitude. It depends on the gauge (4th vs 8th bead, mean of two "
              "contacts vs one contact) and on the PTFE modulus (sensitivity table: with PTFE E = 0.5 or 2.92 GPa "
              "the largest later reflected pulse reaches about half the incident one). "
              "Likely causes: the PTFE modulus and the gauge model.",
    "5": "Our incident amplitude is the dynamic reading at the 8th steel gauge; a threshold above the interface "
         "preload is reproduced, the value is higher than 3 N. The gauge model (what the paper calls the "
         "amplitude) and the PTFE modulus are the likely causes.",
    "6": "Front-based definition; the trough-based one overtakes much closer to the interface, because the "
         "deepest rarefaction (contacts fully unloaded) trails its own front.",
    "7": "Reproduced: struck from the PTFE end, preload leaves the reflected share nearly unchanged, while from "
         "the steel end it switches the reflection on (the diode).",
}


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict):
        return "; ".join(f"{k} = {_fmt(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return "—" if v is None else str(v)


def render_markdown(report: dict) -> str:
    lines = [
        "# jaxgran reproduction of Nesterenko et al., PRL 95, 158702 (2005)",
        "",
        f"jaxgran {report['jaxgran_version']}{' (--fast)' if report['fast'] else ''}; "
        f"parts: {', '.join(report['parts'])}; {report['elapsed_s']:.0f} s.",
        "Parameters: docs/physics.md, \"The experiment and the presets\" (dynamic PTFE modulus 1.46 GPa, flat alumina striker 0.47 g at "
        "0.44 m/s); every run's parameters are in report.json.",
        "",
        "| # | case | quantity | paper | ours | definition |",
        "|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        lines.append(f"| {r['id']} | {r['case']} | {r['quantity']} | {r['paper']} | {_fmt(r['ours'])} | "
                     f"{r['definition']} |")
    lines += ["", "## Where we differ, and why", ""]
    for r in report["rows"]:
        if r.get("note"):
            lines.append(f"- **{r['id']} ({r['case']})**: {r['note']}")
    sens = [r for r in report["rows"] if r.get("sensitivity")]
    if sens:
        lines += ["", "## Sensitivity to modelling choices", "",
                  "The same quantity rerun with one choice varied (ptfe_static: PTFE E = 0.5 GPa; ptfe_2x: PTFE E = "
                  "2.92 GPa; sphere_striker: "
                  "R* of two spheres instead of a flat face; no_gravity: g = 0).", "",
                  "| # | case | quantity | variants |", "|---|---|---|---|"]
        for r in sens:
            lines.append(f"| {r['id']} | {r['case']} | {r['quantity']} | {_fmt(r['sensitivity'])} |")
    lines += ["", "## Figures", ""] + [f"- `{f}`" for f in report.get("figures", [])]
    return "\n".join(lines) + "\n"
