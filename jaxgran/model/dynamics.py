"""Equations of motion of a granular chain: energy first, force from the energy.

With displacements u (bodies 0..N) and velocities v, the potential is

    V(u) = sum_c U(delta_c) - sum_i f_i u_i,
    delta_c = u_c - u_{c+1}   (contact c between bodies c and c+1),
    delta_N = u_N             (bead N against a fixed wall, when there is one),

with U the contact law's potential (`jaxgran.model.contact`), and
m_i du_i/dt = v_i, m_i dv_i/dt = -dV/du_i + (dissipative forces). The
Hamiltonian H = sum m v^2 / 2 + V is conserved without dissipation; with it,
H + W is, W the work the dissipative forces have taken out
(dW/dt = sum_c F_d,c d(delta_c)/dt = -sum_i f_d,i v_i >= 0), carried as a third
state component w_i = (work through body i) / m_i when the run is damped
(W = sum_i m_i w_i; docs/physics.md, "Dissipation").
Source: Nesterenko, *Dynamics of Heterogeneous Materials* (2001), eq. (1.1);
docs/physics.md, "Conventions" and "Contact law".
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import energy
from .chain import Setup, body_masses, contact_pairs, external_forces, static_state
from .contact import AbstractContact, AbstractDissipation


class ChainDynamics(eqx.Module):
    """The numbers the vector field needs, derived once from a `Setup`.

    Built inside the compiled program, so every field stays differentiable
    with respect to the set-up's leaves.
    """

    mass: Float[Array, " B"]
    inv_mass: Float[Array, " B"]
    law: AbstractContact
    dissipation: AbstractDissipation
    f_ext: Float[Array, " B"]
    F0: Float[Array, " C"]
    delta0: Float[Array, " C"]
    U0: Float[Array, " C"]
    u0: Float[Array, " B"]
    v0: Float[Array, " B"]
    has_wall: bool = eqx.field(static=True)
    damped: bool = eqx.field(static=True, default=True)

    @classmethod
    def from_setup(cls, setup: Setup, damped: bool = True) -> "ChainDynamics":
        """`damped=False` drops the dissipative force from `force` (static):
        only for set-ups whose dissipation coefficients are known to be zero
        and are not differentiated."""
        pairs = contact_pairs(setup)
        law = setup.contact.bind(pairs)
        F0, delta0, u0 = static_state(setup, law)
        v0 = jnp.zeros(setup.n_bodies).at[0].set(setup.striker.velocity)
        mass = body_masses(setup)
        return cls(
            mass=mass,
            inv_mass=1.0 / mass,
            law=law,
            dissipation=setup.dissipation.bind(pairs, law),
            f_ext=external_forces(setup),
            F0=F0,
            delta0=delta0,
            U0=law.potential(delta0),
            u0=u0,
            v0=v0,
            has_wall=setup.wall is not None,
            damped=damped,
        )

    # ---- geometry ---------------------------------------------------------
    def overlaps(self, u):
        """delta_c, m (positive = compressed)."""
        d = u[:-1] - u[1:]
        return jnp.concatenate([d, u[-1:]]) if self.has_wall else d

    def overlap_rates(self, v):
        """d(delta_c)/dt, m/s."""
        rate = v[:-1] - v[1:]
        return jnp.concatenate([rate, v[-1:]]) if self.has_wall else rate

    def _contacts_to_bodies(self, q):
        """Body forces from contact forces q_c (compression positive): -q_c on
        body c, +q_c on body c + 1 (the wall takes its own reaction)."""
        n = self.mass.shape[0] - 1
        on_upper = q if self.has_wall else jnp.concatenate([q, jnp.zeros(1)])
        on_lower = jnp.concatenate([jnp.zeros(1), q[:n]])
        return on_lower - on_upper

    # ---- energy and force ------------------------------------------------
    def contact_potential(self, u):
        """Elastic energy of each contact, U(delta_c), J."""
        return self.law.potential(self.overlaps(u))

    def potential_energy(self, u):
        """V(u) = sum_c U(delta_c) - sum_i f_i u_i, J."""
        return jnp.sum(self.contact_potential(u)) - jnp.dot(self.f_ext, u)

    def contact_force(self, u):
        """Elastic force of each contact, N, compression positive."""
        return self.law.force(self.overlaps(u))

    def conservative_force(self, u):
        """-dV/du, N (autodiff of the potential)."""
        return -jax.grad(self.potential_energy)(u)

    def contact_dissipative_force(self, u, v):
        """The dissipative force of each contact as applied, N (compression
        positive; clipped so that the contact does not pull, unless the law
        has `allow_pull`)."""
        d = self.overlaps(u)
        return self.dissipation.contact_force(d, self.overlap_rates(v), self.law.force(d))

    def dissipative_force(self, u, v):
        """The dissipative force on each body, N."""
        return self._contacts_to_bodies(self.contact_dissipative_force(u, v))

    dashpot_force = dissipative_force  # the name of earlier releases

    def force(self, u, v):
        """Total force on each body, N: f_ext plus, per contact, the elastic
        force dU/d delta and the dissipative force, assembled onto the bodies
        once. This is the analytic -dV/du + dissipation (tests check it against
        `conservative_force`); the hot loop uses it because it costs one pass
        over the contacts."""
        d = self.overlaps(u)
        q = self.law.force(d)
        if self.damped:
            q = q + self.dissipation.contact_force(d, self.overlap_rates(v), q)
        return self.f_ext + self._contacts_to_bodies(q)

    def forces(self, u, v):
        """(total force, dissipative force) on each body, N, from one pass over
        the contacts (the damped state's `vector_field`)."""
        d = self.overlaps(u)
        rate = self.overlap_rates(v)
        q = self.law.force(d)
        q_d = self.dissipation.contact_force(d, rate, q)
        return self.f_ext + self._contacts_to_bodies(q + q_d), self._contacts_to_bodies(q_d)

    def acceleration(self, u, v):
        """dv/dt, m/s^2 (times 1/m, computed once: a division per bead per
        force evaluation is measurably slower)."""
        return self.force(u, v) * self.inv_mass

    def vector_field(self, t, y, args=None):
        """The diffrax vector field: d(u, v)/dt = (v, a(u, v)), or, for the
        state (u, v, w) of a damped run (w_i the work dissipated through body
        i per unit of its mass, J/kg), d(u, v, w)/dt = (v, a, -a_d v), a_d the
        dissipative part of a."""
        if len(y) == 2:
            u, v = y
            return v, self.acceleration(u, v)
        u, v, _ = y
        total, dissipative = self.forces(u, v)
        return v, total * self.inv_mass, -dissipative * self.inv_mass * v

    def splitting_field(self, t, y, args=None):
        """The field the splittings take (`jaxgran.integrate.solvers`): `vector_field`
        for (u, v); for a damped state (u, v, w), (v, a_c, a_d): the
        acceleration of the conservative forces (the kicks) and that of the
        dissipative ones (the dissipation sub-steps, at fixed u)."""
        if len(y) == 2:
            return self.vector_field(t, y)
        u, v, _ = y
        d = self.overlaps(u)
        q = self.law.force(d)
        q_d = self.dissipation.contact_force(d, self.overlap_rates(v), q)
        return (v, (self.f_ext + self._contacts_to_bodies(q)) * self.inv_mass,
                self._contacts_to_bodies(q_d) * self.inv_mass)

    def dissipated_work(self, w):
        """W = sum_i m_i w_i, J, from the per-unit-mass work of a damped state."""
        return jnp.dot(self.mass, w)

    # ---- energy --------------------------------------------------------------
    def kinetic_energy(self, v):
        """m v^2 / 2 per body, J."""
        return energy.kinetic_energy(self.mass, v)

    def hamiltonian(self, u, v):
        """H = sum m v^2 / 2 + V(u), J."""
        return jnp.sum(self.kinetic_energy(v)) + self.potential_energy(u)

    def input_energy(self):
        """E_in = H(0) - H(static) = striker kinetic energy, J."""
        return 0.5 * self.mass[0] * self.v0[0] ** 2

    def contact_excess_energy(self, u):
        """e_c of each contact (`jaxgran.model.energy.contact_excess_energy`), J."""
        return energy.contact_excess_energy(self.law, self.overlaps(u), self.U0, self.F0, self.delta0)

    def body_excess_energy(self, u, v):
        """Kinetic energy of each body plus the striker's gravitational energy
        relative to the start (`jaxgran.model.energy.body_excess_energy`), J."""
        return energy.body_excess_energy(self.mass, v, u, self.f_ext[0], self.u0[0])

    def gauge(self, u):
        """Reading of a gauge inside each bead: the mean of its two contact
        forces, (F_{i-1,i} + F_{i,i+1}) / 2, N (docs/physics.md, "Gauges")."""
        F = self.contact_force(u)
        n = self.mass.shape[0] - 1
        below = F[1 : n + 1] if self.has_wall else jnp.concatenate([F[1:n], jnp.zeros(1)])
        return 0.5 * (F[:n] + below)


def dynamics(setup: Setup) -> ChainDynamics:
    """The `ChainDynamics` of a set-up."""
    return ChainDynamics.from_setup(setup)
