"""Dissipative contact forces, added to the elastic law of `jaxgran.model.contact`.

A dissipation law maps the overlap delta and the overlap rate
r = d(delta)/dt of each contact to a force F_d along the contact (compression
positive, like the elastic force F_e). It acts only on touching contacts
(delta > 0). Each law derives from a Rayleigh dissipation function R(delta, r)
(W), quadratic in r:

    F_d = dR/dr,    power dissipated  F_d r = 2 R >= 0.

Sign convention: r = v_c - v_{c+1} > 0 while the contact closes; F_d pushes the
two bodies apart like F_e (-F_d on body c, +F_d on body c + 1), so the force
on the displacements is -dR/dv, Rayleigh's generalised dissipative force.

**Clipping (the default).** Beads do not pull: a contact without tensile
strength carries a total force F_e + F_d >= 0. While a contact unloads quickly
(r < 0) the viscous term can exceed the elastic one and the plain sum turns
tensile just before separation, gluing the beads together, an artefact of
adding a viscous term to a no-tension law (T. Schwager, T. Poeschel, Granular
Matter 9, 465 (2007)). So by default the total is clipped at zero: the
dissipative force applied is max(F_d, -F_e) (`contact_force`), and the
contact separates when the total force vanishes. Its power stays >= 0 (the
clip only shrinks F_d toward zero when r < 0). `allow_pull=True` keeps the
unclipped sum F_e + F_d, as several DEM codes do by default (e.g. LIGGGHTS,
whose Hertz model clips only with `limitForce on`), for comparison with them.

Laws (parameters per contact: one value, or an array with one per contact,
see docs/physics.md, "Dissipation"):

- `LinearDashpot` (`damping` = c, N s/m): F_d = c r.
- `Viscoelastic` (`eta`, 1/(m s)), of Kuwabara-Kono form: F_d = eta m_eff a r,
  a = sqrt(R* delta) the Hertz contact radius, m_eff the pair's reduced mass.
- `HuntCrossley` (`alpha`, s/m): F_d = alpha F_e(delta) r, F_e the elastic
  law's own force (A delta^(3/2) for Hertz).
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..._checks import check_nonnegative, host_floats
from .._fields import parameter
from .base import register

DISSIPATIONS: dict[str, type] = {}
"""Dissipation laws by name (every named subclass of `AbstractDissipation`)."""


def coefficient(x):
    """A coefficient as a float array; a dict (values by contact group, see
    `jaxgran.model.chain.contact_labels`) is kept for `Setup` to spread over the
    contacts."""
    if isinstance(x, dict):
        return dict(x)
    if not isinstance(x, jax.core.Tracer):
        try:
            return host_floats(x)  # a concrete value: converted on the host, no eager program
        except (TypeError, ValueError):
            pass  # jnp says what is wrong with it, as before
    return jnp.asarray(x, dtype=float)


def safe_sqrt(d):
    """sqrt(max(d, 0)) with a finite derivative (zero) for d <= 0: sqrt's own
    derivative is infinite at 0, and where() alone would still give 0 x inf = NaN."""
    touching = d > 0
    return jnp.where(touching, jnp.sqrt(jnp.where(touching, d, 1.0)), 0.0)


class AbstractDissipation(eqx.Module):
    """A dissipative contact force. Its parameters are `jaxgran.model._fields.parameter`
    fields, so the parameter table names them (`damping`, `eta`, `alpha`), and
    scenario files take them in `[chain]` beside `dissipation = "NAME"`.

    Class attribute `name`: its name in scenario files. Its constructor takes
    its parameters as keyword arguments. A law that needs the pairs' geometry
    or masses, or the elastic law, overrides `bind`. Subclasses implement `force`, and
    `dissipation_function` where the law has one.

    Attributes:
        allow_pull: keep the unclipped total F_e + F_d (static; default False:
            the total is clipped at zero, beads do not pull; module doc).

    Example:
        ```python
        from jaxgran.model.contact import AbstractDissipation

        def nonnegative(name, value):
            if np.any(np.asarray(value) < 0):
                raise ValueError(f"{name} must be >= 0, got {value}")

        class QuadraticDrag(AbstractDissipation):
            # F_d = b rate |rate| on touching contacts; a class attribute
            # name = "quadratic_drag" would also register it for scenario files
            b: jax.Array = jg.parameter("N s^2/m^2", nonnegative, "quadratic drag coefficient")

            def __init__(self, b, *, allow_pull=False):
                self.b = jnp.asarray(b, dtype=float)
                self.allow_pull = allow_pull

            def force(self, delta, rate):
                return jnp.where(delta > 0, self.b * rate * jnp.abs(rate), 0.0)

        s = jg.presets.fig2()
        setup = jg.Setup(s.striker, s.segments, s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force,
                         interface=s.interface, dissipation=QuadraticDrag(5.0))
        sol = jg.simulate(setup, 3e-4, fields=("dissipated",))
        W = sol.energy_fraction("dissipated")  # the work of the drag, a share of E_in
        assert np.all(np.diff(W) >= 0)  # it only ever takes energy out
        print(f"{float(W[-1]):.2e} of E_in dissipated by 300 us")
        ```
    """

    allow_pull: bool = eqx.field(static=True, default=False, kw_only=True)
    name: ClassVar[str | None] = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        register(DISSIPATIONS, cls, "dissipation")

    def bind(self, pairs, law) -> "AbstractDissipation":
        """The law bound to a chain's contacts (`jaxgran.model.contact.ContactPairs`)
        and to their elastic law, already bound (`AbstractContact.bind`); by
        default it needs nothing from them."""
        del pairs, law
        return self

    @abc.abstractmethod
    def force(self, delta, rate):
        """Dissipative force F_d of each contact, N (compression positive), from
        the overlap delta (m) and its rate (m/s); zero where delta <= 0."""

    def dissipation_function(self, delta, rate):
        """Rayleigh's dissipation function R, W, with F_d = dR/d(rate)."""
        raise NotImplementedError(f"{type(self).__name__} does not define a dissipation function")

    def contact_force(self, delta, rate, elastic):
        """The dissipative force applied, N: F_d, clipped so that the total
        `elastic` + F_d is >= 0 unless `allow_pull` (module doc)."""
        f = self.force(delta, rate)
        return f if self.allow_pull else jnp.maximum(f, -elastic)


