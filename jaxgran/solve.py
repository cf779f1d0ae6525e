"""Integrating a set-up in time: `simulate`, the `Solution`, step choice and
result codes.

Three layers (as in dynamiqs): `simulate` checks and converts its inputs,
`solve_setup` is the traceable core for one simulation (jit it, vmap it), and
the sweep module batches the core.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ._checks import check_time, is_concrete
from .chain import Setup, energy_groups, sides, validate
from .contact import hertz_stiffness
from .dynamics import ChainDynamics
from .solvers import FIXED_STEP, adaptive_solver, check_solver

FIELDS = (
    "u",
    "v",
    "contact_force",
    "gauge",
    "ke",
    "contact_energy",
    "segment_energy",
    "energy_error",
)
FIELD_UNITS = {
    "t": "s",
    "u": "m",
    "v": "m/s",
    "contact_force": "N",
    "gauge": "N",
    "ke": "J",
    "contact_energy": "J",
    "segment_energy": "J",
    "energy_error": "1",
}


class Result:
    """Integer outcome codes of a simulation (one per lane in a batch)."""

    SUCCESS = 0
    MAX_STEPS = 1
    NONFINITE = 2
    SOLVER_FAILED = 3
    ENERGY_DRIFT = 4
    MESSAGES = {
        0: "success",
        1: "the solver reached max_steps before t_end",
        2: "the state became non-finite (NaN or inf): the step is too large or the input is bad",
        3: "the diffrax solver failed (step size underflow or internal error)",
        4: "|energy_error| exceeded energy_tol: the step is too large for this impact",
    }

    @classmethod
    def message(cls, code: int) -> str:
        return cls.MESSAGES.get(int(code), f"unknown result code {code}")


class SolverError(RuntimeError):
    """Raised by `simulate(..., throw=True)` when the integration failed."""


# ---- step choice ---------------------------------------------------------------

#: The solver `simulate`, `sweep` and `sensitivity` use unless told otherwise.
DEFAULT_SOLVER = "pefrl"

#: Default step of each fixed-step solver in units of the shortest linearised
#: contact period / (2 pi): h = factor / omega_max. Each is chosen on fig1/fig2
#: for |energy_error| < 1e-5 over 1 ms, saving every 1 us (tests/test_energy.py):
#: Verlet 4.9e-6 and 4.0e-6 at 0.01; PEFRL 1.6e-6 and 1.4e-6 at 0.08 (at 0.1
#: it reaches 1.5e-5: its energy error jumps at contact events and is not
#: monotone in the step). Verlet is stable below 2.
STEP_FACTORS = {"verlet": 0.01, "pefrl": 0.08}
STEP_FACTOR = STEP_FACTORS["verlet"]


def step_factor(solver: str = DEFAULT_SOLVER) -> float:
    """The default step factor of `solver` (adaptive solvers start from Verlet's)."""
    check_solver(solver)
    return STEP_FACTORS.get(solver, STEP_FACTOR)


def peak_force_estimate(setup: Setup):
    """Upper estimate of the largest contact force, N: the two-body Hertz
    collision of the striker with bead 1 (reduced mass mu),
    F = A (5 mu v^2 / (4 A))^(3/5), plus the largest static force.
    Source: Johnson, *Contact Mechanics*, sec. 11.4."""
    dyn = ChainDynamics.from_setup(setup)
    m_s, m_1 = dyn.mass[0], dyn.mass[1]
    mu = m_s * m_1 / (m_s + m_1)
    A0 = dyn.A[0]
    delta_max = (1.25 * mu * setup.striker.velocity**2 / A0) ** 0.4
    return A0 * delta_max**1.5 + jnp.max(dyn.F0)


def contact_frequencies(setup: Setup, force=None):
    """Linearised angular frequency of each contact at `force` (default: the
    peak estimate plus the contact's static force), rad/s:
    omega_c = sqrt(k_c (1/m_c + 1/m_{c+1})), k_c = (3/2) A_c^(2/3) F^(1/3)."""
    dyn = ChainDynamics.from_setup(setup)
    F = peak_force_estimate(setup) + dyn.F0 if force is None else force
    k = hertz_stiffness(F, dyn.A)
    inv_m = 1.0 / dyn.mass
    pair = inv_m[:-1] + inv_m[1:]
    if dyn.has_wall:
        pair = jnp.concatenate([pair, inv_m[-1:]])
    return jnp.sqrt(k * pair)


def choose_dt(setup: Setup, factor: float | None = None, *, solver: str = DEFAULT_SOLVER) -> float:
    """The default step of `solver`, s: `factor / max(omega_c)` at the expected
    peak force (the stiffest linearised contact); `factor` defaults to
    `STEP_FACTORS[solver]`. Needs a concrete set-up."""
    factor = step_factor(solver) if factor is None else factor
    for leaf in jax.tree_util.tree_leaves(setup):
        if not is_concrete(leaf):
            raise ValueError(
                "choose_dt needs concrete set-up values; inside jit/grad/vmap pass dt= "
                "explicitly (compute it beforehand with jaxgran.choose_dt(setup))"
            )
    omega = float(jnp.max(contact_frequencies(setup)))
    if not math.isfinite(omega) or omega <= 0:
        raise ValueError("cannot choose a step: the chain has no loaded or impacted contact; pass dt=")
    return factor / omega


# ---- configuration (static) ------------------------------------------------------


def _n_intervals(t_end: float, every: float) -> int:
    ratio = t_end / every
    return max(1, round(ratio) if abs(ratio - round(ratio)) < 1e-9 * ratio else math.ceil(ratio))


@dataclasses.dataclass(frozen=True)
class SolveConfig:
    """Static description of one integration (hashable: part of the compiled program)."""

    t_end: float
    save_every: float
    fields: tuple[str, ...] = FIELDS
    solver: str = DEFAULT_SOLVER
    substeps: int = 1
    rtol: float = 1e-10
    atol: float = 1e-16
    dt0: float | None = None
    max_steps: int = 100_000
    adjoint: str = "reverse"
    energy_tol: float | None = 1e-3
    unroll: int = 2
    damped: bool = True

    @property
    def n_saves(self) -> int:
        return _n_intervals(self.t_end, self.save_every) + 1

    def save_times(self):
        """0, s, 2 s, ..., t_end (the last interval may be shorter)."""
        ts = np.arange(self.n_saves, dtype=float) * self.save_every
        ts[-1] = self.t_end
        return ts

    @property
    def dt(self) -> float:
        """The fixed step actually taken, s."""
        return self.save_every / self.substeps


def make_config(
    setup: Setup,
    t_end,
    *,
    save_every=None,
    fields=None,
    dt=None,
    solver: str = DEFAULT_SOLVER,
    rtol: float = 1e-10,
    atol: float = 1e-16,
    max_steps: int | None = None,
    adjoint: str = "reverse",
    energy_tol: float | None = 1e-3,
    damped: bool | None = None,
) -> SolveConfig:
    """Check the run options and turn them into a `SolveConfig`.

    `damped` (static) keeps the dashpot in the force; by default it is dropped
    only when `setup.damping` is concrete and zero. Batched callers pass it
    for the whole batch, and derivatives with respect to damping need True.
    """
    t_end = check_time("t_end", t_end)
    save_every = t_end / 1000 if save_every is None else check_time("save_every", save_every)
    if save_every > t_end * (1 + 1e-12):
        raise ValueError(f"save_every must be <= t_end ({t_end!r} s), got {save_every!r}")
    fields = FIELDS if fields is None else tuple(fields)
    unknown = [f for f in fields if f not in FIELDS]
    if unknown or not fields:
        raise ValueError(f"fields: unknown or empty {unknown or fields!r}; valid: {', '.join(FIELDS)}")
    check_solver(solver)
    if adjoint not in ("reverse", "forward"):
        raise ValueError(f"adjoint must be 'reverse' or 'forward', got {adjoint!r}")
    if energy_tol is not None and not energy_tol > 0:
        raise ValueError(f"energy_tol must be > 0 or None, got {energy_tol!r}")
    h = choose_dt(setup, solver=solver) if dt is None else check_time("dt", dt)
    damped = has_damping(setup) if damped is None else bool(damped)
    n_saves = _n_intervals(t_end, save_every) + 1
    if solver in FIXED_STEP:
        substeps = max(1, int(math.ceil(save_every / h - 1e-9)))
        steps = n_saves + 1
        if max_steps is not None and max_steps < steps:
            steps = max_steps
        return SolveConfig(
            t_end, save_every, fields, solver, substeps, rtol, atol, None, int(steps), adjoint, energy_tol,
            damped=damped,
        )
    if not (rtol > 0 and atol > 0):
        raise ValueError(f"rtol and atol must be > 0, got rtol={rtol!r}, atol={atol!r}")
    steps = 100_000 if max_steps is None else int(max_steps)
    return SolveConfig(t_end, save_every, fields, solver, 1, rtol, atol, h, steps, adjoint, energy_tol, damped=damped)


def has_damping(setup: Setup) -> bool:
    """False only when every lane's damping is concrete and zero."""
    d = setup.damping
    return not (is_concrete(d) and not np.any(np.asarray(d) != 0))


# ---- core -------------------------------------------------------------------------


def _saved_fields(dyn: ChainDynamics, y, fields, body_group, contact_group, n_groups, H0, E_in):
    u, v = y
    out = {}
    if "u" in fields:
        out["u"] = u
    if "v" in fields:
        out["v"] = v
    if "contact_force" in fields:
        out["contact_force"] = dyn.contact_force(u)
    if "gauge" in fields:
        out["gauge"] = dyn.gauge(u)
    if "ke" in fields:
        out["ke"] = dyn.kinetic_energy(v)
    if "contact_energy" in fields:
        out["contact_energy"] = dyn.contact_excess_energy(u)
    if "segment_energy" in fields:
        # sums by group as one product with a constant 0/1 matrix: one kernel
        # per save, where a scatter-add or per-group reductions take several
        groups = np.concatenate([body_group, contact_group])
        to_group = np.equal.outer(np.arange(n_groups), groups).astype(float)
        parts = jnp.concatenate([dyn.body_excess_energy(u, v), dyn.contact_excess_energy(u)])
        out["segment_energy"] = to_group @ parts
    if "energy_error" in fields:
        scale = jnp.where(E_in > 0, E_in, 1.0)
        out["energy_error"] = (dyn.hamiltonian(u, v) - H0) / scale
    return out


def _vector_field(t, y, dyn: ChainDynamics):
    return dyn.vector_field(t, y)


def solve_setup(setup: Setup, cfg: SolveConfig):
    """Core: integrate one set-up. Traceable (jit, vmap, jvp, grad).

    Returns (fields: dict of arrays with a leading time axis, result code,
    number of diffrax steps).
    """
    dyn = ChainDynamics.from_setup(setup, damped=cfg.damped)
    names, body_group, contact_group = energy_groups(setup)
    n_groups = len(names)
    y0 = (dyn.u0, dyn.v0)
    H0 = dyn.hamiltonian(*y0)
    E_in = dyn.input_energy()
    ts = jnp.asarray(cfg.save_times())

    def save_fn(t, y, args):
        return _saved_fields(args, y, cfg.fields, body_group, contact_group, n_groups, H0, E_in)

    if cfg.solver in FIXED_STEP:
        solver = FIXED_STEP[cfg.solver](substeps=cfg.substeps, unroll=cfg.unroll)
        controller = diffrax.StepTo(ts=ts)
        dt0 = None
    else:
        solver = adaptive_solver(cfg.solver)
        controller = diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol)
        dt0 = cfg.dt0
    adjoint = diffrax.ForwardMode() if cfg.adjoint == "forward" else diffrax.RecursiveCheckpointAdjoint()
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_vector_field),
        solver,
        t0=0.0,
        t1=cfg.t_end,
        dt0=dt0,
        y0=y0,
        args=dyn,
        saveat=diffrax.SaveAt(ts=ts, fn=save_fn),
        stepsize_controller=controller,
        max_steps=cfg.max_steps,
        adjoint=adjoint,
        throw=False,
    )
    out = sol.ys
    code = jnp.where(
        sol.result == diffrax.RESULTS.successful,
        Result.SUCCESS,
        jnp.where(sol.result == diffrax.RESULTS.max_steps_reached, Result.MAX_STEPS, Result.SOLVER_FAILED),
    )
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(out)]))
    code = jnp.where((code == Result.SUCCESS) & ~finite, Result.NONFINITE, code)
    if cfg.energy_tol is not None and "energy_error" in cfg.fields:
        drift = jnp.max(jnp.abs(out["energy_error"])) > cfg.energy_tol
        code = jnp.where((code == Result.SUCCESS) & drift, Result.ENERGY_DRIFT, code)
    n_steps = sol.stats["num_steps"]
    return out, code, n_steps


