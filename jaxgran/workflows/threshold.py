"""Which preload flips the switch: threshold search and switching curves.

`find_threshold` finds the smallest parameter value in a bracket at which an
observable crosses a level; `switching_curve` does the same for many impact
velocities at once. Both are `jaxgran.workflows.refine.refine_crossings`: a coarse
vmapped pass brackets the first crossing of each lane, then a safeguarded
Newton iteration (Newton step when it stays strictly inside the bracket,
bisection otherwise) refines it with forward-mode derivatives, one vmapped
solve across the lanes still active per iteration. `find_threshold` is the
one-lane case.
"""

from __future__ import annotations

from typing import Unpack

import dataclasses
import time

import numpy as np

from .._json import Record
from ..integrate.options import OptionError, RunKeywords, RunOptions
from ..observe.observables import EnergyFraction, Observable, natural_time
from ..model.params import resolve, set_params
from .refine import refine_crossings, resolve_observable
from ..integrate.solution import SUCCESS


@dataclasses.dataclass
class Threshold(Record):
    """Outcome of a threshold search.

    Attributes:
        found: a crossing was bracketed and the refinement converged.
        value: the parameter at the crossing (NaN unless `found`).
        observable: the observable there; derivative: d observable / d parameter there.
        level: the level crossed; bracket: the final bracket (always valid:
            it contains `value`, and the observable at its two ends,
            `bracket_values`, lies on opposite sides of `level` or at it).
        iterations: refinement solves; n_solves: simulations run (a
            forward-mode solve with its tangent counts as one).
        tolerance: the bracket/step tolerance on the parameter; history: the
            iterates (x, R, dR/dx, step kind); message: what happened.
        param: the parameter searched.
        bracket_values: the observable at the two bracket ends.
        result: `Result` code of the failed solve (SUCCESS unless one failed).
        dt: the refinement's step, s (NaN if none ran).
        pilot: with `accuracy`, the pilot's report (`jaxgran.integrate.accuracy.PilotReport`).
        timings: seconds spent ("total_s").

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        th = jg.find_threshold(setup, reflected, level=0.5, bracket=(0.0, 5.0), t_end=3.1e-4, n_coarse=4)
        print(th.message)
        print(f"{th.param} = {th.value:.4f} N in the bracket {np.round(th.bracket, 4)} N "
              f"(share there {np.round(th.bracket_values, 4)}), tolerance {th.tolerance:g} N")
        assert abs(th.observable - th.level) < 1e-3
        ```
    """

    found: bool
    value: float
    observable: float
    derivative: float
    level: float
    bracket: tuple
    iterations: int
    n_solves: int
    tolerance: float
    history: list
    message: str
    param: str = "magnetic_force"
    bracket_values: tuple = (float("nan"), float("nan"))
    result: int = SUCCESS
    dt: float = float("nan")
    pilot: object = None
    timings: dict = dataclasses.field(default_factory=dict)


#: Default end time of each run of a threshold search, s: past the default
#: observable's 400-600 us window.
T_END = 6.5e-4
#: Default save interval of a threshold search (and a switching curve), s.
SAVE_EVERY = 1e-6


def default_observable() -> Observable:
    """The windowed steel-side (reflected) energy fraction, 400-600 us."""
    return EnergyFraction("near", window=(4e-4, 6e-4))


