"""Static equilibrium and a two-bead collision."""

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.model import materials


@pytest.mark.parametrize("name", ["fig1", "fig2", "fig3", "fig2_reversed"])
def test_static_residual(name):
    setup = jg.presets.get(name)
    dyn = jg.dynamics(setup)
    force = np.asarray(dyn.conservative_force(dyn.u0))[1:]  # beads; the striker falls freely
    load = float(np.asarray(dyn.F0).max())
    assert np.abs(force).max() < 1e-9 * load
    # overlaps at rest reproduce F0 = A delta0^(3/2); overlaps are differences of
    # displacements that add up over the chain (2 mm for fig3's 2000 contacts
    # against 1 um overlaps), which costs about three of float64's 16 digits.
    np.testing.assert_allclose(np.asarray(dyn.contact_force(dyn.u0))[1:], np.asarray(dyn.F0)[1:], rtol=1e-11)
    # the interface of fig2 carries F_m + weight of the 21 beads above it (docs/physics.md, "Loads and the static state": 2.473 N)
    if name == "fig2":
        iface = setup.interface_contact()
        assert float(dyn.F0[iface]) == pytest.approx(2.38 + 21 * 0.45e-3 * 9.81, rel=1e-12)


def test_head_on_collision_exchanges_velocities():
    mat = materials.ss316()
    d = 4.76e-3
    m = jg.model.chain.sphere_mass(d, mat.density)
    setup = jg.Setup(jg.Striker(m, 0.3, mat, shape="sphere", diameter=d), [jg.Segment(mat, 1, d)], wall=None)
    sol = jg.simulate(setup, 3e-5, save_every=1e-6, fields=("v", "contact_force"))
    v = np.asarray(sol.v)
    assert np.asarray(sol.contact_force)[-1].max() == 0.0  # separated again
    np.testing.assert_allclose(v[-1], [0.0, 0.3], atol=1e-6 * 0.3)
