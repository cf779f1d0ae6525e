"""The contact-law interface.

A contact law maps the overlap delta of a contact (m, compression positive) to
its elastic energy and force. `Setup(contact=...)` holds a law *instance*: its
own parameters are `jaxgran.model._fields.parameter` fields (one value for
every contact, or one per contact), so they are leaves of the set-up and
entries of the parameter table (`contact.NAME`), sweepable, differentiable and
fittable like any other. `bind(pairs)` gives the law bound to the contacts of
one chain: every coefficient then holds one value per contact, computed from
its own parameters and the pair's geometry and materials (`ContactPairs`), so
every method is elementwise over contacts and differentiable in them.

To add a law, subclass `AbstractContact` with a `name` (its name in scenario
files, `[chain] contact = "NAME"`, its parameters beside it as
`contact_FIELD = value`), declare its parameters with `parameter(...,
shape="contact")`, implement `bind`, `potential`, `force`, `stiffness` and
`static_overlap`, and `peak_force` and `impact_time`. Subclasses register
themselves in `LAWS`. `jaxgran.model.contact.power_law` is such a law, in one
module. The step choice
(`jaxgran.integrate.stepping`), the static state, the energy partition and the natural
time unit (`jaxgran.observe.observables.natural_time`) ask the law; nothing else knows
its formula. See docs/physics.md, "Contact law".
"""

from __future__ import annotations

import abc
from typing import ClassVar, NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float


class ContactPairs(NamedTuple):
    """What a law may use about the two bodies of each contact (arrays over contacts).

    Attributes:
        E_star: effective modulus 1 / ((1 - nu1^2)/E1 + (1 - nu2^2)/E2), Pa.
        R_star: effective radius R1 R2 / (R1 + R2), m (R for a sphere on a flat).
        m_eff: effective mass m1 m2 / (m1 + m2), kg (the bead's mass at the wall).

    Example:
        ```python
        from jaxgran.model.contact import ContactPairs, effective_modulus, effective_radius
        steel, R, m = jg.materials.ss316(), 4.76e-3 / 2, 0.45e-3  # two steel beads: radius m, mass kg
        pairs = ContactPairs(E_star=jnp.atleast_1d(effective_modulus(steel.E, steel.nu, steel.E, steel.nu)),
                             R_star=jnp.atleast_1d(effective_radius(R, R)), m_eff=jnp.array([m * m / (m + m)]))
        law = jg.Hertz().bind(pairs)  # what a Setup does with the pairs of its contacts
        tau = law.impact_time(pairs.m_eff, 0.44)  # at 0.44 m/s
        print(f"A = {float(law.A[0]):.4g} N/m^(3/2), impact time scale {float(tau[0]) * 1e6:.2f} us")
        ```
    """

    E_star: Float[Array, " C"]
    R_star: Float[Array, " C"]
    m_eff: Float[Array, " C"]


LAWS: dict[str, type] = {}
"""Contact laws by name (every named subclass of `AbstractContact`)."""


def register(registry: dict, cls: type, what: str, key: str = "name") -> None:
    """Add `cls` to `registry` under its own `key` attribute (set in its class
    body; default `name`), refusing a name another class holds. Called from
    `__init_subclass__`."""
    name = cls.__dict__.get(key)
    if name is None:
        return
    if name in registry and registry[name] is not cls:
        raise ValueError(f"a {what} named {name!r} exists already ({registry[name].__qualname__})")
    registry[name] = cls


class AbstractContact(eqx.Module):
    """An elastic contact law with zero tensile strength: as given to a `Setup`
    (its parameters), or bound to a chain's contacts (`bind`).

    Class attribute `name`: the law's name in scenario files and metadata.

    Example:
        ```python
        from jaxgran.model.contact import AbstractContact, ContactPairs

        class LinearSpring(AbstractContact):
            # F = k max(delta, 0), k = E* R* (N/m); a class attribute
            # name = "linear_spring" would also register it for scenario files
            k: jax.Array | None = None  # N/m, one per contact once bound

            def bind(self, pairs: ContactPairs):
                return LinearSpring(pairs.E_star * pairs.R_star)

            def potential(self, delta):
                return 0.5 * self.k * jnp.maximum(delta, 0.0) ** 2

            def force(self, delta):
                return self.k * jnp.maximum(delta, 0.0)

            def stiffness(self, delta):
                return jnp.where(delta > 0, self.k, 0.0)

            def static_overlap(self, force):
                return jnp.maximum(force, 0.0) / self.k

            def peak_force(self, reduced_mass, velocity):  # k d^2 / 2 = mu v^2 / 2
                return jnp.sqrt(self.k * reduced_mass) * jnp.abs(velocity)

        steel, m = jg.materials.ss316(), 0.45e-3  # kg
        striker = jg.Striker(m, 0.1, steel, shape="sphere", diameter=4.76e-3)  # at 0.1 m/s
        setup = jg.Setup(striker, [jg.Segment(steel, 1, 4.76e-3, m)], contact=LinearSpring())  # one free bead
        sol = jg.simulate(setup, 2e-5, fields=("v",))
        print(np.round(sol.v[-1], 6), "m/s")  # [0. 0.1]: equal masses on a linear spring swap velocities
        ```
    """

    name: ClassVar[str | None] = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        register(LAWS, cls, "contact law")

    @abc.abstractmethod
    def bind(self, pairs: ContactPairs) -> "AbstractContact":
        """The law bound to the contacts described by `pairs` (traceable)."""

    @abc.abstractmethod
    def potential(self, delta):
        """Elastic energy U(delta) of each contact, J (0 for delta <= 0)."""

    @abc.abstractmethod
    def force(self, delta):
        """Contact force F = dU/d delta, N (compression positive, 0 when apart)."""

    @abc.abstractmethod
    def stiffness(self, delta):
        """dF/d delta, N/m (the step choice linearises the chain with it)."""

    @abc.abstractmethod
    def static_overlap(self, force):
        """The overlap carrying a static compressive `force`, m (0 for force <= 0)."""

    def stiffness_at_force(self, force):
        """dF/d delta at the overlap that carries `force`, N/m."""
        return self.stiffness(self.static_overlap(force))

    def peak_force(self, reduced_mass, velocity):
        """Peak force of a head-on two-body impact at `velocity` (reduced mass
        `reduced_mass`), N, from energy conservation: U(delta_max) = mu v^2 / 2.
        Laws without a closed form may override this with a bracketed solve."""
        raise NotImplementedError(f"{type(self).__name__} does not implement peak_force")

    def impact_time(self, mass, velocity):
        """The duration scale of an impact of `mass` at `velocity` on this law, s."""
        raise NotImplementedError(f"{type(self).__name__} does not implement impact_time")

    def __getitem__(self, index):
        """The law restricted to some contacts (e.g. `law[0]`, the striker contact)."""
        import jax

        return jax.tree_util.tree_map(lambda x: jnp.asarray(x)[index], self)
