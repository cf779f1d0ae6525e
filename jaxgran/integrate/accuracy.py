"""The largest fixed step that gives the accuracy asked: a short pilot.

`accuracy=a` on `simulate`, `sweep`, `sensitivity`, `find_threshold`,
`optimise` and `fit` is an absolute tolerance on each requested quantity (an
observable in its own SI unit; for derivatives, see below). Instead of the
solver's default step (chosen for |energy_error| < 1e-5, far finer than most
observables need), the step is taken from a pilot:

1. Pilot lanes (`pilot_lanes`): for every parameter that varies over the
   lanes, the lanes of its smallest and largest value (where the peak forces
   and velocities are largest or smallest), the lane of the stiffest contact,
   and evenly spaced lanes in between, at most `Accuracy.lanes` in all.
1b. Screen (`screen_lanes`, `steepest_lanes`): the step error of a lane the
   pilot did not run can spike far above its neighbours' (below), so the two
   coarsest rungs, the cheapest, are run on a wider screen, the pilot lanes
   and evenly spaced others, `Accuracy.screen` in all (default 64; every lane
   of a smaller sweep). The pilot goes on to the finer rungs with its own
   lanes and the `Accuracy.steep_lanes` (default 6) screen lanes of the
   largest D_i = |Q_0 - Q_1| (the first difference of the ladder, the
   largest over the quantities; a lane failed there first): D_i is the same
   lane's error at h_0, to first order, and where it is large the finer
   rungs' errors are too (measured below), while a lane's value alone, or its
   change from its neighbours, does not tell. Only where the caller's lanes
   are known (`pilot_lanes` keeps them; values, not derivatives) and only
   where the screen's cost can be repaid (step 6).
2. A ladder of steps h_0 > h_1 = h_0/2 > h_2 = h_0/4 ... (`step_ladder`),
   each dividing the save interval, from h_0 = the largest that is at most
   `Accuracy.coarsest` x the solver's default step. The pilot lanes are run at
   h_0, h_1, h_2 and, while needed, at further halvings.
3. Richardson's estimate (`error_estimates`): with Q_j the quantity at h_j and
   d_j = |Q_j - Q_{j+1}|, the observed order over the finest three steps is
   q = log2(d_{n-2} / d_{n-1}), clipped to [1, p] (p the solver's order; a
   ratio outside it means the coarse steps are not yet asymptotic, and the
   clip keeps the estimate on the safe side). The error of the finest value is
   e_n = d_{n-1} / (2^q - 1), and of each coarser one e_j = d_j + e_{j+1} (the
   triangle inequality: no extrapolation beyond the steps actually run). A
   lane that fails at h_j (non-finite, energy drift) has e = inf there and at
   every coarser step.
4. The step is the largest tested h_j whose estimate, the largest over the
   pilot lanes and quantities, is at most `safety` x a (default safety
   0.25); if none is, the ladder goes on, down to `max_halvings`. Only steps
   that were run are taken, never a step interpolated between them.
5. If the rung above the chosen one failed, the gap between them is bisected
   in log h, `Accuracy.refinements` times (default 2): each try is the
   geometric mean of the largest step taken so far and the smallest that
   failed, rounded to divide the save interval (`between`). Its error on
   each lane is bounded as the rungs' are, by the triangle inequality
   through a step already taken, |Q(h) - Q_k| + e_k (the smaller of the
   bounds through the rung h_j and through the last step taken); it is
   taken if that is at most `safety` x a on every pilot lane and quantity,
   and otherwise becomes the new upper end. A ladder of halvings lands up to
   2x below the largest step that meets the target; two bisections leave at
   most 2^(1/4) = 1.19x, for two more pilot runs.

6. Payback (`Payback`, set by the front door around the pilot): the pilot
   knows its own cost and the most it could save, both in lane-steps (lanes
   x sub-steps per save interval; every run goes to the same t_end). Before
   any solve, its least cost (the pilot lanes at the first three rungs) is
   set against the best-case saving (the main run's work, its lanes x solves,
   times the sub-steps at the default step less those at the coarsest rung);
   when the cost is not below the saving, no pilot runs and the default step
   is taken, its error not estimated (`PilotReport.note` says so). Not for
   derivatives: they converge more slowly than values, and their default
   step carries no error contract (on an 8-lane fig2 sensitivity at 1e-3 the
   default derivative step missed by 1.1e-3), so their pilot always runs. After each
   failed rung, the next one is run only while its cost is below what it
   could save against the default, or while the error model (the finest
   estimate scaled by (h_default / h)^q, q the observed order) puts the
   default step above the target; otherwise the default step is taken.
   Where the next rung would be finer than the default and the model could
   not clear it, the default step itself is run first, its error
   Richardson's from the last rung at their ratio r, |Q_d - Q_last| /
   (r^q - 1); where that meets the target, the default is taken.
   A bisection between rungs is tried only while its cost is below the steps
   it could save, and where a try would be finer than the default step that
   lies in the gap, the default is tried instead (a finer step cannot beat
   it). Every cost is in lane-steps of the main run (one lane's sub-step
   there) per save interval, and a pilot run of k lanes at n sub-steps per
   save costs n (k + o) + k s + r (`Payback.cost`): o the loop's fixed cost
   per step (`step_overhead`), s a lane's work at each save (`LANE_SAVE_COST`),
   r the run's fixed cost per save interval (`run_overhead`), measured by
   `python -m benchmarks.accuracy_bench --pilot-cost` (for fig2's 43 bodies
   o = 2 lanes' worth, s = 0.7, r = 25: the numbers at
   `STEP_OVERHEAD_LANE_BODIES`); at the coarse rungs' 1-2 sub-steps per save
   the saves and the run's fixed cost are a third to a half of a run's. The
   least cost counts the screen (step 1b) at the first two rungs; a screen
   that cannot be repaid is not run (the pilot's own lanes only). The
   pilot's report counts the runs it made (the screen's at its width) in
   its note. A step chosen that is no coarser than the default (the
   same sub-steps per save) is replaced by the default, bit for bit the
   default run. `Accuracy(payback=False)` runs the full pilot regardless.
   Compiles are not counted (the pilot's program is its own).

Why 0.25: lanes the pilot did not run can have larger errors than its own.
On a 1024-lane fig2 preload sweep of the share at t_end (steps 5.2e-7 s), the
worst lane (F = 1.40 N, where the reflection switches on) was off by 1.0e-4
while the pilot's estimate was 3.1e-5 with 9 lanes and 3.7e-5 with 33: rare
spikes between lanes, not a matter of sampling more of them. At safety 0.5
that sweep missed accuracy=1e-4 by 1 %; a step interpolated between rungs to
meet the target exactly on the pilot lanes missed it by up to 2.3x.
tests/test_accuracy.py checks every lane of large sweeps.

Why the screen (step 1b): a safety alone does not cover such spikes. On the
same column without gravity, 1024 lanes F = 0..5 N, the share at 1 ms saved
every 1 us (benchmarks/accuracy_bench.py, the payback rows), the 9-lane pilot
took 5e-7 s on its estimate 2.0e-5 (target 2.5e-5), and lanes at F = 1.57 and
1.58 N were off by 1.06e-4 and 1.15e-4 against the step / 8, a factor 5.7
over the estimate (on 256 lanes over the same range: 1.01e-4 at 1.51 N). The
error there is rough lane to lane (1e-4 next to 3e-6, 0.005 N apart) in a
band, 1.44..1.6 N, where the share itself is jagged but not steep on average:
lanes placed where the share changes most between neighbouring pilot lanes
went to 0..0.6 N (where it rises fastest) and missed the band (estimate
2.2e-5 on 256 lanes), as did the roughness of the share at h_0. The first
difference D_i found it: the lane of the largest D_i over all 1024 lanes
was one of the worst; the pilot's estimate with the 6 screen lanes of the
largest D_i out of 64 (plus the pilot's 9) is 1.1e-4 on the 1024 lanes
(1.0e-4 on 256), and 5e-7 s is refused (a screen of 48 still missed on 1024,
16..32 only just cleared it: 64 has a margin). What it costs there: the
default step is taken (a bisection at 3.3e-7 s fails its bound), worst lane
2.8e-5, and the pilot's 528 lane-steps per save (`Payback.cost`; the
screen's two rungs 338 of them) are not repaid: 11 % of the main run's
~4800 (its saves included). Measured by `python -m benchmarks.accuracy_bench
--payback-only` (two runs of 5 rounds, the 2 cores shared with a test
suite, load 4): 1.10x and 1.13x the default's time (1.08..1.26), where the
pilot stored every field at every save and selected every lane's state at
every sub-step: 1.26x and 1.27x (1.23..1.46; 1.21x in an earlier session),
the two versions run one after the other. That is not within the noise,
and no rule can make it so while every lane stays within the tolerance: the
least pilot that finds the worst lane, the screen's 64 lanes at the two
coarsest rungs and the third rung on 15 lanes, costs 8 % of the default run
(6.2..11.8 % over 10 rounds, `--pilot-cost`), against a noise of 3..9 %
(the default's own spread), and which rungs fail is not known before they
run (the 9 lanes alone, 0.97x, took 5e-7 s and missed). On the velocity
sweep (0.1..1 m/s) the screen's lanes put the default step's estimate at
3.2e-5, above the target 2.5e-5 (its worst lane: 2.2e-5), and 1.67e-7 s, 6
sub-steps per save against the default's 5, is taken (worst lane 1.9e-5):
the main run alone is 1.2x the default's, 1.30x and 1.34x with the pilot
(1.18..1.49; 1.58x and 1.50x before), where the 9 lanes alone took the default (1.07x); only a
looser safety for the default step would keep it. The screen's lanes are a
second compiled program on a first call (a 1024-lane sweep's first
accuracy=1e-4 call: 10.0 s against 6.1 s). On 256 lanes of the preload
sweep the screen passes the payback's least cost (441 lane-steps against a
best case of 774) but 3.3e-7 s saves 258 for the pilot's 528: 2.3x the
default's time before (7 rounds, 1.6..2.7x; the 9 lanes alone, at 5e-7 s
and missing by 1.0e-4: 1.1x).

Derivatives: where a step is chosen for derivatives (`sensitivity`,
`find_threshold`, `optimise`, `fit`), the quantities are the value and each
derivative times the parameter's magnitude |theta| (1 where theta = 0), the
change of the observable that the derivative predicts for a change of the
parameter by its own size; each must meet the tolerance. Derivatives of these
C^1 contact laws converge more slowly than values (docs/physics.md, "Steps for
derivatives"), and the pilot measures that instead of assuming it.

Sources: L. F. Richardson, Phil. Trans. R. Soc. A 210, 307 (1911); E. Hairer,
S. P. Norsett, G. Wanner, *Solving Ordinary Differential Equations I*
(Springer 1993), sec. II.4 (step-size estimates from two steps).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
import time
from collections.abc import Callable

import jax
import numpy as np

__all__ = ["LANE_SAVE_COST", "Accuracy", "Payback", "PilotReport", "Screen", "as_accuracy", "choose_step", "describe",
           "error_estimates", "expected_work", "pilot_lanes", "pilot_solver", "run_overhead", "run_pilot", "screen_lanes",
           "steepest_lanes", "step_ladder", "step_overhead", "substeps", "with_payback"]


@dataclasses.dataclass(frozen=True)
class Accuracy:
    """What `accuracy=` asks (a number is `Accuracy(number)`).

    Attributes:
        tolerance: absolute tolerance on each quantity, in its SI unit.
        safety: the chosen step's estimated error is at most `safety` x
            `tolerance` (default 0.25; module doc).
        lanes: pilot lanes at most (default 9).
        coarsest: the largest step tried, in units of the solver's default
            step (default 8).
        max_halvings: ladder steps at most beyond the first (default 8: down to
            h_0 / 256).
        refinements: bisections between the chosen rung and the failed rung
            above it (module doc, step 5; default 2, 0 for rungs only).
        payback: weigh the pilot's cost against what it could save and take
            the default step where it cannot repay (module doc, step 6;
            default True); False runs the pilot regardless, so that its
            estimate always checks the step.
        screen: lanes run at the two coarsest rungs to find where the step
            error is largest between the pilot lanes (module doc, step 1b;
            default 64, 0 for none).
        steep_lanes: screen lanes kept in the pilot beyond its own, those of
            the largest difference between the two coarsest rungs (default 6).

    Example:
        ```python
        # the largest step that a pilot estimates to keep the final near and
        # transmitted shares of E_in (simulate's default accuracy_of) within 1e-3
        setup = jg.presets.fig2()
        # one run cannot repay a pilot of three runs: payback=False runs it regardless
        acc = jg.Accuracy(1e-3, safety=0.25, payback=False)
        sol = jg.simulate(setup, 3e-4, save_every=1e-5, accuracy=acc)
        print(f"dt = {sol.dt:.3g} s, against the default {jg.choose_dt(setup):.3g} s")
        assert max(sol.pilot.estimate.values()) <= acc.safety * acc.tolerance
        ```
    """

    tolerance: float
    safety: float = 0.25
    lanes: int = 9
    coarsest: float = 8.0
    max_halvings: int = 8
    refinements: int = 2
    payback: bool = True
    screen: int = 64
    steep_lanes: int = 6

    def __post_init__(self):
        for name in ("tolerance", "safety", "coarsest"):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(x) or not x > 0:
                raise ValueError(f"accuracy: {name} must be a positive finite number, got {x!r}")
        if not self.safety <= 1:
            raise ValueError(f"accuracy: safety must be in (0, 1], got {self.safety!r}")
        for name, lowest in (("lanes", 1), ("max_halvings", 2), ("refinements", 0),
                             ("screen", 0), ("steep_lanes", 0)):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < lowest:
                raise ValueError(f"accuracy: {name} must be an integer >= {lowest}, got {x!r}")
        if not isinstance(self.payback, (bool, np.bool_)):
            raise ValueError(f"accuracy: payback must be True or False, got {self.payback!r}")


def as_accuracy(accuracy, dt=None) -> Accuracy | None:
    """None, an `Accuracy`, or a positive number (the tolerance) -> Accuracy or
    None. `dt`: the caller's explicit step, refused beside an accuracy (which
    chooses the step)."""
    if accuracy is not None and dt is not None:
        raise ValueError("give dt= or accuracy=, not both: accuracy chooses the step")
    if accuracy is None or isinstance(accuracy, Accuracy):
        return accuracy
    if isinstance(accuracy, (bool, np.bool_)):
        raise ValueError(f"accuracy must be a positive number (an absolute tolerance), got {accuracy!r}")
    try:
        tol = float(accuracy)
    except (TypeError, ValueError):
        raise ValueError(f"accuracy must be a positive number (an absolute tolerance) or jaxgran.Accuracy, "
                         f"got {accuracy!r}") from None
    return Accuracy(tol)


def pilot_solver(solver, what: str = "solver"):
    """The fixed-step splitting class of `solver` (a name or an instance), or
    ValueError: a pilot chooses a fixed step, which adaptive solvers do not
    take. `what`: the argument's name in the message."""
    from .solvers import FIXED_STEP, solver_name

    name = solver_name(solver)
    if name not in FIXED_STEP:
        raise ValueError(f"accuracy= chooses a fixed step: give {what}='pefrl' or 'verlet' (the adaptive solver "
                         f"{name!r} takes rtol/atol instead)")
    return FIXED_STEP[name]


