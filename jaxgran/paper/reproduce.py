"""Reproduction of Nesterenko, Daraio, Herbold & Jin, PRL 95, 158702 (2005).

`reproduce()` runs the presets, measures every quantity the paper states,
writes `report.json` and `report.md`, and draws the figures (through
`jaxgran.plots.figures`, imported only when figures are drawn). Nothing here is tuned to
the paper: each row gives the paper's value, ours, and the definition we used.
"""

from __future__ import annotations

import os
import sys
import time

import equinox as eqx
import jax
import numpy as np

from ..model import materials, presets
from ..observe import signals as obs
from .._version import __version__
from ..integrate.batch import simulate_batch
from ..model.chain import Segment, Setup, Striker
from ..model.contact import Viscoelastic
from ..model.energy import side_bodies
from ..io.files import terminal_bar, wants_bar, write_json, write_text
from ..model.params import lane
from ..io.scenario import describe
from ..integrate.solution import Solution
from ..integrate.solve import simulate

PARTS = ("fig1", "fig2", "fig3", "reverse", "threshold", "dissipation")


#: The bar of the reproduction in progress (None: none shown).
_BAR = [None]


def _log(msg: str) -> None:
    """A timestamped line on stdout; with a bar, it also moves the bar by one
    step (each line opens a step) and prints above it."""
    line = f"[jaxgran reproduce {time.strftime('%H:%M:%S')}] {msg}"
    bar = _BAR[0]
    if bar is None:
        print(line, flush=True)
        return
    if bar.n < bar.total and getattr(bar, "_opened", False):
        bar.update(1)
    bar._opened = True
    bar.write(line, file=sys.stdout)
    bar.set_postfix_str(msg.split(":")[0], refresh=True)


def _plan(parts, fast: bool) -> int:
    """The steps `reproduce` logs (each `_log` line opens one)."""
    n = 0
    if "fig1" in parts or "fig2" in parts:
        n += 3 + (0 if fast else 6)
    n += 2 * ("reverse" in parts) + ("threshold" in parts) + ("dissipation" in parts) + ("fig3" in parts)
    return n + 1  # drawing the figures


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
    one = lane_solution(sol, 1, base)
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


def lane_solution(sol: Solution, i: int, setup: Setup | None = None) -> Solution:
    """Lane i of a batched solution (`simulate_batch`), as a one-run `Solution`
    whose set-up is lane i of the stacked one (or `setup`)."""
    return Solution(sol.ts, {k: x[i] for k, x in sol.fields.items()}, jax.tree_util.tree_map(lambda x: x[i], sol.result),
                    sol.n_steps[i], sol.input_energy[i], lane(sol.setup, i) if setup is None else setup, sol.dt,
                    sol.groups)


def _interface_force(setup: Setup) -> float:
    from ..model.chain import static_contact_forces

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


# ---- the paper revisited: viscoelastic dissipation (issue 12) -----------------------

#: Shares of its amplitude that the incident pulse loses over 20 steel beads at
#: the two coefficients the dissipation part calibrates: a modest one and a
#: strong one, where its sweep stops. Stated choices, not fitted to anything.
#: (Not 30 %: past eta ~ 1e9 1/(m s) the loss over beads 20-40 levels off near
#: 27 %, as the pulse has lost most of its amplitude before bead 20.)
LOSS_SHARES = (0.10, 0.20)
#: Steel beads (counted from the top of the steel segment) of the calibration
#: chain between which the loss is measured: bead 20 is where fig2's incident
#: pulse meets the PTFE, bead 40 lies 20 beads further on.
LOSS_BEADS = (20, 40)
#: Root-find tolerance on the measured loss (absolute share of the amplitude).
LOSS_TOL = 1e-3
#: Run time of the calibration chain, s: the incident peak has passed bead 40
#: (~320 us at the strongest damping) and no echo from the wall is back.
LOSS_T_END = 4.5e-4


def with_dissipation(setup: Setup, dissipation) -> Setup:
    """`setup` with another dissipation law (everything else as it is)."""
    return Setup(setup.striker, setup.segments, setup.wall, gravity=setup.gravity,
                 magnetic_force=setup.magnetic_force, forces=setup.forces, interface=setup.interface,
                 contact=setup.contact, dissipation=dissipation)


