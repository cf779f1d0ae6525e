"""The core of a run: its static configuration (`SolveConfig`, `make_config`),
the traceable solve of one set-up (`solve_setup`; reduced in the loop,
`solve_reduced`; to observables, `observe`), its `Solution` (`wrap`), the
lane programs over devices and the value pilot.

The entry points build on it in three layers (as in dynamiqs): they check and
convert their inputs, go through the front door (`jaxgran.integrate.prepare`),
and run the core jitted and vmapped (`jaxgran.integrate.simulate`, and the
workflows).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._checks import is_concrete
from .accuracy import choose_step, pilot_lanes, pilot_solver
from .adjoint import with_discrete_adjoint
from ..model.chain import Setup, has_damping
from ..model.dynamics import ChainDynamics, ChainState
from ..model.energy import energy_groups, group_matrix
from .estimate import check_limits
from .kernel import lane_program
from .options import OptionError, RunOptions
from .progress import tick
from ..observe.observables import MaxEnergyError
from .solution import (
    FIELDS,
    PEAK_FIELDS,
    Result,
    SaveContext,
    Solution,
    SolverError,
    check_fields,
    flag_nonfinite,
    is_successful,
    result_code,
    result_message,
    save_fields,
)
from .solvers import DEFAULT_SOLVER, FIXED_STEP, Folding, adaptive_solver
from .stepping import check_dissipation_step, choose_dt, choose_dt_batch, lane_frequencies

# ---- configuration (static) ------------------------------------------------------


def _n_intervals(t_end: float, every: float) -> int:
    ratio = t_end / every
    return max(1, round(ratio) if abs(ratio - round(ratio)) < 1e-9 * ratio else math.ceil(ratio))


@dataclasses.dataclass(frozen=True)
class SolveConfig:
    """Static description of one integration (hashable: part of the compiled program).

    `in_loop`: the observables are reduced as the run goes (`solve_reduced`,
    fixed-step solvers only); `fields` are then computed at every save and
    folded in, never saved. Otherwise (`solve_setup`) they are saved.
    """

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
    in_loop: bool = False
    progress: bool = False
    #: dtype of the splittings' contact forces ("float64"; "float32" under `MixedPrecision`)
    force_dtype: str = "float64"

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
        """The fixed step actually taken, s (for adaptive solvers, the initial step)."""
        return self.save_every / self.substeps if self.solver in FIXED_STEP else float(self.dt0)


def make_config(
    setup: Setup,
    t_end=None,
    *,
    options: RunOptions | None = None,
    fields=None,
    adjoint: str = "reverse",
    damped: bool | None = None,
    in_loop: bool = False,
    default_dt: float | None = None,
    **run,
) -> SolveConfig:
    """The `SolveConfig` of one run of `setup` under the run options
    (`options` and/or keywords, `RunOptions.of`; `t_end` required).

    `damped` (static) keeps the dissipative force and the dissipated work in
    the state; by default they are dropped only when every coefficient of
    `setup.dissipation` is concrete and zero. Batched callers pass it for the
    whole batch, and derivatives with respect to a dissipation coefficient
    need True. `in_loop` (static): see `SolveConfig`; a fixed-step solver only.
    The step is `dt`, else `default_dt` (a step the caller chose: the front
    door's, over every lane), else `choose_dt(setup)`; a step above
    `save_every` is cut to it unless it is the `dt` asked. `save_every`
    defaults to t_end / 1000.

    Limits, checked here before anything is traced or compiled
    (`jaxgran.integrate.estimate`): a fixed-step run of more than `max_steps` steps
    (default `MAX_FIXED_STEPS`, 1e9) is refused, and one
    whose saved fields would exceed `memory_limit` bytes (default
    `MEMORY_LIMIT`, 4 GB) is refused; the message says what to change.
    """
    opts = RunOptions.of(options, **run, **({} if t_end is None else {"t_end": t_end}))
    if opts.t_end is None:
        raise OptionError("t_end", "t_end (the end time, s) is required")
    t_end = opts.t_end
    save_every = t_end / 1000 if opts.save_every is None else opts.save_every
    if save_every > t_end * (1 + 1e-12):
        raise OptionError("save_every", f"save_every must be <= t_end ({t_end!r} s), got {save_every!r}")
    fields = check_fields(fields, setup)
    solver, dt = opts.solver, opts.dt
    peaks = [f for f in fields if f in PEAK_FIELDS]
    if peaks and solver not in FIXED_STEP:
        raise OptionError("fields", f"{', '.join(peaks)}: the running maxima over every step are kept by the "
                                    f"fixed-step splittings ({', '.join(FIXED_STEP)}), not by solver={solver!r}; "
                                    "choose a splitting or leave them out")
    if in_loop and solver not in FIXED_STEP:
        raise ValueError(f"in_loop needs a fixed-step solver ({', '.join(FIXED_STEP)}): the reductions fold in "
                         f"the saves, which only fixed steps land on; got solver={solver!r}")
    if adjoint not in ("reverse", "forward"):
        raise ValueError(f"mode must be 'reverse' or 'forward', got {adjoint!r}")
    h = dt if dt is not None else (choose_dt(setup, solver=solver) if default_dt is None else default_dt)
    damped = has_damping(setup) if damped is None else bool(damped)
    n_saves = _n_intervals(t_end, save_every) + 1
    if solver in FIXED_STEP:
        if dt is not None and h > save_every * (1 + 1e-9):
            # the step would be cut to save_every without a word: the run would not be the one asked
            raise OptionError("dt", f"dt = {h!r} s exceeds save_every = {save_every!r} s: a fixed step must fit in "
                                    "a save interval (the step is rounded down to divide it); lower dt or raise "
                                    "save_every")
        substeps = max(1, int(math.ceil(save_every / h - 1e-9)))
        if dt is not None and damped:
            check_dissipation_step(setup, save_every / substeps, stacked=False)
        # diffrax's steps are save intervals here; max_steps bounds the fixed steps (check_limits)
        cfg = SolveConfig(
            t_end, save_every, fields, solver, substeps, opts.rtol, opts.atol, None, n_saves + 1, adjoint,
            opts.energy_tol, damped=damped,
        )
    else:
        steps = 100_000 if opts.max_steps is None else int(opts.max_steps)
        cfg = SolveConfig(t_end, save_every, fields, solver, 1, opts.rtol, opts.atol, h, steps, adjoint,
                          opts.energy_tol, damped=damped)
    if in_loop:
        cfg = dataclasses.replace(cfg, in_loop=True)
    if opts.precision is not None:
        cfg = dataclasses.replace(cfg, force_dtype=opts.precision.force_dtype)
    check_limits(setup, cfg, max_steps=opts.max_steps, memory_limit=opts.memory_limit)
    return cfg


# ---- core -------------------------------------------------------------------------


def _vector_field(t, y, dyn: ChainDynamics):
    return dyn.vector_field(t, y)


def _splitting_field(t, y, dyn: ChainDynamics):
    return dyn.splitting_field(t, y)


def _folding_field(t, state, dyn: ChainDynamics):
    """The field of (chain state, carry) under `solvers.Folding`: the carry does not move."""
    y, carry = state
    return dyn.splitting_field(t, y), jax.tree_util.tree_map(jnp.zeros_like, carry)


def solve_setup(setup: Setup, cfg: SolveConfig, substeps=None):
    """Core: integrate one set-up. Traceable (jit, vmap, jvp, grad).

    `substeps` (fixed-step solvers): a traced number of sub-steps per save
    interval that overrides `cfg.substeps`, so that one compiled program runs
    any step (forward mode only: the loop's trip count is then dynamic).

    Returns (fields: dict of arrays with a leading time axis, `Result` item,
    number of diffrax steps).
    """
    dyn = _dynamics(setup, cfg)
    y0 = _initial_state(dyn, cfg)
    extra = (dyn.hamiltonian(dyn.u0, dyn.v0, 0.0), dyn.input_energy())
    groups = group_matrix(setup)
    run = functools.partial(_run_frames, cfg, groups, substeps)
    if uses_discrete_adjoint(cfg, substeps) and not isinstance(y0, ChainState):
        solve = with_discrete_adjoint(
            run, splitting=FIXED_STEP[cfg.solver], ts=cfg.save_times(), substeps=cfg.substeps,
            acceleration=_kick_field,
            save=lambda d, y, e, t: save_fields(d, y, cfg.fields, SaveContext(groups, *e), t),
        )
        out, result, n_steps = solve(dyn, y0, extra)
    else:
        out, result, n_steps, _ = run(dyn, y0, extra, False)
    drift = None
    if cfg.energy_tol is not None and "energy_error" in cfg.fields:
        drift = jnp.max(jnp.abs(out["energy_error"])) > cfg.energy_tol
    code = _result(result, _all_finite(out), drift)
    return out, code, n_steps


def _dynamics(setup: Setup, cfg: SolveConfig) -> ChainDynamics:
    """The dynamics of a run: the drives' work in the state only where the
    energy balance is saved."""
    return ChainDynamics.from_setup(setup, damped=cfg.damped,
                                    drive_work=any(f in cfg.fields for f in ("energy_error", "drive_work")),
                                    force_dtype=cfg.force_dtype)


def _initial_state(dyn: ChainDynamics, cfg: SolveConfig):
    """The state at t = 0: a damped run carries the dissipated work, a driven
    one the drives' work (per body and unit mass, see
    jaxgran.integrate.solvers), one that saves running maxima (`PEAK_FIELDS`)
    their values at t = 0; an undamped, undriven one keeps the pair (u, v),
    so nothing new enters its computation (and the discrete adjoint takes it)."""
    y0 = dyn.initial_state()
    peaks = {f: PEAK_FIELDS[f](dyn, y0.u, y0.v, 0.0) for f in cfg.fields if f in PEAK_FIELDS}
    if peaks:
        return y0._replace(peak=peaks)
    return (y0.u, y0.v) if y0.w is None and y0.e is None else y0


def _track_peaks(dyn: ChainDynamics, t, y):
    """The splittings' per-step monitor: each running maximum of `y.peak`
    updated with the state after the step."""
    if not isinstance(y, ChainState) or y.peak is None:
        return y
    return y._replace(peak={f: jnp.maximum(m, PEAK_FIELDS[f](dyn, y.u, y.v, t)) for f, m in y.peak.items()})


def _splitting(cfg: SolveConfig, traced_substeps=None):
    """The fixed-step solver of `cfg`, with the running maxima's monitor where fields ask for them."""
    monitor = _track_peaks if any(f in PEAK_FIELDS for f in cfg.fields) else None
    return FIXED_STEP[cfg.solver](substeps=cfg.substeps, unroll=cfg.unroll, traced_substeps=traced_substeps,
                                  monitor=monitor)


def uses_discrete_adjoint(cfg: SolveConfig, substeps=None) -> bool:
    """Whether reverse-mode derivatives of `solve_setup` under `cfg` take the
    splitting's discrete adjoint (`jaxgran.integrate.adjoint`): a splitting at a static
    sub-step count, an undamped run, `adjoint="reverse"` (and, with drives, no
    saved energy balance, whose drive work the state would carry). Otherwise
    diffrax's `RecursiveCheckpointAdjoint` differentiates the run."""
    return cfg.adjoint == "reverse" and cfg.solver in FIXED_STEP and not cfg.damped and substeps is None


def _kick_field(dyn: ChainDynamics, t, u):
    """The kicks' acceleration at time t of an undamped state."""
    return dyn.splitting_field(t, (u, u))[1]


@contextlib.contextmanager
def host_checked_times(ts, t_end: float):
    """Trace a diffrax solve whose save times `ts` (from `SolveConfig.save_times`)
    are checked here, on the host, instead of in the program.

    diffrax checks `saveat.ts` (increasing, within [t0, t1]) and `StepTo.ts`
    (strictly increasing, from t0 to t1) with equinox's
    `error_if`, which compiles a host callback into the program; JAX's
    persistent compilation cache keeps no program with a host callback, so
    every process would compile the solve afresh (issue 26). The same checks
    run here on the concrete times, and while the solve is traced equinox's
    runtime errors take their `nan` form (`EQX_ON_ERROR=nan`: the failing
    value becomes NaN, which the run's finiteness check reports), so the
    program has no callback. The solve's other errors are off anyway
    (`throw=False`: jaxgran reads diffrax's result code)."""
    ts = np.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.size < 2 or np.any(np.diff(ts) <= 0) or ts[0] != 0.0 or ts[-1] != t_end:
        raise ValueError(f"the save times must increase strictly from 0 to t_end = {t_end!r} s, got {ts!r}")
    import equinox._errors as eqx_errors  # the module-level default that error_if's on_error="default" reads

    old = eqx_errors.EQX_ON_ERROR
    eqx_errors.EQX_ON_ERROR = "nan" if old == "raise" else old  # breakpoint/off, set by a user, stand
    try:
        yield
    finally:
        eqx_errors.EQX_ON_ERROR = old


def _run_frames(cfg: SolveConfig, groups, substeps, dyn: ChainDynamics, y0, extra, keep_states: bool):
    """The diffrax run of `solve_setup`: (fields at the saves, diffrax result,
    number of diffrax steps, the state (u, v) at every save when
    `keep_states`, else None). `extra` = (H0, E_in) of the `SaveContext`."""
    ctx = SaveContext(groups, *extra)
    ts = jnp.asarray(cfg.save_times())

    def save_fn(t, y, args):
        if cfg.progress:
            # one host call per save interval, not per step, and only for a metered run
            jax.debug.callback(tick, t)
        fields = save_fields(args, y, cfg.fields, ctx, t)
        return (fields, (y[0], y[1])) if keep_states else fields

    if cfg.solver in FIXED_STEP:
        solver = _splitting(cfg, substeps)
        controller = diffrax.StepTo(ts=ts)
        dt0 = None
        field = _splitting_field
    else:
        solver = adaptive_solver(cfg.solver)
        controller = diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol)
        dt0 = cfg.dt0
        field = _vector_field
    with host_checked_times(cfg.save_times(), cfg.t_end):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            solver,
            t0=0.0,
            t1=cfg.t_end,
            dt0=dt0,
            y0=y0,
            args=dyn,
            saveat=diffrax.SaveAt(ts=ts, fn=save_fn),
            stepsize_controller=controller,
            max_steps=cfg.max_steps,
            adjoint=_adjoint(cfg),
            throw=False,
        )
    fields, states = sol.ys if keep_states else (sol.ys, None)
    return fields, sol.result, sol.stats["num_steps"], states


