"""What a run will cost, worked out before any tracing or compiling, and the
limits beyond which jaxgran refuses to start.

`estimate(setup, cfg, lanes)` counts the steps, the force evaluations, the
bytes of the saved fields, of the state and of the output file, and guesses
the wall time from a measured cost per body-force evaluation. Everything is
arithmetic on the static configuration: it costs microseconds.

Limits (module constants; the messages say how to go beyond each):

* `MAX_FIXED_STEPS`: fixed steps (substeps) of one run of a fixed-step solver,
  1e9. `make_config` refuses more, or more than an explicit `max_steps`
  (a larger one allows it), before any work.
  `dt = 1e-15` on fig2 asks for ~1e12 steps and is refused at once.
* `MEMORY_LIMIT`: bytes of the saved fields of one run (one lane), 4 GB.
  `make_config(memory_limit=...)` raises or lowers it for one call.
* `jaxgran.model.chain.MAX_BEADS`: beads in one `Setup`, 1e6, checked before any
  array of that size is allocated.

Notes: the command line prints `str(estimate)` to stderr before a run that is
large (`Estimate.large`: over `LARGE_SECONDS` or `LARGE_BYTES`).
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from .solution import floats_per_save
from .solvers import FIXED_STEP

MAX_FIXED_STEPS = 10**9
MEMORY_LIMIT = 4e9
LARGE_SECONDS = 10.0
LARGE_BYTES = 100e6

# Force evaluations per step of each solver.
FORCE_EVALS = {"verlet": 1, "pefrl": 4, "tsit5": 6, "dopri5": 6, "dopri8": 12}
# Rough costs on one CPU core, measured on fig2 (43 bodies, PEFRL, float64):
# ~5 ns per body-force evaluation on long runs with sparse saves (t_end = 20 ms,
# a save every 0.1 ms: 75 400 steps in 0.068 s), and the saves themselves, whose
# fields are computed at every save: ~50 ns per saved float (the default 1 us
# saves of a 1 ms run spend most of its 0.024 s there). Good to a factor ~3.
FORCE_EVAL_S = 5e-9
SAVED_FLOAT_S = 50e-9


def format_bytes(n: float) -> str:
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def format_seconds(s: float) -> str:
    if s >= 3600:
        return f"{s / 3600:.3g} h"
    if s >= 60:
        return f"{s / 60:.3g} min"
    return f"{s:.2g} s"


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The cost of a run, per lane and in all.

    Attributes:
        steps: steps of one lane: fixed steps (substeps) for a fixed-step
            solver; for an adaptive one, its max_steps (an upper bound).
        adaptive: whether `steps` is only the bound of an adaptive solver.
        force_evals: force evaluations of one lane (steps x evaluations per step).
        n_bodies: bodies (striker and beads).
        n_saves: save times.
        lanes: runs (1 for `simulate`).
        saved_bytes: bytes of the saved fields of one lane (n_saves x floats
            per save x 8), the arrays a `Solution` holds; 0 when the
            observables are reduced in the loop (`SolveConfig.in_loop`: the
            fields are computed at every save, and folded in, not kept).
        state_bytes: bytes of one lane's state (u, v and, when damped, W).
        output_bytes: bytes of the output file, before compression.
        seconds: rough wall time on one CPU core (`FORCE_EVAL_S`, `SAVED_FLOAT_S`).
    """

    steps: int
    adaptive: bool
    force_evals: int
    n_bodies: int
    n_saves: int
    lanes: int
    saved_bytes: int
    state_bytes: int
    output_bytes: int
    seconds: float

    @property
    def large(self) -> bool:
        """Over `LARGE_SECONDS` of work or `LARGE_BYTES` of saves or output."""
        return (self.seconds > LARGE_SECONDS or self.saved_bytes > LARGE_BYTES
                or self.output_bytes > LARGE_BYTES)

    def __str__(self) -> str:
        steps = f"{'<= ' if self.adaptive else ''}{self.steps:,} steps x {self.n_bodies:,} bodies"
        lanes = f" x {self.lanes:,} lanes" if self.lanes != 1 else ""
        per = " per lane" if self.lanes != 1 else " per run"
        return (f"estimate: {steps}{lanes}, saves {format_bytes(self.saved_bytes)}{per}, "
                f"writes ~{format_bytes(self.output_bytes)}, ~{format_seconds(self.seconds)}")