def calibration_chain(n_steel: int = 60) -> Setup:
    """Fig. 2's column with its PTFE replaced by steel: the same striker,
    magnetic bead, magnet, gravity and wall over `n_steel` stainless beads, with
    a Viscoelastic(0) law so that `eta` is a sweepable parameter. The pulse
    travels through uniform steel past the place of fig2's interface."""
    s = presets.fig2()
    magnet, steel = s.segments[0], s.segments[1]
    longer = Segment(steel.material, n_steel, steel.diameter, steel.mass, name=steel.name)
    return Setup(s.striker, (magnet, longer), s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force,
                 dissipation=Viscoelastic(0.0))


def amplitude_loss(t, gauge, setup: Setup, beads=LOSS_BEADS) -> float:
    """1 - P(k + 20) / P(k): the share of its amplitude the incident pulse loses
    between steel beads k and k + 20 (`beads`), P the peak of the dynamic gauge
    reading (`signals.incident_pulse`). `gauge`: (saves, beads) readings."""
    p = [float(obs.incident_pulse(t, gauge[:, setup.bead("steel", k) - 1])[1]) for k in beads]
    return 1.0 - p[1] / p[0]


def calibrate_eta(shares=LOSS_SHARES, tol: float = LOSS_TOL, max_rounds: int = 8, t_end: float = LOSS_T_END) -> dict:
    """The viscoelastic coefficients eta (1/(m s), the same on every contact) at
    which the incident pulse loses each share of `shares` of its amplitude over
    20 steel beads of `calibration_chain` (`amplitude_loss`), by a vmapped root
    find on the measured loss, which grows with eta.

    Each round runs 2 lanes per share (one compiled program for all rounds): a
    decade grid 0, 1e7, 1e8, 1e9 (it must bracket every share), then
    for each share two points around the interpolate (linear in log eta) of its
    bracket, closer each round. The answer is the evaluated eta whose measured
    loss is nearest the share, within `tol` unless `converged` is False.
    """
    setup = calibration_chain()
    n = 2 * len(shares)
    grid = np.concatenate([[0.0], np.geomspace(1e7, 1e9, n - 1)])
    etas, losses = [], []

    def run(lanes):
        sol = simulate_batch(setup, {"eta": np.asarray(lanes, dtype=float)}, t_end, save_every=1e-6,
                             fields=("gauge",), throw=True)
        t, g = _np(sol.ts), _np(sol.gauge)
        for i, e in enumerate(lanes):
            etas.append(float(e))
            losses.append(amplitude_loss(t, g[i], setup))

    run(grid)
    if max(losses) < max(shares):  # no widening: near 1e10 the explicit damping half-steps turn unstable
        raise ValueError(f"calibrate_eta: a loss of {max(shares):.0%} is beyond the grid (at eta = {grid[-1]:.0e} "
                         f"1/(m s) the loss is {max(losses):.1%})")
    rounds, d = 1, 0.05
    while True:
        e, L = np.asarray(etas), np.asarray(losses)
        best = [int(np.argmin(np.abs(L - s))) for s in shares]
        if all(abs(L[b] - s) <= tol for b, s in zip(best, shares)) or rounds >= max_rounds:
            break
        lanes = []
        for s in shares:
            below, above = e[L < s], e[L >= s]
            lo, hi = below.max(), above.min()
            if lo > hi:
                raise RuntimeError(f"calibrate_eta: the loss does not grow with eta near {s:.0%}")
            L_lo, L_hi = L[e == lo][0], L[e == hi][0]
            x = (s - L_lo) / (L_hi - L_lo)
            mid = lo + x * (hi - lo) if lo == 0 else lo * (hi / lo) ** x
            lanes += [max(mid * (1 - d), lo), min(mid * (1 + d), hi)]
        run(lanes)
        rounds, d = rounds + 1, d / 10
    order = np.argsort(etas)
    return {
        "shares": list(shares),
        "eta": [float(etas[b]) for b in best],
        "loss": [float(losses[b]) for b in best],
        "loss_elastic": float(np.asarray(losses)[np.asarray(etas) == 0][0]),
        "tolerance": tol,
        "converged": bool(all(abs(losses[b] - s) <= tol for b, s in zip(best, shares))),
        "rounds": rounds,
        "beads": list(LOSS_BEADS),
        "evaluated": {"eta": np.asarray(etas)[order].tolist(), "loss": np.asarray(losses)[order].tolist()},
    }


