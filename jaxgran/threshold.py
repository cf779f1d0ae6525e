"""Which preload flips the switch: threshold search and switching curves.

`find_threshold` finds the smallest parameter value in a bracket at which an
observable crosses a level: a coarse vmapped pass brackets the first crossing,
then a Newton iteration on (R - level)^2, with optax shaping the step and the
bracket as a safeguard, refines it using forward-mode derivatives.
`switching_curve` does the same for many impact velocities at once (every
iteration is one vmapped solve across velocities).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import optax

from . import observables as obs_mod
from .params import get as get_param
from .chain import Setup
from .params import validate
from .observables import Observable, energy_fraction, natural_time
from .sensitivity import sensitivity
from .solution import SUCCESS as _SUCCESS, result_message
from .sweeps import sweep


@dataclasses.dataclass
class Threshold:
    """Outcome of a threshold search.

    Attributes:
        found: a crossing was bracketed and the refinement converged.
        value: the parameter at the crossing (NaN unless `found`).
        observable: the observable there; derivative: d observable / d parameter there.
        level: the level crossed; bracket: the final bracket (always valid).
        iterations: Newton iterations; n_solves: simulations run (a forward-mode
            solve with its tangent counts as one).
        tolerance: the bracket/step tolerance on the parameter; history: the
            iterates (x, R, dR/dx, step kind); message: what happened.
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


def default_observable() -> Observable:
    """The windowed steel-side (reflected) energy fraction, 400-600 us."""
    return energy_fraction("near", window=(4e-4, 6e-4))


def _first_crossing(x, r, level):
    """Index i with the first sign change of r - level between x[i] and x[i+1]."""
    d = np.sign(np.asarray(r) - level)
    change = np.flatnonzero((d[:-1] != d[1:]) | (d[1:] == 0))
    return int(change[0]) if change.size else None


def _newton_step(r, drdx, level, lo, hi, optimizer, opt_state, x):
    """One safeguarded Gauss-Newton step on L = (r - level)^2 / 2: the step
    (r - level) / r' goes through `optimizer` (clipping it to the bracket's
    width); outside the bracket, or with r' = 0, bisect instead."""
    if np.isfinite(drdx) and drdx != 0:
        direction = np.asarray((r - level) / drdx)
        updates, opt_state = optimizer.update(direction, opt_state)
        x_new = float(x + updates)
        if lo < x_new < hi:
            return x_new, opt_state, "newton"
    return 0.5 * (lo + hi), opt_state, "bisect"