@dataclasses.dataclass(frozen=True)
class PilotReport:
    """What the pilot measured (hashable: a `Solution` may carry it).

    Attributes:
        tolerance, safety: as asked.
        dt: the chosen step, s.
        steps: the steps run, s: the ladder's, coarsest first, then the
            steps between two rungs that were tried, in order (module doc,
            step 5).
        errors: ((quantity, (estimated error at each step, the largest over
            the pilot lanes; inf where a lane failed)), ...).
        orders: ((quantity, smallest observed order over the lanes), ...).
        lanes: the pilot lanes (indices into the caller's lanes).
        solves: simulations run; seconds: wall time of the pilot.
        derivative: whether derivatives were among the quantities.
        estimates: ((quantity, estimated error at `dt`), ...); empty where
            the pilot was skipped, or stopped with the default step taken on
            the error model's word.
        note: why the default step was taken instead of a pilot's (module
            doc, step 6), else "".
        default_dt: the default step the payback weighed against, as the run
            takes it (rounded to divide the save interval), s (None without one).

    Example:
        ```python
        acc = jg.Accuracy(1e-3, payback=False)     # one run: a pilot could not repay its cost
        sol = jg.simulate(jg.presets.fig2(), 3e-4, save_every=1e-5, accuracy=acc)
        report = sol.pilot                         # what the pilot measured
        print(report)                              # one line: the step chosen and what it cost
        print({q: f"{e:.1e}" for q, e in report.estimate.items()})   # errors at dt (shares of E_in)
        assert jg.PilotReport.from_dict(report.as_dict()) == report  # as saved results keep it
        ```
    """

    tolerance: float
    safety: float
    dt: float
    steps: tuple
    errors: tuple
    orders: tuple
    lanes: tuple
    solves: int
    seconds: float
    derivative: bool
    estimates: tuple = ()
    note: str = ""
    default_dt: float | None = None

    @property
    def estimate(self) -> dict:
        """{quantity: estimated error at the chosen step}."""
        return dict(self.estimates)

    def as_dict(self) -> dict:
        """Plain JSON-able form (for metadata)."""
        return {"tolerance": self.tolerance, "safety": self.safety, "dt": self.dt, "steps": list(self.steps),
                "estimate": self.estimate, "errors": {k: list(v) for k, v in self.errors},
                "orders": dict(self.orders), "lanes": list(self.lanes), "solves": self.solves,
                "seconds": self.seconds, "derivative": self.derivative, "note": self.note,
                "default_dt": self.default_dt}

    @classmethod
    def from_dict(cls, d: dict) -> "PilotReport":
        """The report of its `as_dict()` (a saved result's metadata)."""
        est = d.get("estimate", {})
        return cls(tolerance=d["tolerance"], safety=d["safety"], dt=d["dt"], steps=tuple(d["steps"]),
                   errors=tuple((k, tuple(float(x) if x is not None else float("inf") for x in v))
                                for k, v in d["errors"].items()),
                   orders=tuple(d["orders"].items()), lanes=tuple(d["lanes"]), solves=d["solves"],
                   seconds=d["seconds"], derivative=d["derivative"], estimates=tuple(est.items()),
                   note=d.get("note", ""), default_dt=d.get("default_dt"))

    def __str__(self) -> str:
        return describe(self.as_dict())