def dissipation_sweep(etas, t_end: float = 1e-3) -> list:
    """Fig. 2 with a Viscoelastic(eta) law on every contact, one vmapped lane
    per eta: [(eta, Solution, analysis)] with the analysis of `analyse_column`
    (the rows' own definitions) plus the dissipated share W / E_in at 500 us."""
    setup = with_dissipation(presets.fig2(), Viscoelastic(0.0))
    sol = simulate_batch(setup, {"eta": np.asarray(etas, dtype=float)}, t_end, save_every=1e-6, throw=True)
    out = []
    for i, eta in enumerate(etas):
        one = lane_solution(sol, i)
        an = analyse_column(one, "steel", "ptfe")
        t = _np(one.ts)
        k500 = int(np.argmin(np.abs(t - 5e-4)))
        an["energy"]["dissipated_500us"] = _f(_np(one.dissipated)[k500] / float(one.input_energy))
        an["energy"]["dissipated_end"] = _f(_np(one.dissipated)[-1] / float(one.input_energy))
        out.append((float(eta), one, an))
    return out


def measure_losses(etas, t_end: float = LOSS_T_END, lanes: int = 2 * len(LOSS_SHARES)) -> list:
    """`amplitude_loss` of `calibration_chain` at each eta, in vmapped batches of
    `lanes` lanes (the root find's, so its compiled program is reused)."""
    setup = calibration_chain()
    etas = [float(e) for e in etas]
    out = []
    for i in range(0, len(etas), lanes):
        chunk = etas[i : i + lanes]
        padded = np.asarray(chunk + [chunk[-1]] * (lanes - len(chunk)))
        sol = simulate_batch(setup, {"eta": padded}, t_end, save_every=1e-6, fields=("gauge",), throw=True)
        t, g = _np(sol.ts), _np(sol.gauge)
        out += [amplitude_loss(t, g[j], setup) for j in range(len(chunk))]
    return out


def damping_ratio_ptfe_over_steel(setup: Setup) -> float:
    """How much more one eta damps a PTFE-PTFE contact than a steel-steel one,
    per period of its own oscillation, at the same force F: the damping rate
    F_d / (m_eff r) = eta sqrt(R* delta) over the contact's frequency
    sqrt(k / m_eff), k = (3/2) A^(2/3) F^(1/3), delta = (F / A)^(2/3), is
    eta sqrt(R* m_eff / 1.5) F^(1/6) A^(-2/3): the ratio of two contacts does
    not depend on F."""
    from ..model.chain import contact_pairs, contact_prefactors

    pairs, A = contact_pairs(setup), _np(contact_prefactors(setup))
    iface = setup.interface_contact()
    s, p = iface - 1, iface + 1  # the steel contact above the interface, the PTFE one below

    def zeta(c):
        return np.sqrt(float(pairs.R_star[c]) * float(pairs.m_eff[c])) * A[c] ** (-2 / 3)

    return float(zeta(p) / zeta(s))


def revisit_dissipation(fast: bool = False) -> dict:
    """The dissipation part: how fig2's reflected pulse and energy split change
    with viscoelastic damping on every contact, of Kuwabara-Kono form,

        F_d = eta m_eff sqrt(R* delta) d(delta)/dt,   eta in 1/(m s)

    (G. Kuwabara, K. Kono, Jpn. J. Appl. Phys. 26, 1230 (1987); N. V.
    Brilliantov et al., Phys. Rev. E 53, 5382 (1996); `jaxgran.Viscoelastic`).
    Calibrates eta by the incident pulse's loss over 20 beads
    (`calibrate_eta`), then sweeps fig2 from eta = 0 to the strongest level
    (`dissipation_sweep`): 6 lanes, 3 in `fast`. The loss of every swept eta
    is measured too. Defaults stay elastic."""
    cal = calibrate_eta()
    e_lo, e_hi = cal["eta"][0], cal["eta"][-1]
    etas = [0.0, e_lo, e_hi] if fast else [0.0, e_lo / 4, e_lo / 2, e_lo, float(np.sqrt(e_lo * e_hi)), e_hi]
    known = {0.0: cal["loss_elastic"], **dict(zip(cal["eta"], cal["loss"]))}
    others = [e for e in etas if e not in known]
    known.update(zip(others, measure_losses(others)) if others else {})
    lanes = dissipation_sweep(etas)
    return {"calibration": cal, "lanes": lanes, "loss": [known[e] for e in etas],
            "ptfe_over_steel_damping": damping_ratio_ptfe_over_steel(lanes[0][1].setup)}


