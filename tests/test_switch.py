"""Sensitivities, threshold search and switching curve."""

import importlib

import equinox as eqx
import numpy as np
import pytest

import jaxgran as jg
from jaxgran.observe import observables as obs
from jaxgran.observe import signals
from jaxgran.model.params import set_params
from jaxgran.workflows.refine import safeguarded_newton
from jaxgran.integrate.solution import SUCCESS, result_code

NONFINITE = int(result_code(jg.Result.nonfinite))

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


def test_smooth_max_bounds():
    x = np.array([0.0, 1.0, 3.0, 2.9])
    for T in (0.01, 0.1, 1.0):
        m = float(signals.smooth_max(x, T))
        assert 3.0 - T * np.log(4) - 1e-12 <= m <= 3.0 + 1e-12
    assert float(signals.smooth_max(x, 1e-3)) == pytest.approx(3.0, abs=2e-3)


@pytest.fixture(scope="module")
def fig2_threshold():
    return jg.find_threshold(jg.presets.fig2(), bracket=(0.0, 5.0), t_end=T_END)


@pytest.mark.slow  # moved to .ci/run's slow pass: the default suite reached 5 min (300 s) on a fresh clone
def test_find_threshold_agrees_with_dense_sweep(fig2_threshold):
    setup = jg.presets.fig2()
    th = fig2_threshold
    assert th.found, th.message
    assert th.bracket[0] <= th.value <= th.bracket[1]
    # independent check at the returned value (same step as the refinement)
    dt = 0.5 * jg.choose_dt(setup)
    r = value(setup, WINDOWED, dt, magnetic_force=th.value)
    assert abs(r - th.level) < abs(th.derivative) * th.tolerance + 1e-9
    # a dense sweep brackets the same crossing
    F = np.linspace(th.value - 0.05, th.value + 0.05, 11)
    dense = jg.sweep(setup, {"magnetic_force": F}, [WINDOWED], T_END, dt=dt, progress_meter=jg.NoProgressMeter())
    R = dense.observables[WINDOWED.name]
    k = np.flatnonzero(np.diff(np.sign(R - th.level)))[0]
    assert F[k] <= th.value <= F[k + 1]
    assert th.n_solves < 40 and th.iterations <= 6


def test_no_crossing_is_reported_not_invented():
    th = jg.find_threshold(jg.presets.fig2(), level=0.99, bracket=(0.0, 1.0), t_end=T_END, n_coarse=4)
    assert not th.found and np.isnan(th.value) and "no crossing" in th.message


@pytest.mark.slow  # ~10 s: run by .ci/run after the default suite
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


def ok(code):
    return np.asarray(code) == SUCCESS


def assert_valid_bracket(value, bracket, bracket_values, level):
    """`value` in [a, b], and the observable at a and b on opposite sides of `level` (or at it)."""
    a, b = bracket
    ra, rb = bracket_values
    assert a <= value <= b, (value, bracket)
    assert (ra - level) * (rb - level) <= 0, (bracket_values, level)


@pytest.mark.slow  # ~10 s: run by .ci/run after the default suite
def test_switching_curve_and_find_threshold_share_one_driver(fig2_threshold):
    """At fig2's own velocity, switching_curve (here with another velocity
    batched beside it, which sets a smaller refinement step) finds the
    threshold find_threshold finds, within the tolerance."""
    th = fig2_threshold
    curve = jg.switching_curve(jg.presets.fig2(), [0.44, 1.0], th.level, observable=WINDOWED, t_end=T_END,
                               n_coarse=6)
    assert curve.found.all(), curve.messages
    print(f"switching_curve - find_threshold: {curve.thresholds[0] - th.value:.3g} N; derivative "
          f"{curve.derivative[0]:.6g} vs {th.derivative:.6g}; steps {curve.dt:.4g} vs {th.dt:.4g} s")
    assert abs(curve.thresholds[0] - th.value) < th.tolerance
    assert curve.derivative[0] == pytest.approx(th.derivative, rel=5e-3)
    assert 2 * 6 < curve.n_solves <= 2 * 6 + 2 * curve.iterations
    for j in range(2):
        assert_valid_bracket(curve.thresholds[j], curve.bracket[j], curve.bracket_values[j], curve.level)