def fixed_steps(cfg) -> int:
    """Fixed steps (substeps) of one run of a fixed-step `cfg`: save intervals x substeps."""
    return (cfg.n_saves - 1) * cfg.substeps


def estimate(setup, cfg, lanes: int = 1, *, outputs_per_lane: int | None = None) -> Estimate:
    """The `Estimate` of `lanes` runs of `setup` under `cfg` (a `SolveConfig`).

    `outputs_per_lane`: floats written per lane (a sweep's observables and
    result code); None (a single run): the saved fields and times.
    """
    adaptive = cfg.solver not in FIXED_STEP
    steps = int(cfg.max_steps) if adaptive else fixed_steps(cfg)
    evals = steps * FORCE_EVALS.get(cfg.solver, 6)
    per_save = floats_per_save(setup, cfg.fields)
    saved = 0 if cfg.in_loop else cfg.n_saves * per_save * 8
    state = (3 if cfg.damped else 2) * setup.n_bodies * 8
    if outputs_per_lane is None:
        output = lanes * (saved + cfg.n_saves * 8)
    else:
        output = lanes * outputs_per_lane * 8
    seconds = lanes * (evals * setup.n_bodies * FORCE_EVAL_S + cfg.n_saves * per_save * SAVED_FLOAT_S)
    return Estimate(steps, adaptive, evals, setup.n_bodies, cfg.n_saves, int(lanes), saved, state, output,
                    seconds)


def check_limits(setup, cfg, *, max_steps: int | None = None, memory_limit: float | None = None) -> None:
    """Refuse (ValueError) a fixed-step configuration of more than
    `max_steps` steps (default `MAX_FIXED_STEPS`) or one whose saved fields
    exceed `memory_limit` (default `MEMORY_LIMIT`) bytes per run, naming what
    to change."""
    est = estimate(setup, cfg)
    if not est.adaptive and est.steps > (MAX_FIXED_STEPS if max_steps is None else max_steps):
        limit = (f"the limit of {MAX_FIXED_STEPS:.0e}" if max_steps is None
                 else f"max_steps = {int(max_steps):,}")
        raise ValueError(
            f"this run needs {est.steps:.3g} fixed steps (t_end {cfg.t_end:.3g} s / dt {cfg.dt:.3g} s), more than "
            f"{limit} (~{format_seconds(est.seconds)}): raise dt, lower t_end, or pass max_steps >= {est.steps:.3g} "
            "to allow it")
    limit = MEMORY_LIMIT if memory_limit is None else float(memory_limit)
    if est.saved_bytes > limit:
        raise ValueError(
            f"this run would save {format_bytes(est.saved_bytes)} ({est.n_saves:,} saves x "
            f"{est.saved_bytes // (8 * est.n_saves):,} floats), more than the memory limit of {format_bytes(limit)}: "
            "raise save_every, lower t_end, save fewer fields, shorten the chain, or pass memory_limit "
            "(bytes) explicitly to go beyond")


def lane_bytes(setup) -> int:
    """Bytes one lane of a stacked `setup` holds: 8 per parameter value (544
    for fig2)."""
    return 8 * sum(int(np.size(x)) for x in jax.tree_util.tree_leaves(setup))


def check_lanes(what: str, n_lanes, setup, extra_bytes: int = 0) -> None:
    """Refuse, before anything is built, `n_lanes` lanes of `setup` (asked
    through `what`, an argument's name) whose stacked set-ups, with
    `extra_bytes` more per lane, would take more than `MEMORY_LIMIT` bytes."""
    need = float(n_lanes) * float(lane_bytes(setup) + extra_bytes)
    if need > MEMORY_LIMIT:
        raise ValueError(f"{what} = {int(n_lanes):,} would need {format_bytes(need)} for its lanes alone, more than the "
                         f"limit of {format_bytes(MEMORY_LIMIT)} (jaxgran.integrate.estimate.MEMORY_LIMIT): ask for fewer")


__all__ = ["Estimate", "FORCE_EVAL_S", "MAX_FIXED_STEPS", "MEMORY_LIMIT", "check_lanes", "check_limits", "estimate",
           "fixed_steps", "lane_bytes"]
