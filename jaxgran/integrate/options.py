"""How a run is integrated: one frozen `RunOptions` for every entry point.

`simulate`, `sweep`, `sensitivity`, `find_threshold`, `switching_curve`,
`optimise`, `fit` and `compare_models` all take the same run options, with
the same meaning: either as keywords (`simulate(setup, 1e-3, dt=1e-8)`) or as
one object (`simulate(setup, options=RunOptions(t_end=1e-3, dt=1e-8))`), never
the same option both ways. The command line fills the same object from a
scenario file's `[run]` table and its flags. Every check of an option lives
here, once; a refusal is an `OptionError`, which names the option (the command
line names the flag instead).

Options (SI units):
    t_end: end time of each simulation, s (each entry point has its default).
    save_every: save interval, s (default: the entry point's).
    dt: the fixed step, s (default: from the contact law's stiffness,
        `jaxgran.integrate.stepping`; not with `accuracy`).
    solver: the time integrator: "pefrl" (default, fourth order), "verlet",
        or a diffrax adaptive solver "tsit5", "dopri5", "dopri8"; a name or an
        instance (`jaxgran.PEFRL()`).
    energy_tol: flag a run whose |energy_error| exceeds it (None: never).
    accuracy: an absolute tolerance on what the entry point reads, or an
        `Accuracy`: the step from a pilot (`jaxgran.integrate.accuracy`).
    rtol, atol: the adaptive solvers' tolerances.
    max_steps: the step limit (`jaxgran.integrate.estimate`).
    memory_limit: the most bytes one run's saved fields may take.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TypedDict

import numpy as np

from .._checks import OptionError, check_time
from .accuracy import Accuracy, as_accuracy
from .solvers import DEFAULT_SOLVER, FIXED_STEP, solver_name

__all__ = ["OptionError", "RunKeywords", "RunOptions"]


class RunKeywords(TypedDict, total=False):
    """The run options as keywords (`**run` of every entry point)."""

    t_end: float
    save_every: float
    dt: float
    solver: object
    energy_tol: float | None
    accuracy: object
    rtol: float
    atol: float
    max_steps: int
    memory_limit: float


def _time(name: str, value):
    if value is None:
        return None
    try:
        return check_time(name, value)
    except ValueError as e:
        raise OptionError(name, str(e)) from None


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How a run is integrated (module doc). Frozen and hashable; `replace`
    gives a copy with some options changed.

    Example:
        ```python
        opts = jg.RunOptions(t_end=3e-4, save_every=1e-6)   # s; every other option at its default
        sol = jg.simulate(jg.presets.fig2(), options=opts)   # = simulate(setup, 3e-4, save_every=1e-6)
        print(sol.ts.shape, f"dt = {sol.dt:.3g} s")
        verlet = opts.replace(solver="verlet")               # a checked copy with one option changed
        print(verlet.to_dict()["solver"], verlet.t_end, "s")
        ```
    """

    t_end: float | None = None
    save_every: float | None = None
    dt: float | None = None
    solver: str = DEFAULT_SOLVER
    energy_tol: float | None = 1e-3
    accuracy: Accuracy | None = None
    rtol: float = 1e-10
    atol: float = 1e-16
    max_steps: int | None = None
    memory_limit: float | None = None

    def __post_init__(self):
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731  (frozen: normalise in place)
        for name in ("t_end", "save_every", "dt"):
            put(name, _time(name, getattr(self, name)))
        try:
            put("solver", solver_name(self.solver))
        except ValueError as e:
            raise OptionError("solver", str(e)) from None
        try:
            put("accuracy", as_accuracy(self.accuracy, self.dt))
        except ValueError as e:
            raise OptionError("dt" if "not both" in str(e) else "accuracy", str(e)) from None
        if self.accuracy is not None and self.solver not in FIXED_STEP:
            raise OptionError("accuracy", f"accuracy= chooses a fixed step: give solver='pefrl' or 'verlet' (the "
                                          f"adaptive solver {self.solver!r} takes rtol/atol instead)")
        if self.energy_tol is not None:
            tol = self.energy_tol
            if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating)) or not tol > 0:
                raise OptionError("energy_tol", f"energy_tol must be > 0 or None, got {tol!r}")
            put("energy_tol", float(tol))
        for name in ("rtol", "atol"):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, (int, float, np.floating)) or not (math.isfinite(x) and x > 0):
                raise OptionError(name, f"{name} must be > 0, got {x!r}")
        n = self.max_steps
        if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1):
            raise OptionError("max_steps", f"max_steps must be a positive integer, got {n!r}")
        m = self.memory_limit
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, float)) or not m > 0):
            raise OptionError("memory_limit", f"memory_limit must be a positive number of bytes, got {m!r}")
        if self.t_end is not None and self.save_every is not None and self.save_every > self.t_end * (1 + 1e-12):
            raise OptionError("save_every", f"save_every must be <= t_end ({self.t_end!r} s), got {self.save_every!r}")

    @classmethod
    def of(cls, options: RunOptions | None = None, **keywords) -> RunOptions:
        """`options` (default `RunOptions()`) with `keywords` set; an option
        set in `options` (not at its default) and given as a keyword too is
        refused (the two would disagree, or one is idle). A keyword given as
        None sets the option to None (`energy_tol=None`: never flag)."""
        if options is not None and not isinstance(options, RunOptions):
            raise OptionError("options", f"options must be a jaxgran RunOptions, got {options!r}")
        given = dict(keywords)
        unknown = sorted(set(given) - set(FIELDS))
        if unknown:
            raise TypeError(f"unknown run option(s) {unknown}; the run options are {', '.join(FIELDS)}")
        if options is None:
            return cls(**given)
        default = cls()
        twice = sorted(k for k in given if getattr(options, k) != getattr(default, k))
        if twice:
            raise OptionError(twice[0], f"{', '.join(twice)} given both in options= and as a keyword; give each once")
        return options.replace(**given)

    def replace(self, **changes) -> RunOptions:
        """A copy with `changes` (checked as the constructor checks)."""
        return dataclasses.replace(self, **changes)

    def with_defaults(self, **defaults) -> RunOptions:
        """A copy with each option that is None set to its default here."""
        return self.replace(**{k: v for k, v in defaults.items() if getattr(self, k) is None and v is not None})

    def to_dict(self) -> dict:
        """The options as plain JSON values (what results record)."""
        out = dataclasses.asdict(self)
        if self.accuracy is not None:
            out["accuracy"] = dataclasses.asdict(self.accuracy)
        return out


FIELDS = tuple(f.name for f in dataclasses.fields(RunOptions))
