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
    """d^(3/2) for d >= 0, as d sqrt(d); derivative (3/2) sqrt(d).

    Example:
        ```python
        from jaxgran.model.contact import pow32
        d = 1e-6  # overlap, m
        print(float(pow32(d)), "m^(3/2)")  # 1e-09
        assert float(jax.grad(pow32)(0.0)) == 0.0  # finite (zero) at contact, unlike d ** 1.5
        ```
    """
    return d * jnp.sqrt(d)


@pow32.defjvp
def _pow32_jvp(primals, tangents):
    (d,), (t,) = primals, tangents
    s = jnp.sqrt(d)
    return d * s, 1.5 * s * t


@jax.custom_jvp
def pow52(d):
    """d^(5/2) for d >= 0, as d^2 sqrt(d); derivative (5/2) d^(3/2).

    Example:
        ```python
        from jaxgran.model.contact import pow32, pow52
        d = 4e-6  # overlap, m
        print(float(pow52(d)), "m^(5/2)")  # 3.2e-14
        assert np.isclose(float(jax.grad(pow52)(d)), 2.5 * float(pow32(d)), rtol=1e-14)
        ```
    """
    return d * d * jnp.sqrt(d)


@pow52.defjvp
def _pow52_jvp(primals, tangents):
    (d,), (t,) = primals, tangents
    return pow52(d), 2.5 * pow32(d) * t


def effective_modulus(E1, nu1, E2, nu2):
    """E* = 1 / ((1 - nu1^2)/E1 + (1 - nu2^2)/E2), Pa.

    Example:
        ```python
        from jaxgran.model.contact import effective_modulus
        steel, ptfe = jg.materials.ss316(), jg.materials.ptfe()
        E_star = effective_modulus(steel.E, steel.nu, ptfe.E, ptfe.nu)  # the steel|PTFE interface
        print(f"E* = {float(E_star) / 1e9:.3f} GPa")  # 1.836 GPa: the soft PTFE sets it
        ```
    """
    return 1.0 / ((1.0 - nu1**2) / E1 + (1.0 - nu2**2) / E2)


def effective_radius(R1, R2):
    """R* = R1 R2 / (R1 + R2), m, for two spheres. For a sphere on a flat, R* = R.

    Example:
        ```python
        from jaxgran.model.contact import effective_radius
        R = 4.76e-3 / 2  # bead radius, m
        print(f"R* = {float(effective_radius(R, R)) * 1e3:.3f} mm")  # 1.190 mm: two equal beads, R / 2
        ```
    """
    return R1 * R2 / (R1 + R2)


def hertz_prefactor(E_star, R_star):
    """A = (4/3) E* sqrt(R*), N/m^(3/2).

    Example:
        ```python
        from jaxgran.model.contact import effective_modulus, effective_radius, hertz_prefactor
        steel, R = jg.materials.ss316(), 4.76e-3 / 2  # two 4.76 mm stainless beads
        A = hertz_prefactor(effective_modulus(steel.E, steel.nu, steel.E, steel.nu), effective_radius(R, R))
        print(f"A = {float(A):.4g} N/m^(3/2)")  # 4.878e+09
        ```
    """
    return (4.0 / 3.0) * E_star * jnp.sqrt(R_star)


def hertz_potential(delta, A):
    """U = (2/5) A max(delta, 0)^(5/2), J.

    Example:
        ```python
        from jaxgran.model.contact import hertz_force, hertz_potential
        A, delta = 4.878e9, 1e-6  # N/m^(3/2) (two 4.76 mm steel beads); overlap, m
        print(f"U = {float(hertz_potential(delta, A)):.4g} J")  # 1.951e-06 J
        # the force is the potential's derivative; no energy when apart
        assert np.isclose(float(jax.grad(hertz_potential)(delta, A)), float(hertz_force(delta, A)), rtol=1e-14)
        assert float(hertz_potential(-delta, A)) == 0.0
        ```
    """
    return 0.4 * A * pow52(jnp.maximum(delta, 0.0))


def hertz_force(delta, A):
    """F = dU/d delta = A max(delta, 0)^(3/2), N (compression positive).

    Example:
        ```python
        from jaxgran.model.contact import hertz_force
        A = 4.878e9  # N/m^(3/2), two 4.76 mm stainless beads
        delta = jnp.array([-1e-7, 1e-7, 1e-6])  # overlaps, m (the first contact is open)
        print(hertz_force(delta, A), "N")  # [0, 0.154, 4.878]: no tension
        ```
    """
    return A * pow32(jnp.maximum(delta, 0.0))


def hertz_stiffness(force, A):
    """Linearised stiffness dF/d delta = (3/2) A^(2/3) F^(1/3) at a force F, N/m.

    Example:
        ```python
        from jaxgran.model.contact import hertz_force, hertz_stiffness, static_overlap
        A, F = 4.878e9, 2.38  # N/m^(3/2) (two steel beads); the fig2 preload, N
        k = hertz_stiffness(F, A)
        print(f"k = {float(k):.4g} N/m")  # 5.76e+06 N/m
        # the slope of F(delta) at the overlap carrying F
        assert np.isclose(float(k), float(jax.grad(hertz_force)(static_overlap(F, A), A)), rtol=1e-12)
        ```
    """
    return 1.5 * A ** (2.0 / 3.0) * jnp.maximum(force, 0.0) ** (1.0 / 3.0)


def static_overlap(force, A):
    """Overlap under a static compressive force, delta0 = (F/A)^(2/3), m.

    Uses a safe branch so the gradient stays finite (zero) at F = 0, where the
    true derivative dF^(2/3)/dF is infinite.

    Example:
        ```python
        from jaxgran.model.contact import hertz_force, static_overlap
        A, F = 4.878e9, 2.38  # N/m^(3/2) (two steel beads); the fig2 preload, N
        delta0 = static_overlap(F, A)
        print(f"delta0 = {float(delta0) * 1e9:.1f} nm")  # 619.8 nm
        assert np.isclose(float(hertz_force(delta0, A)), F, rtol=1e-13)
        assert float(jax.grad(static_overlap)(0.0, A)) == 0.0  # finite at F = 0
        ```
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

    Example:
        ```python
        from jaxgran.model.contact import ContactPairs
        setup = jg.presets.fig2()
        assert isinstance(setup.contact, jg.Hertz)  # the default law of every Setup
        # bound to two contacts: steel|steel and steel|PTFE (E*, Pa; R*, m; m_eff, kg)
        pairs = ContactPairs(E_star=jnp.array([106.0e9, 1.836e9]), R_star=jnp.array([1.19e-3, 1.19e-3]),
                             m_eff=jnp.array([2.25e-4, 9.66e-5]))
        law = jg.Hertz().bind(pairs)
        print(law.A, "N/m^(3/2)")  # [4.875e9, 8.445e7]
        print(law.force(jnp.array([1e-6, 1e-6])), "N at 1 um overlap")  # [4.88, 0.084]
        print(law.peak_force(pairs.m_eff, 0.44), "N: peak force of a 0.44 m/s two-body impact")  # [20.7, 2.47]
        ```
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