def describe(report: dict) -> str:
    """One line on a pilot, from its report (`PilotReport.as_dict()`, as a
    result's metadata keeps it)."""
    note = report.get("note", "")
    if not report["steps"]:
        return f"accuracy {report['tolerance']:g}: dt = {report['dt']:.4g} s, the default step: {note}"
    est = report["estimate"]
    out = (f"accuracy {report['tolerance']:g}: dt = {report['dt']:.4g} s from a pilot of {len(report['lanes'])} "
           f"lane(s) at {len(report['steps'])} steps ({report['solves']} solves, {report['seconds']:.1f} s)")
    if est:
        out += f"; estimated error {max(est.values()):.2g} at that step"
    return out + (f"; {note}" if note else "")


def pilot_lanes(stacked, most: int, extra: np.ndarray | None = None) -> np.ndarray:
    """Indices of the pilot lanes of a stacked set-up (every leaf has a leading
    lane axis): for each varying leaf, the lanes of its smallest and largest
    value; the lanes in `extra` (e.g. the stiffest contact); then evenly
    spaced lanes, up to `most` in all (the extremes first: they are where the
    forces are largest or smallest)."""
    leaves = [np.asarray(x) for x in jax.tree_util.tree_leaves(stacked)]
    n = leaves[0].shape[0] if leaves and leaves[0].ndim else 1
    picks = []
    for x in leaves:
        flat = x.reshape(n, -1).astype(float)
        if flat.size and np.any(flat != flat[:1]):
            m = flat.mean(axis=1)
            picks += [int(np.argmin(m)), int(np.argmax(m))]
    if extra is not None:
        picks += [int(i) for i in np.ravel(extra)]
    picks += [int(i) for i in np.linspace(0, n - 1, max(most, 2)).round()]
    out = []
    for i in picks:
        if i not in out:
            out.append(i)
    return np.asarray(sorted(out[:max(most, 1)]), dtype=int)


