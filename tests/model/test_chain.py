"""`jaxgran.model.chain`, the set-up: per-bead masses, diameters and moduli
(one segment runs exactly as the same beads as one-bead segments), tapered and
decorated chains (static forces against the closed form of the loads above),
the reversed chain, and bad input refused with a message that names the
argument and the value; a billion beads are refused before any per-bead array
is built (`no_allocation` in tests/conftest.py)."""

import math

import jax
import numpy as np
import pytest

import jaxgran as jg
from jaxgran import cli
from jaxgran.io import scenario
from jaxgran.model import materials, presets
from jaxgran.model.chain import reversed_chain, static_contact_forces, static_state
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


M = presets.STEEL_BEAD_MASS


def small_protector():
    return presets.protector(n_chain=3, n_protector=4)


def test_reversed_fig2_is_the_fig2_reversed_preset_and_reversing_twice_is_the_identity():
    for a, b in ((reversed_chain(presets.fig2()), presets.fig2_reversed()),
                 (reversed_chain(reversed_chain(presets.fig2())), presets.fig2())):
        la, ta = jax.tree_util.tree_flatten(a)
        lb, tb = jax.tree_util.tree_flatten(b)
        assert ta == tb
        assert all(np.array_equal(x, y) for x, y in zip(la, lb))


def test_reversed_chain_flips_per_bead_arrays():
    s = small_protector()
    masses = M * np.array([0.5, 1.0, 1.5, 2.0])
    s = jg.model.params.set_params(s, {"protector.mass": masses})
    r = reversed_chain(s)
    assert [seg.name for seg in r.segments] == ["protector", "steel"]
    assert np.array_equal(np.asarray(r.segments[0].mass), masses[::-1])
    assert np.array_equal(np.asarray(jg.model.chain.body_masses(r))[1:], np.asarray(jg.model.chain.body_masses(s))[1:][::-1])


def test_reversed_chain_keeps_the_striker_and_wall_contacts_and_reverses_the_rest():
    s = presets.fig2()
    eta = np.arange(s.n_contacts, dtype=float)
    s = jg.Setup(s.striker, s.segments, s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force,
                 interface=s.interface, dissipation=jg.Viscoelastic(eta))
    r = reversed_chain(s)
    e = np.asarray(r.dissipation.eta)
    assert e[0] == 0 and e[-1] == eta[-1] and np.array_equal(e[1:-1], eta[1:-1][::-1])
    assert np.array_equal(np.asarray(reversed_chain(r).dissipation.eta), eta)


def good_setup(**kw):
    mat = materials.ss316()
    st = kw.pop("striker", jg.Striker(0.45e-3, 0.44, mat))
    segs = kw.pop("segments", [jg.Segment(mat, 3, D)])
    return jg.Setup(st, segs, jg.Wall(mat), **kw)


@pytest.mark.parametrize("mass,match", [(0.0, "mass must be > 0, got 0.0"), (-1e-3, "mass must be > 0"),
                                        (math.nan, "mass must be finite")])
def test_bad_masses(mass, match):
    mat = materials.ss316()
    with pytest.raises(ValueError, match="Segment 'ss316': " + match):
        jg.Segment(mat, 3, D, mass=mass)
    with pytest.raises(ValueError, match="Striker." + match):
        jg.Striker(mass, 0.44, mat)


def test_bad_counts_and_empty_chain():
    mat = materials.ss316()
    with pytest.raises(ValueError, match="Segment.count must be a positive integer, got 0"):
        jg.Segment(mat, 0, D)
    with pytest.raises(ValueError, match="Segment.count must be a positive integer, got 2.5"):
        jg.Segment(mat, 2.5, D)
    with pytest.raises(ValueError, match="empty chain"):
        jg.Setup(jg.Striker(1e-3, 1.0, mat), [], jg.Wall(mat))


def test_bad_diameter_velocity_loads():
    mat = materials.ss316()
    with pytest.raises(ValueError, match="diameter must be > 0, got -0.001"):
        jg.Segment(mat, 2, -1e-3)
    with pytest.raises(ValueError, match="Striker.velocity must be finite, got inf"):
        jg.Striker(1e-3, math.inf, mat)
    with pytest.raises(ValueError, match="Setup.gravity must be finite, got nan"):
        good_setup(gravity=math.nan)
    with pytest.raises(ValueError, match="Setup.damping must be >= 0"):
        good_setup(damping=-1.0)
    with pytest.raises(ValueError, match=r"Setup.forces must have shape \(3,\)"):
        good_setup(forces=[1.0, 2.0])
    with pytest.raises(ValueError, match="no static equilibrium"):
        jg.Setup(jg.Striker(1e-3, 1.0, mat), [jg.Segment(mat, 2, D)], None, gravity=9.81)
    with pytest.raises(ValueError, match="Striker.shape must be 'flat' or 'sphere', got 'cube'"):
        jg.Striker(1e-3, 1.0, mat, shape="cube")


