"""`jaxgran.integrate.solution`: result codes are an eqx.Enumeration whose
messages say what failed (checked on a run whose step is far too large)."""

import equinox as eqx

import jaxgran as jg


def test_result_is_an_enumeration_with_messages():
    assert issubclass(jg.Result, eqx.Enumeration)
    sol = jg.simulate(jg.presets.fig2(), 2e-4, dt=2e-5, throw=False, save_every=2e-5)
    assert not bool(sol.ok) and int(sol.result_code) in (2, 4)
    assert "step is too large" in sol.message()
    assert jg.Result[jg.Result.energy_drift].startswith("|energy_error| exceeded")
