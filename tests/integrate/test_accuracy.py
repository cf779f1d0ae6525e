"""`jaxgran.integrate.accuracy`, accuracy=: the step from a pilot.

Checked against independent things: Richardson's estimate against a closed-form
error model; every lane of a sweep against a converged reference (the default
step / 4, whose own error is ~1e-8), including lanes the pilot never ran; and
what simulate, sensitivity, find_threshold, fit and optimise promise under
accuracy= against their own results at a finer step (or, for the threshold, a
tighter search at the default step)."""

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.integrate.accuracy import (
    Accuracy,
    as_accuracy,
    error_estimates,
    pilot_lanes,
    run_pilot,
    step_ladder,
)

T = 6.2e-4  # covers the 400-600 us window of reflected_fraction


def test_richardson_estimate_is_exact_for_a_pure_power_law():
    # Q(h) = Q* + C h^p: the estimate of the finest value's error is its true error
    p, C, Q = 4, 3e20, 0.25
    hs = np.array([1e-6, 5e-7, 2.5e-7])
    vals = [np.array([Q + C * h**p, Q - C * h**p]) for h in hs]
    e, q = error_estimates(vals, [np.ones(2, bool)] * 3, order=p)
    np.testing.assert_allclose(q, p, rtol=1e-9)
    np.testing.assert_allclose(e[-1], C * hs[-1] ** p, rtol=1e-9)
    # coarser steps: bounded above by the triangle inequality, never below the truth
    assert np.all(e[:-1] >= C * hs[:-1, None] ** p * (1 - 1e-9))


def test_an_order_above_the_solvers_is_clipped_and_a_failed_step_spoils_coarser_ones():
    hs = [4e-7, 2e-7, 1e-7, 5e-8]
    vals = [np.array([1 + (h / 1e-7) ** 8]) for h in hs]  # "order 8" from a 4th-order solver
    ok = [np.array([False]), np.array([True]), np.array([True]), np.array([True])]
    e, q = error_estimates(vals, ok, order=4)
    assert q[0] == 4.0  # clipped to the solver's order: the safe side
    assert np.isinf(e[0, 0]) and np.all(np.isfinite(e[1:, 0]))
    # the clipped order overestimates the finest error (2^8 - 1 > 2^4 - 1)
    assert e[-1, 0] > (hs[-1] / 1e-7) ** 8


def test_run_pilot_takes_the_largest_step_that_meets_the_tolerance():
    C = 1e24  # error C h^4 in units of the quantity
    ladder = step_ladder(1e-6, 1e-6, 6)

    def evaluate(hs):
        return [({"q": np.array([0.5 + C * h**4])}, np.array([True])) for h in hs]

    rep = run_pilot(evaluate, ladder, Accuracy(1e-3), 4, lanes=[0])
    # true errors: 1e0, 6e-2, 3.9e-3, 2.4e-4, ...; safety 0.25 -> the first below 2.5e-4
    true = C * np.asarray(rep.steps) ** 4
    assert rep.dt == ladder[int(np.flatnonzero(true <= 2.5e-4)[0])]
    assert rep.estimate["q"] <= 2.5e-4 + 1e-12
    with pytest.raises(ValueError, match="accuracy 1e-30 was not reached"):
        run_pilot(evaluate, ladder, Accuracy(1e-30), 4, lanes=[0])


def test_a_step_between_two_rungs_is_taken_when_its_bound_meets_the_target():
    """Error C h^4: the rung 1.25e-7 s (true 4.9e-5) meets 2.5e-4, the one above
    (2.5e-7 s, 7.8e-4) does not; the step between, 1e-6 / 6 s (true 1.5e-4),
    is run, and its bound |Q(h) - Q_j| + e_j holds and meets the target."""
    from jaxgran.integrate.accuracy import between

    C = 2e23
    ladder = step_ladder(1e-6, 1e-6, 6)

    def evaluate(hs):
        return [({"q": np.array([0.5 + C * h**4])}, np.array([True])) for h in hs]

    rungs = run_pilot(evaluate, ladder, Accuracy(1e-3), 4, lanes=[0])
    assert rungs.dt == 1.25e-7
    rep = run_pilot(evaluate, ladder, Accuracy(1e-3, refinements=1), 4, lanes=[0], refine=between(1e-6))
    assert rep.dt == pytest.approx(1e-6 / 6, rel=1e-15) and rep.steps[-1] == rep.dt
    true = C * rep.dt**4
    assert true <= rep.estimate["q"] <= 2.5e-4
    assert rep.solves == rungs.solves + 1
    # when the bound misses, the rung stays
    rep = run_pilot(evaluate, ladder, Accuracy(1e-3, safety=0.1, refinements=1), 4, lanes=[0],
                    refine=between(1e-6))
    assert rep.dt == 1.25e-7 and len(rep.steps) == len(rungs.steps) + 1