def dissipation_table(dis: dict) -> list:
    """One dict per swept eta: its loss over 20 beads and fig2's numbers by the
    definitions of rows 1 and 4."""
    table = []
    for (eta, _, an), loss in zip(dis["lanes"], dis["loss"]):
        e, r = an["energy"], an["reflected"]
        table.append({
            "eta_per_m_s": eta, "loss_over_20_beads": loss,
            "ratio_4th_gauge": r["incident_4"]["ratio_same_gauge"],
            "ratio_8th_gauge": r["incident_8"]["ratio_same_gauge"],
            "largest_after_incident_4th": r["incident_4"]["largest_after_incident"],
            "delay_s": an["reflection_delay"],
            "incident_amplitude_8th_N": an["incident"]["incident_8"]["amplitude"],
            "near_500us": e["reflected_exact_500us"], "interface_500us": e["interface_exact_500us"],
            "transmitted_500us": e["transmitted_exact_500us"],
            "transmitted_paper_accounting_500us": e["transmitted_paper_accounting_500us"],
            "striker_500us": e["striker_exact_500us"], "dissipated_500us": e["dissipated_500us"],
        })
    return table


PAPER_REFLECTED = 0.5  # the paper's reflected pulse, in units of the incident one ("about half")


def dissipation_verdict(dis: dict) -> str:
    """The answer to issue 12, written from the numbers of `dissipation_table`."""
    tab = dissipation_table(dis)
    el = tab[0]
    found = [t for t in tab[1:] if t["ratio_4th_gauge"] is not None]
    best = max(found, key=lambda t: t["ratio_4th_gauge"]) if found else None
    top = tab[-1]
    gap0 = abs(el["ratio_4th_gauge"] - PAPER_REFLECTED)
    lines = []
    if best is None or abs(best["ratio_4th_gauge"] - PAPER_REFLECTED) >= gap0:
        lines.append(f"No dissipation level swept brings the leading reflected pulse at the 4th steel gauge closer "
                     f"to the paper's ≈ {PAPER_REFLECTED} than the elastic {el['ratio_4th_gauge']:.2f}.")
    else:
        reach = "reaches" if abs(best["ratio_4th_gauge"] - PAPER_REFLECTED) < 0.05 else "stays below"
        lines.append(
            f"Some dissipation brings the leading reflected pulse at the 4th steel gauge closer to the paper's "
            f"≈ {PAPER_REFLECTED}, but it {reach} it: from {el['ratio_4th_gauge']:.2f} (elastic) to at most "
            f"{best['ratio_4th_gauge']:.2f}, at eta = {best['eta_per_m_s']:.3g} 1/(m s) (incident pulse losing "
            f"{best['loss_over_20_beads']:.1%} over 20 steel beads; 8th gauge: {el['ratio_8th_gauge']:.2f} → "
            f"{best['ratio_8th_gauge']:.2f}). At the strongest level "
            f"({top['loss_over_20_beads']:.1%} loss) it falls back to {top['ratio_4th_gauge']:.2f} (largest later "
            f"reading {top['largest_after_incident_4th']:.2f}).")
    ref = best or top
    lines.append(
        f"The cost, at eta = {ref['eta_per_m_s']:.3g} 1/(m s): by 500 µs {ref['dissipated_500us']:.0%} of E_in has "
        f"been dissipated; the PTFE side's share falls from {el['transmitted_500us']:.2f} to "
        f"{ref['transmitted_500us']:.2f} (paper's accounting {el['transmitted_paper_accounting_500us']:.2f} → "
        f"{ref['transmitted_paper_accounting_500us']:.2f}, against the paper's ≈ 0.86), the steel side's from "
        f"{el['near_500us']:.2f} to {ref['near_500us']:.2f}, and the incident pulse at the 8th steel gauge from "
        f"{el['incident_amplitude_8th_N']:.2f} N to {ref['incident_amplitude_8th_N']:.2f} N.")
    lines.append(
        f"One eta damps a PTFE contact {dis['ptfe_over_steel_damping']:.0f} times more per period of its "
        f"oscillation than a steel one at the same force (a softer contact: a wider contact radius, a slower "
        f"oscillation), so a level that costs the steel pulse a modest loss damps the transmitted pulse far more.")
    if ref["transmitted_500us"] < el["transmitted_500us"]:
        lines.append("So viscoelastic damping of this form, one coefficient for both media, does not give the "
                     "paper's reflected amplitude, and what it gains moves the energy split further from the "
                     "paper's.")
    lines.append("The defaults stay elastic.")
    return " ".join(lines)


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


