"""Shock from a piston in a dashpot-damped Hertz chain (issue 24, reproduction 1):
E. B. Herbold and V. F. Nesterenko, Phys. Rev. E 75, 021304 (2007).

A piston (`jaxgran.Piston`) pushes a chain of identical beads (no precompression,
a free far end the shock never reaches) at constant velocity V; a linear
dashpot c (`jaxgran.LinearDashpot`, N s/m) acts in every bead-bead contact.
Behind the front the chain moves with the piston at V with a uniform overlap
delta_f. The pieces, each in SI units (docs/physics.md, "Shock from a piston"):

- `rankine_hugoniot`: the jump conditions (mass and momentum balance over the
  front), for F = A delta^n,

      V = D delta_f / a,   A delta_f^n = (m / a) D V
      =>  D = a (A / m)^(1/(n+1)) V^((n-1)/(n+1))  (n = 3/2: D = a (A/m)^(2/5) V^(1/5)),

  D the front speed counted in undeformed bead spacings a per second;
- `long_wave_critical_damping`: the damping above which the long-wave
  equation's steady profile is monotonic, from its linearisation about the
  final state, c_lw = (m D / a) sqrt(n (n - 1) / 3) = sqrt((n - 1) m k_f / 3),
  k_f = n A delta_f^(n-1) the contact stiffness at the shock strain
  (n = 3/2: c_lw = m D / (2 a) = sqrt(m k_f / 6));
- `tail_modes`, `discrete_critical_ratio`: the same linearisation for the
  discrete chain, z^2 = 4 (n - gamma z) sinh^2(z / 2), gamma = c a / (m D): the
  profile's tail is oscillatory while the slowest-decaying mode is complex;
- `overshoot`, `oscillation_measure`, `critical_viscosity`: the simulated
  profile's overshoot (the largest velocity of a probe bead over V, minus 1)
  and the damping at which it vanishes, root-found with `k_section`;
- `shock_speed`: the front speed measured from arrival times.

The striker is the piston's head, a sphere of the beads' size and material, so
every contact has the same Hertz law. Its contact with bead 1 carries no
dashpot, so that the dashpots' power is the chain's alone (the shock's steady
structure lies far from the head). A dashpot there would not slow the
prescribed head: the splittings' dissipation sub-steps leave a prescribed body
alone (before that was mended they slowed it to 0.877 V after 50 us with
c = 10 N s/m; tests/paper/test_shock.py checks it moves at V).
"""

from __future__ import annotations

import math

import numpy as np

from ..integrate.batch import simulate_batch
from ..model.chain import Segment, Setup, Striker, contact_prefactors
from ..model.contact import LinearDashpot
from ..model.drives import Piston
from ..model.materials import ss316
from ..workflows.refine import k_section

__all__ = ["critical_viscosity", "discrete_critical_ratio", "long_wave_critical_damping", "long_wave_critical_ratio",
           "oscillation_measure", "overshoot", "rankine_hugoniot", "shock_chain", "shock_speed", "tail_modes"]

#: Beads of the documented chain: stainless steel 316 spheres (docs/physics.md's table).
DIAMETER, MASS = 4.76e-3, 0.45e-3  # m, kg
#: The piston's velocity (m/s) and ramp (s, about 3 bead transit times a / D).
VELOCITY, RAMP = 1.0, 2e-5
#: Beads the front must pass before the profile counts as steady (measured: the
#: overshoot at beads 20, 40 and 60 agrees to 6 %, at 40 and 60 to 0.1 %).
FORMATION = 20
#: Bead transit times a / D the front must have moved past the probe bead at t_end,
#: so that its record holds the whole overshoot and the tail behind it.
TAIL = 20
#: Beads left untouched beyond the front at t_end: the free end must not matter.
MARGIN = 10
#: Hertz exponent of the chain.
N_HERTZ = 1.5


