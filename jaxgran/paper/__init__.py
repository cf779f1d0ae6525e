"""The reproduction of the seed paper (`reproduce`, its `analysis`, the
`dissipation` revisit and its `figures`), the documented design problems
(`design`) and the shock from a piston with dissipation (`shock`: Herbold and
Nesterenko, Phys. Rev. E 75, 021304 (2007))."""

from . import analysis, design, dissipation, reproduce, shock
from .reproduce import reproduce as run_reproduction
from .shock import (
    critical_viscosity,
    discrete_critical_ratio,
    long_wave_critical_damping,
    long_wave_critical_ratio,
    oscillation_measure,
    overshoot,
    rankine_hugoniot,
    shock_chain,
    shock_speed,
    tail_modes,
)

__all__ = ["analysis", "critical_viscosity", "design", "discrete_critical_ratio", "dissipation",
           "long_wave_critical_damping", "long_wave_critical_ratio", "oscillation_measure", "overshoot",
           "rankine_hugoniot", "reproduce", "run_reproduction", "shock", "shock_chain", "shock_speed", "tail_modes"]

# the figures (paper.figures) import matplotlib: loaded when first drawn
