"""`jaxgran.integrate.solve`, the core of a run: failures (a step far too large,
an adaptive solver out of steps) are reported, never returned quietly; the
undamped fast path (the dashpot left out of the compiled force) gives the state
of the damped program to rounding, and the derivative with respect to damping
at zero matches a Richardson-extrapolated one-sided difference. Also the
`no_solve` fixture of tests/conftest.py: with it an ordinary run fails."""

import numpy as np
import pytest
from helpers import steel_chain

import jaxgran as jg


@pytest.mark.slow  # 8-30 s: run by .ci/run after the default suite
def test_undamped_fast_path_is_exact_and_damping_stays_differentiable():
    """With zero damping the dashpot is dropped from the compiled force (a
    static choice); the state is the same as with it kept, a sweep over damping
    keeps it, and d/d damping at zero matches a one-sided finite difference
    (Richardson: 2 D(h) - D(2h), error O(h^2))."""
    from jaxgran.integrate.solve import make_config, solve_setup

    setup = jg.presets.fig2()
    kw = dict(save_every=1e-5, fields=("u", "v"), energy_tol=None)
    fast = make_config(setup, 2e-4, **kw)
    assert not fast.damped
    a = solve_setup(setup, fast)[0]
    b = solve_setup(setup, make_config(setup, 2e-4, damped=True, **kw))[0]
    # (to rounding: adding the zero dashpot changes how XLA fuses the sums)
    np.testing.assert_allclose(np.asarray(a["u"]), np.asarray(b["u"]), rtol=1e-13, atol=0)
    # a sweep with a damped lane keeps the dashpot for every lane
    # (energy_tol=None: the dashpot's loss shows up as energy_error)
    early = jg.observe.observables.EnergyFraction("near", window=(2e-4, 3e-4))  # within the 3e-4 s run
    r = jg.sweep(setup, {"damping": [0.0, 0.05]}, ["energy_error", early], 3e-4, progress_meter=jg.NoProgressMeter(),
                 energy_tol=None)
    assert r.metadata["solver"] == "pefrl"
    damped = jg.simulate(jg.model.params.set_params(setup, {"damping": 0.05}), 3e-4, save_every=1e-6, energy_tol=None)
    assert r.observables[early.name][1] == pytest.approx(float(early(damped)), rel=1e-10)
    # derivative with respect to damping at damping = 0
    o = jg.observe.observables.EnergyFraction("near", window=(2e-4, 3e-4))
    dt = jg.choose_dt(setup) / 4
    s = jg.sensitivity(setup, o, "damping", 3e-4, dt=dt)

    def R(g):
        sol = jg.simulate(jg.model.params.set_params(setup, {"damping": g}), 3e-4, save_every=1e-6, dt=dt, energy_tol=None)
        return float(o(sol))

    h = 1e-3
    D1, D2 = (R(h) - R(0.0)) / h, (R(2 * h) - R(0.0)) / (2 * h)
    assert float(s.gradient["damping"]) != 0.0
    assert float(s.gradient["damping"]) == pytest.approx(2 * D1 - D2, rel=1e-3)


def test_failures_are_reported_not_returned_quietly():
    setup = jg.presets.fig2()
    # a step far too large: the state blows up or the energy drifts, never silently
    for solver in ("pefrl", "verlet"):
        sol = jg.simulate(setup, 2e-4, save_every=1e-5, dt=5e-6, solver=solver, throw=False)
        assert bool(sol.result == jg.Result.nonfinite) or bool(sol.result == jg.Result.energy_drift), solver
        with pytest.raises(jg.SolverError, match="simulation failed"):
            jg.simulate(setup, 2e-4, save_every=1e-5, dt=5e-6, solver=solver)
    # adaptive solver out of steps
    sol = jg.simulate(setup, 2e-4, solver="tsit5", max_steps=20, throw=False)
    assert bool(sol.result == jg.Result.max_steps)
    assert "max_steps" in sol.message()


