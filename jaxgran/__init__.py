"""jaxgran: a differentiable simulator of strongly nonlinear granular chains.

Importing jaxgran enables float64 in JAX: contact overlaps (~1e-7 m) need it.
"""

import jax

jax.config.update("jax_enable_x64", True)

from . import batch, materials, observables, presets  # noqa: E402
from .chain import Segment, Setup, Striker, Wall, describe, static_state, validate  # noqa: E402
from .contact import hertz_force, hertz_potential, hertz_prefactor  # noqa: E402
from .dynamics import ChainDynamics, dynamics  # noqa: E402
from .materials import Material  # noqa: E402
from .solve import (  # noqa: E402
    FIELDS,
    Result,
    Solution,
    SolverError,
    choose_dt,
    simulate,
    solve_setup,
)
from .solvers import PEFRL, SymplecticSplitting, VelocityVerlet  # noqa: E402
from .devices import use_cpu_devices  # noqa: E402
from .sweeps import SweepResult, load_sweep, sweep  # noqa: E402
from .sensitivity import Sensitivity, sensitivity  # noqa: E402
from .threshold import SwitchingCurve, Threshold, find_threshold, switching_curve  # noqa: E402

from ._version import __version__  # noqa: E402

__all__ = [
    "ChainDynamics", "FIELDS", "Material", "PEFRL", "SymplecticSplitting", "Result", "Segment", "Setup", "Solution", "SolverError",
    "Striker", "VelocityVerlet", "Wall", "__version__", "choose_dt", "describe", "dynamics",
    "hertz_force", "hertz_potential", "hertz_prefactor", "materials", "presets", "simulate",
    "solve_setup", "static_state", "validate", "batch", "observables", "sweep", "SweepResult", "load_sweep",
    "use_cpu_devices", "Sensitivity", "sensitivity", "SwitchingCurve", "Threshold", "find_threshold", "switching_curve",
]