def find_threshold(
    setup,
    observable=None,
    level: float | None = None,
    param: str = "magnetic_force",
    bracket=(0.0, 5.0),
    *,
    t_end: float | None = None,
    n_coarse: int = 16,
    tol: float = 1e-4,
    max_iter: int = 20,
    options: RunOptions | None = None,
    **run: Unpack[RunKeywords],
) -> Threshold:
    """Smallest `param` in `bracket` at which `observable` crosses `level`.

    Args:
        setup: the set-up (its own value of `param` is ignored).
        observable: an `Observable` or registry name (default: the steel-side
            energy fraction averaged over 400-600 us).
        level: the level (default: midway between the observable at the two
            ends of the bracket).
        param: the parameter searched (SI units).
        bracket: (lo, hi) in `param` units.
        t_end: end time of each simulation, s (default 650 us; must cover the
            observable's window).
        n_coarse: lanes of the coarse vmapped pass.
        tol: stop when the step or the bracket is below `tol` (param units;
            below the bracket's width).
        max_iter: Newton iterations at most.
        options: a `jaxgran.RunOptions`, or None.
        **run: the run options (`jaxgran.RunOptions`), as one object or
            as keywords: dt (default: the sweep's for the coarse pass, the
            sensitivity's for the refinement), save_every (default 1 us),
            accuracy (an absolute tolerance on the observable, or a
            `jaxgran.Accuracy`: the step of both passes from a pilot,
            `refine.refine_crossings`; the threshold is then off by about
            accuracy / |derivative|; not with `dt`), solver, energy_tol.

    A `param` that holds one value per bead in `setup` (a list of masses) is
    refused: search one bead, `SEGMENT.mass[k]`. An observable that takes one
    value at every coarse point (`refine.FLAT`) is reported not found, with no
    refinement.

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        # the smallest preload (N) in [0, 5] at which the reflected share reaches 0.5
        th = jg.find_threshold(setup, reflected, level=0.5, bracket=(0.0, 5.0), t_end=3.1e-4, n_coarse=4)
        print(f"F* = {th.value:.4f} N, d share / dF = {th.derivative:.4f} per N, {th.n_solves} solves")
        assert th.found and th.bracket[0] <= th.value <= th.bracket[1]
        ```
    """
    started = time.perf_counter()
    obs = default_observable() if observable is None else resolve_observable(observable)
    opts = RunOptions.of(options, **run, **({} if t_end is None else {"t_end": t_end}))
    opts = opts.with_defaults(t_end=T_END, save_every=SAVE_EVERY)
    named = observable if isinstance(observable, str) else obs  # a registry name as given, for the messages
    c = refine_crossings(setup, named, param, bracket, level, n_coarse=n_coarse, tol=tol, max_iter=max_iter,
                         options=opts)
    return Threshold(
        found=bool(c.found[0]), value=float(c.value[0]), observable=float(c.observable[0]),
        derivative=float(c.derivative[0]), level=float(c.level[0]), bracket=tuple(map(float, c.bracket[0])),
        iterations=int(c.iterations[0]), n_solves=int(c.n_solves), tolerance=c.tolerance, history=c.history[0],
        message=c.messages[0], param=param, bracket_values=tuple(map(float, c.bracket_values[0])),
        result=int(c.result[0]), dt=c.dt, pilot=c.pilot, timings={"total_s": time.perf_counter() - started},
    )


@dataclasses.dataclass
class SwitchingCurve(Record):
    """F*(v): the threshold of `param` at each impact velocity.

    Attributes:
        velocities: m/s; thresholds: param units (NaN where not found);
        found: per velocity; level; derivative: dR/dparam at the threshold;
        power_law: (C, exponent) of a least-squares fit thresholds = C v^exponent
            over the found points; iterations: batched refinement solves (the
            most any velocity needed); n_solves: simulations run; time_unit;
            message.
        bracket: (n_v, 2) final brackets (valid where found); bracket_values:
            the observable at their ends; observable: the observable at each
            threshold; result: `Result` code of each velocity's failed solve
            (SUCCESS unless one failed); messages: per velocity; dt: the
            refinement's step, s; pilot: with `accuracy`, the pilot's report;
            timings: seconds spent ("total_s").

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        curve = jg.switching_curve(setup, [0.3, 0.44, 0.6], 0.5, bracket=(0.0, 5.0), window=(2e-4, 3e-4), n_coarse=8)
        for v, F, ok in zip(curve.velocities, curve.thresholds, curve.found):
            print(f"v = {v:.2f} m/s: F* = {F:.4f} N" if ok else f"v = {v:.2f} m/s: no threshold in the bracket")
        print(f"{curve.n_solves} simulations, refinement step {curve.dt:.3g} s")
        ```
    """

    velocities: np.ndarray
    thresholds: np.ndarray
    found: np.ndarray
    derivative: np.ndarray
    level: float
    power_law: tuple
    iterations: int
    n_solves: int
    time_unit: str
    message: str
    bracket: np.ndarray | None = None
    bracket_values: np.ndarray | None = None
    observable: np.ndarray | None = None
    result: np.ndarray | None = None
    messages: list | None = None
    dt: float = float("nan")
    pilot: object = None
    timings: dict = dataclasses.field(default_factory=dict)


