"""`jaxgran.model.params`, the parameter table: one source for names, units and
checks; refusals of parameters that cannot act and of loads that leave a
contact in tension; one bead's entry and a whole per-bead array as sweep axes
(against set-ups built by hand with that change)."""

import numpy as np
import pytest
from helpers import steel_chain

import jaxgran as jg
from jaxgran.model import params

T = 2e-4  # s: enough for the impact to reach the first beads


def test_every_active_parameter_has_a_unit_and_is_in_the_saved_units():
    setup = jg.presets.fig2()
    names = params.names(setup)
    for expected in ("magnetic_force", "gravity", "damping", "forces", "striker.mass", "striker.velocity",
                     "striker.E", "steel.E", "steel.mass", "steel.diameter", "ptfe.nu", "wall.E"):
        assert expected in names
    # explicit masses: densities cannot act; a flat striker has no diameter
    for inactive in ("steel.density", "ptfe.density", "striker.density", "striker.diameter", "wall.density"):
        assert inactive not in names
    units = jg.describe(setup)["units"]
    assert set(units) == set(names)
    assert units["steel.E"] == "Pa" and units["striker.velocity"] == "m/s" and units["damping"] == "N s/m"


def test_free_chain_under_load_refused_alone_and_in_a_sweep():
    free = steel_chain(4, 0.1)
    with pytest.raises(ValueError, match="free chain under a load"):
        jg.Setup(free.striker, free.segments, None, gravity=9.81)
    with pytest.raises(ValueError, match="'gravity' has no effect: Setup.wall is None: a free chain under a load"):
        jg.sweep(free, {"gravity": [0.0, 9.81]}, ["energy_error"], T, progress_meter=jg.NoProgressMeter())
    with pytest.raises(ValueError, match="free chain under a load"):  # and no derivative at such a point
        jg.sensitivity(free, "energy_error", "gravity", T)


def test_a_load_that_leaves_a_contact_in_tension_is_refused_at_the_weight_of_bead_1():
    """fig2's bead 1 (the magnet) weighs m1 g; a magnetic pull just below it
    leaves contact 1 compressed (m1 g - F > 0) and is a state at rest, one just
    above it would put contact 1 in tension, which a contact cannot carry."""
    import equinox as eqx
    import jax.numpy as jnp

    setup = jg.presets.fig2()
    m1 = float(np.asarray(jg.model.chain.body_masses(setup))[1])
    weight = m1 * float(setup.gravity)
    pull = lambda f: eqx.tree_at(lambda s: s.magnetic_force, setup, jnp.asarray(f))  # noqa: E731
    params.validate(pull(-0.99 * weight))
    F0 = np.asarray(jg.model.chain.static_contact_forces(pull(-0.99 * weight)))
    assert F0[1] == pytest.approx(0.01 * weight, rel=1e-9) and np.all(F0 >= 0)
    with pytest.raises(ValueError, match=r"leave contact 1 \('magnet\|steel'\) in tension"):
        params.validate(pull(-1.01 * weight))
    with pytest.raises(ValueError, match=r"magnetic_force = -1.0 N.*in tension"):
        jg.simulate(pull(-1.0), T)
    with pytest.raises(ValueError, match=r"in tension in lane \[2\] of the batch"):
        jg.sweep(setup, {"magnetic_force": [0.0, 1.0, -1.0]}, ["energy_error"], T, progress_meter=jg.NoProgressMeter())


@pytest.mark.parametrize("v", [0.0, -0.44])
def test_a_striker_that_does_not_strike_is_refused(v):
    """E_in = m v^2 / 2 is the denominator of every share: v = 0 would give 0/0.
    A striker moving away is refused as it is built; one at rest by the set-up
    (a drive may move a striker at rest)."""
    s = jg.presets.fig2()
    with pytest.raises(ValueError, match=r"triker.velocity must be .*never strikes"):
        jg.Setup(jg.Striker(s.striker.mass, v, s.striker.material), s.segments, s.wall)
    with pytest.raises(ValueError, match=r"striker.velocity must be (> 0|>= 0).*index \[1\].*never strikes"):
        jg.sweep(s, {"velocity": [0.44, v]}, ["energy_error"], T, progress_meter=jg.NoProgressMeter())


@pytest.mark.parametrize("name, why", [
    ("ptfe.density", "explicit masses"),
    ("striker.density", "striker's mass is given"),
    ("striker.diameter", "flat"),
    ("wall.density", "rigid"),
])
def test_parameters_without_effect_are_refused(name, why):
    with pytest.raises(ValueError, match=why):
        jg.sweep(jg.presets.fig2(), {name: [1.0, 2.0]}, ["energy_error"], T, progress_meter=jg.NoProgressMeter())
    with pytest.raises(ValueError, match=why):
        jg.sensitivity(jg.presets.fig2(), "energy_error", name, T)


