"""A fixed-step velocity-Verlet integrator written as a diffrax solver.

One diffrax step of length H advances `substeps` Verlet steps of h = H / substeps:

    v_{1/2} = v_n + (h/2) a(u_n, v_n),
    u_{n+1} = u_n + h v_{1/2},
    v_{n+1} = v_{1/2} + (h/2) a(u_{n+1}, v_{1/2}).

It is symplectic and second order for forces that depend on u only; the
acceleration is carried between steps (first same as last), so each Verlet step
costs one force evaluation. Packing many Verlet steps into one diffrax step
keeps diffrax's per-step bookkeeping off the hot loop. A dashpot force is
evaluated at the half-step velocity (first-order in the damping only).
Source: W. C. Swope et al., J. Chem. Phys. 76, 637 (1982); E. Hairer, C. Lubich,
G. Wanner, *Geometric Numerical Integration* (Springer 2006), sec. I.1.4.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import diffrax
import equinox as eqx
import jax


class VelocityVerlet(diffrax.AbstractSolver):
    """Velocity Verlet for an `ODETerm` whose vector field maps (u, v) to (v, a).

    Attributes:
        substeps: Verlet steps per diffrax step (static).
        unroll: loop unrolling of the sub-steps (static, speed only).
    """

    substeps: int = eqx.field(static=True, default=1)
    unroll: int = eqx.field(static=True, default=1)

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar[Callable[..., diffrax.LocalLinearInterpolation]] = (
        diffrax.LocalLinearInterpolation
    )

    def __check_init__(self):
        if self.substeps < 1:
            raise ValueError(f"VelocityVerlet.substeps must be >= 1, got {self.substeps}")

    def order(self, terms):
        return 2

    def _acc(self, terms, t, u, v, args):
        return terms.vf(t, (u, v), args)[1]

    def init(self, terms, t0, t1, y0, args):
        u, v = y0
        return self._acc(terms, t0, u, v, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        del made_jump
        h = (t1 - t0) / self.substeps
        half = 0.5 * h

        def body(i, carry):
            u, v, a = carry
            v_half = v + half * a
            u = u + h * v_half
            a = self._acc(terms, t0 + (i + 1) * h, u, v_half, args)
            return u, v_half + half * a, a

        u, v = y0
        u, v, a = jax.lax.fori_loop(0, self.substeps, body, (u, v, solver_state), unroll=self.unroll)
        y1 = (u, v)
        return y1, None, dict(y0=y0, y1=y1), a, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


def adaptive_solver(name: str) -> diffrax.AbstractSolver:
    """The diffrax adaptive solvers offered for verification."""
    solvers = {"tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5, "dopri8": diffrax.Dopri8}
    try:
        return solvers[name]()
    except KeyError:
        raise ValueError(
            f"unknown solver {name!r}; valid: 'verlet', {', '.join(map(repr, solvers))}"
        ) from None


SOLVERS = ("verlet", "tsit5", "dopri5", "dopri8")