@pytest.mark.slow  # moved to .ci/run's slow pass: the default suite reached 5 min (300 s) on a fresh clone
def test_bracket_is_valid_and_holds_up_independently(fig2_threshold):
    """The returned bracket contains the value, and the observable at its two
    ends, recomputed by an independent sweep at the refinement's step, lies on
    opposite sides of the level."""
    th = fig2_threshold
    assert th.found and np.isfinite(th.dt)
    assert_valid_bracket(th.value, th.bracket, th.bracket_values, th.level)
    ends = jg.sweep(jg.presets.fig2(), {"magnetic_force": np.asarray(th.bracket)}, [WINDOWED], T_END, grid="zip",
                    dt=th.dt, progress_meter=jg.NoProgressMeter())
    assert not ends.failed.any()
    r = ends.observables[WINDOWED.name]
    assert (r[0] - th.level) * (r[1] - th.level) <= 0
    np.testing.assert_allclose(r, th.bracket_values, atol=1e-6)


def test_safeguarded_newton_keeps_brackets_and_marks_failures():
    """The driver's loop on cheap analytic lanes (increasing, so the bracket
    every lane's evaluations so far imply is known): every evaluated point lies
    inside it, a lane where Newton would leave the bracket bisects, a lane with
    a zero derivative bisects, and a lane whose solve fails is marked without
    stopping the others."""
    rng = np.random.default_rng(0)
    k = 40
    c = rng.uniform(0.5, 4.5, k)  # roots
    s = rng.uniform(0.2, 20.0, k)  # steepness: large s makes Newton overshoot from the flat tails
    level = np.zeros(k)
    fail_lane, flat_lane = 3, 5
    seen = []
    known_lo, known_hi = np.zeros(k), np.full(k, 5.0)  # last point below / above the root, per lane

    def r_of(j, x):
        return np.arctan(s[j] * (x - c[j]))

    def evaluate(idx, x):
        r = r_of(idx, x)
        dr = s[idx] / (1 + (s[idx] * (x - c[idx])) ** 2)
        dr = np.where(idx == flat_lane, 0.0, dr)
        code = np.where(idx == fail_lane, NONFINITE, SUCCESS)
        assert np.all((known_lo[idx] <= x) & (x <= known_hi[idx]))
        known_lo[idx] = np.where(r < 0, x, known_lo[idx])
        known_hi[idx] = np.where(r >= 0, x, known_hi[idx])
        seen.append(idx.copy())
        return r, dr, code

    a, b = np.zeros(k), np.full(k, 5.0)
    ra, rb = r_of(np.arange(k), a), r_of(np.arange(k), b)
    out = safeguarded_newton(evaluate, 0.5 * (a + b), a, b, ra, rb, level, tol=1e-10, max_iter=200)
    good = np.arange(k) != fail_lane
    assert out["found"][good].all() and not out["found"][fail_lane]
    assert out["result"][fail_lane] == NONFINITE and ok(out["result"][good]).all()
    assert "failed" in out["messages"][fail_lane] and np.isnan(out["value"][fail_lane])
    np.testing.assert_allclose(out["value"][good], c[good], atol=1e-9)
    assert out["n_solves"] == sum(i.size for i in seen) == out["iterations"].sum()
    assert fail_lane not in np.concatenate(seen[1:])  # dropped after its failure
    for j in np.flatnonzero(good):
        assert_valid_bracket(out["value"][j], (out["a"][j], out["b"][j]), (out["ra"][j], out["rb"][j]), 0.0)
        xs = [h["x"] for h in out["history"][j]]
        assert all(0.0 <= x <= 5.0 for x in xs)
    steps = {h["step"] for j in np.flatnonzero(good) for h in out["history"][j]}
    assert steps == {"newton", "bisect"}
    assert {h["step"] for h in out["history"][flat_lane]} == {"bisect"}
    assert out["iterations"][flat_lane] > max(out["iterations"][good & (np.arange(k) != flat_lane)])


@pytest.mark.slow  # moved with the default suite at 4 min 45 s; .ci/run still runs it
def test_switching_curve_marks_a_failed_lane_and_keeps_the_others():
    """A step fine at 0.44 m/s is far too large at 1e4 m/s: that lane's solves
    fail (energy drift or non-finite) and it is marked, not fatal."""
    setup = jg.presets.fig2()
    dt = 2 * jg.choose_dt(setup)
    curve = jg.switching_curve(setup, [0.44, 1e4], 0.3, bracket=(0.5, 1.5), observable=WINDOWED, t_end=T_END,
                               n_coarse=3, dt=dt)
    assert curve.found.tolist() == [True, False], curve.messages
    assert ok(curve.result).tolist() == [True, False]
    assert np.isnan(curve.thresholds[1]) and np.isnan(curve.derivative[1]) and "failed" in curve.messages[1]
    assert "1 failed" in curve.message
    assert_valid_bracket(curve.thresholds[0], curve.bracket[0], curve.bracket_values[0], 0.3)
    assert 0.9 * dt < curve.dt <= dt  # rounded down to divide the save interval