def reproduce(out: str = "jaxgran-out", only=None, fast: bool = False, pdf: bool = False,
              progress: bool | None = None) -> dict:
    """Run the reproduction, write figures and `report.{json,md}` into `out`.

    Args:
        out: output directory.
        only: subset of ("fig1", "fig2", "fig3", "reverse", "threshold",
            "dissipation").
        fast: reduced sizes (Fig. 3 on a 5x shorter chain, a coarse threshold
            search, no sensitivity reruns, 3 dissipation lanes instead of 6).
        pdf: also write PDF figures.
        progress: a tqdm bar on stderr over the runs (and one in simulated
            time inside the long Fig. 3 run); None (default): only where
            stderr is a terminal.
    """
    parts = PARTS if only is None else tuple(only)
    unknown = [p for p in parts if p not in PARTS]
    if unknown:
        raise ValueError(f"--only: unknown part(s) {unknown}; valid: {', '.join(PARTS)}")
    show = wants_bar(progress, sys.stderr)
    with terminal_bar(total=_plan(parts, fast), desc="reproduce", unit="run", disable=not show) as bar:
        _BAR[0] = None if not show else bar
        try:
            report = _reproduce(out, parts, fast, pdf, show)
            bar.update(bar.total - bar.n)
        finally:
            _BAR[0] = None
    return report


def _reproduce(out, parts, fast: bool, pdf: bool, show: bool) -> dict:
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
    if "dissipation" in parts:
        _log("dissipation: eta calibrated on a steel chain, then fig2 vmapped over eta")
        dis = revisit_dissipation(fast)
        res["dissipation"] = dis
        report["runs"]["dissipation"] = {"setup": describe(dis["lanes"][0][1].setup), "t_end": T,
                                         "dt": dis["lanes"][0][1].dt, "eta": [e for e, _, _ in dis["lanes"]],
                                         "calibration_setup": describe(calibration_chain()), "calibration_t_end": LOSS_T_END}
        report["dissipation"] = {"calibration": dis["calibration"], "table": dissipation_table(dis),
                                 "ptfe_over_steel_damping": dis["ptfe_over_steel_damping"],
                                 "verdict": dissipation_verdict(dis)}
    if "fig3" in parts:
        s3 = presets.fig3()
        t3 = 20e-3
        if fast:
            s3 = _shorter_fig3(5)
            t3 = 4e-3
        _log(f"fig3: {s3.n_beads} beads, {t3 * 1e3:g} ms")
        sol3 = simulate(s3, t3, save_every=5e-6, fields=("u", "contact_force", "segment_energy", "energy_error"),
                        progress=None if show else False)
        report["runs"]["fig3"] = {"setup": describe(s3), "t_end": t3, "dt": sol3.dt}
        res["fig3"] = (sol3, analyse_fig3(sol3))

    report["rows"] = build_rows(res, fast)
    report["elapsed_s"] = time.time() - t0
    _log("drawing figures")
    from ..plots import figures as plots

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
    dis = res.get("dissipation")
    if dis is not None:
        rows += dissipation_rows(dis)
    return rows