def test_wall_parameter_without_wall_is_refused():
    with pytest.raises(ValueError, match="no wall"):
        params.resolve(steel_chain(4, 0.1), "wall.E")


@pytest.mark.parametrize("axes", [
    {"velocity": [0.1, 0.2], "striker.velocity": [0.3, 0.4]},
    {"steel.mass": np.full((2, 20), 4.5e-4), "steel.mass[3]": [4e-4, 5e-4]},
])
def test_two_axes_on_one_leaf_are_refused(axes):
    with pytest.raises(ValueError, match="address"):
        jg.sweep(jg.presets.fig2(), axes, ["energy_error"], T, progress_meter=jg.NoProgressMeter())


def test_unknown_and_out_of_range_names():
    setup = jg.presets.fig2()
    with pytest.raises(ValueError, match="unknown parameter 'steel.colour'"):
        params.resolve(setup, "steel.colour")
    with pytest.raises(ValueError, match=r"index must be in \[0, 19\]"):
        params.resolve(setup, "steel.mass[20]")
    with pytest.raises(ValueError, match="holds one value"):
        params.resolve(setup, "steel.nu[2]")


def test_invalid_lane_value_is_named_with_its_lane():
    with pytest.raises(ValueError, match=r"steel\.E must be > 0"):
        jg.sweep(jg.presets.fig2(), {"steel.E": [193e9, -1.0]}, ["energy_error"], T, progress_meter=jg.NoProgressMeter())


@pytest.mark.slow  # moved with the default suite at 4 min 45 s; .ci/run still runs it
def test_one_bead_axis_equals_a_set_up_with_that_bead_changed():
    """A sweep over `steel.mass[3]` runs the same chain as a Setup whose mass
    array has that entry changed (the table addresses one element)."""
    setup = jg.presets.fig2()
    m = np.full(20, 0.45e-3)
    m[3] = 0.6e-3
    by_hand = jg.Setup(setup.striker, (setup.segments[0], jg.Segment(jg.materials.ss316(), 20, 4.76e-3, m,
                       name="steel"), setup.segments[2]), setup.wall, gravity=9.81, magnetic_force=2.38,
                       interface=2)
    res = jg.sweep(setup, {"steel.mass[3]": [0.6e-3]}, ["peak_gauge_ptfe4", "reflected_fraction"], 6e-4,
                   progress_meter=jg.NoProgressMeter())
    sol = jg.simulate(by_hand, 6e-4, save_every=1e-6, dt=res.metadata["dt"])
    g = np.asarray(sol.gauge_at(by_hand.bead("ptfe", 4)))
    assert abs(res.observables["peak_gauge_ptfe4"][0] - (g - g[0]).max()) < 1e-12


def test_whole_array_axis_is_two_dimensional():
    """An axis over `steel.mass` has shape (lanes, count); each lane runs the
    chain with that mass array (the same as a set-up built with it)."""
    setup = jg.presets.fig2()
    masses = np.stack([np.full(20, 0.45e-3), np.linspace(0.5e-3, 0.4e-3, 20)])
    res = jg.sweep(setup, {"steel.mass": masses}, ["peak_gauge_ptfe4"], 4e-4, progress_meter=jg.NoProgressMeter())
    assert res.shape == (2,) and res.coords["steel.mass"].shape == (2, 20)
    graded = params.set_params(setup, {"steel.mass": masses[1]})
    sol = jg.simulate(graded, 4e-4, save_every=1e-6, dt=res.metadata["dt"])
    g = np.asarray(sol.gauge_at(graded.bead("ptfe", 4)))
    assert abs(res.observables["peak_gauge_ptfe4"][1] - (g - g[0]).max()) < 1e-12
    assert res.observables["peak_gauge_ptfe4"][0] != res.observables["peak_gauge_ptfe4"][1]
    with pytest.raises(ValueError, match=r"shape \(n, 20\)"):
        jg.sweep(setup, {"steel.mass": np.full((2, 19), 4.5e-4)}, ["energy_error"], T, progress_meter=jg.NoProgressMeter())


def test_whitespace_inside_a_parameter_name_is_ignored():
    s = jg.presets.fig2()
    assert jg.model.params.resolve(s, " steel.mass [3] ").name == "steel.mass[3]"
