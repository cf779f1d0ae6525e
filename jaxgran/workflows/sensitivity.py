"""Derivatives of observables with respect to named set-up parameters.

`sensitivity` differentiates through the whole discrete solve ("discretise then
optimise"): forward mode (`jax.jacfwd`, diffrax `ForwardMode`) by default, one
tangent per parameter, primal and tangents in one solve; reverse mode
(`jax.grad`: the splitting's discrete adjoint, `jaxgran.integrate.adjoint`, for undamped
runs, else diffrax's `RecursiveCheckpointAdjoint`) for many parameters.
Derivatives need a finer step than values (docs/physics.md, "Steps for
derivatives"): by default the step is the solver's `derivative_step_fraction`
of `choose_dt`.
"""

from __future__ import annotations

from typing import Unpack

import dataclasses
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._json import Record
from ..observe import observables as obs_mod
from ..integrate.accuracy import choose_step, pilot_lanes, pilot_solver
from ..integrate.stepping import choose_dt_batch, lane_frequencies
from ..model.chain import Setup
from ..model.params import as_beads, as_names, check_distinct, get as get_param, set_params, stack, validate
from ..integrate.solution import flag_nonfinite, is_successful, result_code
from ..integrate.options import OptionError, RunKeywords, RunOptions
from ..integrate.prepare import prepare
from ..integrate.solve import solve_setup, wrap
from ..integrate.solvers import FIXED_STEP

#: Default step for derivatives, as a fraction of `choose_dt(setup, solver=)`;
#: each solver class states its own and how it was chosen (`jaxgran.integrate.solvers`).
DERIVATIVE_STEP_FRACTIONS = {name: cls.derivative_step_fraction for name, cls in FIXED_STEP.items()}


@dataclasses.dataclass
class Sensitivity(Record):
    """Value of an observable and its derivatives.

    Attributes:
        value: the observable (scalar, or one per lane of `at`).
        gradient: {parameter: d value / d parameter} (same shape as value),
            in the observable's unit per the parameter's SI unit.
        result: integer `Result` code(s) of the solve(s) (0 = success).
        dt: the fixed step used, s.
        mode: "forward" or "reverse".
        pilot: the `jaxgran.integrate.accuracy.PilotReport` that chose `dt` when
            `accuracy=` was given, else None.
        timings: seconds spent ("total_s").

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        # value and slope at 4 preloads (N) in one vmapped program
        s = jg.sensitivity(setup, reflected, "magnetic_force", t_end=3e-4, at={"magnetic_force": [1.0, 2.0, 3.0, 4.0]})
        for F, v, g in zip([1.0, 2.0, 3.0, 4.0], s.value, s.gradient["magnetic_force"]):
            print(f"F = {F:.1f} N: reflected share {v:.4f}, slope {g:+.4f} per N")
        assert np.all(s.result == 0)
        ```
    """

    value: np.ndarray
    gradient: dict
    result: np.ndarray
    dt: float
    mode: str
    pilot: object = None
    timings: dict = dataclasses.field(default_factory=dict)


def observable_of(setup: Setup, theta: dict, observable, cfg, substeps=None):
    """Core: the observable of `setup` with the parameters in `theta` ({name:
    value}) set, and the integer result code. Traceable and differentiable in
    `theta`. `substeps`: a traced sub-step count (`solve_setup`; forward mode)."""
    s = set_params(setup, theta)
    sol = wrap(s, cfg, *solve_setup(s, cfg, substeps))
    return observable(sol), result_code(sol.result)


def _value_and_derivatives(setup, theta, observable, cfg, mode, substeps=None):
    def f(th):
        return observable_of(setup, th, observable, cfg, substeps)

    if mode == "forward":
        # the value rides along as aux: one solve carries primal and tangents
        # (a separate primal solve would cost a whole extra simulation)
        def with_value(th):
            value, code = f(th)
            return value, (value, code)

        leaves = jax.tree_util.tree_leaves(theta)
        if len(leaves) == 1 and jnp.shape(leaves[0]) == ():
            # one scalar parameter: a plain jvp, without jacfwd's size-1 vmap
            ones = jax.tree_util.tree_map(jnp.ones_like, theta)
            value, dvalue, code = jax.jvp(f, (theta,), (ones,), has_aux=True)
            return value, jax.tree_util.tree_map(lambda _: dvalue, theta), code
        jac, (value, code) = jax.jacfwd(with_value, has_aux=True)(theta)
        return value, jac, code
    (value, code), grad = jax.value_and_grad(f, has_aux=True)(theta)
    return value, grad, code


