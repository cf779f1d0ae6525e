"""`jaxgran.find_threshold` and `jaxgran.switching_curve`
(`jaxgran.workflows.threshold`): the threshold against a dense sweep and an
independent simulation at the returned value, brackets that hold up in an
independent sweep, the self-similar law F* = C v^(6/5) with gravity off, failed
lanes marked, no crossing reported not invented, and bad inputs refused before
any work."""

import importlib

import equinox as eqx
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


FIG2 = jg.presets.fig2()


@pytest.mark.parametrize("kwargs, match", [
    ({"level": float("nan")}, "level must be finite"),
    ({"bracket": (0.0, float("inf"))}, r"bracket must be finite with lo < hi, got \(0.0, inf\)"),
    ({"bracket": (1.0, 1.0)}, "lo < hi"),
])
def test_threshold_inputs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jg.find_threshold(FIG2, **kwargs)


refine_mod = importlib.import_module("jaxgran.workflows.refine")


def _work_started(*args, **kwargs):
    raise AssertionError("the work started before the refusal")


def test_find_threshold_refuses_a_non_finite_level_before_any_work(monkeypatch):
    monkeypatch.setattr(refine_mod, "sweep", _work_started)
    monkeypatch.setattr(refine_mod, "sensitivity", _work_started)
    for level in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match=rf"^level must be finite, got {level}$"):
            jg.find_threshold(FIG2, level=level)
    with pytest.raises(ValueError, match="^level must be finite"):
        jg.switching_curve(FIG2, [0.3, 0.4], level=float("nan"))
    # the stubs are on the path: a finite level reaches the coarse sweep
    with pytest.raises(AssertionError, match="the work started"):
        jg.find_threshold(FIG2, level=0.5)


def _pushed():
    """fig2's chain pushed by a piston: the striker's velocity is the drive's (0 in the set-up)."""
    f = FIG2
    return jg.Setup(jg.Striker(f.striker.mass, 0.0, f.striker.material, shape="flat"), f.segments, f.wall,
                    magnetic_force=f.magnetic_force, drives=(jg.Piston(0.05, 2e-5),))


def _per_bead():
    """fig2 with the steel masses given bead by bead (20 values)."""
    steel = FIG2.segments[1]
    assert steel.name == "steel" and steel.count == 20
    masses = np.full(20, float(np.asarray(steel.mass).reshape(-1)[0]))
    return eqx.tree_at(lambda s: s.segments[1].mass, FIG2, masses)


def test_a_per_bead_parameter_is_refused_before_any_work(no_solve):
    """One number cannot search a leaf of 20 (the refinement ended in an IndexError after the coarse pass)."""
    setup = _per_bead()
    want = r"^param steel.mass holds one value per bead \(20\); search one bead, steel.mass\[k\] \(k = 0..19\)$"
    with pytest.raises(jg.OptionError, match=want) as e:
        jg.find_threshold(setup, "peak_gauge_steel8", param="steel.mass", bracket=(3e-4, 6e-4), t_end=2e-4)
    assert e.value.option == "param"
    with pytest.raises(jg.OptionError, match=want):
        jg.switching_curve(setup, [0.3, 0.4], 13.0, param="steel.mass", bracket=(3e-4, 6e-4),
                           observable="peak_gauge_steel8", t_end=2e-4)
    # one bead of it passes the checks and reaches the coarse pass
    with pytest.raises(AssertionError, match="a solve started"):
        jg.find_threshold(setup, "peak_gauge_steel8", param="steel.mass[3]", bracket=(3e-4, 6e-4), t_end=2e-4)


@pytest.mark.parametrize("tol", [3.0, 10.0])
def test_a_tol_not_below_the_bracket_width_is_refused(no_solve, tol):
    with pytest.raises(jg.OptionError, match=rf"^tol = {tol:g} N is not below the width of the bracket \(0, 3\), "
                                             r"3 N: give a tol < 3 N$") as e:
        jg.find_threshold(FIG2, bracket=(0.0, 3.0), tol=tol)
    assert e.value.option == "tol"


def test_a_drive_and_an_adaptive_solver_are_refused_before_any_work(no_solve):
    with pytest.raises(jg.OptionError, match="^velocities cannot act: .*a drive prescribes the striker's motion") as e:
        jg.switching_curve(_pushed(), [0.3, 0.4], 1.0, bracket=(0.0, 3.0), observable="peak_gauge_steel8",
                           t_end=2e-4)
    assert e.value.option == "velocities"
    # the refinement's derivatives need a fixed step: refused before the coarse pass, not after it
    with pytest.raises(jg.OptionError, match=r"need a fixed-step solver \(verlet, pefrl\) or an explicit dt, "
                                             "got solver='tsit5'") as e:
        jg.find_threshold(FIG2, "peak_gauge_steel8", bracket=(0.0, 3.0), t_end=2e-4, solver="tsit5")
    assert e.value.option == "solver"


@pytest.mark.parametrize("spread", [0.0, 1e-12])
def test_an_observable_that_does_not_vary_is_not_found_without_refinement(monkeypatch, spread):
    """Coarse values equal (to rounding) over the bracket: not found at once,
    no Newton iteration (it bisected 20 times on a zero derivative)."""
    import types

    def coarse(setup, axes, obs, **kwargs):
        x = np.asarray(axes["wall.E"])
        return types.SimpleNamespace(observables={obs[0].name: 13.3415 + spread * (x - 1e11) / 2e11},
                                     result=np.full(x.size, SUCCESS), pilot=None)

    monkeypatch.setattr(refine_mod, "sweep", coarse)
    monkeypatch.setattr(refine_mod, "sensitivity", _work_started)
    th = jg.find_threshold(FIG2, "peak_gauge_steel8", param="wall.E", bracket=(1e11, 3e11), t_end=2e-4, n_coarse=3)
    within = "" if spread == 0 else ", within 1e-12"
    assert not th.found and th.iterations == 0 and th.n_solves == 3, th
    assert th.message == ("the observable peak_gauge_steel8 does not vary over the bracket [1e+11, 3e+11] (every "
                          f"coarse value is 13.3415{within}): the parameter has no effect on it here")
    # a level given does not change it, nor do several lanes
    curve = jg.switching_curve(FIG2, [0.3, 0.4], 13.0, param="wall.E", bracket=(1e11, 3e11),
                               observable="peak_gauge_steel8", t_end=2e-4, n_coarse=3)
    assert not curve.found.any() and curve.n_solves == 6
    assert all("does not vary over the bracket" in m for m in curve.messages)