def test_bisections_between_rungs_close_in_on_the_largest_step_that_meets_the_target():
    """Error C h^4 with steps 1e-5 / n: the largest step whose bound meets
    2.5e-4 lies between the rungs 1.25e-7 and 2.5e-7 s. Each bisection halves
    the gap in log h; every estimate bounds the true error; the step taken is
    the largest tried whose bound meets the target."""
    from jaxgran.integrate.accuracy import between

    C = 2e23
    ladder = step_ladder(1e-5, 1e-6, 6)

    def evaluate(hs):
        return [({"q": np.array([0.5 + C * h**4])}, np.array([True])) for h in hs]

    rungs = run_pilot(evaluate, ladder, Accuracy(1e-3), 4, lanes=[0])
    last = rungs.dt
    for k in (1, 2, 3):
        rep = run_pilot(evaluate, ladder, Accuracy(1e-3, refinements=k), 4, lanes=[0], refine=between(1e-5))
        tried = rep.steps[len(rungs.steps):]
        assert len(tried) == k and all(rungs.dt < h < 2 * rungs.dt for h in tried)
        errs = dict(rep.errors)["q"][len(rungs.steps):]
        for h, e in zip(tried, errs):
            assert C * h**4 <= e  # a bound, never below the truth
        ok = [h for h, e in zip(tried, errs) if e <= 2.5e-4]
        assert rep.dt == max([rungs.dt, *ok]) and rep.dt >= last
        last = rep.dt
        # the step taken is within 2^(1/2^k) of the smallest that failed (up to the rounding to 1e-5 / n)
        failed = [h for h, e in zip(tried, errs) if e > 2.5e-4] + [2 * rungs.dt]
        assert min(failed) / rep.dt <= 2 ** (1 / 2**k) * 1.1
    with pytest.raises(ValueError, match="refinements"):
        Accuracy(1e-3, refinements=-1)


def test_pilot_lanes_hold_the_extremes_of_every_axis():
    s = jg.model.params.stack(jg.presets.fig2(), {"magnetic_force": np.linspace(0, 5, 40),
                                            "velocity": np.tile([0.6, 0.2, 0.4, 0.3], 10)})
    idx = pilot_lanes(s, 9).tolist()
    # F: smallest in lane 0, largest in lane 39; v: largest (0.6) first in lane 0, smallest (0.2) in lane 1
    assert {0, 1, 39} <= set(idx) and len(idx) <= 9


@pytest.mark.parametrize("bad", [0, -1e-4, float("nan"), float("inf"), "tight", True])
def test_bad_accuracy_is_refused_naming_it(bad):
    with pytest.raises(ValueError, match="accuracy"):
        as_accuracy(bad)


def test_accuracy_with_dt_or_an_adaptive_solver_is_refused_before_any_work():
    s = jg.presets.fig2()
    with pytest.raises(ValueError, match="dt= or accuracy="):
        jg.sweep(s, {"magnetic_force": [1.0, 2.0]}, ["reflected_fraction"], T, dt=1e-7, accuracy=1e-4)
    with pytest.raises(ValueError, match="dt= or accuracy="):
        jg.simulate(s, T, dt=1e-7, accuracy=1e-4)
    with pytest.raises(ValueError, match="adaptive solver .tsit5."):
        jg.simulate(s, T, solver="tsit5", accuracy=1e-4)
    with pytest.raises(ValueError, match="accuracy_of= names what accuracy= applies to"):
        jg.simulate(s, T, accuracy_of=["reflected_fraction"])
    with pytest.raises(ValueError, match="dt= or accuracy="):
        jg.find_threshold(s, dt=1e-7, accuracy=1e-4, t_end=T)


