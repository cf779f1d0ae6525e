"""Refine bracketed crossings r(x) = level, K lanes at once.

One driver, `refine_crossings`, serves `find_threshold` (K = 1) and
`switching_curve` (one lane per velocity):

1. a coarse pass: one vmapped `sweep` over `n_coarse` values of the parameter
   for every lane brackets each lane's first crossing of its level;
2. a safeguarded Newton iteration (`safeguarded_newton`): each iteration is one
   vmapped `sensitivity` solve over the lanes still active, which returns the
   observable and its forward-mode derivative together (one solve per lane per
   iteration). The Newton step is taken when it lands strictly inside the
   lane's current bracket; otherwise the lane bisects. Each evaluation replaces
   the bracket end on its own side of the level, so the bracket stays valid
   (the observable at its two ends on opposite sides of the level, or at it).
   A lane stops when |step| < tol or the bracket is narrower than tol; the
   result is the last evaluated point (whose observable and derivative are
   known), which is always one end of the final bracket. A lane whose solve
   fails (Result code != success) is marked and dropped; the others go on.

Why not optimistix. `optimistix.root_find` (and the solvers' `init/step/
terminate`, which call `fn` themselves inside the step) needs `fn` to be a
traceable JAX function: `Newton.step` linearises it with `jax.linearize`, and
`root_find` runs the loop under `jit` in a `lax.while_loop`. Here one function
evaluation is a whole `jaxgran.sensitivity` call (host-side checks, step choice
and a compiled vmapped solve); making it traceable would mean bypassing that
public API for the package's internals, or a `pure_callback` that re-enters JAX
from the host. Past that, in optimistix 0.1.0:
- `Bisection` only accepts scalar R -> R functions (its `init` rejects a vector
  `y`), so K lanes would need `vmap(root_find)`, and a vmapped `while_loop` keeps
  evaluating every lane until the slowest converges (it cannot drop finished or
  failed lanes from the batched solve, so the solve count is K x the most
  iterations any lane needs);
- `Newton` has no bracket: its `lower`/`upper` options clip the iterate to a
  box, which on a bracket end re-evaluates a point already known, instead of
  bisecting; there is no Newton-with-bisection-fallback solver to combine them;
- a simulation failure is a `Result` code of jaxgran's solve, not one of
  optimistix's `RESULTS`, and marking such a lane without stopping the others
  has no place in its termination logic.
So the safeguarded loop is written here, vectorised with numpy over lanes; it
is a dozen lines, and every rule of it is stated above. Its derivative-free
partner, `k_section`, narrows the bracket of a quantity without a derivative
(whether a gap opens) by evaluating several points of it in one batch. (optax is not used:
the old code's clipping of the step to a width never changed a step that the
bracket test then accepted.)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..observe import observables as obs_mod
from ..integrate.options import OptionError, RunOptions
from ..model.params import resolve, set_params, validate
from ..integrate.progress import NoProgressMeter
from ..integrate.estimate import check_lanes
from ..observe.observables import Observable
from .sensitivity import sensitivity
from ..integrate.solution import SUCCESS, is_successful, result_message
from ..integrate.solvers import FIXED_STEP
from .sweep import sweep


#: A lane whose coarse values spread over at most this fraction of their magnitude
#: is constant (rounding: a parameter without effect moves them by ~1e-13), not refined.
FLAT = 1e-10


def resolve_observable(observable) -> Observable:
    """An `Observable` from an `Observable` or a registry name."""
    return obs_mod.resolve(observable)[1]


def first_crossing(r, level):
    """Index i of the first sign change of r - level between r[i] and r[i+1]
    (or r[i+1] at the level); None if there is none."""
    d = np.sign(np.asarray(r) - level)
    change = np.flatnonzero((d[:-1] != d[1:]) | (d[1:] == 0))
    return int(change[0]) if change.size else None


@dataclasses.dataclass
class Crossings:
    """Outcome of `refine_crossings`, one entry per lane (arrays of length K).

    Attributes:
        found: a crossing was bracketed and the refinement converged.
        value: the parameter at the crossing (NaN unless `found`).
        observable, derivative: the observable and d observable / d parameter
            there (NaN unless `found`).
        level: the level of each lane.
        bracket: (K, 2) final bracket [a, b] (the full search range where no
            crossing was bracketed); bracket_values: (K, 2) the observable at
            a and b as evaluated (coarse ends by the sweep's step, refined
            ends by the sensitivity's).
        iterations: refinement solves of each lane; n_solves: all simulations
            run (coarse lanes plus refinement lanes; a forward-mode solve with
            its tangent counts as one).
        result: `Result` code of each lane's failed solve (SUCCESS otherwise).
        messages: what happened, per lane.
        history: per lane, the evaluated points: dicts (x, value, derivative,
            step), step = "coarse", or the kind of step taken from there
            ("newton", "bisect").
        tolerance; dt: the refinement step, s (NaN if no refinement ran);
        grid: the coarse parameter values; coarse: (K, n_coarse) observable.
        pilot: with `accuracy`, the pilot's report (`jaxgran.integrate.accuracy`).
    """

    found: np.ndarray
    value: np.ndarray
    observable: np.ndarray
    derivative: np.ndarray
    level: np.ndarray
    bracket: np.ndarray
    bracket_values: np.ndarray
    iterations: np.ndarray
    n_solves: int
    result: np.ndarray
    messages: list
    history: list
    tolerance: float
    dt: float
    grid: np.ndarray
    coarse: np.ndarray
    pilot: object = None

    @property
    def failed(self) -> np.ndarray:
        """Lanes where a simulation failed (a subset of ~found)."""
        return ~is_successful(self.result)


def safeguarded_newton(evaluate, x, a, b, ra, rb, level, *, tol: float, max_iter: int, active=None, name: str = "x"):
    """Safeguarded Newton on r(x) = level in brackets [a, b], vectorised over lanes.

    Args:
        evaluate: `evaluate(idx, x) -> (r, dr, code)`: the observable, its
            derivative and `Result` codes at the points `x` of lanes `idx`
            (1-D arrays), in one batched solve.
        x: (K,) first iterates (inside their brackets); a, b, ra, rb: (K,) the
            bracket ends and the observable there, (ra - level) and
            (rb - level) of opposite signs (or zero); level: (K,).
        tol: stop a lane when |step| < tol or b - a < tol.
        max_iter: evaluations per lane at most.
        active: (K,) lanes to refine (default all).
        name: what x is called in the messages.

    Returns:
        dict of (K,) arrays: found, value, observable, derivative, a, b, ra, rb,
        iterations, result; plus messages (list, None where nothing happened),
        history (list of lists) and n_solves.
    """
    x, a, b, ra, rb, level = (np.array(np.broadcast_to(np.asarray(v, float), np.shape(x)))
                              for v in (x, a, b, ra, rb, level))
    k = x.size
    active = np.ones(k, bool) if active is None else np.array(active, bool)
    found = np.zeros(k, bool)
    value, robs, deriv = (np.full(k, np.nan) for _ in range(3))
    iterations = np.zeros(k, int)
    result = np.full(k, SUCCESS, dtype=np.int64)
    messages = [None] * k
    history = [[] for _ in range(k)]
    n_solves = 0
    while active.any():
        idx = np.flatnonzero(active & (iterations < max_iter))
        if idx.size == 0:
            break
        r, dr, code = (np.asarray(v).reshape(-1) for v in evaluate(idx, x[idx]))
        n_solves += idx.size
        iterations[idx] += 1
        ok = is_successful(code)
        for j, c in zip(idx[~ok], code[~ok]):
            active[j] = False
            result[j] = int(c)
            messages[j] = f"solve failed at {name} = {x[j]:.6g}: {result_message(c)}"
        idx, r, dr = idx[ok], r[ok], dr[ok]
        xi, lv = x[idx], level[idx]
        # replace the bracket end on the evaluated point's side of the level
        same_as_a = (r - lv) * (ra[idx] - lv) > 0
        a[idx] = np.where(same_as_a, xi, a[idx])
        ra[idx] = np.where(same_as_a, r, ra[idx])
        b[idx] = np.where(same_as_a, b[idx], xi)
        rb[idx] = np.where(same_as_a, rb[idx], r)
        ai, bi = a[idx], b[idx]
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = xi - (r - lv) / dr
        inside = np.isfinite(newton) & (ai < newton) & (newton < bi)
        x_new = np.where(inside, newton, 0.5 * (ai + bi))
        done = (np.abs(x_new - xi) < tol) | (bi - ai < tol)
        for n, j in enumerate(idx):
            history[j].append({"x": float(xi[n]), "value": float(r[n]), "derivative": float(dr[n]),
                               "step": "newton" if inside[n] else "bisect"})
        d = idx[done]
        value[d], robs[d], deriv[d] = xi[done], r[done], dr[done]
        found[d] = True
        active[d] = False
        for j in d:
            messages[j] = f"converged: |step| or bracket below {tol:g}"
        x[idx[~done]] = x_new[~done]
    for j in np.flatnonzero(active):
        messages[j] = f"not converged in {max_iter} iterations (bracket [{a[j]:.6g}, {b[j]:.6g}])"
    return dict(found=found, value=value, observable=robs, derivative=deriv, a=a, b=b, ra=ra, rb=rb,
                iterations=iterations, result=result, messages=messages, history=history, n_solves=n_solves)


def k_section(evaluate, xs, *, points: int, rounds: int, interpolate: bool = False, log: bool = False):
    """The first crossing of a monotone quantity over a grid, narrowed by
    k-section: `evaluate(x) -> ok` (one batched evaluation of the 1-D array x;
    True where the crossing is passed) over `xs` (ascending) brackets the
    first True, then `rounds` times `points` points evenly spaced inside the
    bracket (in log x with `log`) narrow it. The derivative-free partner of
    `safeguarded_newton`, for quantities that have none (a gap opens or not).

    Returns (lo, hi, history): the final bracket (evaluate is False at lo,
    True at hi) and the evaluated points of each round [(x, ok)], or None for
    the bracket where the grid holds no crossing (all True or all False).
    """
    xs = np.asarray(xs, dtype=float)
    ok = np.asarray(evaluate(xs), bool)
    history = [(xs, ok)]
    if ok.all() or not ok.any():
        return None, None, history
    j = int(np.argmax(ok))
    lo, hi = xs[j - 1], xs[j]
    for _ in range(rounds):
        inner = (np.geomspace(lo, hi, points + 2) if log and lo > 0 else np.linspace(lo, hi, points + 2))[1:-1]
        got = np.asarray(evaluate(inner), bool)
        history.append((inner, got))
        if got.any():
            k = int(np.argmax(got))
            hi = inner[k]
            lo = inner[k - 1] if k > 0 else lo
        else:
            lo = inner[-1]
    return lo, hi, history


def refine_crossings(
    setup,
    observable,
    param: str,
    bracket,
    level=None,
    *,
    lanes: dict | None = None,
    n_coarse: int = 16,
    tol: float = 1e-4,
    max_iter: int = 20,
    options: RunOptions,
) -> Crossings:
    """The smallest `param` in `bracket` at which `observable` crosses `level`,
    for each of K lanes.

    Args:
        setup: the base set-up (its own value of `param` is ignored).
        observable: an `Observable` or a registry name.
        param: the parameter searched (SI units).
        bracket: (lo, hi), the range searched, in `param` units.
        level: scalar or (K,) levels (default: per lane, midway between the
            observable at the two ends of the range).
        lanes: {other parameter: (K,) values} (zipped): lane k sets each of
            them to its k-th value (default: one lane, `setup` as is).
        options: the run options (`jaxgran.RunOptions`, t_end required), as
            for `sweep` and `sensitivity` (dt: both the coarse pass and the
            refinement; default: each chooses its own, and the refinement
            keeps the step of its first solve).
        n_coarse: coarse values of `param` per lane (>= 2).
        tol: stop when the step or the bracket is below `tol` (param units;
            below the width of `bracket`).
        max_iter: refinement solves per lane at most.

    `param` is one number: a leaf that holds one value per bead (or contact)
    in `setup` is refused (search one entry, `SEGMENT.mass[k]`). A lane whose
    coarse values are all equal (to `FLAT` of their magnitude) is not refined:
    it is reported not found.
        options.accuracy: an absolute tolerance on the observable (or a
            `jaxgran.Accuracy`): the coarse sweep's pilot (over its lanes, so
            over the whole range and every lane) chooses the step, and the
            refinement keeps it. The crossing is then off by about
            accuracy / |d observable / d param|; the derivative only steers
            the Newton steps, and a less accurate one costs iterations, not
            accuracy, so its step is not refined further. Not with `dt`.
    """
    try:
        lo, hi = map(float, bracket)
    except (TypeError, ValueError):
        raise OptionError("bracket", f"bracket must be two numbers (lo, hi) in {param} units, got {bracket!r}") \
            from None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise OptionError("bracket", f"bracket must be finite with lo < hi, got {bracket!r}")
    if level is not None and not np.all(np.isfinite(np.asarray(level, dtype=float))):
        raise OptionError("level", f"level must be finite, got {level!r}")
    if isinstance(n_coarse, bool) or not isinstance(n_coarse, (int, np.integer)) or n_coarse < 2:
        raise OptionError("n_coarse", f"n_coarse must be an integer >= 2, got {n_coarse!r}")
    if not (isinstance(tol, (int, float, np.floating)) and math.isfinite(tol) and tol > 0):
        raise OptionError("tol", f"tol must be finite and > 0 ({param} units), got {tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise OptionError("max_iter", f"max_iter must be an integer >= 1, got {max_iter!r}")
    if options.dt is None and options.solver not in FIXED_STEP:  # else sensitivity refuses after the coarse pass
        raise OptionError("solver", f"the refinement's derivatives need a fixed-step solver "
                                    f"({', '.join(FIXED_STEP)}) or an explicit dt, got solver={options.solver!r}")
    try:
        p = resolve(setup, param)
    except ValueError as e:
        raise OptionError("param", str(e)) from None
    if p.index is None and p.entry.size is not None and np.ndim(p.entry.get(setup)) >= 1:
        # one number searched for a leaf of many: one value per lane and its derivative are undefined
        what = "contact" if p.entry.spec.shape == "contact" else "bead"
        raise OptionError("param", f"param {p.name} holds one value per {what} ({p.entry.size}); search one "
                                   f"{what}, {p.name}[k] (k = 0..{p.entry.size - 1})")
    if tol >= hi - lo:  # the search would stop at its first point, which says nothing of the crossing
        unit = "" if p.unit in ("", "1") else f" {p.unit}"
        raise OptionError("tol", f"tol = {tol:g}{unit} is not below the width of the bracket ({lo:g}, {hi:g}), "
                                 f"{hi - lo:g}{unit}: give a tol < {hi - lo:g}{unit}")
    for end in (lo, hi):  # both ends must be values the parameter may take in this set-up
        try:
            validate(set_params(setup, {param: end}))
        except ValueError as e:
            raise OptionError("bracket", f"bracket ({lo:g}, {hi:g}): {param} = {end:g} cannot be searched: {e}") \
                from None
    obs = resolve_observable(observable)
    label = observable if isinstance(observable, str) else obs.name  # a registry name as given
    obs_mod.check_covered([(obs.name, obs)], setup, options.t_end, options.save_every)  # before the coarse pass
    lanes = {name: np.atleast_1d(np.asarray(v, dtype=float)) for name, v in (lanes or {}).items()}
    if param in lanes:
        raise ValueError(f"{param!r} is the searched parameter; it cannot also be a lane axis")
    sizes = {v.size for v in lanes.values()}
    if len(sizes) > 1 or any(v.ndim != 1 for v in lanes.values()):
        raise ValueError(f"lane axes must be 1-D arrays of one length, got {[v.shape for v in lanes.values()]}")
    k = sizes.pop() if sizes else 1
    if k < 1:
        raise ValueError("lane axes must not be empty")

    # 1. coarse pass: lane-major zipped lanes, reshaped to (K, n_coarse)
    check_lanes("n_coarse x lanes", n_coarse * k, setup, 8)  # each lane's set-up and parameter value
    xs = np.linspace(lo, hi, n_coarse)
    axes = {param: np.tile(xs, k), **{name: np.repeat(v, n_coarse) for name, v in lanes.items()}}
    coarse = sweep(setup, axes, [obs], grid="zip", progress_meter=NoProgressMeter(), options=options)
    pilot = coarse.pilot
    dt = options.dt if pilot is None else pilot.dt
    R = np.asarray(coarse.observables[obs.name], dtype=float).reshape(k, n_coarse)
    codes = np.asarray(coarse.result).reshape(k, n_coarse)
    n_solves = R.size
    lvl = 0.5 * (R[:, 0] + R[:, -1]) if level is None else np.broadcast_to(np.asarray(level, float), (k,)).copy()

    a, b = np.full(k, lo), np.full(k, hi)
    ra, rb = R[:, 0].copy(), R[:, -1].copy()
    x0 = np.full(k, np.nan)
    todo = np.zeros(k, bool)
    result = np.full(k, SUCCESS, dtype=np.int64)
    messages = [None] * k
    for j in range(k):
        bad = ~is_successful(codes[j])
        if bad.any():
            result[j] = codes[j][bad][0]
            where = ", ".join(f"{param} = {xs[i]:.6g}: {result_message(codes[j][i])}"
                              for i in np.flatnonzero(bad)[:3])
            messages[j] = f"{int(bad.sum())} coarse solves failed ({where})"
            continue
        spread = float(R[j].max() - R[j].min())
        if spread <= FLAT * float(np.abs(R[j]).max()):  # constant: Newton would only bisect (dR/dx = 0)
            within = "" if spread == 0 else f", within {spread:.2g}"
            messages[j] = (f"the observable {label} does not vary over the bracket [{lo:g}, {hi:g}] (every "
                           f"coarse value is {R[j, 0]:.6g}{within}): the parameter has no effect on it here")
            continue
        i = first_crossing(R[j], lvl[j])
        if i is None:
            messages[j] = (f"no crossing of level {lvl[j]:.6g} in {param} = [{lo:g}, {hi:g}]: the observable "
                           f"ranges over [{R[j].min():.6g}, {R[j].max():.6g}]")
            continue
        a[j], b[j], ra[j], rb[j] = xs[i], xs[i + 1], R[j, i], R[j, i + 1]
        # regula falsi start inside the coarse bracket (midpoint if flat)
        x0[j] = a[j] + (b[j] - a[j]) * (lvl[j] - ra[j]) / (rb[j] - ra[j]) if rb[j] != ra[j] else 0.5 * (a[j] + b[j])
        todo[j] = True

    # 2. safeguarded Newton: one vmapped forward-mode solve per iteration
    step_dt = [dt]

    def evaluate(idx, x):
        at = {param: x, **{name: v[idx] for name, v in lanes.items()}}
        s = sensitivity(setup, obs, param, at=at, options=options.replace(dt=step_dt[0], accuracy=None))
        step_dt[0] = s.dt  # one step for the whole refinement, whichever lanes remain
        return s.value, s.gradient[param], s.result

    out = safeguarded_newton(evaluate, x0, a, b, ra, rb, lvl, tol=tol, max_iter=max_iter, active=todo, name=param)
    messages = [out["messages"][j] if todo[j] else messages[j] for j in range(k)]
    result = np.where(todo, out["result"], result)
    history = [[{"x": float(x), "value": float(r), "derivative": None, "step": "coarse"} for x, r in zip(xs, R[j])]
               + out["history"][j] for j in range(k)]
    return Crossings(
        found=out["found"], value=out["value"], observable=out["observable"], derivative=out["derivative"],
        level=lvl, bracket=np.stack([out["a"], out["b"]], axis=1),
        bracket_values=np.stack([out["ra"], out["rb"]], axis=1),
        iterations=out["iterations"], n_solves=n_solves + out["n_solves"], result=result, messages=messages,
        history=history, tolerance=float(tol), dt=float("nan") if step_dt[0] is None else float(step_dt[0]),
        grid=xs, coarse=R, pilot=pilot,
    )
