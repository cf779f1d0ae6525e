"""The splittings follow diffrax's term interface: each kick sees its own
time, the step comes from the term's control; solvers are named or passed as
instances; results are an eqx.Enumeration."""

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgran as jg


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


def test_result_is_an_enumeration_with_messages():
    assert issubclass(jg.Result, eqx.Enumeration)
    sol = jg.simulate(jg.presets.fig2(), 2e-4, dt=2e-5, throw=False, save_every=2e-5)
    assert not bool(sol.ok) and int(sol.result_code) in (2, 4)
    assert "step is too large" in sol.message()
    assert jg.Result[jg.Result.energy_drift].startswith("|energy_error| exceeded")