def _reference(setup, axes, obs, grid="product"):
    return jg.sweep(setup, axes, obs, T, grid=grid, dt=jg.choose_dt(setup) / 4, progress_meter=jg.NoProgressMeter()).observables


@pytest.mark.slow  # three compiles (reference, pilot, sweep): ~12 s on 2 cores
def test_every_lane_of_a_sweep_meets_the_accuracy_asked():
    s = jg.presets.fig2()
    axes = {"magnetic_force": np.linspace(0, 5, 8), "velocity": [0.25, 0.6]}
    obs = ["reflected_fraction", "transmitted_fraction"]
    ref = _reference(s, axes, obs)
    for a in (1e-3,):
        res = jg.sweep(s, axes, obs, T, accuracy=a, progress_meter=jg.NoProgressMeter())
        pilot = res.metadata["accuracy"]
        assert pilot["dt"] == res.metadata["dt"] and pilot["tolerance"] == a
        assert len(pilot["lanes"]) < res.result.size  # most lanes were never in the pilot
        for k in obs:
            err = np.abs(res.observables[k] - ref[k])
            assert err.max() <= a, (a, k, err.max())
        assert not res.failed.any()


@pytest.mark.slow
def test_simulate_meets_the_accuracy_on_the_final_fractions():
    s = jg.presets.fig2()
    sol = jg.simulate(s, T, accuracy=1e-4)
    ref = jg.simulate(s, T, dt=jg.choose_dt(s) / 4)
    assert sol.pilot is not None and sol.dt == sol.pilot.dt
    for side in ("near", "transmitted"):
        assert abs(float(sol.energy_fraction(side)[-1] - ref.energy_fraction(side)[-1])) <= 1e-4


@pytest.mark.slow
def test_every_lane_of_a_large_sweep_meets_the_accuracy_far_from_the_pilot():
    s = jg.presets.fig2()
    axes = {"magnetic_force": np.linspace(0, 5, 128), "velocity": [0.2, 0.33, 0.47, 0.6]}
    obs = ["reflected_fraction", "transmitted_fraction", "reflected_fraction_500us", "peak_gauge_ptfe4"]
    ref = _reference(s, axes, obs)
    for a in (1e-3, 1e-4, 1e-5):
        res = jg.sweep(s, axes, obs, T, accuracy=a, progress_meter=jg.NoProgressMeter())
        for k in obs[:3]:
            assert np.abs(res.observables[k] - ref[k]).max() <= a
        # a force in N is held to the same absolute tolerance in N
        assert np.abs(res.observables["peak_gauge_ptfe4"] - ref["peak_gauge_ptfe4"]).max() <= a
    # an instantaneous share at t_end, saved every T / 10, so that steps up to 8x the default
    # are open to the pilot: the steepest case (a lane at 1.40 N was off 3x the pilot's estimate at 5.2e-7 s)
    at_end = jg.observe.observables.EnergyFraction("near", at=T)
    F = {"magnetic_force": np.linspace(0, 5, 1024)}
    ref = jg.sweep(s, F, [at_end], T, save_every=T / 10, dt=jg.choose_dt(s) / 4, progress_meter=jg.NoProgressMeter()).observables
    for a in (1e-3, 1e-4):
        res = jg.sweep(s, F, [at_end], T, save_every=T / 10, accuracy=a, progress_meter=jg.NoProgressMeter())
        assert np.abs(res.observables[at_end.name] - ref[at_end.name]).max() <= a


@pytest.mark.slow
def test_sensitivity_accuracy_holds_for_the_derivative():
    s = jg.presets.fig2()
    F = np.linspace(0.2, 3.0, 8)
    a = 1e-3
    r = jg.sensitivity(s, "reflected_fraction", "magnetic_force", T, at={"magnetic_force": F}, accuracy=a)
    ref = jg.sensitivity(s, "reflected_fraction", "magnetic_force", T, at={"magnetic_force": F}, dt=r.dt / 8)
    assert r.pilot is not None and r.pilot.derivative
    assert np.abs(r.value - ref.value).max() <= a
    # the derivative times |F|: the change of R it predicts for a change of F by F
    assert np.abs((r.gradient["magnetic_force"] - ref.gradient["magnetic_force"]) * F).max() <= a