def shock_chain(n_beads: int = 60, velocity=VELOCITY, damping=0.0, ramp=RAMP, *, material=None,
                diameter=DIAMETER, mass=MASS) -> Setup:
    """A piston at `velocity` (m/s, after a `ramp` of s) pushing `n_beads`
    identical spheres (`diameter` m, `mass` kg, `material`: default stainless
    steel 316) with a free far end, a linear dashpot of `damping` N s/m in every
    bead-bead contact (none on the head's contact: module doc).

    Example:
        ```python
        setup = jg.paper.shock.shock_chain(60, velocity=1.0, damping=20.0)
        rh = jg.paper.shock.rankine_hugoniot(setup)
        print(f"D = {rh['speed']:.1f} m/s, F_f = {rh['force']:.2f} N, delta_f = {rh['overlap'] * 1e6:.3f} um")
        ```
    """
    if int(n_beads) != n_beads or n_beads < 2:
        raise ValueError(f"n_beads must be an integer >= 2, got {n_beads!r}")
    _check_velocity(velocity)
    if np.any(np.asarray(damping) < 0):
        raise ValueError(f"damping must be >= 0 N s/m, got {damping!r}")
    mat = ss316() if material is None else material
    head = Striker(mass, 0.0, mat, shape="sphere", diameter=diameter)
    return Setup(head, [Segment(mat, int(n_beads), diameter, mass, name="beads")], None,
                 drives=(Piston(velocity, ramp),), dissipation=LinearDashpot({"striker": 0.0, "beads": damping}))


def _check_velocity(velocity) -> None:
    v = np.asarray(velocity, dtype=float)
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"velocity must be > 0 m/s (the piston pushes into the chain), got {velocity!r}")


def _piston(setup: Setup) -> Piston:
    pistons = [d for d in setup.drives if isinstance(d, Piston)]
    if not pistons:
        raise ValueError("setup has no Piston drive: the shock needs a piston pushing the first bead")
    return pistons[0]


def rankine_hugoniot(setup: Setup, n: float = N_HERTZ) -> dict:
    """The jump conditions of a steady shock into the undisturbed chain of
    `setup` (the beads' A, m, a and the piston's V; module doc):

        D = a (A / m)^(1/(n+1)) V^((n-1)/(n+1)),  delta_f = a V / D,
        F_f = A delta_f^n = m D V / a,  k_f = n F_f / delta_f = n m D^2 / a^2.

    Returns {"speed": D (m/s), "overlap": delta_f (m), "strain": delta_f / a,
    "force": F_f (N), "stiffness": k_f (N/m), "velocity": V, "A", "mass",
    "diameter"}. Source: mass and momentum balance over the front (docs/physics.md).

    Example:
        ```python
        rh = jg.paper.shock.rankine_hugoniot(jg.paper.shock.shock_chain(velocity=1.0))
        assert abs(rh["force"] - 0.45e-3 * rh["speed"] * 1.0 / 4.76e-3) < 1e-9 * rh["force"]  # F_f = m D V / a
        print(f"D = {rh['speed']:.1f} m/s, strain {rh['strain']:.2e}")
        ```
    """
    seg = setup.segments[0]
    A = float(np.asarray(contact_prefactors(setup))[1])
    m, a = float(np.asarray(seg.bead_mass).ravel()[0]), float(np.asarray(seg.diameter).ravel()[0])
    V = float(_piston(setup).velocity)
    D = a * (A / m) ** (1 / (n + 1)) * V ** ((n - 1) / (n + 1))
    delta = a * V / D
    F = A * delta**n
    return {"speed": D, "overlap": delta, "strain": delta / a, "force": F, "stiffness": n * F / delta,
            "velocity": V, "A": A, "mass": m, "diameter": a}


def long_wave_critical_ratio(n: float = N_HERTZ) -> float:
    """gamma_lw = c_lw a / (m D) = sqrt(n (n - 1) / 3): 1/2 for Hertz (n = 3/2)
    (docs/physics.md, "Shock from a piston", derivation).

    Example:
        ```python
        print(jg.paper.shock.long_wave_critical_ratio(1.5))  # 0.5
        ```
    """
    return math.sqrt(n * (n - 1) / 3)


