"""Contact laws: the interface (`AbstractContact`), Hertz, a power law with its
own parameters (`PowerLaw`), and dissipation.

See `jaxgran.model.contact.base` for how to add a law.
"""

from .base import LAWS, AbstractContact, ContactPairs
from .dissipation import DISSIPATIONS, AbstractDissipation, HuntCrossley, LinearDashpot, Viscoelastic
from .power_law import PowerLaw
from .hertz import (
    Hertz,
    effective_modulus,
    effective_radius,
    hertz_force,
    hertz_potential,
    hertz_prefactor,
    hertz_stiffness,
    pow32,
    pow52,
    static_overlap,
)

__all__ = [
    "DISSIPATIONS", "LAWS", "AbstractContact", "AbstractDissipation", "ContactPairs", "Hertz", "HuntCrossley",
    "LinearDashpot", "PowerLaw", "Viscoelastic", "effective_modulus", "effective_radius",
    "hertz_force", "hertz_potential", "hertz_prefactor", "hertz_stiffness", "pow32", "pow52", "static_overlap",
]