@pytest.mark.slow
def test_threshold_with_accuracy_is_within_accuracy_over_the_slope():
    s = jg.presets.fig2()
    ref = jg.find_threshold(s, level=0.3, tol=1e-7, t_end=T)
    for a in (1e-3, 1e-4):
        th = jg.find_threshold(s, level=0.3, tol=1e-7, t_end=T, accuracy=a)
        assert th.found and th.pilot.tolerance == a
        assert abs(th.value - ref.value) <= a / abs(ref.derivative)


@pytest.mark.slow
def test_fit_accuracy_holds_for_the_model_at_the_data_points():
    import pathlib
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).parent.parent / "workflows"))
    from test_fit import SAVE_EVERY, T_END, measured

    setup = jg.presets.fig2()
    truth = jg.simulate(setup, T_END, save_every=0.125e-6, fields=("gauge",), dt=0.1 * jg.choose_dt(setup))
    data = measured(truth, 2e-6, 1)
    start = {"ptfe.E": 1.3 * 1.46e9, "velocity": 1.3 * 0.44}
    a = 0.02  # N: below the 0.05 N noise
    res = jg.fit(setup, data, start, save_every=SAVE_EVERY, t0=20e-6, accuracy=a)
    assert res.pilot is not None and res.pilot.dt == res.dt and res.converged
    # the fitted model at the chosen step against the same model at dt / 8, at every data point
    fine = jg.simulate(res.setup, res.t_end, save_every=SAVE_EVERY, fields=("gauge",), dt=res.dt / 8)
    coarse = jg.simulate(res.setup, res.t_end, save_every=SAVE_EVERY, fields=("gauge",), dt=res.dt)
    for g, tr in res.traces.items():
        b = jg.io.traces.gauge_body(setup, g)
        t = np.asarray(tr["t"]) - res.t0
        m1 = np.interp(t, np.asarray(coarse.ts), np.asarray(coarse.gauge_at(b)))
        m2 = np.interp(t, np.asarray(fine.ts), np.asarray(fine.gauge_at(b)))
        assert np.abs(m1 - m2).max() <= a
    for n, v in {"ptfe.E": 1.46e9, "velocity": 0.44}.items():
        assert abs(res.estimates[n] - v) <= 3 * res.stderr[n]


@pytest.mark.slow
def test_optimise_accuracy_holds_for_the_objective_at_the_result():
    from jaxgran.observe.objectives import Target

    s = jg.presets.fig2()
    obj = Target(jg.observe.observables.REGISTRY["reflected_fraction"], 0.3)
    a = 1e-4
    res = jg.optimise(s, obj, "magnetic_force", {"magnetic_force": (0.0, 3.0)}, steps=5, accuracy=a, progress_meter=jg.NoProgressMeter(),
                      t_end=T)
    assert res.pilot is not None and res.pilot.dt == res.dt and res.pilot.derivative
    # the objective at the best point: at the chosen step against dt / 8
    o = jg.observe.observables.REGISTRY["reflected_fraction"]
    r1 = jg.sweep(res.setup, {"velocity": [0.44]}, [o], T, dt=res.dt, progress_meter=jg.NoProgressMeter()).observables[o.name][0]
    r2 = jg.sweep(res.setup, {"velocity": [0.44]}, [o], T, dt=res.dt / 8, progress_meter=jg.NoProgressMeter()).observables[o.name][0]
    assert abs((r1 - 0.3) ** 2 - (r2 - 0.3) ** 2) <= a
    assert abs(res.objective - (r1 - 0.3) ** 2) <= 1e-12


# ---- payback (issue 26, item 4): the pilot weighs its cost against what it could save ------------------------

def _power_law(C, calls=None):
    """evaluate() of a quantity 0.5 + C h^4, counting the steps it is asked for."""
    def evaluate(hs):
        if calls is not None:
            calls.extend(hs)
        return [({"q": np.array([0.5 + C * h**4])}, np.array([True])) for h in hs]
    return evaluate


