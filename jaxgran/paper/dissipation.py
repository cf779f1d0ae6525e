"""The paper revisited with viscoelastic dissipation: eta calibrated by the
incident pulse's loss over 20 steel beads, then Fig. 2 rerun over eta
(`revisit_dissipation`), its table and its verdict against the paper's
reflected pulse (docs/physics.md, "Dissipation").
"""

from __future__ import annotations

import numpy as np

from .._json import json_float
from ..integrate.batch import simulate_batch
from ..model import presets
from ..model.chain import Segment, Setup
from ..model.contact import Viscoelastic
from ..observe import signals as obs
from .analysis import _np, analyse_column, lane_solution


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
        an["energy"]["dissipated_500us"] = json_float(_np(one.dissipated)[k500] / float(one.input_energy))
        an["energy"]["dissipated_end"] = json_float(_np(one.dissipated)[-1] / float(one.input_energy))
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
