"""Equations of motion of a Hertzian chain: energy first, force from the energy.

With displacements u (bodies 0..N) and velocities v, the potential is

    V(u) = sum_c U(delta_c; A_c) - sum_i f_i u_i,
    delta_c = u_c - u_{c+1}   (contact c between bodies c and c+1),
    delta_N = u_N             (bead N against a fixed wall, when there is one),

and m_i du_i/dt = v_i, m_i dv_i/dt = -dV/du_i + (dashpot forces). The
Hamiltonian H = sum m v^2 / 2 + V is conserved without damping.
Source: Nesterenko, *Dynamics of Heterogeneous Materials* (2001), eq. (1.1);
`physics.md`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .chain import Setup, body_masses, contact_prefactors, external_forces, static_state
from .contact import hertz_force, hertz_potential


class ChainDynamics(eqx.Module):
    """The numbers the vector field needs, derived once from a `Setup`.

    Built inside the compiled program, so every field stays differentiable
    with respect to the set-up's leaves.
    """

    mass: Float[Array, " B"]
    inv_mass: Float[Array, " B"]
    A: Float[Array, " C"]
    f_ext: Float[Array, " B"]
    damping: Float[Array, ""]
    F0: Float[Array, " C"]
    delta0: Float[Array, " C"]
    U0: Float[Array, " C"]
    u0: Float[Array, " B"]
    v0: Float[Array, " B"]
    has_wall: bool = eqx.field(static=True)
    damped: bool = eqx.field(static=True, default=True)

    @classmethod
    def from_setup(cls, setup: Setup, damped: bool = True) -> "ChainDynamics":
        """`damped=False` drops the dashpot from `force` (static): only for
        set-ups whose damping is known to be zero and is not differentiated."""
        F0, delta0, u0 = static_state(setup)
        v0 = jnp.zeros(setup.n_bodies).at[0].set(setup.striker.velocity)
        mass = body_masses(setup)
        A = contact_prefactors(setup)
        return cls(
            mass=mass,
            inv_mass=1.0 / mass,
            A=A,
            f_ext=external_forces(setup),
            damping=setup.damping,
            F0=F0,
            delta0=delta0,
            U0=hertz_potential(delta0, A),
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

    def _contacts_to_bodies(self, q):
        """Body forces from contact forces q_c (compression positive): -q_c on
        body c, +q_c on body c + 1 (the wall takes its own reaction)."""
        n = self.mass.shape[0] - 1
        on_upper = q if self.has_wall else jnp.concatenate([q, jnp.zeros(1)])
        on_lower = jnp.concatenate([jnp.zeros(1), q[:n]])
        return on_lower - on_upper

    # ---- energy and force ------------------------------------------------
    def contact_potential(self, u):
        """Elastic energy of each contact, U(delta_c) = (2/5) A_c delta_c^(5/2), J."""
        return hertz_potential(self.overlaps(u), self.A)

    def potential_energy(self, u):
        """V(u) = sum_c U(delta_c) - sum_i f_i u_i, J."""
        return jnp.sum(self.contact_potential(u)) - jnp.dot(self.f_ext, u)

    def contact_force(self, u):
        """Hertz force of each contact, N, compression positive."""
        return hertz_force(self.overlaps(u), self.A)

    def conservative_force(self, u):
        """-dV/du, N (autodiff of the potential)."""
        return -jax.grad(self.potential_energy)(u)

    def dashpot_force(self, u, v):
        """Linear dashpot gamma (v_c - v_{c+1}) on touching contacts, N."""
        rate = v[:-1] - v[1:]
        if self.has_wall:
            rate = jnp.concatenate([rate, v[-1:]])
        touching = self.overlaps(u) > 0
        return self._contacts_to_bodies(jnp.where(touching, self.damping * rate, 0.0))

    def force(self, u, v):
        """Total force on each body, N: f_ext plus, per contact, the Hertz force
        dU/d delta and the dashpot, assembled onto the bodies once. This is the
        analytic -dV/du + dashpot (tests check it against `conservative_force`);
        the hot loop uses it because it costs one pass over the contacts."""
        d = self.overlaps(u)
        q = hertz_force(d, self.A)
        if self.damped:
            rate = v[:-1] - v[1:]
            if self.has_wall:
                rate = jnp.concatenate([rate, v[-1:]])
            q = q + jnp.where(d > 0, self.damping * rate, 0.0)
        return self.f_ext + self._contacts_to_bodies(q)

    def acceleration(self, u, v):
        """dv/dt, m/s^2 (times 1/m, computed once: a division per bead per
        force evaluation is measurably slower)."""
        return self.force(u, v) * self.inv_mass

    def vector_field(self, t, y, args=None):
        """d(u, v)/dt = (v, a(u, v)); the diffrax vector field."""
        u, v = y
        return v, self.acceleration(u, v)

    # ---- energy bookkeeping ----------------------------------------------
    def kinetic_energy(self, v):
        """m v^2 / 2 per body, J."""
        return 0.5 * self.mass * v**2

    def hamiltonian(self, u, v):
        """H = sum m v^2 / 2 + V(u), J."""
        return jnp.sum(self.kinetic_energy(v)) + self.potential_energy(u)

    def input_energy(self):
        """E_in = H(0) - H(static) = striker kinetic energy, J."""
        return 0.5 * self.mass[0] * self.v0[0] ** 2

    def contact_excess_energy(self, u):
        """e_c = U(delta_c) - U(delta0_c) - F0_c (delta_c - delta0_c) >= 0, J.

        The local energy of each contact above the loaded static state; convexity
        of U makes it non-negative. Source: `physics.md`, "Energy".
        """
        d = self.overlaps(u)
        return hertz_potential(d, self.A) - self.U0 - self.F0 * (d - self.delta0)

    def body_excess_energy(self, u, v):
        """Kinetic energy of each body, plus the striker's gravitational energy
        -f_0 (u_0 - u_0(0)): what the virtual work of the loads leaves over."""
        striker = jnp.arange(v.shape[0]) == 0  # elementwise, so it fuses (a scatter would not)
        return self.kinetic_energy(v) - jnp.where(striker, self.f_ext[0] * (u[0] - self.u0[0]), 0.0)

    def gauge(self, u):
        """Reading of a gauge inside each bead: the mean of its two contact
        forces, (F_{i-1,i} + F_{i,i+1}) / 2, N (`physics.md`, "Gauges")."""
        F = self.contact_force(u)
        n = self.mass.shape[0] - 1
        below = F[1 : n + 1] if self.has_wall else jnp.concatenate([F[1:n], jnp.zeros(1)])
        return 0.5 * (F[:n] + below)


def dynamics(setup: Setup) -> ChainDynamics:
    """The `ChainDynamics` of a set-up."""
    return ChainDynamics.from_setup(setup)