def switching_curve(
    setup,
    velocities,
    level: float,
    param: str = "magnetic_force",
    bracket=(0.0, 5.0),
    *,
    observable=None,
    window=(4e-4, 6e-4),
    time_unit: str = "s",
    t_end: float | None = None,
    n_coarse: int = 16,
    tol: float = 1e-4,
    max_iter: int = 20,
    options: RunOptions | None = None,
    **run: Unpack[RunKeywords],
) -> SwitchingCurve:
    """The threshold F*(v) at which `observable` first crosses `level`, for each
    striker velocity (m/s), all velocities batched.

    `observable`: an `Observable` or registry name; by default the steel-side
    energy fraction averaged over `window`, which is in seconds, or with
    `time_unit="natural"` in units of the impact's natural time
    (`natural_time`, which scales as v^(-1/5)). With gravity off and natural
    time units, pure Hertz contacts make the problem self-similar and
    F*(v) = C v^(6/5) (docs/physics.md, "Self-similar scaling"). `t_end` defaults to 5 % past
    the end of `window` (at the slowest velocity when in natural units) plus two
    saves; pass it explicitly for an `observable` that reads later times. `options`,
    `run`: the run options, as for `find_threshold` (save_every default 1 us).

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        # the threshold preload F*(v), N, for 3 impact velocities (m/s), all batched
        curve = jg.switching_curve(setup, [0.3, 0.44, 0.6], 0.5, bracket=(0.0, 5.0), window=(2e-4, 3e-4), n_coarse=8)
        print(curve.message)
        print("F* (N):", np.round(curve.thresholds, 4), "fit: F* = %.3g v^%.3g" % curve.power_law)
        assert curve.found.all()
        ```
    """
    started = time.perf_counter()
    v = np.asarray(velocities, dtype=float)
    if v.ndim != 1 or v.size < 1 or not np.all(v > 0):
        raise ValueError(f"velocities must be a 1-D array of positive m/s values, got {velocities!r}")
    try:  # a drive prescribes the striker's motion: its impact velocity is no lane axis
        resolve(setup, "velocity")
    except ValueError as e:
        raise OptionError("velocities", f"velocities cannot act: {e}") from None
    obs = (EnergyFraction("near", window=window, time_unit=time_unit) if observable is None
           else resolve_observable(observable))
    opts = RunOptions.of(options, **run, **({} if t_end is None else {"t_end": t_end}))
    opts = opts.with_defaults(save_every=SAVE_EVERY)
    if opts.t_end is None:
        scale = 1.0
        if time_unit == "natural":
            scale = float(natural_time(set_params(setup, {"velocity": float(v.min())})))
        opts = opts.replace(t_end=window[1] * scale * 1.05 + 2 * opts.save_every)
    named = observable if isinstance(observable, str) else obs  # a registry name as given, for the messages
    c = refine_crossings(setup, named, param, bracket, level, lanes={"velocity": v}, n_coarse=n_coarse, tol=tol,
                         max_iter=max_iter, options=opts)
    thresholds = c.value
    ok = c.found & (thresholds > 0)
    if ok.sum() >= 2:
        expo, logc = np.polyfit(np.log(v[ok]), np.log(thresholds[ok]), 1)
        power = (float(np.exp(logc)), float(expo))
    else:
        power = (float("nan"), float("nan"))
    lo, hi = map(float, bracket)
    n_failed = int(c.failed.sum())
    msg = f"{int(c.found.sum())} of {v.size} thresholds found in {param} = [{lo:g}, {hi:g}]"
    if n_failed:
        msg += f"; {n_failed} failed (see messages)"
    return SwitchingCurve(
        velocities=v, thresholds=thresholds, found=c.found, derivative=c.derivative, level=float(level),
        power_law=power, iterations=int(c.iterations.max()), n_solves=int(c.n_solves), time_unit=time_unit,
        message=msg, bracket=c.bracket, bracket_values=c.bracket_values, observable=c.observable,
        result=c.result, messages=c.messages, dt=c.dt, pilot=c.pilot,
        timings={"total_s": time.perf_counter() - started},
    )
