"""jaxgran: a differentiable simulator of strongly nonlinear granular chains.

Contact overlaps (~1e-7 m) against positions (~0.1 m) need float64, so jaxgran
needs `jax_enable_x64`. Importing jaxgran does not switch it on behind your
back (that would change every other JAX user in the process): it checks, and
the public entry points refuse to run in float32 with a message saying what to
do. The command line and the notebooks switch it on. See the README.

The names below are imported on first use (PEP 562), so that `import jaxgran`
and `jaxgran --help` do not pay for importing JAX until something needs it.
"""

import importlib
import sys
import types

from ._version import __version__

_SUBMODULES = (
    "accuracy", "batch", "chain", "contact", "datasets", "devices", "dynamics", "energy", "fit", "fitplots", "io",
    "materials", "objectives", "observables", "optimise", "params", "plots", "presets", "reductions", "refine",
    "reproduce", "results", "scenario", "sensitivity", "signals", "solution", "solve", "solvers", "stepping",
    "sweeps", "threshold", "traces",
)
_NAMES = {
    "Accuracy": "accuracy", "PilotReport": "accuracy",
    "Segment": "chain", "Setup": "chain", "Striker": "chain", "Wall": "chain", "reversed_chain": "chain",
    "static_state": "chain",
    "AbstractContact": "contact", "Hertz": "contact", "LinearDashpot": "contact", "Viscoelastic": "contact",
    "HuntCrossley": "contact", "hertz_force": "contact",
    "hertz_potential": "contact", "hertz_prefactor": "contact",
    "parameter": "_fields",
    "ChainDynamics": "dynamics", "dynamics": "dynamics",
    "FitResult": "fit", "ModelComparison": "fit", "compare_models": "fit", "fit": "fit",
    "Traces": "traces", "read_traces": "traces",
    "Material": "materials",
    "OBJECTIVES": "objectives", "Objective": "objectives",
    "OptimiseResult": "optimise", "TotalMass": "optimise", "optimise": "optimise",
    "validate": "params",
    "describe": "scenario",
    "FIELDS": "solution", "Result": "solution", "Solution": "solution", "SolverError": "solution",
    "simulate": "solve", "solve_setup": "solve",
    "PEFRL": "solvers", "SymplecticSplitting": "solvers", "VelocityVerlet": "solvers",
    "choose_dt": "stepping",
    "use_cpu_devices": "devices",
    "SweepResult": "sweeps", "load_sweep": "sweeps", "sweep": "sweeps",
    "Sensitivity": "sensitivity", "sensitivity": "sensitivity",
    "SwitchingCurve": "threshold", "Threshold": "threshold", "find_threshold": "threshold",
    "switching_curve": "threshold",
}

__all__ = sorted([*_NAMES, *_SUBMODULES, "__version__"])


# functions named like their module: `jg.sensitivity(...)`, `jg.dynamics(...)`, `jg.fit(...)`
_SHADOWED = {"dynamics", "fit", "optimise", "sensitivity"}


def __getattr__(name):
    if name in _NAMES:
        value = getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
        if name not in _SHADOWED:
            globals()[name] = value  # once
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'jaxgran' has no attribute {name!r}")


def __dir__():
    return __all__


class _Package(types.ModuleType):
    """Importing a submodule sets it as an attribute of the package; for the
    names shadowed by a function of that module, the function wins (as an
    eager `from .sensitivity import sensitivity` would have arranged)."""

    def __getattribute__(self, name):
        if name in _SHADOWED:
            return getattr(importlib.import_module(f"{__name__}.{name}"), name)
        return super().__getattribute__(name)


sys.modules[__name__].__class__ = _Package
