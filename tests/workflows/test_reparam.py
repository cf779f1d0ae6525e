"""`jaxgran.workflows.reparam`, the bounded reparametrisation of optimise and
fit: every z maps inside the bounds at a fixed total mass, the fixed total's
shift has the implicit-function derivative (against central differences), and
z = 0 is the set-up itself."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxgran.model import presets
from jaxgran.workflows.optimise import TotalMass, design_problem

M = presets.STEEL_BEAD_MASS


def small_protector():
    return presets.protector(n_chain=3, n_protector=4)


PROTECTOR_BOUNDS = {"protector.mass": (0.2 * M, 3 * M), "protector.E": (1e9, 2e11)}


def test_reparametrisation_keeps_bounds_and_the_total_mass_for_any_z():
    s = small_protector()
    pb = design_problem(s, "peak_wall_force", list(PROTECTOR_BOUNDS), PROTECTOR_BOUNDS, constraints=[TotalMass("protector")],
                 t_end=2e-4)
    total = 4 * M
    rng = np.random.default_rng(1)
    for scale in (0.1, 3.0, 30.0):  # near the middle, and deep into the sigmoids' saturated ends
        for _ in range(20):
            z = rng.normal(scale=scale, size=pb.reparam.n)
            p = pb.params(z)
            for name, (lo, hi) in PROTECTOR_BOUNDS.items():
                assert np.all(p[name] >= lo) and np.all(p[name] <= hi), name
            assert abs(p["protector.mass"].sum() - total) <= 1e-12 * total


def test_the_shift_of_a_fixed_total_has_the_implicit_function_derivative():
    # the map z -> masses keeps sum = M, so its Jacobian's columns each sum to 0,
    # and it matches central differences
    s = small_protector()
    pb = design_problem(s, "peak_wall_force", ["protector.mass"], {"protector.mass": (0.2 * M, 3 * M)},
                 constraints=[TotalMass("protector")], t_end=2e-4)
    z = np.array([0.3, -1.2, 2.0, 0.5])
    J = np.asarray(jax.jacfwd(lambda zz: pb.reparam.params(zz)["protector.mass"])(jnp.asarray(z)))
    assert np.max(np.abs(J.sum(axis=0))) < 1e-12 * M
    h = 1e-5
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        fd = (pb.params(z + e)["protector.mass"] - pb.params(z - e)["protector.mass"]) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-6, atol=1e-9 * M)


def test_start_zero_is_the_setup_itself():
    s = presets.fig2()
    pb = design_problem(s, "reflected_fraction", ["magnetic_force"], {"magnetic_force": (0.0, 5.0)})
    assert abs(pb.params(pb.z0[0])["magnetic_force"] - 2.38) < 1e-12