def dissipation_rows(dis: dict) -> list:
    """Row 8: the calibration of eta, then one row per swept eta."""
    cal = dis["calibration"]
    k0, k1 = cal["beads"]
    rows = [{
        "id": "8", "case": "dissipation: calibration",
        "quantity": "viscoelastic coefficient eta at which the incident pulse loses "
                    + " / ".join(f"{s:.0%}" for s in cal["shares"]) + " of its amplitude over 20 steel beads",
        "paper": "— (the paper's analysis is elastic)",
        "ours": {**{f"eta_{s:.0%}_per_m_s": e for s, e in zip(cal["shares"], cal["eta"])},
                 **{f"loss_at_eta_{s:.0%}": L for s, L in zip(cal["shares"], cal["loss"])},
                 "loss_elastic": cal["loss_elastic"], "tolerance": cal["tolerance"],
                 "converged": cal["converged"]},
        "definition": f"F_d = eta m_eff sqrt(R* delta) d(delta)/dt on every contact (Kuwabara-Kono); chain: "
                      f"fig2's striker, magnetic bead, magnet, gravity and wall over 60 steel beads; loss = 1 - "
                      f"P({k1}) / P({k0}), P = peak dynamic gauge reading of the incident pulse at steel bead k "
                      f"from the top (bead {k0} is fig2's interfacial bead); eta by a vmapped root find on the "
                      f"measured loss to ±{cal['tolerance']:g}",
        "note": "A stated choice of two levels, not a fit: 10 % is a modest loss, 20 % a strong one. Past "
                "eta ≈ 1e9 1/(m s) this loss levels off near 27 %: the pulse has lost most of its amplitude "
                "before bead 20.",
    }]
    for t in dissipation_table(dis):
        eta = t["eta_per_m_s"]
        rows.append({
            "id": "8", "case": "dissipation: fig2, eta = 0 (elastic)" if eta == 0 else
                               f"dissipation: fig2, eta = {eta:.3g} 1/(m s)",
            "quantity": "reflected compression pulse and energy split with viscoelastic damping",
            "paper": f"≈ {PAPER_REFLECTED} of the incident amplitude; ≈ 0.86 into the PTFE (paper's accounting)",
            "ours": {k: v for k, v in t.items() if k != "eta_per_m_s"},
            "definition": "as rows 4 (reflected pulse, incident amplitude at the 8th steel gauge) and 1 "
                          "(exact partition at 500 µs, paper's accounting); dissipated = W / E_in, W the work of "
                          "the dissipative forces; loss as in the calibration row",
        })
    rows[-1]["note"] = dissipation_verdict(dis)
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
    dis = report.get("dissipation")
    if dis:
        cal = dis["calibration"]
        lines += ["", "## The paper revisited: viscoelastic dissipation", "",
                  "Fig. 2 rerun with F_d = eta m_eff sqrt(R* delta) d(delta)/dt on every contact (Kuwabara and Kono "
                  "1987; Brilliantov et al. 1996), eta from 0 up to where the incident pulse loses "
                  f"{cal['shares'][-1]:.0%} of its amplitude over 20 steel beads (row 8). Shares of E_in at 500 µs, "
                  "exact partition.", "",
                  "| eta (1/(m s)) | loss over 20 beads | reflected / incident, 4th gauge | 8th gauge | incident "
                  "at 8th (N) | steel side | interface | PTFE side | PTFE, paper's accounting | dissipated |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for t in dis["table"]:
            lines.append("| " + " | ".join(_fmt(t[k]) for k in (
                "eta_per_m_s", "loss_over_20_beads", "ratio_4th_gauge", "ratio_8th_gauge", "incident_amplitude_8th_N",
                "near_500us", "interface_500us", "transmitted_500us", "transmitted_paper_accounting_500us",
                "dissipated_500us")) + " |")
        lines += ["", dis["verdict"]]
    lines += ["", "## Figures", ""] + [f"- `{f}`" for f in report.get("figures", [])]
    return "\n".join(lines) + "\n"
