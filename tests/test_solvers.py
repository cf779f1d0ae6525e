"""The adaptive diffrax solvers agree with the default Verlet solver; the
dashpot only removes energy; force is minus the gradient of the energy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgran as jg


@pytest.mark.slow  # moved to .ci/run's slow pass: the default suite reached 5 min (300 s) on a fresh clone
def test_tsit5_agrees_with_verlet():
    setup = jg.presets.fig2()
    kw = dict(save_every=1e-5, fields=("segment_energy", "energy_error"))
    verlet = jg.simulate(setup, 3e-4, dt=1e-8, **kw)
    tsit5 = jg.simulate(setup, 3e-4, solver="tsit5", rtol=1e-10, atol=1e-15, **kw)
    a = np.asarray(verlet.energy_fraction("near"))
    b = np.asarray(tsit5.energy_fraction("near"))
    assert np.abs(a - b).max() < 1e-5
    assert int(tsit5.n_steps) > 100


def test_damping_dissipates():
    setup = jg.Setup(*[getattr(jg.presets.fig2(), k) for k in ("striker", "segments", "wall")],
                     gravity=9.81, magnetic_force=2.38, damping=0.05, interface=2)
    sol = jg.simulate(setup, 5e-4, save_every=1e-6, fields=("segment_energy", "energy_error", "dissipated"))
    total = sum(np.asarray(e) for e in sol.segment_energy.values())
    # the dissipated work grows and never falls; H + W is conserved (energy_error)
    E_in = float(sol.input_energy)
    W = np.asarray(sol.dissipated) / E_in
    err = np.asarray(sol.energy_error)
    assert W[-1] > 0.01
    assert np.all(np.diff(W) >= 0)
    assert np.abs(err).max() < 1e-5
    np.testing.assert_allclose(total / E_in + W - 1, err, atol=1e-10)


def test_force_is_minus_gradient_and_matches_hertz():
    dyn = jg.dynamics(jg.presets.fig2())
    u = dyn.u0 + 1e-7 * jnp.sin(jnp.arange(dyn.u0.size))
    F = dyn.contact_force(u)
    net = -jnp.concatenate([F[:1], F[1:] - F[:-1]]) + dyn.f_ext  # bodies 0..N, wall contact last
    np.testing.assert_allclose(np.asarray(dyn.conservative_force(u)), np.asarray(net), rtol=1e-10, atol=1e-12)
    delta = dyn.overlaps(u)
    np.testing.assert_allclose(np.asarray(F), np.asarray(dyn.law.A * jnp.maximum(delta, 0) ** 1.5), rtol=1e-14)
    # the trap of docs/physics.md ("Finite gradients at zero overlap"): the gradient of the force law is finite for separated contacts
    g = jax.grad(lambda d: jg.model.contact.hertz_force(d, 1.0))(jnp.asarray(-1e-7))
    assert float(g) == 0.0


def test_identical_spheres_prefactor():
    """A = E sqrt(a) / (3 (1 - nu^2)) for identical spheres of diameter a (docs/physics.md, "Hertz law")."""
    s = jg.presets.fig3()
    A = np.asarray(jg.model.chain.contact_prefactors(s))
    a, E, nu = 4.76e-3, 193e9, 0.3
    assert A[5] == pytest.approx(E * np.sqrt(a) / (3 * (1 - nu**2)), rel=1e-14)


def test_hot_path_force_equals_autodiff_of_the_energy():
    """The integrator's assembled force equals -dV/du (jax.grad of the potential)
    plus the dashpot, for touching and separated contacts alike."""
    base = jg.presets.fig2()
    for damping in (0.0, 0.07):
        setup = jg.Setup(base.striker, base.segments, base.wall, gravity=9.81, magnetic_force=2.38,
                         damping=damping, interface=2)
        dyn = jg.dynamics(setup)
        k = jnp.arange(dyn.u0.size)
        u = dyn.u0 + 2e-6 * jnp.sin(1.7 * k)  # some contacts open, some pressed
        v = 0.1 * jnp.cos(0.9 * k)
        assert bool(jnp.any(dyn.overlaps(u) < 0)) and bool(jnp.any(dyn.overlaps(u) > 0))
        expect = dyn.conservative_force(u) + dyn.dissipative_force(u, v)
        np.testing.assert_allclose(np.asarray(dyn.force(u, v)), np.asarray(expect), rtol=1e-12, atol=1e-12)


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
