"""Choosing the fixed step from the contact law's stiffness.

The chain is linearised at the expected peak force: each contact c has the
stiffness k_c = dF/d delta of its law at that force, and the angular frequency
omega_c = sqrt(k_c (1/m_c + 1/m_{c+1})) (the wall contact: sqrt(k/m_N)). The
default step of a splitting is `step_factor / max(omega_c)`; its class states
the factor and how it was chosen (`jaxgran.integrate.solvers`). See docs/physics.md,
"Time integration".
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp

from .._checks import is_concrete
from ..model.chain import Setup
from ..model.dynamics import ChainDynamics
from .solvers import DEFAULT_SOLVER, FIXED_STEP, VelocityVerlet, solver_name


def step_factor(solver=None) -> float:
    """The default step factor of `solver` (adaptive solvers start from Verlet's)."""
    name = solver_name(DEFAULT_SOLVER if solver is None else solver)
    return FIXED_STEP.get(name, VelocityVerlet).step_factor


def derivative_step_fraction(solver) -> float:
    """The step for derivatives as a fraction of the default step of `solver`."""
    name = solver_name(solver)
    if name not in FIXED_STEP:
        raise ValueError(f"derivatives need a fixed-step solver ({', '.join(FIXED_STEP)}) or an explicit dt=, "
                         f"got solver={name!r}")
    return FIXED_STEP[name].derivative_step_fraction


def peak_force_estimate(setup: Setup, dyn: ChainDynamics | None = None):
    """Upper estimate of the largest contact force, N: the law's two-body
    collision of the striker with bead 1 (reduced mass mu), or the largest of
    the drives' equivalent impacts (`AbstractDrive.equivalent_impact`), plus
    the largest static force."""
    dyn = ChainDynamics.from_setup(setup) if dyn is None else dyn
    m_s, m_1 = dyn.mass[0], dyn.mass[1]
    mu = m_s * m_1 / (m_s + m_1)
    peak = dyn.law[0].peak_force(mu, setup.striker.velocity)
    for d in setup.drives:
        impact = d.equivalent_impact(dyn.mass)
        if impact is not None:
            peak = jnp.maximum(peak, dyn.law[0].peak_force(*impact))
    return peak + jnp.max(dyn.F0)


def contact_frequencies(setup: Setup, force=None):
    """Linearised angular frequency of each contact at `force` (default: the
    peak estimate plus the contact's static force), rad/s."""
    dyn = ChainDynamics.from_setup(setup)
    F = peak_force_estimate(setup, dyn) + dyn.F0 if force is None else force
    k = dyn.law.stiffness_at_force(F)
    inv_m = dyn.inv_mass
    pair = inv_m[:-1] + inv_m[1:]
    if dyn.has_wall:
        pair = jnp.concatenate([pair, inv_m[-1:]])
    return jnp.sqrt(k * pair)


def choose_dt(setup: Setup, factor: float | None = None, *, solver=None) -> float:
    """The default step of `solver`, s: `factor / max(omega_c)` at the expected
    peak force (the stiffest linearised contact); `factor` defaults to the
    solver's `step_factor`. Needs a concrete set-up.

    Example:
        ```python
        setup = jg.presets.fig2()
        print(f"PEFRL  {jg.choose_dt(setup):.3g} s")                    # 0.08 / omega_max
        print(f"Verlet {jg.choose_dt(setup, solver='verlet'):.3g} s")   # 0.01 / omega_max
        # simulate's default step: this one, rounded down to divide the save interval
        assert jg.simulate(setup, 3e-4).dt <= jg.choose_dt(setup)
        ```
    """
    factor = step_factor(solver) if factor is None else factor
    for leaf in jax.tree_util.tree_leaves(setup):
        if not is_concrete(leaf):
            raise ValueError(
                "choose_dt needs concrete set-up values; inside jit/grad/vmap pass dt= "
                "explicitly (compute it beforehand with jaxgran.choose_dt(setup))"
            )
    omega = float(jnp.max(contact_frequencies(setup)))
    if not math.isfinite(omega) or omega <= 0:
        raise ValueError("cannot choose a step: the chain has no loaded or impacted contact; pass dt=")
    return factor / omega


@eqx.filter_jit
def lane_frequencies(stacked):
    """The largest linearised contact frequency of each lane, rad/s."""
    return jax.vmap(lambda s: jnp.max(contact_frequencies(s)))(stacked)


def _max_frequency(stacked):
    return jnp.max(lane_frequencies(stacked))


def choose_dt_batch(stacked: Setup, factor: float | None = None, *, solver=DEFAULT_SOLVER) -> float:
    """One step for all lanes: `factor / omega_max` over the batch, s
    (`factor` defaults to the solver's step factor, as in `choose_dt`)."""
    factor = step_factor(solver) if factor is None else factor
    return factor / float(_max_frequency(stacked))