def long_wave_critical_damping(setup: Setup, n: float = N_HERTZ) -> float:
    """c_lw = (m D / a) sqrt(n (n - 1) / 3) = sqrt((n - 1) m k_f / 3), N s/m:
    below it the long-wave equation's steady shock is oscillatory, above it
    monotonic (docs/physics.md). D, k_f: `rankine_hugoniot`.

    Example:
        ```python
        setup = jg.paper.shock.shock_chain(velocity=1.0)
        rh = jg.paper.shock.rankine_hugoniot(setup)
        c = jg.paper.shock.long_wave_critical_damping(setup)
        assert abs(c - np.sqrt(rh["mass"] * rh["stiffness"] / 6)) < 1e-9 * c  # n = 3/2
        print(f"c_lw = {c:.2f} N s/m")
        ```
    """
    rh = rankine_hugoniot(setup, n)
    return rh["mass"] * rh["speed"] / rh["diameter"] * long_wave_critical_ratio(n)


def _g(z, gamma, n):
    return z**2 - 4 * (n - gamma * z) * np.sinh(z / 2) ** 2


def _dg(z, gamma, n):
    return 2 * z + 4 * gamma * np.sinh(z / 2) ** 2 - 2 * (n - gamma * z) * np.sinh(z)


def _newton(z, gamma, n, steps=100):
    for _ in range(steps):
        dz = _g(z, gamma, n) / _dg(z, gamma, n)
        z = z - dz
        if abs(dz) < 1e-14 * max(1.0, abs(z)):
            return z
    raise RuntimeError(f"tail_modes: Newton did not converge at gamma = {gamma}")