def find_threshold(
    setup: Setup,
    observable=None,
    level: float | None = None,
    param: str = "magnetic_force",
    bracket=(0.0, 5.0),
    *,
    t_end: float = 6.5e-4,
    n_coarse: int = 16,
    tol: float = 1e-4,
    max_iter: int = 20,
    dt: float | None = None,
    save_every: float = 1e-6,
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
        t_end: end time of each simulation, s (must cover the observable's window).
        n_coarse: lanes of the coarse vmapped pass.
        tol: stop when the step or the bracket is below `tol` (param units).
        max_iter: Newton iterations at most.
    """
    validate(setup)
    get_param(setup, param)
    lo, hi = map(float, bracket)
    if not hi > lo:
        raise ValueError(f"bracket must satisfy lo < hi, got {bracket!r}")
    if n_coarse < 2:
        raise ValueError(f"n_coarse must be >= 2, got {n_coarse}")
    obs = default_observable() if observable is None else (
        obs_mod.resolve(observable)[1])
    xs = np.linspace(lo, hi, n_coarse)
    coarse = sweep(setup, {param: xs}, [obs], t_end, dt=dt, save_every=save_every, progress=False)
    r = coarse.observables[obs.name]
    n_solves = n_coarse
    history = [{"x": float(x), "value": float(v), "derivative": None, "step": "coarse"} for x, v in zip(xs, r)]
    lvl = 0.5 * (r[0] + r[-1]) if level is None else float(level)

    def fail(msg, br=(lo, hi)):
        return Threshold(False, float("nan"), float("nan"), float("nan"), lvl, tuple(map(float, br)), 0, n_solves,
                         tol, history, msg, param)

    if coarse.failed.any():
        return fail(f"{int(coarse.failed.sum())} coarse lanes failed: {coarse.failures()[:3]}")
    i = _first_crossing(xs, r, lvl)
    if i is None:
        return fail(f"no crossing of level {lvl:.6g} in {param} = [{lo:g}, {hi:g}]: the observable ranges over "
                    f"[{r.min():.6g}, {r.max():.6g}]")
    a, b = float(xs[i]), float(xs[i + 1])
    ra = float(r[i])
    x = a + (b - a) * (lvl - ra) / (float(r[i + 1]) - ra) if r[i + 1] != ra else 0.5 * (a + b)
    optimizer = optax.chain(optax.clip(b - a), optax.scale(-1.0))
    opt_state = optimizer.init(np.zeros(()))
    step_dt = dt
    for it in range(1, max_iter + 1):
        sens = sensitivity(setup, obs, param, t_end, at={param: [x]}, dt=step_dt, save_every=save_every)
        step_dt = sens.dt
        n_solves += 1
        rx, dr = float(sens.value[0]), float(sens.gradient[param][0])
        if sens.result[0] != _SUCCESS:
            return fail(f"solve failed at {param} = {x:.6g}: {result_message(sens.result[0])}", (a, b))
        if (rx - lvl) * (ra - lvl) > 0:
            a, ra = x, rx
        else:
            b = x
        x_new, opt_state, kind = _newton_step(rx, dr, lvl, a, b, optimizer, opt_state, x)
        history.append({"x": x, "value": rx, "derivative": dr, "step": kind})
        if abs(x_new - x) < tol or (b - a) < tol:
            return Threshold(True, x, rx, dr, lvl, (a, b), it, n_solves, tol, history,
                             f"converged: |step| or bracket below {tol:g}", param)
        x = x_new
    return fail(f"not converged in {max_iter} iterations (bracket [{a:.6g}, {b:.6g}])", (a, b))


@dataclasses.dataclass
class SwitchingCurve:
    """F*(v): the threshold of `param` at each impact velocity.

    Attributes:
        velocities: m/s; thresholds: param units (NaN where not found);
        found: per velocity; level; derivative: dR/dparam at the threshold;
        power_law: (C, exponent) of a least-squares fit thresholds = C v^exponent
            over the found points; iterations; n_solves; time_unit; message.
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


def switching_curve(
    setup: Setup,
    velocities,
    level: float,
    param: str = "magnetic_force",
    bracket=(0.0, 5.0),
    *,
    window=(4e-4, 6e-4),
    time_unit: str = "s",
    t_end: float | None = None,
    n_coarse: int = 16,
    tol: float = 1e-4,
    max_iter: int = 20,
    dt: float | None = None,
    save_every: float = 1e-6,
) -> SwitchingCurve:
    """The threshold F*(v) at which the windowed steel-side energy fraction first
    crosses `level`, for each striker velocity (m/s), all velocities batched.

    `window` is in seconds, or with `time_unit="natural"` in units of the
    impact's natural time (`natural_time`, which scales as v^(-1/5)). With
    gravity off and natural time units, pure Hertz contacts make the problem
    self-similar and F*(v) = C v^(6/5) (`physics.md`, scaling).
    """
    validate(setup)
    v = np.asarray(velocities, dtype=float)
    if v.ndim != 1 or v.size < 1 or not np.all(v > 0):
        raise ValueError(f"velocities must be a 1-D array of positive m/s values, got {velocities!r}")
    lo, hi = map(float, bracket)
    obs = energy_fraction("near", window=window, time_unit=time_unit)
    if t_end is None:
        from .params import set_params

        longest = max(float(natural_time(set_params(setup, {"velocity": x}))) for x in (v.min(),))
        t_end = window[1] * (longest if time_unit == "natural" else 1.0) * 1.05 + 2 * save_every
    xs = np.linspace(lo, hi, n_coarse)
    coarse = sweep(setup, {param: xs, "velocity": v}, [obs], t_end, dt=dt, save_every=save_every, progress=False)
    R = coarse.observables[obs.name]  # (n_coarse, n_v)
    n_solves = R.size
    found = np.zeros(v.size, bool)
    a = np.full(v.size, np.nan)
    b = np.full(v.size, np.nan)
    ra = np.full(v.size, np.nan)
    x = np.full(v.size, np.nan)
    for j in range(v.size):
        i = _first_crossing(xs, R[:, j], level)
        if i is not None and not coarse.failed[:, j].any():
            found[j] = True
            a[j], b[j], ra[j] = xs[i], xs[i + 1], R[i, j]
            x[j] = a[j] + (b[j] - a[j]) * (level - R[i, j]) / (R[i + 1, j] - R[i, j])
    deriv = np.full(v.size, np.nan)
    active = found.copy()
    it = 0
    step_dt = dt
    optimizer = optax.chain(optax.clip(hi - lo), optax.scale(-1.0))
    states = [optimizer.init(np.zeros(())) for _ in v]
    while active.any() and it < max_iter:
        it += 1
        idx = np.flatnonzero(active)
        sens = sensitivity(setup, obs, param, t_end, at={param: x[idx], "velocity": v[idx]}, dt=step_dt,
                           save_every=save_every)
        step_dt = sens.dt
        n_solves += idx.size
        for k, j in enumerate(idx):
            rx, dr = float(sens.value[k]), float(sens.gradient[param][k])
            if sens.result[k] != _SUCCESS:
                found[j] = active[j] = False
                continue
            if (rx - level) * (ra[j] - level) > 0:
                a[j], ra[j] = x[j], rx
            else:
                b[j] = x[j]
            x_new, states[j], _ = _newton_step(rx, dr, level, a[j], b[j], optimizer, states[j], x[j])
            deriv[j] = dr
            if abs(x_new - x[j]) < tol or (b[j] - a[j]) < tol:
                active[j] = False
            else:
                x[j] = x_new
    found &= ~active  # not converged within max_iter
    thresholds = np.where(found, x, np.nan)
    ok = found & (thresholds > 0)
    if ok.sum() >= 2:
        expo, logc = np.polyfit(np.log(v[ok]), np.log(thresholds[ok]), 1)
        power = (float(np.exp(logc)), float(expo))
    else:
        power = (float("nan"), float("nan"))
    msg = f"{int(found.sum())} of {v.size} thresholds found in {param} = [{lo:g}, {hi:g}]"
    return SwitchingCurve(v, thresholds, found, np.where(found, deriv, np.nan), float(level), power, it, n_solves,
                          time_unit, msg)