_vd_jit = eqx.filter_jit(_value_and_derivatives)


@eqx.filter_jit
def _vd_lanes(stacked, theta, observable, cfg, mode):
    return jax.vmap(lambda s, th: _value_and_derivatives(s, th, observable, cfg, mode))(stacked, theta)


@eqx.filter_jit
def _vd_lanes_traced(stacked, theta, substeps, observable, cfg):
    return jax.vmap(lambda s, th, n: _value_and_derivatives(s, th, observable, cfg, "forward", n))(
        stacked, theta, substeps)


def _start(s, n, p, nb):
    """The value of parameter `n` (resolved `p`) in `s` (`nb` batch axes), as
    differentiated: a whole per-bead array held as one value is spread bead by bead."""
    x = jnp.asarray(get_param(s, n, batch_ndim=nb), dtype=float)
    if p.index is None and p.entry.spec.per_bead:
        x = as_beads(x, p.entry.size, nb)
    return x


def derivative_pilot(lanes: Setup, observable, names, resolved, cfg, accuracy):
    """The `jaxgran.integrate.accuracy` pilot for `observable` and its derivatives with
    respect to `names` over the lanes of `lanes` (stacked) -> PilotReport, its
    program at `cfg` (forward mode; each lane takes its own traced sub-step count).
    Quantities: the value and each derivative times |theta| (1 where theta = 0)."""
    splitting = pilot_solver(cfg.solver)
    save_every = cfg.save_every
    idx = pilot_lanes(lanes, accuracy.lanes, extra=np.argmax(np.asarray(lane_frequencies(lanes))))
    sub = jax.tree_util.tree_map(lambda x: jnp.asarray(x)[idx], lanes)
    theta0 = {n: _start(sub, n, p, 1) for n, p in zip(names, resolved)}
    scale = {n: np.where(np.asarray(x) != 0, np.abs(np.asarray(x)), 1.0) for n, x in theta0.items()}

    def program(rows, substeps):
        stacked, theta, scales = rows  # the pilot lanes, repeated once per step asked
        value, jac, code = _vd_lanes_traced(stacked, theta, jnp.asarray(substeps), observable, cfg)
        out = {"value": np.asarray(value)}
        for n in names:
            g = (np.asarray(jac[n]) * scales[n]).reshape(substeps.size, -1)
            for i in range(g.shape[1]):
                out[f"d/d{n}" + (f"[{i}]" if g.shape[1] > 1 else "")] = g[:, i]
        ok = is_successful(np.asarray(code)) & np.all([np.isfinite(v) for v in out.values()], axis=0)
        return out, ok

    largest = accuracy.coarsest * splitting.derivative_step_fraction * choose_dt_batch(sub, solver=splitting.name)
    return choose_step(program, (sub, theta0, scale), idx, save_every=save_every, largest=largest,
                       accuracy=accuracy, order=splitting.splitting_order, derivative=True)