def _adjoint(cfg: SolveConfig):
    if cfg.adjoint == "forward":
        return diffrax.ForwardMode()
    # fixed steps (damped runs: undamped ones take jaxgran.integrate.adjoint): one
    # checkpoint per save interval (max_steps = saves + 1, a few MB), each
    # recomputed once; adaptive runs keep diffrax's logarithmic default
    ckpt = cfg.max_steps if cfg.solver in FIXED_STEP else None
    return diffrax.RecursiveCheckpointAdjoint(checkpoints=ckpt)


def _all_finite(tree):
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


def _result(diffrax_result, finite, drift):
    """The `Result` of a run: diffrax's outcome, then non-finite values, then
    energy drift (`drift`: whether max |energy_error| > energy_tol, or None)."""
    code = Result.where(
        diffrax_result == diffrax.RESULTS.successful,
        Result.success,
        Result.where(diffrax_result == diffrax.RESULTS.max_steps_reached, Result.max_steps, Result.solver_failed),
    )
    code = Result.where((code == Result.success) & ~finite, Result.nonfinite, code)
    if drift is not None:
        code = Result.where((code == Result.success) & drift, Result.energy_drift, code)
    return code


def solve_reduced(setup: Setup, cfg: SolveConfig, observables, substeps=None):
    """Core of the in-loop path: integrate one set-up and reduce `observables`
    ((label, Observable) pairs, each `reducible`) as the run goes. Traceable
    (jit, vmap, jvp with `cfg.adjoint="forward"`); a fixed-step `cfg`.

    The state is (chain state, carry) under `solvers.Folding`: after each
    `StepTo` step, which ends at a save time, the fields of `cfg.fields` are
    computed (`save_fields`, as `solve_setup` saves them) and each
    observable's `reduce_update` folds them into its carry; nothing else is
    kept. The result codes are those of `solve_setup`: non-finite fields at
    any save, or a non-finite final state or carry, flag the lane; with
    `energy_tol`, a running max |energy_error| (`MaxEnergyError`) flags the drift.
    `substeps`: a traced sub-step count per save interval, as for `solve_setup`.

    Returns ({label: value}, `Result` item, number of diffrax steps).
    """
    if cfg.solver not in FIXED_STEP:
        raise ValueError(f"solve_reduced needs a fixed-step solver ({', '.join(FIXED_STEP)}), got {cfg.solver!r}")
    dyn = _dynamics(setup, cfg)
    y0 = _initial_state(dyn, cfg)
    ctx = SaveContext(group_matrix(setup), dyn.hamiltonian(dyn.u0, dyn.v0, 0.0), dyn.input_energy())
    ts = cfg.save_times()
    reducers = tuple(o for _, o in observables)
    check_drift = cfg.energy_tol is not None and "energy_error" in cfg.fields
    if check_drift:
        reducers += (MaxEnergyError(),)

    def sample_at(y, d, t):
        sample = save_fields(d, y, cfg.fields, ctx, t)
        return sample, _all_finite(sample).astype(float)

    sample, finite = sample_at(y0, dyn, 0.0)
    carry0 = (finite, tuple(o.reduce_init(setup, ts[0], sample) for o in reducers))

    def fold(carry, t, y, d):
        sample, finite = sample_at(y, d, t)
        return carry[0] * finite, tuple(o.reduce_update(setup, c, t, sample) for o, c in zip(reducers, carry[1]))

    solver = _splitting(cfg, substeps)
    with host_checked_times(ts, cfg.t_end):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(_folding_field),
            Folding(solver, fold),
            t0=0.0,
            t1=cfg.t_end,
            dt0=None,
            y0=(y0, carry0),
            args=dyn,
            saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=diffrax.StepTo(ts=jnp.asarray(ts)),
            max_steps=cfg.max_steps,
            adjoint=_adjoint(cfg),
            throw=False,
        )
    y1, (finite, carries) = jax.tree_util.tree_map(lambda x: x[0], sol.ys)
    values = tuple(o.reduce_finish(setup, c) for o, c in zip(reducers, carries))
    finite = (finite > 0) & _all_finite((y1, carries))
    drift = values[-1] > cfg.energy_tol if check_drift else None
    code = _result(sol.result, finite, drift)
    return {label: v for (label, _), v in zip(observables, values)}, code, sol.stats["num_steps"]


