"""Dissipative contact forces, added to the elastic law of `jaxgran.contact`.

A dissipation piece maps the overlap delta and its rate d(delta)/dt of each
contact to a force along the contact (compression positive). It acts only on
touching contacts. See docs/physics.md, "Dissipation".
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._fields import parameter
from .._checks import check_nonnegative
from .base import register


DISSIPATIONS: dict[str, type] = {}
"""Dissipative pieces by name (every named subclass of `AbstractDissipation`)."""


class AbstractDissipation(eqx.Module):
    """A dissipative contact force. Its parameters are `jaxgran._fields.parameter`
    fields, so the parameter table names them (`damping` for the dashpot), and
    scenario files take them in `[chain]` beside `dissipation = "NAME"`.

    Class attribute `name`: its name in scenario files. Its constructor takes
    its parameters as keyword arguments. A piece that needs the pairs'
    geometry or masses (a viscoelastic law) overrides `bind`.
    """

    name: ClassVar[str | None] = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        register(DISSIPATIONS, cls, "dissipation")

    def bind(self, pairs) -> "AbstractDissipation":
        """The piece bound to a chain's contacts (`jaxgran.contact.ContactPairs`);
        by default it needs nothing from them."""
        del pairs
        return self

    @abc.abstractmethod
    def force(self, delta, rate):
        """Dissipative force of each contact, N (compression positive), from
        the overlap delta (m) and its rate (m/s); zero where delta <= 0."""


class LinearDashpot(AbstractDissipation):
    """Linear dashpot between touching neighbours: F_d = c d(delta)/dt for delta > 0.

    Attributes:
        damping: c, N s/m, >= 0.

    Source: the viscous damping of granular-chain models, e.g. E. B. Herbold and
    V. F. Nesterenko, Phys. Rev. E 75, 021304 (2007).
    """

    damping: Float[Array, ""] = parameter("N s/m", check_nonnegative, "linear dashpot coefficient")
    name: ClassVar[str] = "dashpot"

    def __init__(self, damping=0.0):
        self.damping = jnp.asarray(damping, dtype=float)

    def force(self, delta, rate):
        """c rate on touching contacts (delta > 0), else 0, N."""
        return jnp.where(delta > 0, self.damping * rate, 0.0)
