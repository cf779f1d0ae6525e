"""Derivatives of the steel-side energy fraction with respect to the magnetic
force: reverse mode (jax.grad) and forward mode (jax.jvp)
against central finite differences of the same discrete solve."""

import equinox as eqx
import jax
import numpy as np
import pytest

import jaxgran as jg

DT = 2e-8  # converged for the derivative: dt = 1e-8 changes it by 1e-5 relative
T_END = 4e-4  # past the interface: gaps have opened and closed


def reflected_fraction(force, adjoint="reverse"):
    setup = eqx.tree_at(lambda s: s.magnetic_force, jg.presets.fig2(), force)
    sol = jg.simulate(setup, T_END, save_every=2e-5, dt=DT, fields=("segment_energy",), mode=adjoint)
    return sol.energy_fraction("near")[-1]


@pytest.fixture(scope="module")
def finite_difference():
    # the map is only C^1 (Hertz force ~ delta^(3/2)), so the FD step must be small
    h = 1e-5
    return float((reflected_fraction(2.38 + h) - reflected_fraction(2.38 - h)) / (2 * h))


def test_grad_matches_finite_difference(finite_difference):
    g = float(jax.grad(reflected_fraction)(2.38))
    assert np.isfinite(g)
    assert g == pytest.approx(finite_difference, rel=1e-4)


def test_jvp_matches_finite_difference_and_grad(finite_difference):
    _, tangent = jax.jvp(lambda f: reflected_fraction(f, "forward"), (2.38,), (1.0,))
    assert np.isfinite(float(tangent))
    assert float(tangent) == pytest.approx(finite_difference, rel=1e-4)
    assert float(tangent) == pytest.approx(float(jax.grad(reflected_fraction)(2.38)), rel=1e-10)