def screen_lanes(n: int, pilot, size: int) -> np.ndarray:
    """The screen of a pool of `n` lanes (module doc, step 1b): the `pilot`
    lanes and evenly spaced lanes, `size` in all at most (every lane where
    `n` <= `size`), sorted."""
    pilot = np.asarray(pilot, dtype=int)
    if n <= size:
        return np.arange(n)
    extra = np.setdiff1d(np.linspace(0, n - 1, size).round().astype(int), pilot)
    return np.union1d(pilot, extra[np.linspace(0, extra.size - 1, max(0, min(extra.size, size - pilot.size)))
                                   .round().astype(int)] if extra.size else extra)


def steepest_lanes(coarse: dict, finer: dict, ok, fixed, most: int) -> np.ndarray:
    """Positions in the screen kept for the finer rungs (module doc, step
    1b): the `fixed` positions (the pilot's own lanes), then the `most` others
    of the largest |Q_0 - Q_1| over the quantities (`coarse`, `finer`: the two
    coarsest rungs' {quantity: (S, ...)}; a lane failed there, `ok` False,
    first), sorted."""
    fixed = np.asarray(fixed, dtype=int)
    ok = np.asarray(ok, bool).reshape(-1)
    d = np.zeros(ok.size)
    for name, v in coarse.items():
        x = np.abs(np.asarray(v, float) - np.asarray(finer[name], float)).reshape(ok.size, -1).max(axis=1)
        d = np.maximum(d, np.where(np.isfinite(x), x, np.inf))
    d = np.where(ok, d, np.inf)
    rest = np.setdiff1d(np.arange(ok.size), fixed)
    top = rest[np.argsort(-d[rest], kind="stable")[:max(0, most)]]
    return np.union1d(fixed, top)


def step_ladder(save_every: float, largest: float, halvings: int) -> list[float]:
    """h_0 = save_every / k, k the smallest integer with h_0 <= `largest`, then
    h_0 / 2, h_0 / 4, ... (`halvings` more): every step divides the save interval."""
    k = max(1, math.ceil(save_every / largest * (1 - 1e-12)))
    return [save_every / (k * 2**j) for j in range(halvings + 1)]


