"""Contact laws: the interface (`AbstractContact`), Hertz, and dissipation.

See `jaxgran.model.contact.base` for how to add a law.
"""

from .base import LAWS, AbstractContact, ContactPairs
from .dissipation import DISSIPATIONS, AbstractDissipation, HuntCrossley, LinearDashpot, Viscoelastic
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
    "LinearDashpot", "Viscoelastic", "effective_modulus", "effective_radius",
    "hertz_force", "hertz_potential", "hertz_prefactor", "hertz_stiffness", "pow32", "pow52", "static_overlap",
]
