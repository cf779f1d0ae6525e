"""The parameter table: one source for names, units and checks; refusals of
parameters that cannot act; metadata that loads back as a scenario."""

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.model import params
from jaxgran.io import scenario
from helpers import steel_chain

T = 2e-4  # s: enough for the impact to reach the first beads


def _leaves_equal(a, b):
    import jax

    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    return ta == tb and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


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


@pytest.mark.parametrize("name", jg.presets.names())
def test_describe_loads_back_as_the_same_setup(name):
    setup = jg.presets.get(name)
    again, run = scenario.from_dict(jg.describe(setup))
    assert run == {} and _leaves_equal(setup, again)


def test_per_bead_setup_round_trips_through_metadata_and_toml():
    seg = jg.presets.tapered(jg.materials.ss316(), 6, 4.76e-3, 0.1, name="taper")
    setup = jg.Setup(jg.presets.fig2().striker, [seg], jg.Wall(jg.materials.ss316()), gravity=9.81)
    setup = params.set_params(setup, {"taper.E": np.linspace(190e9, 200e9, 6)})
    assert _leaves_equal(setup, scenario.from_dict(jg.describe(setup))[0])
    assert _leaves_equal(setup, scenario.loads(scenario.dumps(setup))[0])


def test_sweep_metadata_loads_back_as_the_setup():
    setup = jg.presets.fig2()
    res = jg.sweep(setup, {"magnetic_force": [1.0, 2.0]}, ["energy_error"], T, progress_meter=jg.NoProgressMeter())
    assert _leaves_equal(setup, scenario.from_dict(res.metadata["setup"])[0])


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


def test_cli_refuses_an_axis_given_twice():
    from jaxgran.cli import main

    with pytest.raises(SystemExit, match="--axis magnetic_force given more than once"):
        main(["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:1:2", "--axis", "magnetic_force=1,2"])


def test_observable_window_past_t_end_is_refused_before_work():
    """A window past t_end would be read from the last save: refused, naming
    the observable, its time and t_end (sweep, sensitivity, threshold, CLI)."""
    fig2 = jg.presets.fig2()
    msg = r"'reflected_fraction' reads the run up to t = 0.0006 s, but t_end = 0.0002 s"
    with pytest.raises(ValueError, match=msg):
        jg.sweep(fig2, {"magnetic_force": [0.0, 1.0]}, ["reflected_fraction"], 2e-4, progress_meter=jg.NoProgressMeter())
    with pytest.raises(ValueError, match=msg):
        jg.sensitivity(fig2, "reflected_fraction", "magnetic_force", 2e-4)
    with pytest.raises(ValueError, match="reads the run up to t = 0.0006 s"):
        jg.find_threshold(fig2, t_end=2e-4)
    with pytest.raises(ValueError, match="reads the run up to t = 0.0005 s"):
        jg.sweep(fig2, {"magnetic_force": [1.0]}, ["reflected_fraction_500us"], 2e-4, progress_meter=jg.NoProgressMeter())
    from jaxgran.cli import main

    with pytest.raises(SystemExit, match="reads the run up to"):
        main(["sweep", "--preset", "fig2", "--t-end", "2e-4", "--axis", "magnetic_force=0:1:2"])

