"""Reading the paper's quantities off a run: the gauges of a two-chain
column, its incident, reflected and transmitted pulses, energy shares, gaps
and delays (`analyse_column`), the threshold of gap opening (`gap_threshold`)
and Fig. 3's overtaking (`analyse_fig3`). Definitions: docs/physics.md, "The
experiment and the presets"; the report states each one.
"""

from __future__ import annotations

import jax
import numpy as np

from .._json import json_float
from ..integrate.batch import simulate_batch
from ..workflows.refine import k_section
from ..integrate.solution import Solution
from ..model.chain import Setup
from ..model.energy import side_bodies
from ..model.params import lane
from ..observe import signals as obs


def _np(x):
    return np.asarray(x)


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
    out["incident"] = {k: {"time": json_float(a), "amplitude": json_float(b)} for k, (a, b) in inc.items()}
    refl = {}
    for k in ("incident_4", "incident_8"):
        ratio, tr, largest = obs.reflected_pulse(t, read[k])
        refl[k] = {"ratio_same_gauge": json_float(ratio), "time": json_float(tr), "largest_after_incident": json_float(largest),
                   "ratio_to_incident_8": None if not np.isfinite(ratio) else json_float(ratio * inc[k][1] / inc["incident_8"][1])}
    # gauge-model variant: a gauge reading the single contact below the bead
    F = _np(sol.contact_force)
    r_c, _, big_c = obs.reflected_pulse(t, F[:, gi["incident_4"]])
    refl["incident_4_contact_model"] = {"ratio_same_gauge": json_float(r_c), "largest_after_incident": json_float(big_c)}
    out["reflected"] = refl
    out["reflection_delay"] = json_float(obs.reflection_delay(t, read["incident_4"], read["incident_8"]))
    # gaps between the steel beads next to the interface (contacts 1-2 ... 5-6)
    first = s.bead(incident, 1, from_end=True)
    gaps = []
    for k in range(5):
        opened, width = obs.gap_opened(u, first - k - 1, first - k)
        gaps.append({"contact": f"{k + 2}-{k + 1}", "opened": bool(opened), "widest_gap_m": json_float(width)})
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
        "t_500us": json_float(t[k500]),
        "transmitted_exact_500us": json_float(tr[k500]),
        "reflected_exact_500us": json_float(sides["near"][k500]),
        "interface_exact_500us": json_float(sides["interface"][k500]),
        "striker_exact_500us": json_float(sides["striker"][k500]),
        "transmitted_kinetic_500us": json_float(ke_tr[k500]),
        "reflected_kinetic_500us": json_float(ke_inc[k500]),
        "magnet_work_25us_J": json_float(W_mag),
        "transmitted_paper_accounting_500us": json_float(tr[k500] * E_in / (E_in + W_mag)),
        "t_transmission_complete": json_float(t[k_c]),
        "reflected_kinetic_at_completion": json_float(ke_inc[k_c]),
        "reflected_backward_kinetic_at_completion": json_float(ke_back[k_c]),
        "t_first_transmission": json_float(t[k1]),
        "t_transmitted_peak": json_float(t[k_pk]),
        "transmitted_peak_first_interaction": json_float(tr[k_pk]),
        "reflected_at_transmitted_peak": json_float(sides["near"][k_pk]),
        "max_abs_energy_error": json_float(np.abs(_np(sol.energy_error)).max()),
    }
    out["second_bead"] = {
        "velocity_at_completion": json_float(v[k_c, i2]),
        "first_backward_time": json_float(t[back[0]]) if back.size else None,
        "most_backward_velocity": json_float(v[:, i2].min()),
        "most_backward_time": json_float(t[np.argmin(v[:, i2])]),
    }
    out["series"] = {
        "kinetic_incident": ke_inc, "kinetic_transmitted": ke_tr, **{f"exact_{k}": x for k, x in sides.items()}
    }
    return out


# ---- threshold of gap opening ---------------------------------------------------


def gap_threshold(base: Setup, velocities, t_end: float, refine: int, lanes: int, incident="steel", transmitted="ptfe"):
    """Smallest incident amplitude (8th steel gauge) at which the gap between the
    interfacial and the 2nd steel bead opens, by varying the striker velocity:
    a vmapped coarse pass, then `refine` vmapped rounds of `lanes` lanes
    (`jaxgran.workflows.refine.k_section`)."""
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

    amplitudes = {}

    def gap_opens(vs):
        opened, amp, _ = run(vs)
        amplitudes.update(zip(np.asarray(vs).tolist(), amp.tolist()))
        return opened

    lo, hi, rounds = k_section(gap_opens, velocities, points=lanes, rounds=refine)
    history = [{"velocity": x.tolist(), "opened": o.tolist(), "amplitude": [amplitudes[v] for v in x.tolist()]}
               for x, o in rounds]
    if lo is None:
        return {"found": False, "history": history}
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
        "reflection_delay": json_float(delay),
        "reflected_ratio_4th": json_float(ratio),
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
        "t_approach": json_float(t[k_app]),
        "k_approach": k_app,
        "t_hit": json_float(t[k_hit]),
        "t_reflected_at_200": json_float(t[k_200]),
        "k_200": k_200,
        "incident_amplitude": incident_amp,
        "overtake_distance_beads": int(pos_front[over[0]]) if over.size else None,
        "overtake_time": json_float(t[over[0]]) if over.size else None,
        "overtake_distance_trough_beads": int(comp[over_trough[0]]) if over_trough.size else None,
        "track": {"t": t, "compression_front": pos_front, "rarefaction_front": neg_front,
                  "compression_peak": comp, "rarefaction_trough": rare},
        "max_abs_energy_error": json_float(np.abs(_np(sol.energy_error)).max()) if "energy_error" in sol.fields else None,
    }