def wrap(setup: Setup, cfg: SolveConfig, fields, result, n_steps) -> Solution:
    """The `Solution` of what `solve_setup` returned for `setup` (one lane or a
    stacked batch) under `cfg`. E_in = m_s v^2 / 2 of the striker."""
    m, v = setup.striker.mass, setup.striker.velocity
    # numpy for concrete values: eager jax ops on scalars cost ~20 us each
    xp = np if is_concrete(m) and is_concrete(v) else jnp
    return Solution(
        ts=xp.asarray(cfg.save_times()),
        fields=fields,
        result=result,
        n_steps=n_steps,
        input_energy=0.5 * xp.asarray(m) * xp.asarray(v) ** 2,
        setup=setup,
        dt=cfg.dt,
        groups=energy_groups(setup)[0],
    )


def observe(setup: Setup, cfg: SolveConfig, observables: tuple, substeps=None):
    """Core of a sweep's lane: solve one set-up and reduce it to observables
    ((label, Observable) pairs) -> ({label: value}, integer result code), a
    non-finite value marking the lane `Result.nonfinite`. The reductions run
    in the time loop (`solve_reduced`) when `cfg.in_loop`, else on the saved
    frames; `substeps` as for `solve_setup`."""
    if cfg.in_loop:
        values, result, _ = solve_reduced(setup, cfg, observables, substeps)
    else:
        sol = wrap(setup, cfg, *solve_setup(setup, cfg, substeps))
        values, result = {label: o(sol) for label, o in observables}, sol.result
    code = result_code(result)
    values = {label: jnp.asarray(v, dtype=float) for label, v in values.items()}
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in values.values()]))
    return values, flag_nonfinite(code, finite)


