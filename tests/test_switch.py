"""Sensitivities, threshold search and switching curve (issue 5)."""

import importlib

import equinox as eqx
import numpy as np
import pytest

import jaxgran as jg
from jaxgran import observables as obs
from jaxgran.batch import set_params

T_END = 6.2e-4
WINDOWED = obs.energy_fraction("incident", window=(4e-4, 6e-4))


def value(setup, o, dt, **params):
    sol = jg.simulate(set_params(setup, params), T_END, save_every=1e-6, dt=dt)
    return float(o(sol))


@pytest.fixture(scope="module")
def converged_dt():
    return jg.choose_dt(jg.presets.fig2()) / 8


@pytest.mark.parametrize("mode", ["forward", "reverse"])
def test_sensitivity_matches_central_difference(mode, converged_dt):
    setup = jg.presets.fig2()
    s = jg.sensitivity(setup, WINDOWED, ["magnetic_force", "velocity"], T_END, mode=mode, dt=converged_dt)
    assert int(s.result) == jg.Result.SUCCESS
    for name, x0, h in (("magnetic_force", 2.38, 1e-4), ("velocity", 0.44, 1e-5)):
        fd = (value(setup, WINDOWED, converged_dt, **{name: x0 + h})
              - value(setup, WINDOWED, converged_dt, **{name: x0 - h})) / (2 * h)
        assert float(s.gradient[name]) == pytest.approx(fd, rel=1e-4), name


def test_default_step_derivative_accuracy(converged_dt):
    """The default call (DERIVATIVE_STEP_FRACTIONS of choose_dt) against the
    converged step: the derivative to better than 1e-3 relative (measured:
    4.7e-4)."""
    setup = jg.presets.fig2()
    ref = jg.sensitivity(setup, WINDOWED, "magnetic_force", T_END, dt=converged_dt)
    default = jg.sensitivity(setup, WINDOWED, "magnetic_force", T_END)
    # the fraction of choose_dt, rounded down so that it divides the save interval
    fractions = importlib.import_module("jaxgran.sensitivity").DERIVATIVE_STEP_FRACTIONS
    h = fractions[jg.solve.DEFAULT_SOLVER] * jg.choose_dt(setup)
    assert 0.9 * h < default.dt <= h
    rel = abs(float(default.gradient["magnetic_force"]) / float(ref.gradient["magnetic_force"]) - 1)
    assert rel < 1e-3, rel


def test_windowed_derivative_follows_the_dense_sweep():
    """Over a dense preload sweep, the forward-mode derivative of the windowed
    fraction agrees with the slope of the sweep itself (central differences
    of neighbouring lanes): the observable is smooth enough to be useful."""
    setup = jg.presets.fig2()
    F = np.linspace(1.0, 3.0, 21)
    s = jg.sensitivity(setup, WINDOWED, "magnetic_force", T_END, at={"magnetic_force": F})
    slope = np.gradient(s.value, F)
    inner = slice(2, -2)
    scale = np.abs(s.gradient["magnetic_force"]).max()
    assert np.abs(slope[inner] - s.gradient["magnetic_force"][inner]).max() < 0.1 * scale


def test_smooth_max_bounds():
    x = np.array([0.0, 1.0, 3.0, 2.9])
    for T in (0.01, 0.1, 1.0):
        m = float(obs.smooth_max(x, T))
        assert 3.0 - T * np.log(4) - 1e-12 <= m <= 3.0 + 1e-12
    assert float(obs.smooth_max(x, 1e-3)) == pytest.approx(3.0, abs=2e-3)


def test_find_threshold_agrees_with_dense_sweep():
    setup = jg.presets.fig2()
    th = jg.find_threshold(setup, bracket=(0.0, 5.0), t_end=T_END)
    assert th.found, th.message
    assert th.bracket[0] <= th.value <= th.bracket[1]
    # independent check at the returned value (same step as the refinement)
    dt = 0.5 * jg.choose_dt(setup)
    r = value(setup, WINDOWED, dt, magnetic_force=th.value)
    assert abs(r - th.level) < abs(th.derivative) * th.tolerance + 1e-9
    # a dense sweep brackets the same crossing
    F = np.linspace(th.value - 0.05, th.value + 0.05, 11)
    dense = jg.sweep(setup, {"magnetic_force": F}, [WINDOWED], T_END, dt=dt, progress=False)
    R = dense.observables[WINDOWED.name]
    k = np.flatnonzero(np.diff(np.sign(R - th.level)))[0]
    assert F[k] <= th.value <= F[k + 1]
    assert th.n_solves < 40 and th.iterations <= 6


def test_no_crossing_is_reported_not_invented():
    th = jg.find_threshold(jg.presets.fig2(), level=0.99, bracket=(0.0, 1.0), t_end=T_END, n_coarse=4)
    assert not th.found and np.isnan(th.value) and "no crossing" in th.message


def test_switching_curve_self_similar_law():
    """Gravity off and a window in natural time units: F*(v) = C v^(6/5)."""
    setup = eqx.tree_at(lambda s: s.gravity, jg.presets.fig2(), 0.0)
    tau = float(obs.natural_time(setup))
    v = np.array([0.2, 0.44, 1.0])
    curve = jg.switching_curve(setup, v, 0.3, window=(4e-4 / tau, 6e-4 / tau), time_unit="natural", n_coarse=12)
    assert curve.found.all(), curve.message
    assert curve.power_law[1] == pytest.approx(1.2, abs=2e-3)
    ratio = curve.thresholds / v**1.2
    assert np.ptp(ratio) / ratio.mean() < 1e-3


def test_reverse_mode_over_per_bead_forces(converged_dt):
    """Reverse mode over many parameters (one constant force per bead, N): the
    force on bead 1 adds to the magnetic force, so their derivatives agree, and
    a component deep in the chain matches a central difference."""
    setup = jg.presets.fig2()
    s = jg.sensitivity(setup, WINDOWED, ["forces", "magnetic_force"], T_END, mode="reverse", dt=converged_dt)
    g = s.gradient["forces"]
    assert g.shape == (setup.n_beads,) and np.all(np.isfinite(g))
    assert g[0] == pytest.approx(float(s.gradient["magnetic_force"]), rel=1e-10)
    k, h = 30, 1e-4  # a PTFE bead below the interface
    f0 = np.zeros(setup.n_beads)
    up, down = f0.copy(), f0.copy()
    up[k], down[k] = h, -h
    fd = (value(setup, WINDOWED, converged_dt, forces=up) - value(setup, WINDOWED, converged_dt, forces=down)) / (2 * h)
    assert g[k] == pytest.approx(fd, rel=1e-4)