def test_a_pilot_that_cannot_repay_is_skipped_and_says_why():
    from jaxgran.integrate.accuracy import Payback

    calls = []
    ladder = step_ladder(1e-6, 1e-6, 6)
    pb = Payback(default_dt=1.3e-7, work=1, save_every=1e-6)  # one run: 8 sub-steps per save at the default
    rep = run_pilot(_power_law(2e23, calls), ladder, Accuracy(1e-3), 4, lanes=[0], payback=pb)
    assert calls == [] and rep.solves == 0 and rep.steps == () and rep.estimate == {}
    assert rep.dt == 1e-6 / 8 == rep.default_dt  # the default step, as the run rounds it to divide the save
    assert "pilot skipped" in rep.note and "7 lane-steps" in rep.note and "not estimated" in rep.note
    assert "pilot skipped" in str(rep)
    assert jg.PilotReport.from_dict(rep.as_dict()) == rep
    # derivatives: the pilot always measures its step (their default step has no error contract)
    rep = run_pilot(_power_law(2e23), ladder, Accuracy(1e-3), 4, lanes=[0], payback=pb, derivative=True)
    assert rep.solves > 0 and "pilot skipped" not in rep.note
    # payback=False: the full pilot, whatever it costs
    full = run_pilot(_power_law(2e23, calls), ladder, Accuracy(1e-3, payback=False), 4, lanes=[0], payback=pb)
    assert full.solves == 4 and full.note == "" and full.dt == 1.25e-7
    with pytest.raises(ValueError, match="payback"):
        Accuracy(1e-3, payback="yes")


def test_the_pilot_stops_where_finer_rungs_cannot_save_and_the_model_clears_the_default():
    """Error 2e23 h^4: the rungs 1e-6, 5e-7, 2.5e-7 s miss 2.5e-4; the next
    rung is the default step (8 sub-steps per save), which cannot save
    anything, and the model (the finest estimate x (h_default / h)^q, q = 4)
    puts the default at 4.9e-5: the default is taken after three solves."""
    from jaxgran.integrate.accuracy import Payback

    calls = []
    ladder = step_ladder(1e-6, 1e-6, 6)
    rep = run_pilot(_power_law(2e23, calls), ladder, Accuracy(1e-3), 4, lanes=[0],
                    payback=Payback(default_dt=1.25e-7, work=10, save_every=1e-6))
    assert calls == ladder[:3] and rep.dt == 1.25e-7 and "stopped after 3 steps" in rep.note
    assert 2e23 * 1.25e-7**4 <= rep.estimate["q"] * (1 + 1e-9) <= 2.5e-4  # the model at the default, here exact
    # where the model puts the default above the target, the pilot goes on to a finer step and says so
    calls.clear()
    rep = run_pilot(_power_law(2e23, calls), ladder, Accuracy(1e-3), 4, lanes=[0],
                    payback=Payback(default_dt=2e-7, work=10, save_every=1e-6))
    # the default (between the last rung and the next) is run first; its Richardson estimate from the
    # rung 2.5e-7 s (ratio 1.25, q = 4: here exact) misses, and the ladder goes on
    assert calls == [*ladder[:3], 2e-7, ladder[3]] and rep.dt == 1.25e-7 and "misses the target" in rep.note
    assert rep.steps == (*ladder[:4], 2e-7) and dict(rep.errors)["q"][-1] == pytest.approx(2e23 * 2e-7**4)
    assert 2e23 * 2e-7**4 > 2.5e-4  # the default step really misses it


def test_a_bisection_is_tried_only_where_it_can_repay_its_cost():
    from jaxgran.integrate.accuracy import Payback, between

    ladder = step_ladder(1e-6, 1e-6, 6)
    acc = Accuracy(1e-3, refinements=1)
    # default 1e-6 / 16 s: the rung 1.25e-7 s (8 sub-steps per save) is chosen; a try at 1e-6 / 6 s
    # (6 sub-steps) would save 2 per lane-run: 4 for two runs, less than its cost of 6
    few = run_pilot(_power_law(2e23), ladder, acc, 4, lanes=[0], refine=between(1e-6),
                    payback=Payback(default_dt=1e-6 / 16, work=2, save_every=1e-6))
    assert few.dt == 1.25e-7 and len(few.steps) == 4 and "no bisection" in few.note
    many = run_pilot(_power_law(2e23), ladder, acc, 4, lanes=[0], refine=between(1e-6),
                     payback=Payback(default_dt=1e-6 / 16, work=100, save_every=1e-6))
    assert many.dt == pytest.approx(1e-6 / 6, rel=1e-15) and len(many.steps) == 5
    assert "saves 1000 lane-steps per save for the pilot's 21" in many.note


