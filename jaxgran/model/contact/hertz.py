"""Hertz contact law with zero tensile strength.

For two elastic bodies of moduli E_i, Poisson ratios nu_i and radii R_i,

    F(delta) = A * max(delta, 0)^(3/2),   A = (4/3) E* sqrt(R*),
    1/E* = (1 - nu_1^2)/E_1 + (1 - nu_2^2)/E_2,   R* = R_1 R_2 / (R_1 + R_2),

with R* = R for a sphere on a flat. The contact potential is

    U(delta) = (2/5) A max(delta, 0)^(5/2),   F = dU/d delta.

No force and no tension when the bodies separate (delta < 0).
Source: K. L. Johnson, *Contact Mechanics* (CUP 1985), ch. 4; V. F. Nesterenko,
*Dynamics of Heterogeneous Materials* (Springer 2001), ch. 1; docs/physics.md,
"Contact law".
Units: delta in m, A in N/m^(3/2), F in N, U in J.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from typing import ClassVar

from jaxtyping import Array, Float

from .base import AbstractContact, ContactPairs

# `jnp.maximum(d, 0)` first keeps gradients finite at and below contact; the
# tempting `jnp.where(d > 0, d ** p, 0)` gives NaN gradients for d < 0.
# d * sqrt(d) is 3-5x faster than d ** 1.5 on CPU (pow is exp(log)); the custom
# derivatives keep it exact and NaN-free at d = 0, where sqrt's own is infinite.


@jax.custom_jvp
def pow32(d):
    """d^(3/2) for d >= 0, as d sqrt(d); derivative (3/2) sqrt(d)."""
    return d * jnp.sqrt(d)


@pow32.defjvp
def _pow32_jvp(primals, tangents):
    (d,), (t,) = primals, tangents
    s = jnp.sqrt(d)
    return d * s, 1.5 * s * t


@jax.custom_jvp
def pow52(d):
    """d^(5/2) for d >= 0, as d^2 sqrt(d); derivative (5/2) d^(3/2)."""
    return d * d * jnp.sqrt(d)


@pow52.defjvp
def _pow52_jvp(primals, tangents):
    (d,), (t,) = primals, tangents
    return pow52(d), 2.5 * pow32(d) * t


def effective_modulus(E1, nu1, E2, nu2):
    """E* = 1 / ((1 - nu1^2)/E1 + (1 - nu2^2)/E2), Pa."""
    return 1.0 / ((1.0 - nu1**2) / E1 + (1.0 - nu2**2) / E2)


def effective_radius(R1, R2):
    """R* = R1 R2 / (R1 + R2), m, for two spheres. For a sphere on a flat, R* = R."""
    return R1 * R2 / (R1 + R2)


def hertz_prefactor(E_star, R_star):
    """A = (4/3) E* sqrt(R*), N/m^(3/2)."""
    return (4.0 / 3.0) * E_star * jnp.sqrt(R_star)


def hertz_potential(delta, A):
    """U = (2/5) A max(delta, 0)^(5/2), J."""
    return 0.4 * A * pow52(jnp.maximum(delta, 0.0))


def hertz_force(delta, A):
    """F = dU/d delta = A max(delta, 0)^(3/2), N (compression positive)."""
    return A * pow32(jnp.maximum(delta, 0.0))


def hertz_stiffness(force, A):
    """Linearised stiffness dF/d delta = (3/2) A^(2/3) F^(1/3) at a force F, N/m."""
    return 1.5 * A ** (2.0 / 3.0) * jnp.maximum(force, 0.0) ** (1.0 / 3.0)


def static_overlap(force, A):
    """Overlap under a static compressive force, delta0 = (F/A)^(2/3), m.

    Uses a safe branch so the gradient stays finite (zero) at F = 0, where the
    true derivative dF^(2/3)/dF is infinite.
    """
    positive = force > 0
    safe = jnp.where(positive, force, 1.0)
    return jnp.where(positive, (safe / A) ** (2.0 / 3.0), 0.0)


class Hertz(AbstractContact):
    """Hertz's law: F = A max(delta, 0)^(3/2), U = (2/5) A max(delta, 0)^(5/2),
    A = (4/3) E* sqrt(R*). It has no parameters of its own: `Hertz()` in a
    `Setup`, bound to the chain's contacts by `bind`.

    Attributes:
        A: prefactor of each contact, N/m^(3/2) (None until bound).
    """

    A: Float[Array, " C"] | None = None
    name: ClassVar[str] = "hertz"

    def bind(self, pairs: ContactPairs) -> "Hertz":
        return Hertz(hertz_prefactor(pairs.E_star, pairs.R_star))

    def potential(self, delta):
        return hertz_potential(delta, self.A)

    def force(self, delta):
        return hertz_force(delta, self.A)

    def stiffness(self, delta):
        """dF/d delta = (3/2) A max(delta, 0)^(1/2), N/m."""
        return 1.5 * self.A * jnp.sqrt(jnp.maximum(delta, 0.0))

    def stiffness_at_force(self, force):
        """(3/2) A^(2/3) F^(1/3), N/m: the closed form of stiffness(static_overlap(F))."""
        return hertz_stiffness(force, self.A)

    def static_overlap(self, force):
        return static_overlap(force, self.A)

    def peak_force(self, reduced_mass, velocity):
        """F = A (5 mu v^2 / (4 A))^(3/5), N (Johnson, *Contact Mechanics*, sec. 11.4)."""
        delta_max = (1.25 * reduced_mass * velocity**2 / self.A) ** 0.4
        return self.A * delta_max**1.5

    def impact_time(self, mass, velocity):
        """tau = (m / A)^(2/5) |v|^(-1/5), s: the time scale of a Hertzian impact
        (Nesterenko 2001, sec. 1.1). Under the self-similarity of pure Hertz
        chains (velocity x mu, static forces x mu^(6/5)) time scales as tau."""
        return (mass / self.A) ** 0.4 * jnp.abs(velocity) ** -0.2
