"""`simulate`: one run of a set-up, its entry point.

Three layers (as in dynamiqs): `simulate` checks and converts its inputs, the
front door (`jaxgran.integrate.prepare`) decides the fields, the step and the
configuration, and the traceable core (`jaxgran.integrate.solve.solve_setup`)
runs jitted.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Unpack

import jax
import numpy as np

from ..model.chain import Setup
from ..model.params import validate
from ..observe import observables as obs_mod
from . import exported
from .estimate import LARGE_SECONDS, estimate
from .kernel import LANE_COMPILER_OPTIONS, wide_vectors
from .options import OptionError, RunKeywords, RunOptions
from .prepare import fields_read, prepare
from .progress import AutoProgressMeter, as_meter, metering, ticking
from .solution import Result, Solution, check_fields
from .solve import check_result, solve_setup, value_pilot, wrap

__all__ = ["DEFAULT_ACCURACY_OF", "simulate"]


# jax.jit rather than eqx.filter_jit: every leaf of a Setup is an array and the
# config is hashable, and jax.jit's C++ dispatch saves ~0.1 ms per call.
_solve_default = jax.jit(solve_setup, static_argnums=1)
# long chains: 512-bit vectors (`jaxgran.integrate.kernel.wide_vectors`)
_solve_wide = jax.jit(solve_setup, static_argnums=1, compiler_options=dict(LANE_COMPILER_OPTIONS))


def _solve_jit(setup, cfg):
    """The compiled solve of `setup` under `cfg` (`_solve_wide` for long chains);
    where the command line turned it on, from the exported program kept on
    disk (`jaxgran.integrate.exported`: no tracing), except for a metered run
    (its host callback cannot be exported)."""
    wide = wide_vectors(setup)
    traced = functools.partial(_solve_wide if wide else _solve_default, setup, cfg)
    if cfg.progress or exported.directory() is None:
        return traced()
    options = dict(LANE_COMPILER_OPTIONS) if wide else None
    fields, code, n_steps = exported.call(_solve_plain, setup, cfg, traced=_plain(traced), name="solve_setup",
                                            compiler_options=options)
    return fields, jax.tree_util.tree_unflatten(_RESULT_TREE, [code]), n_steps


#: A `Result` item's tree: a code array, its enumeration static.
_RESULT_TREE = jax.tree_util.tree_structure(Result.success)


def _plain(solve):
    """`solve()` with its `Result` item as its bare code array (what `jax.export` serialises)."""
    def plain():
        fields, code, n_steps = solve()
        (value,) = jax.tree_util.tree_leaves(code)  # the inverse of the unflatten with `_RESULT_TREE`
        return fields, value, n_steps

    return plain


def _solve_plain(setup, cfg):
    """`solve_setup` with its `Result` item as its bare code array (`_plain`)."""
    return _plain(functools.partial(solve_setup, setup, cfg))()


def simulate(
    setup: Setup,
    t_end=None,
    *,
    fields=None,
    mode: str = "reverse",
    throw: bool = True,
    accuracy_of=None,
    progress_meter=None,
    options: RunOptions | None = None,
    **run: Unpack[RunKeywords],
) -> Solution:
    """Integrate `setup` from t = 0 to `t_end` seconds.

    Args:
        setup: the column (`Setup`).
        t_end: end time, s (or `options.t_end`).
        fields: names from `FIELDS` to save (default: every field that applies).
        mode: "reverse" (for `jax.grad`) or "forward" (for `jax.jvp`/`jacfwd`).
        throw: raise `SolverError` on failure; with False, inspect `Solution.result`.
        options: a `jaxgran.RunOptions`, or None.
        **run: the run options (`jaxgran.RunOptions`: t_end, save_every
            (default t_end / 1000), dt (default `choose_dt(setup, solver=solver)`,
            rounded down so that it divides `save_every`; for adaptive solvers
            the initial step), solver ("pefrl", the default, or "verlet"; or
            "tsit5", "dopri5", "dopri8" with a PID controller on rtol, atol),
            energy_tol (flag the run when |energy_error| exceeds it; None:
            never), accuracy, rtol, atol, max_steps (adaptive solvers: their
            step limit, default 100 000; fixed-step ones: a run of more steps
            than it, default `jaxgran.integrate.estimate.MAX_FIXED_STEPS`, 1e9,
            is refused before any work), memory_limit (the most bytes the saved
            fields may take, default 4 GB)), as one object or as keywords.
            `accuracy`: an absolute tolerance (or a `jaxgran.Accuracy`) on each
            observable of `accuracy_of`: the step is then the largest that a
            short pilot estimates to meet it (`jaxgran.integrate.accuracy`), and
            `Solution.pilot` says what it measured. Not with `dt`.
        accuracy_of: the observables (names or `Observable`s) the tolerance
            applies to; default: the final energy fractions on the near
            (reflected) and transmitted sides.
        progress_meter: a `jaxgran.integrate.progress` meter in simulated time
            (s), moved once per save interval by a host callback compiled into
            the run (it costs a little at every save). Default
            (`AutoProgressMeter`): a bar on a terminal's stderr or in a
            notebook, and only for a run estimated to take over
            `jaxgran.integrate.estimate.LARGE_SECONDS`;
            an explicit `TqdmProgressMeter()` meters any run, `NoProgressMeter()` none.

    Returns:
        A `Solution`.

    Example:
        ```python
        setup = jg.presets.fig2()                  # striker, magnet + 20 steel + 21 PTFE beads, 2.38 N
        sol = jg.simulate(setup, 3e-4)             # 300 us, saved every 0.3 us
        print(f"{float(sol.energy_fraction('transmitted')[-1]):.3f} of E_in in the PTFE at 300 us")
        print(f"max |energy_error| = {float(np.max(np.abs(sol.energy_error))):.1e}")
        ```
    """
    validate(setup)
    opts = RunOptions.of(options, **run, **({} if t_end is None else {"t_end": t_end}))
    if opts.t_end is None:
        raise OptionError("t_end", "simulate needs t_end (the end time, s)")
    opts = opts.with_defaults(save_every=opts.t_end / 1000)
    if mode not in ("reverse", "forward"):
        raise ValueError(f"mode must be 'reverse' or 'forward', got {mode!r}")
    if opts.accuracy is None and accuracy_of is not None:
        raise ValueError("accuracy_of= names what accuracy= applies to; give accuracy= too")
    pilot = None
    if opts.accuracy is not None:
        if accuracy_of is None and not np.all(np.asarray(setup.striker.velocity) != 0):
            raise ValueError("accuracy= holds by default on the reflected and transmitted shares of the impact "
                             "energy, and the striker is at rest (a drive moves it): E_in = 0; give accuracy_of= "
                             "the observables it should hold on (for example 'peak_gauge_steel8')")
        pairs = obs_mod.resolve_many(DEFAULT_ACCURACY_OF if accuracy_of is None else accuracy_of)
        obs_mod.check_covered(pairs, setup, opts.t_end)
        one = jax.tree_util.tree_map(lambda x: np.asarray(x)[None], setup)
        read = fields_read(o for _, o in pairs)
        pilot = lambda pcfg: value_pilot(one, pairs, dataclasses.replace(pcfg, fields=read), opts.accuracy)  # noqa: E731
    prep = prepare(setup, options=opts, fields=check_fields(fields, setup), mode=mode, pilot=pilot)
    cfg = prep.cfg
    auto = progress_meter is None or isinstance(progress_meter, AutoProgressMeter)
    meter = as_meter(progress_meter)
    if meter.shows and (not auto or estimate(setup, cfg).seconds > LARGE_SECONDS):
        cfg = dataclasses.replace(cfg, progress=True)
        with metering(meter, cfg.t_end, "simulate", "s") as progress, ticking(progress):
            sol = wrap(setup, cfg, *jax.block_until_ready(_solve_jit(setup, cfg)))
            progress.step(cfg.t_end)
    else:
        sol = wrap(setup, cfg, *_solve_jit(setup, cfg))
    if prep.pilot is not None:
        sol = dataclasses.replace(sol, pilot=prep.pilot)
    return check_result(sol) if throw else sol


#: What `simulate(accuracy=)` applies to unless told: the final shares of E_in
#: on the near (reflected) and transmitted sides.
DEFAULT_ACCURACY_OF = (obs_mod.EnergyFraction("near"), obs_mod.EnergyFraction("transmitted"))