def _bisect(f, lo, hi, tol=1e-13):
    flo = f(lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if (fm < 0) == (flo < 0):
            lo, flo = mid, fm
        else:
            hi = mid
        if hi - lo < tol * max(1.0, abs(hi)):
            break
    return 0.5 * (lo + hi)


def tail_modes(gamma: float, n: float = N_HERTZ) -> dict:
    """The slowest-decaying modes behind the front of the chain linearised
    about its final state, exp(z (i - D t / a)) with Re z > 0, roots of

        z^2 = 4 (n - gamma z) sinh^2(z / 2),   gamma = c a / (m D)

    (docs/physics.md): {"real": the positive real root, "complex": the complex
    root of smallest real part (Im > 0)}. z is per bead spacing: a mode decays
    by exp(-Re z) per bead and, if complex, oscillates with a period of
    2 pi / Im z bead transit times a / D. The complex root is continued from
    the long-wave one at small gamma (Newton steps in gamma).

    Example:
        ```python
        m = jg.paper.shock.tail_modes(0.1)
        z = m["complex"]
        print(f"real {m['real']:.3f}; complex {z:.4f}: decrement {np.exp(-2 * np.pi * z.real / z.imag):.3f} per period")
        ```
    """
    if not gamma > 0:
        raise ValueError(f"gamma must be > 0, got {gamma!r}")
    with np.errstate(over="ignore"):  # sinh^2 overflows to inf near n / gamma at small gamma: the sign holds
        real = _bisect(lambda z: _g(z, gamma, n) / z**2, 1e-9, n / gamma)
    g0 = min(gamma, 0.05)
    lw = 6 * g0 / n
    z = complex(lw, math.sqrt(12 * (n - 1) / n - lw**2))
    for g in np.linspace(g0, gamma, max(2, int(math.ceil((gamma - g0) / 0.01)) + 1)):
        z = _newton(z, float(g), n)
    return {"real": real, "complex": z}


def discrete_critical_ratio(n: float = N_HERTZ, bracket=(0.2, 0.6)) -> float:
    """gamma* = c* a / (m D) of the linearised discrete chain: the damping at
    which the slowest-decaying tail mode turns from the complex pair to the
    real root (Re z_complex = z_real; `tail_modes`), by bisection. Independent
    of any simulation.

    Example:
        ```python
        print(f"gamma* = {jg.paper.shock.discrete_critical_ratio():.4f}")
        ```
    """
    def f(gamma):
        m = tail_modes(gamma, n)
        return m["complex"].real - m["real"]

    lo, hi = bracket
    if not f(lo) < 0 < f(hi):
        raise ValueError(f"discrete_critical_ratio: {bracket} does not bracket the crossing")
    return _bisect(f, lo, hi, tol=1e-10)


def check_run(setup: Setup, t_end: float, probe: int) -> None:
    """Refuse, before any work, a run in which the shock at the `probe` bead
    is not steady or the free end matters: the probe is at least `FORMATION`
    beads from the piston, the front has moved `TAIL` transit times past it by
    `t_end`, and `MARGIN` beads beyond the front are still at rest."""
    rh = rankine_hugoniot(setup)
    n_beads = setup.n_beads
    per_bead = rh["diameter"] / rh["speed"]
    if probe < FORMATION:
        raise ValueError(f"probe = {probe}: the shock becomes steady after about {FORMATION} beads; "
                         f"probe a bead >= {FORMATION}")
    need = probe + TAIL + MARGIN
    if n_beads < need:
        raise ValueError(f"n_beads = {n_beads} is too short for a steady shock at bead {probe}: the front must "
                         f"pass it by {TAIL} beads with {MARGIN} beads still at rest beyond; give n_beads >= {need}")
    front = t_end / per_bead
    if front < probe + TAIL:
        raise ValueError(f"t_end = {t_end:.4g} s is too short: the front (D = {rh['speed']:.1f} m/s) reaches bead "
                         f"{front:.0f}, not bead {probe + TAIL}; give t_end >= {(probe + TAIL) * per_bead:.4g} s")
    if front > n_beads - MARGIN:
        raise ValueError(f"t_end = {t_end:.4g} s is too long for n_beads = {n_beads}: the front reaches bead "
                         f"{front:.0f}, within {MARGIN} beads of the free end; give t_end <= "
                         f"{(n_beads - MARGIN) * per_bead:.4g} s or more beads")


def default_t_end(setup: Setup, probe: int) -> float:
    """The time at which the front has moved `TAIL` beads past `probe`, s (RH speed)."""
    rh = rankine_hugoniot(setup)
    return (probe + TAIL) * rh["diameter"] / rh["speed"]


def default_probe(n_beads: int) -> int:
    """The bead the measures read: as far from the piston as `TAIL` and `MARGIN` allow."""
    return max(FORMATION, n_beads - TAIL - MARGIN)


def _run(setup: Setup, dampings, t_end: float, save_every: float):
    C = setup.n_beads  # free end: contacts 0 (head) .. N - 1
    lanes = np.outer(np.asarray(dampings, dtype=float), np.r_[0.0, np.ones(C - 1)])
    sol = simulate_batch(setup, {"damping": lanes}, t_end, save_every=save_every, fields=("v", "contact_force"),
                         throw=True)
    return np.asarray(sol.ts), np.asarray(sol.v), np.asarray(sol.contact_force)


def overshoot(v, velocity) -> float:
    """The oscillation measure: max_t v_k(t) / V - 1 of one bead's velocity
    record v (m/s), V the piston's velocity (the bead's final velocity, exactly,
    by kinematics: far behind the front every bead moves with the piston).
    Positive: the bead overshoots its final state (an oscillatory profile);
    zero or negative: it never exceeds it. Continuous in the damping; below the
    crossing it is the overshoot's height, independent of the record's end.

    Example:
        ```python
        t = np.linspace(0, 1, 101)
        print(jg.paper.shock.overshoot(1 - np.exp(-5 * t) * np.cos(8 * t), 1.0))  # a damped overshoot: > 0
        ```
    """
    return float(np.max(np.asarray(v)) / float(velocity) - 1.0)


def oscillation_measure(dampings, n_beads: int = 60, velocity=VELOCITY, *, probe: int | None = None,
                        t_end: float | None = None, save_every: float = 5e-7) -> np.ndarray:
    """`overshoot` of bead `probe`'s velocity (default `default_probe`) for each
    damping of `dampings` (N s/m), one vmapped run of `shock_chain(n_beads,
    velocity)` to `t_end` (default `default_t_end`). Refuses a chain or a run
    too short for a steady shock at the probe (`check_run`) before any work.

    Example:
        ```python
        rh = jg.paper.shock.rankine_hugoniot(jg.paper.shock.shock_chain(60))
        unit = rh["mass"] * rh["speed"] / rh["diameter"]  # N s/m: gamma = c / unit
        print(np.round(jg.paper.shock.oscillation_measure([0.1 * unit, 0.6 * unit], 60), 5))
        ```
    """
    setup = shock_chain(n_beads, velocity)
    probe = default_probe(n_beads) if probe is None else int(probe)
    t_end = default_t_end(setup, probe) if t_end is None else float(t_end)
    check_run(setup, t_end, probe)
    dampings = np.atleast_1d(np.asarray(dampings, dtype=float))
    if np.any(dampings < 0):
        raise ValueError(f"dampings must be >= 0 N s/m, got {dampings.tolist()}")
    _, v, _ = _run(setup, dampings, t_end, save_every)
    return np.array([overshoot(v[i, :, probe], velocity) for i in range(dampings.size)])


def critical_viscosity(n_beads: int = 60, velocity=VELOCITY, *, probe: int | None = None,
                       grid=(0.15, 0.3, 0.45, 0.6), rounds: int = 5, save_every: float = 5e-7) -> dict:
    """The damping c_0 (N s/m) at which the simulated profile stops
    overshooting: the root of `oscillation_measure`, bracketed on `grid`
    (in units of gamma = c a / (m D)) and narrowed by `k_section`
    (`jaxgran.workflows.refine`) with 4 vmapped lanes per round, then linear
    interpolation of the measure in the final bracket.

    Returns {"damping": c_0, "gamma": c_0 a / (m D), "bracket" (N s/m),
    "measure_at_bracket", "long_wave": c_lw, "gamma_long_wave",
    "discrete": c*, "gamma_discrete", "evaluated": {"damping", "measure"},
    "n_beads", "probe", "velocity", "t_end", "rankine_hugoniot"}.

    Example:
        ```python
        crit = jg.paper.shock.critical_viscosity(60, rounds=2)
        print(f"gamma_0 = {crit['gamma']:.3f} (simulated), {crit['gamma_discrete']:.3f} (linearised chain), "
              f"{crit['gamma_long_wave']:.3f} (long wave)")
        ```
    """
    setup = shock_chain(n_beads, velocity)
    rh = rankine_hugoniot(setup)
    unit = rh["mass"] * rh["speed"] / rh["diameter"]
    probe = default_probe(n_beads) if probe is None else int(probe)
    t_end = default_t_end(setup, probe)
    check_run(setup, t_end, probe)
    seen = {}

    def evaluate(cs):
        cs = np.asarray(cs, dtype=float)
        lanes = np.resize(cs, 4)  # 4 lanes every round: one compiled program
        _, v, _ = _run(setup, lanes, t_end, save_every)
        M = np.array([overshoot(v[i, :, probe], velocity) for i in range(cs.size)])
        seen.update(zip(cs.tolist(), M.tolist()))
        return M <= 0.0

    lo, hi, _ = k_section(evaluate, np.asarray(grid, dtype=float) * unit, points=4, rounds=rounds)
    if lo is None:
        raise RuntimeError(f"critical_viscosity: the overshoot does not change sign over gamma = {list(grid)}: "
                           f"{seen}")
    m_lo, m_hi = seen[lo], seen[hi]
    c0 = lo + (hi - lo) * m_lo / (m_lo - m_hi)
    order = sorted(seen)
    gstar = discrete_critical_ratio()
    return {"damping": c0, "gamma": c0 / unit, "bracket": [lo, hi], "measure_at_bracket": [m_lo, m_hi],
            "long_wave": long_wave_critical_ratio() * unit, "gamma_long_wave": long_wave_critical_ratio(),
            "discrete": gstar * unit, "gamma_discrete": gstar,
            "evaluated": {"damping": order, "measure": [seen[c] for c in order]},
            "n_beads": n_beads, "probe": probe, "velocity": float(velocity), "t_end": t_end, "rankine_hugoniot": rh}


def arrival_time(t, v, level) -> float:
    """The first time v(t) reaches `level`, linearly interpolated between saves, s."""
    t, v = np.asarray(t), np.asarray(v)
    i = int(np.argmax(v >= level))
    if v[i] < level or i == 0:
        raise ValueError("arrival_time: the record never crosses the level after its start")
    return float(t[i - 1] + (level - v[i - 1]) * (t[i] - t[i - 1]) / (v[i] - v[i - 1]))


def shock_speed(dampings, n_beads: int = 60, velocity=VELOCITY, *, beads=None, save_every: float = 5e-7) -> dict:
    """The front speed of `shock_chain(n_beads, velocity)` for each damping
    (N s/m): D_sim = a (k2 - k1) / (t2 - t1), t_k the time bead k's velocity
    first reaches V / 2 (`arrival_time`), k1 = `FORMATION`, k2 = the probe
    (`default_probe`) unless `beads` = (k1, k2); against the Rankine-Hugoniot D.

    Returns {"measured": [D_sim per damping] (m/s), "rankine_hugoniot": D,
    "relative_difference": [D_sim / D - 1], "beads", "force_behind": the
    contact force 10 beads behind the front at the end over F_f - 1, per damping,
    "head_velocity": the piston head's velocity at the end, m/s, per damping}.

    Example:
        ```python
        sp = jg.paper.shock.shock_speed([20.0], 60)
        print(f"D = {sp['measured'][0]:.1f} m/s simulated, {sp['rankine_hugoniot']:.1f} m/s Rankine-Hugoniot")
        ```
    """
    setup = shock_chain(n_beads, velocity)
    rh = rankine_hugoniot(setup)
    k1, k2 = (FORMATION, default_probe(n_beads)) if beads is None else (int(beads[0]), int(beads[1]))
    if not FORMATION <= k1 < k2:
        raise ValueError(f"beads = {(k1, k2)}: give FORMATION = {FORMATION} <= k1 < k2")
    t_end = default_t_end(setup, k2)
    check_run(setup, t_end, k2)
    dampings = np.atleast_1d(np.asarray(dampings, dtype=float))
    t, v, F = _run(setup, dampings, t_end, save_every)
    D = []
    behind = []
    for i in range(dampings.size):
        t1, t2 = (arrival_time(t, v[i, :, k], 0.5 * float(velocity)) for k in (k1, k2))
        D.append(rh["diameter"] * (k2 - k1) / (t2 - t1))
        front = int(t[-1] * rh["speed"] / rh["diameter"])
        behind.append(float(F[i, -1, front - 10] / rh["force"] - 1.0))
    return {"measured": D, "rankine_hugoniot": rh["speed"], "relative_difference": [d / rh["speed"] - 1 for d in D],
            "beads": [k1, k2], "force_behind": behind, "dampings": dampings.tolist(),
            "head_velocity": v[:, -1, 0].tolist()}


def shock_profiles(gammas, n_beads: int = 60, velocity=VELOCITY, *, probe: int | None = None,
                   save_every: float = 5e-7) -> dict:
    """The probe bead's velocity and contact force records for dampings
    gamma m D / a, in the front's frame: {"gamma", "s": (t - t_arrival) D / a
    (bead transit times), "v": v / V, "force": F / F_f} (for the figure)."""
    setup = shock_chain(n_beads, velocity)
    rh = rankine_hugoniot(setup)
    unit = rh["mass"] * rh["speed"] / rh["diameter"]
    probe = default_probe(n_beads) if probe is None else int(probe)
    t_end = default_t_end(setup, probe)
    check_run(setup, t_end, probe)
    t, v, F = _run(setup, np.asarray(gammas, dtype=float) * unit, t_end, save_every)
    out = {"gamma": list(gammas), "s": [], "v": [], "force": []}
    for i in range(len(gammas)):
        ta = arrival_time(t, v[i, :, probe], 0.5 * float(velocity))
        out["s"].append((t - ta) * rh["speed"] / rh["diameter"])
        out["v"].append(v[i, :, probe] / float(velocity))
        out["force"].append(F[i, :, probe] / rh["force"])
    return out


def reproduce_shock(fast: bool = False) -> dict:
    """The shock part of `jaxgran reproduce`: the front speed at two dampings (80 beads),
    the critical viscosity (k-section rounds: 3 in `fast`, 5 otherwise), the
    two linearised criteria and the profiles at 0.5, 1 and 1.5 times the
    simulated critical value."""
    n_beads = 60
    crit = critical_viscosity(n_beads, rounds=3 if fast else 5)
    rh = crit["rankine_hugoniot"]
    unit = rh["mass"] * rh["speed"] / rh["diameter"]
    speed = shock_speed(np.array([0.5, 1.5]) * crit["gamma"] * unit, 80)  # beads 20 to 50
    gammas = [0.5 * crit["gamma"], crit["gamma"], 1.5 * crit["gamma"]]
    return {"critical": crit, "speed": speed, "profiles": shock_profiles(gammas, n_beads),
            "tail_modes": {g: tail_modes(g) for g in (0.1, 0.2)}}


def shock_rows(sh: dict) -> list:
    """Rows 9 of the reproduction report: the shock speed and the critical viscosity."""
    crit, sp = sh["critical"], sh["speed"]
    rh = crit["rankine_hugoniot"]
    return [{
        "id": "9", "case": f"shock: piston at {rh['velocity']:g} m/s, {crit['n_beads']} steel beads",
        "quantity": "front speed D (m/s)",
        "paper": f"Rankine-Hugoniot D = a (A/m)^(2/5) V^(1/5) = {rh['speed']:.2f} m/s",
        "ours": {f"gamma_{c / (rh['mass'] * rh['speed'] / rh['diameter']):.3f}": d
                 for c, d in zip(sp["dampings"], sp["measured"])},
        "definition": f"a (k2 - k1) / (t2 - t1), t_k: bead k's velocity first reaches V/2, beads {sp['beads']}",
        "note": "Agrees to " + ", ".join(f"{x:+.2%}" for x in sp["relative_difference"]) + ": the jump conditions "
                "hold for the discrete chain's steady state; the residue is the interpolation of arrival times.",
    }, {
        "id": "9", "case": "shock: critical viscosity",
        "quantity": "damping at which the steady shock turns monotonic, gamma = c a / (m D)",
        "paper": f"long wave (derived in docs/physics.md; the paper's own prefactor not checked): "
                 f"gamma = sqrt(n (n-1) / 3) = {crit['gamma_long_wave']:.3f} "
                 f"(c = {crit['long_wave']:.2f} N s/m); linearised discrete chain {crit['gamma_discrete']:.4f}",
        "ours": {"gamma": crit["gamma"], "damping_N_s_per_m": crit["damping"], "bracket_N_s_per_m": crit["bracket"]},
        "definition": f"root of the overshoot max_t v_k / V - 1 of bead {crit['probe']} (k-section on vmapped runs)",
        "note": f"The simulated overshoot vanishes at gamma = {crit['gamma']:.3f}, "
                f"{crit['gamma'] / crit['gamma_discrete'] - 1:+.1%} from the linearised chain's "
                f"{crit['gamma_discrete']:.3f} and {crit['gamma'] / crit['gamma_long_wave'] - 1:+.1%} from the "
                f"long-wave "
                f"{crit['gamma_long_wave']:.3f}; docs/physics.md explains both differences.",
    }]


def shock_summary(sh: dict) -> dict:
    """The shock part of report.json: plain numbers (complex roots as [Re, Im])."""
    crit = {k: v for k, v in sh["critical"].items()}
    modes = {f"gamma_{g:g}": {"real": m["real"], "complex": [m["complex"].real, m["complex"].imag]}
             for g, m in sh["tail_modes"].items()}
    return {"critical": crit, "speed": sh["speed"], "tail_modes": modes}