# jax.jit rather than eqx.filter_jit: every leaf of a Setup is an array and the
# config is hashable, and jax.jit's C++ dispatch saves ~0.1 ms per call.
_solve_jit = jax.jit(solve_setup, static_argnums=1)


# ---- public -----------------------------------------------------------------------


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=["ts", "fields", "result", "n_steps", "input_energy", "setup"],
    meta_fields=["dt", "groups"],
)
@dataclasses.dataclass(frozen=True)
class Solution:
    """Outputs of `simulate` at the save times (an immutable pytree).

    A registered frozen dataclass rather than an `eqx.Module`: building a
    Module, or binding one of its methods, flattens the whole tree (the set-up
    and every saved field), ~70 us each, which a 1 ms simulation would pay
    several times over in its read-outs.

    Bodies: 0 = striker, 1..N = beads from the impacted end; contact c joins
    bodies c and c + 1 (the last is the wall contact, when there is a wall).
    Units: `FIELD_UNITS`. Arrays carry a leading time axis (and, from a sweep,
    leading batch axes before it).

    Attributes:
        ts: save times, s.
        fields: dict of saved arrays, by name (see `FIELDS`).
        result: `Result` code.
        n_steps: diffrax steps taken.
        input_energy: E_in = striker kinetic energy, J.
        setup: the simulated `Setup`.
        dt: fixed step, s (for adaptive solvers, the initial step).
        groups: names of the `segment_energy` columns (static).
    """

    ts: Array
    fields: dict
    result: Array
    n_steps: Array
    input_energy: Array
    setup: Setup
    dt: float
    groups: tuple[str, ...]

    @classmethod
    def from_core(cls, setup: Setup, cfg: SolveConfig, fields, result, n_steps) -> "Solution":
        """Wrap what `solve_setup` returned for `setup` (one lane or a stacked
        batch) under `cfg`. E_in = m_s v^2 / 2 of the striker."""
        m, v = setup.striker.mass, setup.striker.velocity
        # numpy for concrete values: eager jax ops on scalars cost ~20 us each
        xp = np if is_concrete(m) and is_concrete(v) else jnp
        return cls(
            ts=xp.asarray(cfg.save_times()),
            fields=fields,
            result=result,
            n_steps=n_steps,
            input_energy=0.5 * xp.asarray(m) * xp.asarray(v) ** 2,
            setup=setup,
            dt=cfg.dt if cfg.solver in FIXED_STEP else float(cfg.dt0),
            groups=energy_groups(setup)[0],
        )

    t = property(lambda self: self.ts)
    u = property(lambda self: _field(self, "u"))
    v = property(lambda self: _field(self, "v"))
    contact_force = property(lambda self: _field(self, "contact_force"))
    gauge = property(lambda self: _field(self, "gauge"))
    ke = property(lambda self: _field(self, "ke"))
    contact_energy = property(lambda self: _field(self, "contact_energy"))
    energy_error = property(lambda self: _field(self, "energy_error"))

    @property
    def segment_energy(self) -> dict:
        """Energy of each group (striker, segments, inter-segment contacts), J."""
        e = _field(self, "segment_energy")
        return {g: e[..., i] for i, g in enumerate(self.groups)}

    def side_energy(self) -> dict:
        """Energy on each side of the interface, J: 'striker', 'incident'
        (reflected), 'interface' (the interface contact) and 'transmitted'."""
        return {side: _side_sum(self, side) for side in sides(self.setup)}

    def energy_fraction(self, side: str = "incident"):
        """Share of E_in on `side` (see `side_energy`) against time. 'incident'
        is the reflected-energy fraction of `physics.md` (exact partition)."""
        xp = np if is_concrete(self.input_energy) else jnp
        return _side_sum(self, side) / xp.expand_dims(xp.asarray(self.input_energy), -1)

    @property
    def ok(self):
        return self.result == Result.SUCCESS

    def message(self) -> str:
        codes = np.unique(np.asarray(self.result))
        return "; ".join(Result.message(c) for c in codes)


