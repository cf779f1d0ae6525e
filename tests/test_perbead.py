"""Per-bead masses, diameters and moduli; tapered and decorated chains."""

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.io import scenario
from jaxgran.model.chain import static_contact_forces, static_state
from jaxgran.model.materials import ss316

D = 4.76e-3
RNG = np.random.default_rng(7)


def _striker():
    return jg.Striker(0.47e-3, 0.44, jg.materials.alumina())


def test_per_bead_segment_equals_single_bead_segments():
    """One segment with per-bead masses, diameters and moduli runs exactly as
    the same beads written as one-bead segments (to 1e-13 relative)."""
    n = 6
    m = 0.45e-3 * (1 + 0.3 * RNG.random(n))
    d = D * (1 + 0.1 * RNG.random(n))
    E = 193e9 * (1 + 0.2 * RNG.random(n))
    one = jg.Setup(_striker(), [jg.Segment(jg.Material(E, 0.3, 8000.0, "s"), n, d, m, name="s")],
                   jg.Wall(ss316()), gravity=9.81, magnetic_force=1.0, interface=1)
    many = jg.Setup(_striker(), [jg.Segment(jg.Material(E[k], 0.3, 8000.0, "s"), 1, d[k], m[k], name=f"s{k}")
                                 for k in range(n)], jg.Wall(ss316()), gravity=9.81, magnetic_force=1.0, interface=n)
    dt = jg.choose_dt(one)
    assert dt == jg.choose_dt(many)
    a = jg.simulate(one, 2e-4, save_every=1e-6, dt=dt)
    b = jg.simulate(many, 2e-4, save_every=1e-6, dt=dt)
    for f in ("u", "v", "contact_force", "gauge"):
        x, y = np.asarray(a.fields[f]), np.asarray(b.fields[f])
        assert np.max(np.abs(x - y)) <= 1e-13 * np.max(np.abs(y)), f
    # the energy partition groups differently but adds up the same
    assert np.allclose(a.energy_fraction("near"), b.energy_fraction("near"), atol=1e-13)


@pytest.mark.slow  # moved with the default suite at 4 min 45 s; .ci/run still runs it
def test_tapered_chain_static_state_and_energy():
    """A tapered chain: d_k = d0 (1 - q)^k, m_k = rho pi d_k^3 / 6; its static
    contact forces are the loads above (closed form), its static state is in
    equilibrium, and energy is conserved at the default step."""
    q = 0.05
    seg = jg.presets.tapered(ss316(), 12, D, q, name="taper")
    d = D * (1 - q) ** np.arange(12)
    m = 8000.0 * np.pi * d**3 / 6
    assert np.allclose(np.asarray(seg.diameter), d, rtol=1e-15)
    setup = jg.Setup(_striker(), [seg], jg.Wall(ss316()), gravity=9.81, magnetic_force=0.5)
    F0 = np.asarray(static_contact_forces(setup))
    expected = np.concatenate([[0.0], 0.5 + 9.81 * np.cumsum(m)])
    assert np.allclose(F0, expected, rtol=1e-13)
    # equilibrium: the net force on every bead vanishes at the static state
    dyn = jg.dynamics(setup)
    _, _, u0 = static_state(setup)
    net = np.asarray(dyn.force(u0, np.zeros_like(u0)))[1:]
    assert np.max(np.abs(net)) < 1e-9 * expected.max()
    sol = jg.simulate(setup, 1e-3, save_every=1e-6)
    assert np.max(np.abs(np.asarray(sol.energy_error))) < 1e-5


def test_decorated_chain_alternates():
    seg = jg.presets.decorated(ss316(), 7, D, D / 2)
    d = np.asarray(seg.diameter)
    assert np.all(d[::2] == D) and np.all(d[1::2] == D / 2)
    m = np.asarray(seg.bead_mass)
    assert np.allclose(m[1] / m[0], 1 / 8, rtol=1e-14)
    with pytest.raises(ValueError, match="ratio"):
        jg.presets.tapered(ss316(), 5, D, 1.0)


def test_scenario_lists_per_bead_and_refuses_wrong_length():
    toml = """
[striker]
mass = 4.7e-4
velocity = 0.44
material = "alumina"
[[segment]]
name = "s"
material = "ss316"
count = 3
diameter = 4.76e-3
mass = [4.5e-4, 4.0e-4, 3.5e-4]
[wall]
material = "ss316"
"""
    setup, _ = scenario.loads(toml)
    assert np.array_equal(np.asarray(setup.segments[0].mass), [4.5e-4, 4.0e-4, 3.5e-4])
    with pytest.raises(ValueError, match=r"mass must be a scalar or have shape \(3,\)"):
        scenario.loads(toml.replace("[4.5e-4, 4.0e-4, 3.5e-4]", "[4.5e-4, 4.0e-4]"))
    with pytest.raises(ValueError, match="segment\\[0\\].mass must be a number or a list"):
        scenario.loads(toml.replace("[4.5e-4, 4.0e-4, 3.5e-4]", '"heavy"'))


@pytest.mark.slow  # moved with the default suite at 4 min 45 s; .ci/run still runs it
def test_gradient_with_respect_to_one_bead_mass_matches_finite_difference():
    """d(reflected share)/d(mass of steel bead 3), forward mode through the
    per-bead leaf, against a central difference."""
    setup = jg.presets.fig2()
    obs = jg.observe.observables.EnergyFraction("near", window=(2e-4, 3e-4))
    s = jg.sensitivity(setup, obs, "steel.mass[3]", 3e-4)
    h = 2e-6
    up = jg.sensitivity(setup, obs, "steel.mass[3]", 3e-4, at={"steel.mass[3]": [0.45e-3 + h]}, dt=s.dt)
    dn = jg.sensitivity(setup, obs, "steel.mass[3]", 3e-4, at={"steel.mass[3]": [0.45e-3 - h]}, dt=s.dt)
    fd = (up.value[0] - dn.value[0]) / (2 * h)
    g = float(s.gradient["steel.mass[3]"])
    assert abs(g - fd) < 1e-3 * abs(fd), (g, fd)