def error_estimates(values: list[np.ndarray], ok: list[np.ndarray], order: int):
    """Richardson's estimate (module doc, step 3) for one quantity.

    Args:
        values: per step (coarsest first), the quantity on each pilot lane:
            (lanes,) or (lanes, ...) for an array quantity (each element is
            estimated on its own).
        ok: per step, which lanes succeeded, (lanes,).
        order: the solver's order p.

    Returns:
        (errors: (n_steps, lanes, ...) estimated errors, orders: (lanes, ...)
        observed q).
    """
    Q = np.asarray(values, dtype=float)
    ok = np.asarray(ok, bool)
    good = ok.reshape(ok.shape + (1,) * (Q.ndim - 2)) & np.isfinite(Q)
    n = Q.shape[0]
    d = np.abs(np.diff(Q, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.log2(d[-2] / d[-1])
    q = np.where(d[-1] == 0, order, np.where(np.isfinite(q), q, 1.0))
    q = np.clip(q, 1.0, order)
    e = np.empty_like(Q)
    e[-1] = d[-1] / (2.0**q - 1.0)
    for j in range(n - 2, -1, -1):
        e[j] = d[j] + e[j + 1]
    # a failure at a step spoils that step's estimate and every coarser one,
    # and the Richardson estimate needs the finest three
    bad = ~good
    spoiled = np.flip(np.logical_or.accumulate(np.flip(bad, axis=0), axis=0), axis=0)
    spoiled[: n] |= np.any(bad[n - 3:], axis=0)
    e[spoiled] = np.inf
    return e, q


def substeps(save_every: float, h: float) -> int:
    """Sub-steps per save interval at the step `h`, as the run rounds them
    (`make_config`: the step is rounded down to divide the interval)."""
    return max(1, math.ceil(save_every / h - 1e-9))


@dataclasses.dataclass(frozen=True)
class Payback:
    """What the pilot weighs its cost against (module doc, step 6), every
    cost in lane-steps of the main run (the time of one lane's sub-step
    there) per save interval: every run goes to the same t_end.

    Attributes:
        default_dt: the main run's default step, s (the step taken when the
            pilot cannot repay).
        work: the main run's work in lane-runs to t_end (its lanes x the
            solves each runs), as the caller knows it (a lower bound).
        save_every: the save interval, s (steps are counted per interval).
        overhead: the per-step work of a run that does not grow with its
            lanes, in lanes' worth: `step_overhead(bodies)`.
        save_cost: a lane's work at each save (the fields saved and the
            observables folded in), in lane-steps: `LANE_SAVE_COST`. The
            main run's does not change with its step, so it saves nothing.
        run_overhead: a pilot run's work per save interval that grows with
            neither its lanes nor its steps (the call, the loop's per-save
            bookkeeping), in lane-steps: `run_overhead(bodies)`.
    """

    default_dt: float
    work: float
    save_every: float
    overhead: float = 0.0
    save_cost: float = 0.0
    run_overhead: float = 0.0

    @property
    def n_default(self) -> int:
        """Sub-steps per save interval at the default step."""
        return substeps(self.save_every, self.default_dt)

    @property
    def run_dt(self) -> float:
        """The step the main run takes at the default: `default_dt` rounded
        down to divide the save interval, s."""
        return self.save_every / self.n_default

    def saving(self, h: float) -> float:
        """Lane-steps per save interval that the main run at `h` saves against
        the default step (negative where `h` is finer): (work + overhead)
        (n_default - n_h)."""
        return (self.work + self.overhead) * (self.n_default - substeps(self.save_every, h))

    def cost(self, lanes: int, n: int) -> float:
        """Lane-steps per save interval of one pilot run of `lanes` lanes at
        `n` sub-steps per save: n (lanes + overhead) + lanes save_cost +
        run_overhead (measured: `STEP_OVERHEAD_LANE_BODIES`)."""
        return n * (lanes + self.overhead) + lanes * self.save_cost + self.run_overhead


#: The pilot's costs (`Payback.cost`), fitted to its program's time on 15 and
#: 64 lanes at 1, 2, 4 and 8 sub-steps per save, in lane-steps of the main
#: run (the slope of the default 1024-lane sweep's time between its step and
#: half of it), by `python -m benchmarks.accuracy_bench --pilot-cost` on both
#: payback rows (fig2 without gravity, 43 bodies, PEFRL, the near share at
#: 1 ms saved every 1 us), 3 runs of 3-5 interleaved rounds each on 2 cores
#: shared with a test suite (load 2-4), the medians of the rows: per lane-step
#: 0.74..0.99 (the pilot's loop is the main run's: 1 is counted), per
#: lane-save 0.53..1.18 (0.7 counted), per step 1.4..3.2 lanes' worth (2),
#: per run 21..34 lane-steps per save interval (25; single rounds spread
#: 0.3..2.4, 0..18 and 11..50). Per step and per run, a fixed time: in lanes'
#: worth they shrink as a lane's step grows with the bodies. Timed apart (15
#: lanes, t_end 0.1 ms against 1 ms), a call costs 1.0 ms (0.6 of it putting
#: the lanes on the device) and the loop 1.5 us per save, about 10 lane-steps
#: per save interval: the linear fit's 25 makes a small run's cost up to ~30 %
#: high, on the side of taking the default. Before the pilot
#: reduced in the loop with one unbatched sub-step count (it stored every
#: field at every save, and selected every lane's state at every sub-step),
#: the same fit gave 1.4 per lane-step, 1.9 per lane-save, 13 per step and 35
#: per run: the screen's 64 lanes at 1 and 2 sub-steps per save took 2.6x
#: their lane-steps.
STEP_OVERHEAD_LANE_BODIES = 86.0
RUN_OVERHEAD_LANE_BODIES = 1075.0
#: A lane's work at each save in its lane-steps (PEFRL, fig2's fields
#: segment_energy and energy_error), measured as above.
LANE_SAVE_COST = 0.7


def step_overhead(bodies: int) -> float:
    """`Payback.overhead` for a chain of `bodies` bodies, in lanes' worth: the
    loop's fixed cost per step against a lane's, which grows with the bodies."""
    return STEP_OVERHEAD_LANE_BODIES / max(int(bodies), 1)


def run_overhead(bodies: int) -> float:
    """`Payback.run_overhead` for a chain of `bodies` bodies, in lane-steps per
    save interval (`RUN_OVERHEAD_LANE_BODIES`)."""
    return RUN_OVERHEAD_LANE_BODIES / max(int(bodies), 1)


_PAYBACK: contextvars.ContextVar = contextvars.ContextVar("jaxgran_pilot_payback", default=None)
_WORK: contextvars.ContextVar = contextvars.ContextVar("jaxgran_main_work", default=None)


@contextlib.contextmanager
def with_payback(payback: Payback | None):
    """Within this context, `choose_step` weighs its cost against `payback`
    (the front door, `jaxgran.integrate.prepare`, sets it around the pilot)."""
    token = _PAYBACK.set(payback)
    try:
        yield
    finally:
        _PAYBACK.reset(token)


@contextlib.contextmanager
def expected_work(work: float):
    """Within this context, the front door counts the main run's work as
    `work` lane-runs (a workflow that runs many solves, `optimise` and `fit`,
    says how many), instead of its lane count."""
    token = _WORK.set(float(work))
    try:
        yield
    finally:
        _WORK.reset(token)


def main_work() -> float | None:
    """The work set by `expected_work`, or None."""
    return _WORK.get()


def _skipped(accuracy: Accuracy, payback: Payback, lanes, derivative: bool, note: str, t0: float) -> PilotReport:
    return PilotReport(tolerance=float(accuracy.tolerance), safety=float(accuracy.safety),
                       dt=float(payback.run_dt), steps=(), errors=(), orders=(),
                       lanes=tuple(int(i) for i in lanes), solves=0, seconds=time.perf_counter() - t0,
                       derivative=bool(derivative), note=note, default_dt=float(payback.run_dt))


@dataclasses.dataclass(frozen=True)
class Screen:
    """The screen of a pilot (module doc, step 1b), as `run_pilot` takes it.

    Attributes:
        evaluate: as `run_pilot`'s, on the screen's lanes.
        lanes: the screen's lanes (indices into the caller's lanes), sorted.
        fixed: the positions in `lanes` of the pilot's own lanes.
        keep: screen lanes kept beyond the pilot's own.
        narrow: positions in `lanes` -> the `evaluate` of those lanes.
    """

    evaluate: Callable
    lanes: np.ndarray
    fixed: np.ndarray
    keep: int
    narrow: Callable


def run_pilot(
    evaluate: Callable[[list], list],
    ladder: list[float],
    accuracy: Accuracy,
    order: int,
    *,
    lanes,
    derivative: bool = False,
    refine: Callable[[float, float], float | None] | None = None,
    payback: Payback | None = None,
    screen: Screen | None = None,
) -> PilotReport:
    """Run the pilot (module doc): `evaluate([h]) -> [({quantity: (L,)
    values}, (L,) ok)]` on the pilot lanes at one step h (one step per call:
    a batched loop would run every lane to the finest step's count); steps
    from `ladder` (coarsest first), at least three. `refine(h, above)`: a
    step between a step h taken and a failed step above it, tried up to
    `accuracy.refinements` times (step 5 of the module doc); None: rungs
    only. `payback`: the main run's default step and work, against which
    the pilot weighs its cost (step 6; None, or `accuracy.payback` False:
    the full pilot). `screen`: lanes run at the two coarsest rungs, of which
    the pilot's own and those of the largest difference between them go on
    (step 1b; None: the pilot's lanes only). Raises ValueError when no step
    of the ladder meets the tolerance."""
    t0 = time.perf_counter()
    target = accuracy.safety * accuracy.tolerance
    steps: list[float] = []
    vals: list[dict] = []
    oks: list[np.ndarray] = []
    if len(ladder) < 3:
        raise ValueError("the pilot needs at least three steps")
    pb = payback if accuracy.payback else None
    k = max(1, len(lanes))
    use = screen is not None and len(screen.lanes) > len(lanes)
    if use:
        s_w, k_w = len(screen.lanes), min(len(screen.lanes), len(screen.fixed) + int(screen.keep))
    if pb is not None and not derivative:
        # derivatives converge more slowly than values, and their default step has no error contract
        # (the values' keeps |energy_error| < 1e-5): a pilot for derivatives always measures its step
        sub = [substeps(pb.save_every, h) for h in ladder[:3]]
        least, most = sum(pb.cost(k, n) for n in sub), pb.saving(ladder[0])
        if use:
            with_screen = pb.cost(s_w, sub[0]) + pb.cost(s_w, sub[1]) + pb.cost(k_w, sub[2])
            if with_screen < most:
                least = with_screen
            else:  # a screen that cannot repay is not run: the pilot's own lanes only
                use = False
        if least >= most:
            return _skipped(accuracy, pb, lanes, derivative, (
                f"pilot skipped: its least cost, {k} lane(s) at {'+'.join(map(str, sub))} sub-steps per save over "
                f"its first three steps = {least:.4g} lane-steps (with {pb.overhead:.3g} lanes' worth per step, "
                f"{pb.save_cost:.3g} lane-steps per lane-save and {pb.run_overhead:.3g} per run: Payback.cost), is "
                f"not below the most it could save, ({pb.work:g} lane-run(s) + {pb.overhead:.3g}) x "
                f"({pb.n_default} - {sub[0]}) sub-steps = {most:.4g}; the default step's error is not estimated "
                f"(Accuracy(payback=False) runs the pilot regardless)"), t0)
    extra_solves = 0  # the screen's lanes dropped after the two coarsest rungs
    spent = 0.0  # lane-steps per save interval of the runs so far (Payback.cost)

    def solve(h):
        # one run of the current lanes (`evaluate`, k of them) at h, counted
        nonlocal spent
        if pb is not None:
            spent += pb.cost(k, substeps(pb.save_every, h))
        return evaluate([h])[0]

    if use:
        evaluate, lanes, k = screen.evaluate, np.asarray(screen.lanes), s_w
    errors = orders = per_lane = q_lane = None
    chosen = None
    probe = None  # (the default step, {quantity: its estimate}) once run beside the ladder
    note = ""
    for h in ladder:
        if pb is not None and len(steps) >= 3:
            # every rung so far failed: is the next one worth its cost?
            n_next, n_last = substeps(pb.save_every, h), substeps(pb.save_every, steps[-1])
            if pb.cost(k, n_next) >= pb.saving(h) and pb.n_default > n_last:
                model = {name: float(np.max(per_lane[name][-1] * (n_last / pb.n_default) ** q_lane[name]))
                         for name in per_lane}
                if max(model.values()) <= target:
                    note = (f"stopped after {len(steps)} steps: the next, {h:.3g} s, would cost {pb.cost(k, n_next):.4g} "
                            f"lane-steps against at most {max(pb.saving(h), 0):.4g} saved, and the error model puts "
                            f"the default step's error at {max(model.values()):.2g} (the finest estimate x "
                            f"(h_default / {steps[-1]:.3g} s)^q), within the target {target:.2g}: the default step")
                    return PilotReport(
                        estimates=tuple(model.items()), tolerance=float(accuracy.tolerance),
                        safety=float(accuracy.safety), dt=float(pb.run_dt), steps=tuple(steps),
                        errors=tuple((n, tuple(float(x) for x in v)) for n, v in errors.items()),
                        orders=tuple(orders.items()), lanes=tuple(int(i) for i in lanes),
                        solves=k * len(steps) + extra_solves,
                        seconds=time.perf_counter() - t0, derivative=bool(derivative), note=note,
                        default_dt=float(pb.run_dt))
            if probe is None and n_next > pb.n_default > n_last:
                # the next rung is finer than the default, which could not be cleared by the model: run the
                # default itself, its error Richardson's from the last rung at their ratio r, |Q_d - Q_last| /
                # (r^q - 1), q the observed order; where it meets the target, it is the step
                got, ok = solve(pb.run_dt)
                ok = np.asarray(ok, bool).reshape(-1)
                r = pb.n_default / n_last
                probe = (pb.run_dt, {}, (got, ok))
                for name in vals[0]:
                    v = np.asarray(got[name], dtype=float)
                    e = np.abs(v - vals[-1][name]) / (r ** q_lane[name] - 1.0)
                    bad = ~(ok.reshape(ok.shape + (1,) * (v.ndim - 1)) & oks[-1].reshape(ok.shape + (1,) * (v.ndim - 1))
                            & np.isfinite(e))
                    probe[1][name] = float(np.max(np.where(bad, np.inf, e)))
                if max(probe[1].values()) <= target:
                    note = (f"the default step run after {len(steps)} steps (the next, {h:.3g} s, is finer): its "
                            f"error from the last, |Q_default - Q({steps[-1]:.3g} s)| / (r^q - 1) with r = "
                            f"{r:.3g}, is {max(probe[1].values()):.2g}, within the target {target:.2g}")
                    return PilotReport(
                        estimates=tuple(probe[1].items()), tolerance=float(accuracy.tolerance),
                        safety=float(accuracy.safety), dt=float(pb.run_dt), steps=(*steps, pb.run_dt),
                        errors=tuple((n, (*(float(x) for x in v), probe[1][n])) for n, v in errors.items()),
                        orders=tuple(orders.items()), lanes=tuple(int(i) for i in lanes),
                        solves=k * (len(steps) + 1) + extra_solves, seconds=time.perf_counter() - t0, derivative=bool(derivative),
                        note=note, default_dt=float(pb.run_dt))
        got, ok = solve(h)
        steps.append(h)
        vals.append({k_: np.asarray(v, dtype=float) for k_, v in got.items()})
        oks.append(np.asarray(ok, bool).reshape(-1))
        if use and len(steps) == 2:
            # step 1b: the pilot goes on with its own lanes and the screen's of the largest |Q_0 - Q_1|
            pos = steepest_lanes(vals[0], vals[1], oks[0] & oks[1], screen.fixed, int(screen.keep))
            extra_solves = 2 * (s_w - pos.size)
            vals = [{q: v[pos] for q, v in d.items()} for d in vals]
            oks = [o[pos] for o in oks]
            evaluate, lanes, k = screen.narrow(pos), np.asarray(screen.lanes)[pos], pos.size
        if len(steps) < 3:
            continue
        errors, orders, per_lane, q_lane = {}, {}, {}, {}
        for name in vals[0]:
            e, q = error_estimates([v[name] for v in vals], oks, order)
            per_lane[name] = e
            q_lane[name] = q
            errors[name] = e.reshape(e.shape[0], -1).max(axis=1)
            orders[name] = float(q.min())
        worst = np.max(np.stack(list(errors.values())), axis=0)
        meets = np.flatnonzero(worst <= target)
        if meets.size:
            j = int(meets[0])
            chosen = steps[j]
            break
    n_lanes = len(oks[0]) if oks else 0
    if chosen is None:
        detail = "" if errors is None else ", ".join(f"{k_}: {v[-1]:.2g}" for k_, v in errors.items())
        raise ValueError(
            f"accuracy {accuracy.tolerance:g} was not reached by the pilot down to dt = {steps[-1]:.3g} s "
            f"(estimated errors at that step: {detail}): ask for a looser accuracy, or give dt= explicitly")
    at_dt = {k_: float(v[j]) for k_, v in errors.items()}
    probe_listed = False
    if j > 0 and refine is not None:
        # the rung above failed: bisect the gap in log h, each try run on the pilot lanes and
        # bounded through a step already taken (the rung h_j, and the last step taken)
        taken = [(vals[j], {k_: per_lane[k_][j] for k_ in per_lane})]
        above = steps[j - 1]
        for _ in range(accuracy.refinements):
            h = refine(chosen, above)
            if pb is not None and h is not None and h < pb.run_dt < above and pb.run_dt not in steps:
                h = pb.run_dt  # a try finer than the default cannot beat it: the default, in the gap, instead
            if h is None or not chosen < h < above or h in steps:
                break
            if pb is not None:
                n_h = substeps(pb.save_every, h)
                gain = (pb.work + pb.overhead) * (substeps(pb.save_every, chosen) - n_h)
                if pb.cost(k, n_h) >= gain:
                    note = (f"no bisection: a try at {h:.3g} s would cost {pb.cost(k, n_h):.4g} lane-steps against "
                            f"at most {gain:.4g} saved")
                    break
            if probe is not None and h == probe[0]:
                (got, ok), probe_listed = probe[2], True  # run already: bounded now through the rung
            else:
                got, ok = solve(h)
            ok = np.asarray(ok, bool).reshape(-1)
            mid, lane_bounds = {}, {}
            for name in vals[0]:
                v = np.asarray(got[name], dtype=float)
                e = np.min([np.abs(v - q[name]) + eq[name] for q, eq in taken], axis=0)
                bad = ~(ok.reshape(ok.shape + (1,) * (v.ndim - 1)) & np.isfinite(e))
                lane_bounds[name] = np.where(bad, np.inf, e)
                mid[name] = float(np.max(lane_bounds[name]))
            steps.append(h)
            errors = {k_: np.append(v, mid[k_]) for k_, v in errors.items()}
            if max(mid.values()) <= target:
                chosen, at_dt = h, mid
                taken = taken[:1] + [({k_: np.asarray(got[k_], dtype=float) for k_ in vals[0]}, lane_bounds)]
            else:
                above = h
    if probe is not None and not probe_listed:  # the default, run beside the ladder, missed: listed last
        steps.append(probe[0])
        errors = {k_: np.append(v, probe[1][k_]) for k_, v in errors.items()}
    dt = float(chosen)
    if pb is not None:
        n_run = spent
        n_chosen = substeps(pb.save_every, chosen)
        if n_chosen == pb.n_default:
            dt = float(pb.run_dt)  # the same sub-steps: the default run, bit for bit
            note = "; ".join(x for x in (note, (f"the step chosen is the default's ({n_chosen} sub-steps per save): "
                                                f"the default step, the pilot's {n_run:.4g} lane-steps not repaid"))
                             if x)
        elif n_chosen > pb.n_default:
            note = "; ".join(x for x in (note, (f"the default step ({pb.n_default} sub-steps per save) misses the "
                                                f"target: a finer step, {n_chosen} per save")) if x)
        else:
            saved = pb.saving(chosen)
            note = "; ".join(x for x in (note, f"saves {saved:.4g} lane-steps per save for the pilot's {n_run:.4g}"
                                          + ("" if saved > n_run else " (not repaid)")) if x)
    return PilotReport(
        estimates=tuple(at_dt.items()),
        tolerance=float(accuracy.tolerance), safety=float(accuracy.safety), dt=dt, steps=tuple(steps),
        errors=tuple((k_, tuple(float(x) for x in v)) for k_, v in errors.items()),
        orders=tuple(orders.items()), lanes=tuple(int(i) for i in lanes), solves=n_lanes * len(steps) + extra_solves,
        seconds=time.perf_counter() - t0, derivative=bool(derivative), note=note,
        default_dt=None if pb is None else float(pb.run_dt),
    )


def between(save_every: float):
    """The `refine` rule of `choose_step`: the step nearest the geometric mean
    of a step h taken and a failed step above it that still divides
    `save_every` (rounded to a whole number of steps per save)."""
    def mid(h, above):
        n = max(1, round(save_every / math.sqrt(h * above)))
        return save_every / n
    return mid


def choose_step(program, lanes_setup, lanes, *, save_every: float, largest: float, accuracy: Accuracy, order: int,
                derivative: bool = False, pool=None) -> PilotReport:
    """The pilot on a stacked set-up of K pilot lanes.

    `program(stacked, substeps) -> ({quantity: (M, ...) values}, (M,) ok)` runs M
    lanes (`lanes_setup`, any pytree whose leaves have K rows, repeated once per
    step asked), each with its own traced sub-step count per save interval (one
    compiled program for every step of the ladder), one step at a time.
    `lanes`: the pilot lanes' indices, for the report. `pool`: the caller's
    stacked set-up of every lane, the same pytree as `lanes_setup`, which
    `lanes` index; the screen draws from it (module doc, step 1b; None: no
    screen). Steps: `step_ladder(save_every,
    largest, accuracy.max_halvings)`. Within `with_payback`, the pilot
    weighs its cost against the main run's (module doc, step 6).
    """
    def runner(rows):
        k = int(np.shape(jax.tree_util.tree_leaves(rows)[0])[0])

        def evaluate(hs):
            n = np.repeat([round(save_every / h) for h in hs], k)
            both = jax.tree_util.tree_map(lambda x: np.concatenate([np.asarray(x)] * len(hs)), rows)
            vals, ok = program(both, n)
            ok = np.asarray(ok).reshape(len(hs), k)
            vals = {q: np.asarray(v).reshape((len(hs), k) + np.shape(v)[1:]) for q, v in vals.items()}
            return [({q: v[j] for q, v in vals.items()}, ok[j]) for j in range(len(hs))]
        return evaluate

    evaluate = runner(lanes_setup)
    screen = None
    if pool is not None and accuracy.screen and accuracy.steep_lanes and not derivative \
            and jax.tree_util.tree_structure(pool) == jax.tree_util.tree_structure(lanes_setup):
        # step 1b: the screen is drawn from the caller's lanes, of which `lanes_setup` holds the pilot's
        n_pool = int(np.shape(jax.tree_util.tree_leaves(pool)[0])[0])
        idx = np.asarray(lanes, dtype=int)
        scr = screen_lanes(n_pool, idx, max(int(accuracy.screen), idx.size))
        if scr.size > idx.size:
            def rows(at):
                return jax.tree_util.tree_map(lambda x: np.asarray(x)[at], pool)
            screen = Screen(evaluate=runner(rows(scr)), lanes=scr, fixed=np.searchsorted(scr, idx),
                            keep=int(accuracy.steep_lanes), narrow=lambda pos: runner(rows(scr[pos])))

    ladder = step_ladder(save_every, largest, accuracy.max_halvings)
    pb = _PAYBACK.get()
    if pb is not None and not math.isclose(pb.save_every, save_every, rel_tol=1e-12):
        pb = None  # not this run's save interval: no payback known
    return run_pilot(evaluate, ladder, accuracy, order, lanes=lanes, derivative=derivative,
                     refine=between(save_every), payback=pb, screen=screen)