class LinearDashpot(AbstractDissipation):
    """Linear dashpot between touching neighbours:

        F_d = c d(delta)/dt,   R = (c/2) (d(delta)/dt)^2    (delta > 0).

    Attributes:
        damping: c, N s/m, >= 0: one value, or one per contact.

    With Hertz contacts it gives 1 - e growing as v^(-1/5) with impact speed v
    (it damps slow impacts more). Source: the viscous damping of
    granular-chain models, e.g. E. B. Herbold and V. F. Nesterenko, Phys. Rev. E
    75, 021304 (2007).

    Example:
        ```python
        s = jg.presets.fig2()
        setup = jg.Setup(s.striker, s.segments, s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force,
                         interface=s.interface, dissipation=jg.LinearDashpot(damping=0.5))  # N s/m, every contact
        sol = jg.simulate(setup, 3e-4, fields=("dissipated",))
        print(f"damping {float(setup.damping)} N s/m: {float(sol.energy_fraction('dissipated')[-1]):.3f} "
              "of E_in dissipated by 300 us")
        ```
    """

    damping: Float[Array, "*contacts"] = parameter("N s/m", check_nonnegative, "linear dashpot coefficient",
                                                   shape="contact")
    name: ClassVar[str] = "dashpot"

    def __init__(self, damping=0.0, *, allow_pull: bool = False):
        self.damping = coefficient(damping)
        self.allow_pull = bool(allow_pull)

    def force(self, delta, rate):
        """c rate on touching contacts (delta > 0), else 0, N."""
        return jnp.where(delta > 0, self.damping * rate, 0.0)

    def dissipation_function(self, delta, rate):
        return jnp.where(delta > 0, 0.5 * self.damping * rate**2, 0.0)