def sensitivity(
    setup: Setup,
    observable,
    params,
    t_end: float | None = None,
    *,
    mode: str = "forward",
    at: dict | None = None,
    options: RunOptions | None = None,
    **run: Unpack[RunKeywords],
) -> Sensitivity:
    """Value and derivatives of `observable` with respect to `params`.

    Args:
        setup: the set-up.
        observable: an `Observable` or a registry name.
        params: a parameter name or a sequence of them (`jaxgran.model.params`).
            Array-valued parameters (`forces`, per-bead `SEGMENT.mass`) give
            one derivative per element; reverse mode suits them best.
        t_end: end time, s (or `options.t_end`).
        mode: "forward" (default, few parameters) or "reverse" (many).
        at: optional {parameter: 1-D values}: evaluate at each lane (zipped)
            in one vmapped program; derivatives are taken with respect to
            `params` at each lane's values.
        options: a `jaxgran.RunOptions`, or None.
        **run: the run options (`jaxgran.RunOptions`), as one object or
            as keywords: dt (default: the solver's `derivative_step_fraction`
            of `choose_dt`), solver ("pefrl", the default, or "verlet"),
            save_every (default 1 us), energy_tol, accuracy (an absolute
            tolerance, or `jaxgran.Accuracy`, on the value and on each
            derivative times |parameter| (1 where the parameter is 0): the
            step is the largest that a pilot on a few lanes of `at` (the
            extremes of each, evenly spaced ones) estimates to meet it for
            every one of them (`jaxgran.integrate.accuracy`); its report is
            `Sensitivity.pilot`; not with `dt`).

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        s = jg.sensitivity(setup, reflected, ["magnetic_force", "velocity"], t_end=3e-4)
        print(f"reflected share {float(s.value):.4f}; d/dF = {float(s.gradient['magnetic_force']):.4f} per N, "
              f"d/dv = {float(s.gradient['velocity']):.4f} per m/s (step {s.dt:.3g} s, {s.mode} mode)")
        assert int(s.result) == 0
        ```
    """
    started = time.perf_counter()
    validate(setup)
    opts = RunOptions.of(options, **run, **({} if t_end is None else {"t_end": t_end}))
    if opts.t_end is None:
        raise OptionError("t_end", "sensitivity needs t_end (the end time, s)")
    opts = opts.with_defaults(save_every=1e-6)
    names = as_names(params)
    resolved = check_distinct(setup, names)
    if at is not None and not isinstance(at, dict):
        raise ValueError(f"at must be a dict {{parameter: lane values}}, got {type(at).__name__}")
    if mode not in ("forward", "reverse"):
        raise ValueError(f"mode must be 'forward' or 'reverse', got {mode!r}")
    pairs = obs_mod.resolve_many(observable)
    if len(pairs) != 1:
        raise ValueError(f"sensitivity takes one observable, got {len(pairs)}")
    (_, observable), = pairs
    values = {} if at is None else {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in at.items()}
    for k, v in values.items():
        if v.shape[0] == 0:
            raise ValueError(f"at[{k!r}] is empty: give one value per lane")
    # a single set-up's lane in numpy: its config and checks read it, and a dispatched JAX op
    # per leaf (twice, with `lane` below) cost ~6 ms of a ~20 ms fig2 sensitivity
    lanes = stack(setup, values) if values else jax.tree_util.tree_map(lambda x: np.asarray(x)[None], setup)
    obs_mod.check_covered(pairs, lanes, opts.t_end, opts.save_every)
    prep = prepare(lanes, [observable], resolved, opts, derivatives=True, mode=mode,
                   pilot=lambda pcfg: derivative_pilot(lanes, observable, names, resolved, pcfg, opts.accuracy))
    cfg, pilot = prep.cfg, prep.pilot
    if not values:
        theta = {n: _start(setup, n, p, 0) for n, p in zip(names, resolved)}
        value, jac, code = _vd_jit(setup, theta, observable, cfg, mode)
        grad = {n: np.asarray(jac[n]) for n in names}
        return Sensitivity(np.asarray(value), grad, np.asarray(code), cfg.dt, mode, pilot,
                           {"total_s": time.perf_counter() - started})
    theta = {n: _start(lanes, n, p, 1) for n, p in zip(names, resolved)}
    value, jac, code = _vd_lanes(lanes, theta, observable, cfg, mode)
    grad = {n: np.asarray(jac[n]) for n in names}
    code = np.asarray(code)
    bad = ~np.isfinite(np.asarray(value)) | np.any([~np.isfinite(g) for g in grad.values()], axis=0)
    code = flag_nonfinite(code, ~bad)
    return Sensitivity(np.asarray(value), grad, code, cfg.dt, mode, pilot, {"total_s": time.perf_counter() - started})