def over_lanes(run, devices: tuple):
    """`run` (arguments and results with a leading lane axis) compiled for
    `devices`: sharded over them along the lanes when there are several (the
    lane count a multiple of theirs), else with its arguments put on the one
    device (without that the program runs on JAX's default device). On CPU
    devices each device runs its lanes in cache-sized blocks with 512-bit
    vectors (`jaxgran.integrate.kernel`)."""
    run, jit = lane_program(run, tuple(devices))
    if len(devices) > 1:
        from jax.sharding import Mesh
        from jax.sharding import PartitionSpec as P

        mesh = Mesh(np.asarray(devices), ("lanes",))
        return jit(jax.shard_map(run, mesh=mesh, in_specs=P("lanes"), out_specs=P("lanes"), check_vma=False))
    compiled = jit(run)
    return lambda *args: compiled(*jax.device_put(args, devices[0]))


@functools.lru_cache(maxsize=8)
def _observe_lanes(cfg, observables: tuple, devices: tuple, shared: bool = False):
    """The pilot's program: lanes with their own traced sub-step counts,
    vmapped, over `devices` (`over_lanes`). `shared`: every lane is at the
    count of the first, which the loop then takes unbatched (vmapped, a
    per-lane count selects every lane's state at every sub-step, to run the
    largest count: 1.4x the time of a 64-lane run at 1-2 sub-steps per save
    on fig2, `benchmarks/accuracy_bench.py --pilot-cost`)."""
    def run(stacked, substeps):
        if shared:
            return jax.vmap(lambda s: observe(s, cfg, observables, substeps[0]))(stacked)
        return jax.vmap(lambda s, n: observe(s, cfg, observables, n))(stacked, substeps)

    return over_lanes(run, devices)