def test_no_solve_fails_a_run_even_of_a_program_compiled_before(request):
    """The `no_solve` fixture of tests/conftest.py: an ordinary small simulate,
    compiled and run before the fixture is set up, fails with it (it sits where
    a run starts, not only where one is traced), and so does a small sweep.
    (The run is tests/integrate/test_estimate.py's, whose compiled program the
    suite reuses here.)"""
    setup = steel_chain(6, 0.3)
    jg.simulate(setup, 1e-4, save_every=1e-5)
    request.getfixturevalue("no_solve")
    with pytest.raises(AssertionError, match="a solve started"):
        jg.simulate(setup, 1e-4, save_every=1e-5)
    with pytest.raises(AssertionError, match="a solve started"):
        jg.sweep(setup, {"striker.velocity": [0.1, 0.2]}, "energy_error", 1e-4, save_every=1e-5,
                 progress_meter=jg.NoProgressMeter())


def _peaks(setup, t_end, every, dt, fields=("contact_force", "contact_energy", "peak_force", "peak_contact_energy")):
    return jg.simulate(setup, t_end, save_every=every, dt=dt, fields=fields, energy_tol=None)


@pytest.mark.parametrize("damped", [False, pytest.param(True, marks=pytest.mark.slow)], ids=["elastic", "viscoelastic"])
def test_running_maxima_hold_the_maximum_over_every_step(damped):
    """`peak_force` and `peak_contact_energy` are the running maxima over every
    step, not over the saves: saved at every step they are the cumulative
    maximum of the saved force and energy (to rounding, 1e-12 of the peak: the
    monitor and the save compute the same force in different fusions, and a
    damped total force is an elastic and a viscous part that partly cancel:
    1.6e-13 measured on the viscoelastic fig2); saved every 10 steps they
    are that cumulative maximum read at every 10th step, above the maximum of
    their own saves where the peak falls between two; and the trajectory is
    the one without them, bit for bit."""
    from helpers import damped_fig2

    setup = damped_fig2("viscoelastic", 5e7) if damped else jg.presets.protector(n_chain=3, n_protector=4)
    t_end = 1.2e-4
    dt = jg.choose_dt(setup)
    dt = t_end / np.ceil(t_end / dt / 10) / 10  # 10 steps divide a save interval, and the saves divide t_end
    fine = _peaks(setup, t_end, dt, dt)
    coarse = _peaks(setup, t_end, 10 * dt, dt)
    plain = jg.simulate(setup, t_end, save_every=10 * dt, dt=dt, fields=("contact_force",), energy_tol=None)
    assert fine.dt == coarse.dt == plain.dt == pytest.approx(dt, rel=1e-12)
    np.testing.assert_array_equal(np.asarray(coarse.contact_force), np.asarray(plain.contact_force))
    for peak, saved in (("peak_force", "contact_force"), ("peak_contact_energy", "contact_energy")):
        scale = float(np.max(np.asarray(fine.fields[saved])))
        cummax = np.maximum.accumulate(np.asarray(fine.fields[saved]), axis=0)
        np.testing.assert_allclose(np.asarray(fine.fields[peak]), cummax, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(np.asarray(coarse.fields[peak]), cummax[::10], rtol=0, atol=1e-12 * scale)
    between = np.asarray(coarse.peak_force)[-1] - np.asarray(coarse.contact_force).max(axis=0)
    assert between.max() > 1e-6 * float(np.max(np.asarray(coarse.contact_force)))  # the saves miss a peak


def test_running_maxima_need_a_splitting_and_are_not_saved_by_default():
    setup = jg.presets.fig2()
    assert "peak_force" not in jg.simulate(setup, 2e-5).fields
    with pytest.raises(jg.OptionError, match="peak_force.*fixed-step splittings"):
        jg.simulate(setup, 2e-5, solver="tsit5", fields=("u", "peak_force"))
