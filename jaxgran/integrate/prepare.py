"""The front door of every workflow: set-up + what is read + what is
differentiated + run options -> the fields, the damping, the step, the
accuracy pilot and the compiled run's configuration.

`simulate`, `sweep`, `sensitivity`, the threshold search, `optimise` and `fit`
each call `prepare` once, then run one compiled lane program on its
`Prepared.cfg`. What `prepare` does, in this order:

1. the fields: those asked, or those the quantities read (each observable or
   objective states its `fields`) and `energy_error`, whose drift flags a run;
2. damping: kept in the compiled force where any lane's dissipation is
   non-zero, or a dissipation coefficient is differentiated (its derivative
   at zero needs the force);
3. the step: `options.dt`; or, with `options.accuracy`, the workflow's pilot
   (`pilot(cfg) -> PilotReport`, given the configuration it runs at: one
   program for every step of its ladder); or the default, the solver's step
   at the stiffest contact over every lane (`jaxgran.integrate.stepping`),
   times the solver's `derivative_step_fraction` when derivatives are taken.
   The pilot weighs its cost against that default step and the main run's
   work (`jaxgran.integrate.accuracy`, step 6: its lanes, or the solves a
   workflow declares with `expected_work`), and takes the default step where
   it cannot repay;
4. the configuration (`make_config`): the limits are checked there, before
   anything is traced; with drives, each drive's `check_run` (its frequency
   against the chain's modes, a signal's span, a ramp against the step) runs
   before the pilot and again once the step is chosen.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from ..model._fields import param_specs
from ..model.chain import Setup
from ..model.params import lane
from .accuracy import LANE_SAVE_COST, Payback, PilotReport, main_work, run_overhead, step_overhead, with_payback
from .options import RunOptions
from .solution import FIELDS
from .solve import SolveConfig, has_damping, make_config
from .solvers import FIXED_STEP
from .stepping import check_dissipation_step, check_drive_run, choose_dt, choose_dt_batch, derivative_step_fraction

__all__ = ["Prepared", "default_step", "fields_read", "prepare"]


@dataclasses.dataclass(frozen=True)
class Prepared:
    """What `prepare` decided (module doc).

    Attributes:
        options: the run options, with `t_end`, `save_every` and `dt` as run.
        fields: the saved fields (registry order).
        damped: whether the dissipative force is compiled in.
        dt: the fixed step, s (an adaptive solver's first step).
        pilot: the accuracy pilot's report, or None.
        cfg: the `SolveConfig` of every run.
    """

    options: RunOptions
    fields: tuple[str, ...]
    damped: bool
    dt: float
    pilot: PilotReport | None
    cfg: SolveConfig


def fields_read(quantities) -> tuple[str, ...]:
    """The fields the quantities read (each has `.fields`) and `energy_error`,
    in registry order."""
    wanted = {f for q in quantities for f in q.fields} | {"energy_error"}
    return tuple(f for f in FIELDS if f in wanted)


def _is_stacked(setup: Setup) -> bool:
    return np.ndim(setup.striker.velocity) > 0


def prepare(
    setup: Setup,
    quantities=(),
    params: Sequence = (),
    options: RunOptions | None = None,
    *,
    fields=None,
    lanes: Sequence[Setup] | None = None,
    derivatives: bool = False,
    mode: str = "reverse",
    pilot: Callable[[SolveConfig], PilotReport] | None = None,
    in_loop: bool = False,
) -> Prepared:
    """The front door (module doc).

    Args:
        setup: the set-up (checked by the caller), or a stacked one (every
            leaf with a leading lane axis).
        quantities: what the run is read for (observables, objectives): their
            fields are saved, with `energy_error`.
        params: the resolved parameters differentiated (`jaxgran.model.params.Param`).
        options: the run options; `t_end` and `save_every` resolved by the caller.
        fields: the fields to save instead of those the quantities read.
        lanes: stacked set-ups whose stiffest contact sets the default step
            (default: `setup` alone).
        derivatives: whether derivatives are taken (the default step is then
            the solver's `derivative_step_fraction` of the value step).
        mode: "forward" or "reverse" (static).
        pilot: runs the accuracy pilot at a configuration; needed with
            `options.accuracy`.
        in_loop: reduce the quantities in the time loop (`SolveConfig.in_loop`).
    """
    opts = RunOptions() if options is None else options
    opts.check_precision()
    if fields is None:
        fields = fields_read(quantities)
    first = lane(setup, 0) if _is_stacked(setup) else setup
    lanes = [setup] if lanes is None else list(lanes)
    dissipation_params = set(param_specs(first.dissipation))
    damped = (any(has_damping(s) for s in lanes) or has_damping(setup)
              or any(p.base in dissipation_params for p in params))
    adjoint = "forward" if mode == "forward" else "reverse"
    report = None
    dt = opts.dt
    driven = [s for s in lanes if s.drives]
    for s in driven:  # what the drives cannot do (their frequency, a signal's span), before the pilot's work
        check_drive_run(s, opts.t_end, dt, stacked=_is_stacked(s))
    if opts.accuracy is not None:
        if pilot is None:
            raise ValueError("accuracy= needs a pilot of what is read; this entry point has none")
        # one program for every step of the ladder: the pilot gives each lane its own sub-step count
        pcfg = make_config(first, options=opts.replace(dt=opts.save_every, accuracy=None), fields=fields,
                           adjoint="forward" if derivatives else adjoint, damped=damped)
        with with_payback(_payback(lanes, pcfg, opts.solver, derivatives, setup)):
            report = pilot(pcfg)
        dt = report.dt
    if dt is None:
        dt = default_step(lanes, opts.solver, derivatives)
    elif damped and opts.solver in FIXED_STEP:
        for s in lanes:  # make_config checks the first lane; a sweep's other lanes are checked here
            check_dissipation_step(s, dt, stacked=_is_stacked(s))
    cfg = make_config(first, options=opts.replace(accuracy=None), fields=fields, adjoint=adjoint, damped=damped,
                      in_loop=in_loop, default_dt=dt)
    if opts.dt is None:
        for s in driven:  # the step is known now: a ramp shorter than it
            check_drive_run(s, opts.t_end, cfg.dt, stacked=_is_stacked(s))
    return Prepared(opts.replace(dt=cfg.dt, accuracy=None), cfg.fields, damped, cfg.dt, report, cfg)


def _lane_count(setup: Setup) -> int:
    return int(np.shape(setup.striker.velocity)[0]) if _is_stacked(setup) else 1


def _payback(lanes, pcfg: SolveConfig, solver, derivatives: bool, setup: Setup) -> Payback | None:
    """What the pilot weighs its cost against: the default step and the main
    run's work (None where no default step is known or the solver is adaptive:
    the pilot then runs in full)."""
    if solver not in FIXED_STEP:
        return None
    try:
        h = default_step(lanes, solver, derivatives)
    except ValueError:
        return None
    work = main_work()
    if work is None:
        work = max(_lane_count(setup), sum(_lane_count(s) for s in lanes if s is not setup) or 1)
    first = lane(setup, 0) if _is_stacked(setup) else setup
    bodies = 1 + sum(int(seg.count) for seg in first.segments)  # the striker and the beads
    return Payback(default_dt=float(h), work=float(work), save_every=float(pcfg.save_every),
                   overhead=step_overhead(bodies), save_cost=LANE_SAVE_COST, run_overhead=run_overhead(bodies))


def default_step(lanes: Sequence[Setup], solver, derivatives: bool = False) -> float:
    """The solver's default step at the stiffest contact of every lane, s
    (`choose_dt`, `choose_dt_batch`), times its `derivative_step_fraction`
    when derivatives are taken. A lane with nothing loaded or impacted sets
    no step (a bound at v = 0, say); if none sets one, the error says so."""
    steps, why = [], None
    for s in lanes:
        try:
            steps.append(choose_dt_batch(s, solver=solver) if _is_stacked(s) else choose_dt(s, solver=solver))
        except ValueError as e:
            why = e
    if not steps:
        raise why
    h = min(steps)
    return derivative_step_fraction(solver) * h if derivatives else h
