"""jaxgran: a differentiable simulator of strongly nonlinear granular chains.

Contact overlaps (~1e-7 m) against positions (~0.1 m) need float64, so jaxgran
needs `jax_enable_x64`. Importing jaxgran does not switch it on behind your
back (that would change every other JAX user in the process): it checks, and
the public entry points refuse to run in float32 with a message saying what to
do. The command line and the notebooks switch it on. See the README.
"""

from . import batch, energy, materials, observables, params, presets, scenario  # noqa: E402
from .chain import Segment, Setup, Striker, Wall, static_state  # noqa: E402
from .contact import AbstractContact, Hertz, LinearDashpot, hertz_force, hertz_potential, hertz_prefactor  # noqa: E402
from ._fields import parameter  # noqa: E402
from .dynamics import ChainDynamics, dynamics  # noqa: E402
from .materials import Material  # noqa: E402
from .params import validate  # noqa: E402
from .scenario import describe  # noqa: E402
from .solution import FIELDS, Result, Solution, SolverError  # noqa: E402
from .solve import simulate, solve_setup  # noqa: E402
from .solvers import PEFRL, SymplecticSplitting, VelocityVerlet  # noqa: E402
from .stepping import choose_dt  # noqa: E402
from .devices import use_cpu_devices  # noqa: E402
from .sweeps import SweepResult, load_sweep, sweep  # noqa: E402
from .sensitivity import Sensitivity, sensitivity  # noqa: E402
from .threshold import SwitchingCurve, Threshold, find_threshold, switching_curve  # noqa: E402

from ._version import __version__  # noqa: E402

__all__ = [
    "AbstractContact", "ChainDynamics", "FIELDS", "Hertz", "LinearDashpot", "Material", "PEFRL", "Result",
    "Segment", "Setup", "Solution", "SolverError", "Striker", "SweepResult", "Sensitivity", "SwitchingCurve",
    "SymplecticSplitting", "Threshold", "VelocityVerlet", "Wall", "__version__", "batch", "choose_dt",
    "describe", "dynamics", "energy", "find_threshold", "hertz_force", "hertz_potential", "hertz_prefactor",
    "load_sweep", "materials", "observables", "parameter", "params", "presets", "scenario", "sensitivity", "simulate",
    "solve_setup", "static_state", "sweep", "switching_curve", "use_cpu_devices", "validate",
]