FIG2 = jg.presets.fig2()
T = 2e-4


def test_shapes_that_cannot_be_right_are_refused():
    """Per-bead values only where a segment allows them; one value elsewhere."""
    from jaxgran.model.materials import Material, ss316

    seg = FIG2.segments
    with pytest.raises(ValueError, match="has no effect for shape='flat'"):
        jg.Striker(4.7e-4, 0.44, ss316(), shape="flat", diameter=5e-3)
    with pytest.raises(ValueError, match="striker.E must be one value"):
        jg.Setup(jg.Striker(4.7e-4, 0.44, Material([3e11, 3e11, 3e11], 0.2, 3900.0)), seg, FIG2.wall)
    with pytest.raises(ValueError, match="wall.E must be one value"):
        jg.Setup(FIG2.striker, seg, jg.Wall(Material([2e11, 2e11], 0.3, 8000.0)))
    three = jg.Segment(Material(2e11, [0.3, 0.3, 0.3], 8000.0), 3, 4.76e-3)
    with pytest.raises(ValueError, match="custom.nu must be one value"):
        jg.Setup(FIG2.striker, [three], FIG2.wall)
    bad = jg.Setup(FIG2.striker, seg, FIG2.wall, interface=2)
    bad = __import__("equinox").tree_at(lambda s: s.gravity, bad, np.array([9.81, 9.81]))
    with pytest.raises(ValueError, match="gravity must be one value, got shape"):
        jg.simulate(bad, T)


def _viscoelastic_fig2():
    base = jg.presets.fig2()
    return jg.Setup(base.striker, base.segments, base.wall, dissipation=jg.Viscoelastic(1.0))


@pytest.mark.parametrize("make, match", [
    (lambda: jg.Segment(jg.materials.ss316(), 3, 4.76e-3, ["a", "b", "c"]), r"Segment 'ss316': mass must be a number"),
    (lambda: jg.Striker(None, 0.44, jg.materials.ss316()), "Striker.mass must be a number"),
    (lambda: jg.Material("hard", 0.3, 7800.0), "Material 'custom': E must be a number"),
    (lambda: jg.presets.tapered(jg.materials.ss316(), 5, 4.76e-3, "abc"), "ratio must be a number"),
    (lambda: jg.presets.tapered(jg.materials.ss316(), 2000, 4.76e-3, 0.9), "last bead's diameter"),
    (lambda: jg.sweep(jg.presets.fig2(), {"forces": [0.0, 1.0]}, ["energy_error"], 1e-5),
     r"for one bead give forces\[k\]"),
    (lambda: jg.sweep(jg.presets.fig2(), {"magnetic_force": [0.0, None]}, ["energy_error"], 1e-5),
     "values must be numbers"),
    (lambda: jg.simulate(jg.presets.fig2(), 1e-5, save_every=1e-6, dt=3e-6), "exceeds save_every"),
    (lambda: jg.model.params.resolve(_viscoelastic_fig2(), "damping"),
     "belongs to the LinearDashpot dissipation, but this set-up's is Viscoelastic, whose coefficients are eta"),
])
def test_messages_name_the_argument(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def _fig2_toml(tmp_path, **replace):
    text = scenario.dumps(jg.presets.get("fig2"), jg.presets.run_defaults("fig2"))
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "s.toml"
    path.write_text(text)
    return str(path)


def test_a_billion_beads_are_refused_without_allocating(tmp_path, no_solve, no_allocation):
    path = _fig2_toml(tmp_path, **{"count = 20": "count = 1000000000"})
    with pytest.raises(ValueError, match=r"1,000,000,022 beads .*steel: 1,000,000,000.*check the segments' counts"):
        scenario.load(path)
    with pytest.raises(SystemExit, match="^error: .*more than the limit of 1,000,000"):
        cli.main(["simulate", path, "--out", str(tmp_path / "r.npz")])


def test_no_allocation_fails_a_set_up_with_large_per_bead_arrays(monkeypatch, no_allocation):
    """The `no_allocation` fixture of tests/conftest.py: a set-up of 2e7 beads
    (MAX_BEADS raised past it) fails when it builds its per-bead arrays; a small
    one is built as usual."""
    mat = materials.ss316()
    jg.Setup(jg.Striker(0.45e-3, 0.44, mat), [jg.Segment(mat, 3, D)], jg.Wall(mat))
    monkeypatch.setattr(jg.model.chain, "MAX_BEADS", 10**9)
    with pytest.raises(AssertionError, match="an array of 20,000,000 elements was built"):
        jg.Setup(jg.Striker(0.45e-3, 0.44, mat), [jg.Segment(mat, 2 * 10**7, D)], jg.Wall(mat))