def test_a_skipped_pilot_gives_the_default_run_bit_for_bit():
    """One simulate cannot repay a pilot of three runs: accuracy= takes the
    default step, and the run is the default run, every field equal."""
    s = jg.presets.fig2()
    t = 1e-4
    sol = jg.simulate(s, t, accuracy=1e-3)
    ref = jg.simulate(s, t)
    assert sol.pilot is not None and "pilot skipped" in sol.pilot.note and sol.pilot.solves == 0
    assert sol.dt == ref.dt == sol.pilot.dt
    a, b = _leaves(sol), _leaves(ref)
    assert len(a) > 1 and len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


def _leaves(sol):
    import jax

    return [np.asarray(x) for x in jax.tree_util.tree_leaves(sol.fields)] + [np.asarray(sol.ts)]


@pytest.mark.slow  # a 96-lane sweep, its pilot and a reference at 1/8 of the default step: ~15 s on 2 cores
def test_the_step_a_paying_pilot_takes_meets_the_accuracy_against_a_converged_reference():
    """A sweep large enough that the pilot pays: whatever step it takes (its
    own, or the default where finer rungs could not save), every lane is within
    the tolerance of the same sweep at 1/8 of the default step (independent of
    the pilot's estimates). (48 lanes no longer pay: the least 9-lane pilot,
    its saves and runs counted, costs 171 lane-steps per save against at most
    150 saved.)"""
    s = jg.presets.fig2()
    axes = {"magnetic_force": np.linspace(0, 5, 96)}
    obs = ["reflected_fraction", "transmitted_fraction"]
    a = 1e-3
    res = jg.sweep(s, axes, obs, T, accuracy=a, progress_meter=jg.NoProgressMeter())
    pilot = res.pilot
    assert pilot.solves > 0 and pilot.steps and pilot.dt == res.metadata["dt"]
    default = jg.sweep(s, axes, obs, T, progress_meter=jg.NoProgressMeter())
    ref = jg.sweep(s, axes, obs, T, dt=default.metadata["dt"] / 8, progress_meter=jg.NoProgressMeter()).observables
    assert pilot.default_dt == default.metadata["dt"]
    for k in obs:
        assert np.abs(res.observables[k] - ref[k]).max() <= a, k
    if pilot.dt == pilot.default_dt:  # the default taken: the default run, bit for bit
        for k in obs:
            np.testing.assert_array_equal(res.observables[k], default.observables[k])


def test_a_bisection_finer_than_the_default_tries_the_default_instead():
    """Error 2e23 h^4 seen by a 2nd-order clip (the estimates run high): the
    rungs 1e-6 .. 2.5e-7 s miss 5.5e-4 and so does the model at the default
    (1e-6 / 5 s); 1.25e-7 s meets it. The bisection's try, 1e-6 / 6 s, is finer
    than the default and could not beat it: the default is tried instead, and
    its bound through the rung meets the target."""
    from jaxgran.integrate.accuracy import Payback, between

    ladder = step_ladder(1e-6, 1e-6, 6)
    acc = Accuracy(2.2e-3, refinements=1)
    calls = []
    rep = run_pilot(_power_law(2e23, calls), ladder, acc, 2, lanes=[0], refine=between(1e-6),
                    payback=Payback(default_dt=2e-7, work=10, save_every=1e-6))
    # the default, run beside the ladder, misses by its Richardson estimate at the 2nd-order clip (8.2e-4);
    # bounded through the rung 1.25e-7 s (no new run), it meets the target
    assert calls == [*ladder[:3], 2e-7, ladder[3]] and rep.solves == 5
    assert rep.dt == pytest.approx(2e-7, rel=1e-15) and "the default's" in rep.note
    assert 2e23 * 2e-7**4 <= rep.estimate["q"] <= 5.5e-4
    plain = run_pilot(_power_law(2e23), ladder, acc, 2, lanes=[0], refine=between(1e-6))
    assert plain.steps[-1] == pytest.approx(1e-6 / 6, rel=1e-15)  # without a default: the bisection's own try