class Viscoelastic(AbstractDissipation):
    """Viscoelastic damping of Kuwabara-Kono form:

        F_d = eta m_eff a d(delta)/dt,   a = sqrt(R* delta),
        R   = (1/2) eta m_eff a (d(delta)/dt)^2,

    a the Hertz contact radius, m_eff = m_i m_j / (m_i + m_j) the pair's
    effective mass (the bead's mass at the wall), R* the effective radius.

    Attributes:
        eta: eta, 1/(m s), >= 0: one value, or one per contact.

    Brilliantov et al. write the same law as F_d = (3/2) A b sqrt(delta)
    d(delta)/dt (A Hertz's prefactor, b a material time), so b = (2/3) eta m_eff
    sqrt(R*) / A. For a two-body impact at speed v it gives, to first order in
    eta (Schwager and Poeschel 1998),

        1 - e = C1 eta sqrt(R*) m_eff^(3/5) A^(-3/5) v^(1/5),
        C1 = (4/5) B(3/5, 3/2) (5/4)^(3/5) = 1.15345,

    B the beta function (`restitution_deficit`). Sources: G. Kuwabara, K. Kono,
    Jpn. J. Appl. Phys. 26, 1230 (1987); N. V. Brilliantov, F. Spahn,
    J.-M. Hertzsch, T. Poeschel, Phys. Rev. E 53, 5382 (1996); T. Schwager,
    T. Poeschel, Phys. Rev. E 57, 650 (1998).

    Example:
        ```python
        s = jg.presets.fig2()
        setup = jg.Setup(s.striker, s.segments, s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force,
                         interface=s.interface, dissipation=jg.Viscoelastic(eta=1.2e8))  # 1/(m s)
        sol = jg.simulate(setup, 3e-4, fields=("dissipated",))
        print(f"{float(sol.energy_fraction('dissipated')[-1]):.3f} of E_in dissipated by 300 us")
        ```
    """

    eta: Float[Array, "*contacts"] = parameter("1/(m s)", check_nonnegative,
                                               "viscoelastic (Kuwabara-Kono) damping coefficient", shape="contact")
    scale: Float[Array, " C"] | None = None  # m_eff sqrt(R*), kg m^(1/2), once bound
    name: ClassVar[str] = "viscoelastic"

    def __init__(self, eta=0.0, *, allow_pull: bool = False, scale=None):
        self.eta = coefficient(eta)
        self.allow_pull = bool(allow_pull)
        self.scale = scale

    def bind(self, pairs, law) -> "Viscoelastic":
        return Viscoelastic(self.eta, allow_pull=self.allow_pull, scale=pairs.m_eff * jnp.sqrt(pairs.R_star))

    def _viscosity(self, delta):
        # eta m_eff sqrt(R* delta), N s/m; zero, with zero derivative, when apart
        return self.eta * self.scale * safe_sqrt(delta)

    def force(self, delta, rate):
        return self._viscosity(delta) * rate

    def dissipation_function(self, delta, rate):
        return 0.5 * self._viscosity(delta) * rate**2

    @staticmethod
    def restitution_deficit(eta, R_star, m_eff, A, v):
        """1 - e of a head-on two-body impact at speed v, first order in eta (class doc)."""
        return RESTITUTION_C1 * eta * jnp.sqrt(R_star) * m_eff**0.6 * A**-0.6 * jnp.abs(v) ** 0.2


class HuntCrossley(AbstractDissipation):
    """Hunt-Crossley damping, proportional to the elastic force:

        F_d = alpha F_e(delta) d(delta)/dt,   R = (1/2) alpha F_e(delta) (d(delta)/dt)^2,

    F_e the elastic law's force (A delta^(3/2) for Hertz, A = (4/3) E* sqrt(R*)).
    The total force F_e (1 + alpha d(delta)/dt) vanishes at delta = 0, so the
    plain sum only turns tensile when d(delta)/dt < -1/alpha.

    Attributes:
        alpha: alpha, s/m, >= 0: one value, or one per contact.

    For a two-body Hertz impact at speed v, 1 - e = (2/3) alpha v to first
    order. Source: K. H. Hunt, F. R. E. Crossley, J. Appl. Mech. 42, 440 (1975).

    Example:
        ```python
        steel, m, v, alpha = jg.materials.ss316(), 0.45e-3, 0.2, 0.05  # kg, m/s, s/m
        striker = jg.Striker(m, v, steel, shape="sphere", diameter=4.76e-3)
        # a two-body impact: the striker on one free bead
        setup = jg.Setup(striker, [jg.Segment(steel, 1, 4.76e-3, m)], dissipation=jg.HuntCrossley(alpha))
        sol = jg.simulate(setup, 5e-5, fields=("v",))
        e = float(sol.v[-1, 1] - sol.v[-1, 0]) / v  # coefficient of restitution
        print(f"1 - e = {1 - e:.5f}; first order, (2/3) alpha v = {2 / 3 * alpha * v:.5f}")
        assert abs((1 - e) / (2 / 3 * alpha * v) - 1) < 0.02
        ```
    """

    alpha: Float[Array, "*contacts"] = parameter("s/m", check_nonnegative, "Hunt-Crossley damping coefficient",
                                                 shape="contact")
    elastic: object = None  # the elastic law, bound to the chain's contacts, once bound
    name: ClassVar[str] = "hunt_crossley"

    def __init__(self, alpha=0.0, *, allow_pull: bool = False, elastic=None):
        self.alpha = coefficient(alpha)
        self.allow_pull = bool(allow_pull)
        self.elastic = elastic

    def bind(self, pairs, law) -> "HuntCrossley":
        return HuntCrossley(self.alpha, allow_pull=self.allow_pull, elastic=law)

    def _viscosity(self, delta):
        # alpha F_e(delta), N s/m
        return self.alpha * self.elastic.force(delta)

    def force(self, delta, rate):
        return self._viscosity(delta) * rate

    def dissipation_function(self, delta, rate):
        return 0.5 * self._viscosity(delta) * rate**2


# (4/5) B(3/5, 3/2) (5/4)^(3/5) = 2 I (5/4)^(3/5), I = int_0^1 x^(1/2) (1 - x^(5/2))^(1/2) dx:
# the energy a sqrt(delta) d(delta)/dt force takes from the elastic impact (Viscoelastic doc)
RESTITUTION_C1 = 1.1534489