def _field(sol: Solution, name: str):
    if name not in sol.fields:
        raise KeyError(f"{name!r} was not saved; pass fields=(..., {name!r}) to simulate")
    return sol.fields[name]


def _side_columns(sol: Solution, side: str) -> np.ndarray:
    groups_of_side = sides(sol.setup)
    if side not in groups_of_side:
        raise ValueError(f"unknown side {side!r}; valid: {', '.join(groups_of_side)}")
    return np.asarray([sol.groups.index(g) for g in groups_of_side[side]], dtype=int)


def _side_sum(sol: Solution, side: str):
    """Sum of the `segment_energy` columns on `side`, J; numpy for concrete
    values (eager jax ops cost ~50 us each), jnp inside a trace."""
    cols = _side_columns(sol, side)
    e = _field(sol, "segment_energy")
    if is_concrete(e):
        return np.sum(np.asarray(e)[..., cols], axis=-1)
    return jnp.sum(jnp.take(e, jnp.asarray(cols), axis=-1), axis=-1)


def _check_result(sol: Solution) -> Solution:
    if all(is_concrete(x) for x in (sol.result,)):
        if np.any(np.asarray(sol.result) != Result.SUCCESS):
            raise SolverError(f"simulation failed: {sol.message()} (result={np.asarray(sol.result)})")
        return sol
    ys = eqx.error_if(sol.fields, sol.result != Result.SUCCESS, "jaxgran simulation failed (see Result codes)")
    return eqx.tree_at(lambda s: s.fields, sol, ys)