def test_the_default_run_beside_the_ladder_is_taken_where_its_estimate_meets_the_target():
    """As above, at 4e-3 (target 1e-3): the model from the rung 2.5e-7 s puts
    the default at 2.5e-3, but the default's own run, Richardson's from that
    rung at ratio 1.25 and the clipped order 2, is estimated at 8.2e-4 (true
    3.2e-4): the default step, after four solves instead of the rung 1.25e-7 s."""
    from jaxgran.integrate.accuracy import Payback

    calls = []
    ladder = step_ladder(1e-6, 1e-6, 6)
    rep = run_pilot(_power_law(2e23, calls), ladder, Accuracy(4e-3), 2, lanes=[0],
                    payback=Payback(default_dt=2e-7, work=10, save_every=1e-6))
    assert calls == [*ladder[:3], 2e-7] and rep.dt == 2e-7 and rep.solves == 4
    assert "the default step run after 3 steps" in rep.note
    assert 2e23 * 2e-7**4 <= rep.estimate["q"] <= 1e-3
    assert jg.PilotReport.from_dict(rep.as_dict()) == rep


def _lanes_power_law(C, calls=None):
    """evaluate() on lanes of quantities 0.5 + C[i] h^4 (C[i] per lane), and
    `narrow(pos)` -> the evaluate() of the lanes at `pos`; `calls` gets
    (h, lane count) of each run."""
    C = np.asarray(C, dtype=float)

    def on(c):
        def evaluate(hs):
            if calls is not None:
                calls.extend((h, c.size) for h in hs)
            return [({"q": 0.5 + c * h**4}, np.ones(c.size, bool)) for h in hs]
        return evaluate
    return on(C), lambda pos: on(C[np.asarray(pos)])


def test_the_screen_keeps_the_lanes_whose_coarse_rungs_differ_most():
    from jaxgran.integrate.accuracy import screen_lanes, steepest_lanes

    scr = screen_lanes(1024, [0, 128, 1023], 64)
    assert scr.size == 64 and {0, 128, 1023} <= set(scr.tolist()) and np.all(np.diff(scr) > 0)
    assert screen_lanes(20, [0, 19], 64).tolist() == list(range(20))  # a small sweep: every lane
    coarse = {"q": np.array([0.0, 1.0, 5.0, 2.0, 9.0])}
    finer = {"q": np.array([0.0, 0.9, 1.0, 1.9, 8.9])}  # |Q_0 - Q_1|: 0, .1, 4, .1, .1
    ok = np.array([True, True, True, True, False])       # lane 4 failed at a coarse rung: kept first
    assert steepest_lanes(coarse, finer, ok, [0], 2).tolist() == [0, 2, 4]


def test_a_spike_between_pilot_lanes_is_found_by_the_screen_and_bounds_the_step():
    """64 lanes, error 2e19 h^4 except lane 37 (never a pilot lane), 100x more:
    the pilot's own lanes (0, 32, 63) clear the coarsest rung, 1e-6 s, which
    misses on lane 37 by 8x; the screen (every lane, at the two coarsest
    rungs) keeps lane 37, and the step taken meets the target on every lane."""
    from jaxgran.integrate.accuracy import Screen

    C = np.full(64, 2e19)
    C[37] = 2e21
    pilot = np.array([0, 32, 63])
    ladder = step_ladder(1e-6, 1e-6, 6)
    acc = Accuracy(1e-3)
    target = acc.safety * acc.tolerance
    _, narrow = _lanes_power_law(C)
    alone = run_pilot(narrow(pilot), ladder, acc, 4, lanes=pilot)
    assert 2e19 * alone.dt**4 <= target < 2e21 * alone.dt**4  # the miss: lane 37 is off beyond the target
    calls = []
    full, narrow = _lanes_power_law(C, calls)
    scr = np.arange(64)
    rep = run_pilot(narrow(pilot), ladder, acc, 4, lanes=pilot,
                    screen=Screen(evaluate=full, lanes=scr, fixed=pilot, keep=2, narrow=narrow))
    assert 37 in rep.lanes and set(pilot.tolist()) <= set(rep.lanes) and len(rep.lanes) == 5
    assert calls[:2] == [(ladder[0], 64), (ladder[1], 64)] and all(n == 5 for _, n in calls[2:])
    assert rep.dt < alone.dt and np.max(C * rep.dt**4) <= target  # every lane, not only the pilot's
    assert rep.solves == 2 * 64 + 5 * (len(rep.steps) - 2)


