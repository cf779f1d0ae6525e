"""A power-law contact with its own stiffness and exponent: F = k delta^n.

    F(delta) = k max(delta, 0)^n,   U(delta) = k max(delta, 0)^(n+1) / (n + 1),
    dF/d delta = n k delta^(n-1),   delta0(F) = (F / k)^(1/n).

Hertz's law is the case n = 3/2, k = (4/3) E* sqrt(R*). Measured contacts of
real beads often follow a power law with an exponent and a prefactor of their
own (plastic flow, surface roughness, non-spherical shapes), which is why both
are parameters here, in the parameter table as `contact.k` and `contact.n`
(one value for every contact, or one per contact), to be swept, differentiated
and fitted. Source: V. F. Nesterenko, *Dynamics of Heterogeneous Materials*
(Springer 2001), sec. 1.1 (the general power law F = A delta^n and its
solitary waves); K. L. Johnson, *Contact Mechanics* (CUP 1985) for n = 3/2.

Two-body impact (reduced mass mu, speed v), from U(delta_m) = mu v^2 / 2:
delta_m = ((n + 1) mu v^2 / (2 k))^(1/(n+1)), F_max = k delta_m^n, and the time
scale tau = (mu / k)^(1/(n+1)) v^(-(n-1)/(n+1)) (m delta'' = -k delta^n made
dimensionless; for n = 3/2, Hertz's (m / A)^(2/5) v^(-1/5)).

Units: k in N/m^n, n dimensionless (>= 1: the force must not be stiffer than
linear at contact, or its stiffness is infinite there and no fixed step is stable).
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..._checks import check_positive, is_concrete
from .._fields import check_params, parameter
from .base import AbstractContact, ContactPairs


def _check_exponent(name: str, n) -> None:
    check_positive(name, n)
    if is_concrete(n) and not bool(jnp.all(jnp.asarray(n) >= 1.0)):
        raise ValueError(f"{name} must be >= 1 (a contact force stiffer than linear at touching has an infinite "
                         f"stiffness there), got {jnp.asarray(n)!r}")


def _power(x, p):
    """max(x, 0)^p, with finite derivatives in x and in p where x <= 0 (zero):
    the plain power's derivative in p is x^p log(x), NaN at x = 0."""
    touching = x > 0
    return jnp.where(touching, jnp.where(touching, x, 1.0) ** p, 0.0)


def _coefficient(x):
    return dict(x) if isinstance(x, dict) else jnp.asarray(x, dtype=float)


class PowerLaw(AbstractContact):
    """F = k max(delta, 0)^n (module doc).

    Attributes:
        k: prefactor, N/m^n: one value for every contact, or one per contact.
        n: exponent (>= 1): one value for every contact, or one per contact.

    Example:
        ```python
        steel, m, v = jg.materials.ss316(), 0.45e-3, 0.44  # kg, m/s
        law = jg.PowerLaw(k=5e9, n=1.6)  # F = k delta^n, k in N/m^n: a measured contact, say
        striker = jg.Striker(m, v, steel, shape="sphere", diameter=4.76e-3)
        # a two-body impact (the striker on one free bead); k and n are contact.k, contact.n in the table
        setup = jg.Setup(striker, [jg.Segment(steel, 1, 4.76e-3, m)], contact=law)
        sol = jg.simulate(setup, 3e-5, save_every=1e-8, fields=("contact_force",))
        F_max, F_energy = float(sol.contact_force.max()), float(law.peak_force(m / 2, v))
        print(f"peak force {F_max:.4f} N; from U(delta_max) = mu v^2 / 2: {F_energy:.4f} N")
        assert abs(F_max / F_energy - 1) < 1e-4
        ```
    """

    k: Float[Array, "*contacts"] = parameter("N/m^n", check_positive, "power-law contact prefactor (F = k delta^n)",
                                             shape="contact")
    n: Float[Array, "*contacts"] = parameter("1", _check_exponent, "power-law contact exponent (F = k delta^n)",
                                             shape="contact")
    name: ClassVar[str] = "power_law"

    def __init__(self, k, n=1.5):
        self.k = _coefficient(k)
        self.n = _coefficient(n)

    def __check_init__(self):
        check_params(self, "PowerLaw:")

    def bind(self, pairs: ContactPairs) -> "PowerLaw":
        size = jnp.shape(pairs.E_star)
        return PowerLaw(jnp.broadcast_to(self.k, size), jnp.broadcast_to(self.n, size))

    def potential(self, delta):
        return self.k * _power(delta, self.n + 1.0) / (self.n + 1.0)

    def force(self, delta):
        return self.k * _power(delta, self.n)

    def stiffness(self, delta):
        return self.n * self.k * _power(delta, self.n - 1.0)

    def static_overlap(self, force):
        return _power(force / self.k, 1.0 / self.n)

    def peak_force(self, reduced_mass, velocity):
        delta_max = _power((self.n + 1.0) * reduced_mass * velocity**2 / (2.0 * self.k), 1.0 / (self.n + 1.0))
        return self.k * _power(delta_max, self.n)

    def impact_time(self, mass, velocity):
        return (mass / self.k) ** (1.0 / (self.n + 1.0)) * jnp.abs(velocity) ** (-(self.n - 1.0) / (self.n + 1.0))
