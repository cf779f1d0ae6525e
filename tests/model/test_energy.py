"""`jaxgran.model.energy`, energy conservation and the exact energy partition:
the parts sum to E_in (1 + energy_error) against H computed directly, contact
energies are non-negative (convexity of U), and the energy error falls as dt^2
under Verlet."""

import numpy as np
import pytest

import jaxgran as jg


@pytest.mark.parametrize("run", ["fig1_run", "fig2_run"])
def test_energy_error_default_step(run, request):
    sol = request.getfixturevalue(run)
    err = np.abs(np.asarray(sol.energy_error))
    assert err.max() < 1e-5, err.max()


@pytest.mark.parametrize("run", ["fig1_run", "fig2_run"])
def test_partition_sums_to_input_energy(run, request):
    """sum of the local parts = E_in (1 + energy_error): the partition identity
    H - H_static = sum KE + sum e_c - f_0 du_0, checked against H computed directly."""
    sol = request.getfixturevalue(run)
    parts = sum(np.asarray(e) for e in sol.segment_energy.values())
    E_in = float(sol.input_energy)
    resid = parts / E_in - 1.0 - np.asarray(sol.energy_error)
    assert np.abs(resid).max() < 1e-10
    # and the parts themselves add up to E_in to the solver's tolerance
    assert np.abs(parts / E_in - 1.0).max() < 1e-5
    sides = sum(np.asarray(e) for e in sol.side_energy().values())
    np.testing.assert_allclose(sides, parts, rtol=0, atol=1e-14 * E_in)


@pytest.mark.parametrize("run", ["fig1_run", "fig2_run"])
def test_contact_energies_nonnegative(run, request):
    sol = request.getfixturevalue(run)
    e = np.asarray(sol.contact_energy)
    # convexity of U: e_c >= 0 up to rounding of the static terms
    assert e.min() > -1e-12 * float(sol.input_energy)


def test_energy_error_falls_as_dt_squared():
    """Verlet: max |energy_error| ~ dt^2."""
    setup = jg.presets.fig2()
    dts = [8e-8, 4e-8, 2e-8]
    errs = []
    for dt in dts:
        sol = jg.simulate(setup, 3e-4, save_every=1e-6, dt=dt, solver="verlet", fields=("energy_error",))
        errs.append(np.abs(np.asarray(sol.energy_error)).max())
    orders = np.log2(np.asarray(errs[:-1]) / np.asarray(errs[1:]))
    assert np.all(np.abs(orders - 2.0) < 0.15), (errs, orders)


def test_energy_error_below_1e8_at_small_step():
    setup = jg.presets.fig1()
    sol = jg.simulate(setup, 1e-3, save_every=1e-5, dt=1.25e-9, solver="verlet", fields=("energy_error",))
    assert np.abs(np.asarray(sol.energy_error)).max() < 1e-8