@pytest.mark.slow  # a 256-lane sweep three times (the screen, its own lanes only, the default / 8): ~25 s on 2 cores
def test_every_lane_meets_the_accuracy_where_the_reflection_switches_on_between_pilot_lanes():
    """fig2 without gravity, F = 0..5 N on 256 lanes, the steel-side share at
    1 ms (saved every 1 us, as the payback rows of accuracy_bench): the
    reflection switches on between the pilot lanes 1.25 and 1.88 N, where the
    step error is rough lane to lane (module doc, "Why the screen"). With the
    pilot's own 9 lanes only, the step it takes misses 1e-4 on a lane there;
    with the screen, every lane is within 1e-4 of the same sweep at 1/8 of
    the default step."""
    s = jg.model.params.set_params(jg.presets.fig2(), {"gravity": 0.0})
    at = jg.observe.observables.EnergyFraction("near", at=1e-3)
    axes = {"magnetic_force": np.linspace(0, 5, 256)}

    def run(**kw):
        return jg.sweep(s, axes, [at], 1e-3, progress_meter=jg.NoProgressMeter(), **kw)

    a = 1e-4
    res = run(accuracy=a)
    ref = run(dt=res.pilot.default_dt / 8, energy_tol=None).observables[at.name]
    err = np.abs(res.observables[at.name] - ref)
    assert err.max() <= a, (err.max(), res.pilot)
    assert len(res.pilot.lanes) > 9  # the screen's lanes went on with the pilot's own
    alone = run(accuracy=Accuracy(a, screen=0))  # the pilot's own lanes: the case is the hard one
    assert len(alone.pilot.lanes) == 9 and alone.pilot.dt > res.pilot.dt
    miss = np.abs(alone.observables[at.name] - ref)
    assert miss.max() > a and 1.25 < axes["magnetic_force"][miss.argmax()] < 1.88


def test_the_payback_counts_each_run_per_step_per_save_and_per_run():
    """`Payback.cost` of a run: n (lanes + overhead) + lanes save_cost +
    run_overhead. A pilot whose fixed costs per run alone take it past the
    most it could save is skipped; one that runs reports the cost of the runs
    it made (the screen's at its own width), summed from the calls."""
    from jaxgran.integrate.accuracy import Payback, Screen, substeps

    ladder = step_ladder(1e-6, 1e-6, 6)
    # default 1e-6 / 8 s, two lane-runs: at most (2 + 0) x (8 - 1) = 14 saved; the least pilot, one lane at
    # 1 + 2 + 4 sub-steps, costs 7 lane-steps, and 7 + 3 x 3 = 16 with 3 per run
    cheap = Payback(default_dt=1.25e-7, work=2, save_every=1e-6)
    assert run_pilot(_power_law(2e23), ladder, Accuracy(1e-3), 4, lanes=[0], payback=cheap).solves > 0
    dear = Payback(default_dt=1.25e-7, work=2, save_every=1e-6, run_overhead=3.0)
    assert dear.cost(1, 4) == 4 + 3
    rep = run_pilot(_power_law(2e23), ladder, Accuracy(1e-3), 4, lanes=[0], payback=dear)
    assert rep.solves == 0 and "= 16 lane-steps" in rep.note and "3 per run" in rep.note

    C = np.full(64, 2e19)
    C[37] = 2e21
    pilot = np.array([0, 32, 63])
    calls = []
    full, narrow = _lanes_power_law(C, calls)
    pb = Payback(default_dt=1e-6 / 16, work=1e4, save_every=1e-6, overhead=2.0, save_cost=0.5, run_overhead=20.0)
    rep = run_pilot(narrow(pilot), ladder, Accuracy(1e-3), 4, lanes=pilot, payback=pb,
                    screen=Screen(evaluate=full, lanes=np.arange(64), fixed=pilot, keep=2, narrow=narrow))
    spent = sum(substeps(1e-6, h) * (m + 2.0) + 0.5 * m + 20.0 for h, m in calls)
    assert calls[0][1] == 64 and calls[-1][1] == 5  # the screen, then the pilot's lanes and the screen's kept
    assert f"for the pilot's {spent:.4g}" in rep.note, (rep.note, spent)
