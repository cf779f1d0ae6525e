"""`jaxgran.sensitivity` (`jaxgran.workflows.sensitivity`): forward- and
reverse-mode derivatives against central differences of simulate at a
converged step, the default step's accuracy, the windowed derivative against
the slope of a dense sweep, per-bead derivatives, and bad inputs refused."""

import importlib

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.integrate.solution import SUCCESS
from jaxgran.model.params import set_params
from jaxgran.observe import observables as obs

T_END = 6.2e-4
WINDOWED = obs.EnergyFraction("near", window=(4e-4, 6e-4))


def value(setup, o, dt, **params):
    sol = jg.simulate(set_params(setup, params), T_END, save_every=1e-6, dt=dt)
    return float(o(sol))


@pytest.fixture(scope="module")
def converged_dt():
    return jg.choose_dt(jg.presets.fig2()) / 8


@pytest.mark.slow  # moved to .ci/run's slow pass: the default suite reached 5 min (300 s) on a fresh clone
@pytest.mark.parametrize("mode", ["forward", "reverse"])
def test_sensitivity_matches_central_difference(mode, converged_dt):
    setup = jg.presets.fig2()
    s = jg.sensitivity(setup, WINDOWED, ["magnetic_force", "velocity"], T_END, mode=mode, dt=converged_dt)
    assert int(s.result) == SUCCESS
    for name, x0, h in (("magnetic_force", 2.38, 1e-4), ("velocity", 0.44, 1e-5)):
        fd = (value(setup, WINDOWED, converged_dt, **{name: x0 + h})
              - value(setup, WINDOWED, converged_dt, **{name: x0 - h})) / (2 * h)
        assert float(s.gradient[name]) == pytest.approx(fd, rel=1e-4), name


@pytest.mark.slow  # moved to .ci/run's slow pass: the default suite reached 5 min (300 s) on a fresh clone
def test_default_step_derivative_accuracy(converged_dt):
    """The default call (DERIVATIVE_STEP_FRACTIONS of choose_dt) against the
    converged step: the derivative to better than 1e-3 relative (measured:
    4.7e-4)."""
    setup = jg.presets.fig2()
    ref = jg.sensitivity(setup, WINDOWED, "magnetic_force", T_END, dt=converged_dt)
    default = jg.sensitivity(setup, WINDOWED, "magnetic_force", T_END)
    # the fraction of choose_dt, rounded down so that it divides the save interval
    fractions = importlib.import_module("jaxgran.workflows.sensitivity").DERIVATIVE_STEP_FRACTIONS
    h = fractions[jg.integrate.solve.DEFAULT_SOLVER] * jg.choose_dt(setup)
    assert 0.9 * h < default.dt <= h
    rel = abs(float(default.gradient["magnetic_force"]) / float(ref.gradient["magnetic_force"]) - 1)
    assert rel < 1e-3, rel


@pytest.mark.slow  # moved to .ci/run's slow pass: the default suite reached 5 min (300 s) on a fresh clone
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


@pytest.mark.slow  # ~7 s of reverse mode: run by .ci/run after the default suite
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


FIG2 = jg.presets.fig2()
T = 2e-4


def test_sensitivity_inputs():
    with pytest.raises(ValueError, match="params must be a parameter name or a sequence"):
        jg.sensitivity(FIG2, "energy_error", 123, T)
    with pytest.raises(ValueError, match="at must be a dict"):
        jg.sensitivity(FIG2, "energy_error", "velocity", T, at=[0.3])
    with pytest.raises(ValueError, match=r"at\['velocity'\] is empty"):
        jg.sensitivity(FIG2, "energy_error", "velocity", T, at={"velocity": []})


@pytest.mark.slow  # moved with the default suite at 4 min 45 s; .ci/run still runs it
def test_whole_per_bead_derivative_has_one_entry_per_bead():
    """d/d(steel.mass) of a segment whose mass is one value is still one
    derivative per bead (whose sum is the derivative of the common value)."""
    obs = jg.observe.observables.PeakGauge(("ptfe", 4, False))
    s = jg.sensitivity(FIG2, obs, "steel.mass", T, mode="reverse")
    one = jg.sensitivity(FIG2, obs, "steel.mass[0]", T, dt=s.dt)
    g = np.asarray(s.gradient["steel.mass"])
    assert g.shape == (20,) and g[0] == pytest.approx(float(one.gradient["steel.mass[0]"]), rel=1e-8)