def simulate(
    setup: Setup,
    t_end,
    *,
    save_every=None,
    fields=None,
    dt=None,
    solver: str = DEFAULT_SOLVER,
    rtol: float = 1e-10,
    atol: float = 1e-16,
    max_steps: int | None = None,
    adjoint: str = "reverse",
    energy_tol: float | None = 1e-3,
    throw: bool = True,
) -> Solution:
    """Integrate `setup` from t = 0 to `t_end` seconds.

    Args:
        setup: the column (`Setup`).
        t_end: end time, s.
        save_every: save interval, s (default t_end / 1000).
        fields: names from `FIELDS` to save (default all).
        dt: fixed step, s (default `choose_dt(setup, solver=solver)`; rounded
            down so that it divides `save_every`). For adaptive solvers, the
            initial step.
        solver: a fixed-step symplectic splitting, "pefrl" (fourth order, the
            default) or "verlet" (second order), or a diffrax adaptive solver
            "tsit5", "dopri5", "dopri8" with a PID controller (rtol, atol).
        max_steps: diffrax step limit (adaptive solvers; default 100 000).
        adjoint: "reverse" (for `jax.grad`) or "forward" (for `jax.jvp`/`jacfwd`).
        energy_tol: flag the run when |energy_error| exceeds it (None: never).
        throw: raise `SolverError` on failure; with False, inspect `Solution.result`.

    Returns:
        A `Solution`.
    """
    validate(setup)
    cfg = make_config(
        setup, t_end, save_every=save_every, fields=fields, dt=dt, solver=solver, rtol=rtol, atol=atol,
        max_steps=max_steps, adjoint=adjoint, energy_tol=energy_tol,
    )
    sol = Solution.from_core(setup, cfg, *_solve_jit(setup, cfg))
    return _check_result(sol) if throw else sol
