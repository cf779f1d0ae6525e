"""`jaxgran.integrate.solvers`, the fixed-step splittings and the adaptive
solvers.

On smooth problems the splittings show their textbook orders (Verlet 2, PEFRL
4): a pendulum against Dopri8 at rtol 1e-13, and u'' = t against its closed
form (each kick sees its own time, the step comes from the term's control). On
a granular chain, where Hertz forces are only C^1 at opening contacts, PEFRL's
order drops, but its error constant stays far below Verlet's; that is what buys
its larger default step. Tsit5 at rtol 1e-10 agrees with Verlet at a small
step; solvers are named or passed as instances."""

import diffrax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgran as jg


def _pendulum(solver_cls, n_steps, t_end=6.0):
    term = diffrax.ODETerm(lambda t, y, args: (y[1], -jnp.sin(y[0])))
    sol = diffrax.diffeqsolve(
        term, solver_cls(), 0.0, t_end, t_end / n_steps, (jnp.asarray(1.5), jnp.asarray(0.0)),
        saveat=diffrax.SaveAt(t1=True), max_steps=n_steps + 1,
    )
    return np.array([sol.ys[0][-1], sol.ys[1][-1]])


@pytest.mark.parametrize("solver_cls, order", [(jg.VelocityVerlet, 2), (jg.PEFRL, 4)])
def test_order_on_a_smooth_pendulum(solver_cls, order):
    """Pendulum u'' = -sin u from u = 1.5 rad, 6 s, against Dopri8 at rtol 1e-13."""
    ref = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: (y[1], -jnp.sin(y[0]))), diffrax.Dopri8(), 0.0, 6.0, 1e-3,
        (jnp.asarray(1.5), jnp.asarray(0.0)), saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-13), max_steps=100_000,
    )
    ref = np.array([ref.ys[0][-1], ref.ys[1][-1]])
    errs = [np.linalg.norm(_pendulum(solver_cls, n) - ref) for n in (60, 120, 240)]
    orders = np.log2(np.asarray(errs[:-1]) / np.asarray(errs[1:]))
    assert np.all(np.abs(orders - order) < 0.15), (errs, orders)


def test_verlet_order_two():
    """Observed order from three steps h, h/2, h/4: log2(|y_h - y_h/2| / |y_h/2 - y_h/4|),
    on the whole state (u, v) of fig2 after 300 us (gaps open and close by then)."""
    setup = jg.presets.fig2()
    states = []
    for dt in (1e-7, 5e-8, 2.5e-8):
        sol = jg.simulate(setup, 3e-4, save_every=1e-5, dt=dt, solver="verlet", fields=("u", "v"))
        u, v = np.asarray(sol.u[-1]), np.asarray(sol.v[-1])
        states.append((u, v))
    for k, scale in ((0, 1e-6), (1, 1e-2)):
        d1 = np.linalg.norm(states[0][k] - states[1][k])
        d2 = np.linalg.norm(states[1][k] - states[2][k])
        order = np.log2(d1 / d2)
        assert abs(order - 2.0) < 0.15, ("uv"[k], order)


@pytest.mark.slow  # moved to .ci/run's slow pass: the default suite reached 5 min (300 s) on a fresh clone
def test_pefrl_error_against_verlet_at_larger_steps():
    """State error on fig2 after 300 us against PEFRL at 2.5e-8 s. Measured:
    PEFRL at 2e-7 s (4x Verlet's 5e-8 s) has 0.04x Verlet's error in u and
    0.09x in v; at 4e-7 s (8x, the ratio of the default steps, STEP_FACTORS)
    1.2x in u and 0.8x in v, for half the force evaluations."""
    setup = jg.presets.fig2()

    def state(solver, dt):
        sol = jg.simulate(setup, 3e-4, save_every=1e-5, dt=dt, solver=solver, fields=("u", "v"))
        return np.asarray(sol.u[-1]), np.asarray(sol.v[-1])

    ref = state("pefrl", 2.5e-8)
    verlet = state("verlet", 5e-8)
    for dt, bound in ((2e-7, 0.2), (4e-7, 2.0)):
        pefrl = state("pefrl", dt)
        for k in (0, 1):
            ratio = np.linalg.norm(pefrl[k] - ref[k]) / np.linalg.norm(verlet[k] - ref[k])
            assert ratio < bound, (dt, "uv"[k], ratio)
    assert jg.PEFRL.step_factor / jg.VelocityVerlet.step_factor <= 8


def _u_at_one(solver_cls, substeps):
    """u'' = t, u(0) = u'(0) = 0, integrated to t = 1 (exact u(1) = 1/6)."""
    term = diffrax.ODETerm(lambda t, y, args: (y[1], t * jnp.ones_like(y[0])))
    sol = diffrax.diffeqsolve(term, solver_cls(substeps=substeps), t0=0.0, t1=1.0, dt0=1.0,
                              y0=(jnp.zeros(1), jnp.zeros(1)), saveat=diffrax.SaveAt(t1=True))
    return float(sol.ys[0][-1, 0])


@pytest.mark.parametrize("solver_cls, order", [(jg.VelocityVerlet, 2), (jg.PEFRL, 4)])
def test_time_dependent_force_converges(solver_cls, order):
    errors = [abs(_u_at_one(solver_cls, n) - 1 / 6) for n in (4, 8, 16)]
    assert errors[-1] < 1e-3
    if errors[0] > 1e-13:  # PEFRL may be exact for a force linear in t
        observed = np.log2(errors[0] / errors[1])
        assert observed > order - 0.2, errors


def test_solver_instances_and_names_agree():
    setup = jg.presets.fig2()
    a = jg.simulate(setup, 2e-4, save_every=1e-6, solver="pefrl", fields=("u",))
    b = jg.simulate(setup, 2e-4, save_every=1e-6, solver=jg.PEFRL(), fields=("u",))
    assert np.array_equal(np.asarray(a.u), np.asarray(b.u))
    assert jg.PEFRL.step_factor == 0.08 and jg.VelocityVerlet.step_factor == 0.01
    assert jg.choose_dt(setup, solver=jg.VelocityVerlet()) == jg.choose_dt(setup, solver="verlet")
    with pytest.raises(ValueError, match="unknown solver"):
        jg.simulate(setup, 2e-4, solver="rk4")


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