def value_pilot(stacked: Setup, observables: tuple, cfg: SolveConfig, accuracy, devices=None):
    """The `jaxgran.integrate.accuracy` pilot for the values of `observables` over the
    lanes of `stacked` (every leaf with a leading lane axis) -> PilotReport.
    `cfg`: the configuration the pilot's program runs at (its own step is
    irrelevant: each lane takes its traced sub-step count). `devices`: local
    devices to shard the pilot's lanes over (default: this process's first
    local device; in a multi-process run `jax.devices()[0]` may belong to
    another process)."""
    splitting = pilot_solver(cfg.solver)
    name = splitting.name
    save_every = cfg.save_every
    idx = pilot_lanes(stacked, accuracy.lanes, extra=np.argmax(np.asarray(lane_frequencies(stacked))))
    # numpy on the host: a dispatched JAX gather per leaf costs ~1 ms, ~50 ms for fig2's leaves
    sub = jax.tree_util.tree_map(lambda x: np.asarray(x)[idx], stacked)
    devices = tuple(devices) if devices else (jax.local_devices()[0],)
    # reduced in the loop where every observable can be (the same values, bit for bit): the frames path
    # stores every field at every save, which cost 1.9 main-run lane-steps per lane-save against 1.4 per
    # lane-step on fig2, heavy at the coarse rungs' 1-2 sub-steps per save (benchmarks/accuracy_bench.py
    # --pilot-cost)
    key = (dataclasses.replace(cfg, in_loop=all(o.reducible for _, o in observables)), tuple(observables), devices)

    def program(lanes, substeps):
        substeps = np.asarray(substeps)
        m = len(substeps)
        pad = -m % len(devices)  # repeats of the last lane, dropped from the outputs
        if pad:
            take = np.concatenate([np.arange(m), np.full(pad, m - 1)])
            lanes = jax.tree_util.tree_map(lambda x: np.asarray(x)[take], lanes)
            substeps = substeps[take]
        # run_pilot asks one step per call: one count for every lane
        fn = _observe_lanes(*key, shared=bool(np.all(substeps == substeps[0])))
        values, code = fn(lanes, substeps)
        values = {k: np.asarray(v)[:m] for k, v in values.items()}
        return values, is_successful(np.asarray(code)[:m])

    return choose_step(program, sub, idx,
                       save_every=save_every, largest=accuracy.coarsest * choose_dt_batch(sub, solver=name),
                       accuracy=accuracy, order=splitting.splitting_order, pool=stacked)


def check_result(sol: Solution) -> Solution:
    """Raise `SolverError` if a concrete solution failed; under a trace, attach
    a runtime error instead."""
    code = sol.result_code
    if is_concrete(code):
        if not np.all(is_successful(np.asarray(code))):
            raise SolverError(f"simulation failed: {result_message(code)} (result={np.asarray(code)})")
        return sol
    ys = eqx.error_if(sol.fields, ~is_successful(code), "jaxgran simulation failed (see Result codes)")
    return eqx.tree_at(lambda s: s.fields, sol, ys)


__all__ = ["SolveConfig", "SolverError", "check_result", "has_damping", "make_config", "observe", "over_lanes",
           "solve_reduced", "solve_setup", "value_pilot", "wrap"]
