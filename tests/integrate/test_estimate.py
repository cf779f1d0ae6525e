"""`jaxgran.integrate.estimate`: the cost of a run worked out before any
tracing, against a real run's step count and saved bytes, and the limits
beyond which a run is refused before any solve (the points where a run starts
are made to raise, `no_solve` in tests/conftest.py)."""


import numpy as np
import pytest
from helpers import steel_chain

import jaxgran as jg
from jaxgran.integrate import estimate
from jaxgran.integrate.solve import make_config


def test_tiny_dt_is_refused_at_once(no_solve):
    setup = jg.presets.get("fig2")
    with pytest.raises(ValueError, match=r"1e\+12 fixed steps.*raise dt, lower t_end, or pass max_steps"):
        jg.simulate(setup, 1e-3, dt=1e-15)
    # a larger max_steps is the stated way past the limit: the config is made (not run here)
    cfg = make_config(setup, 1e-3, dt=1e-15, max_steps=10**12)
    assert cfg.substeps * (cfg.n_saves - 1) == 10**12


def test_a_fixed_step_run_longer_than_max_steps_is_refused_not_run(no_solve):
    """The fixed step count is known before the run: (t_end / save_every) x
    ceil(save_every / dt) = 1000 x 1e9 here. max_steps = 100 does not cap the
    run at 100 saves of 1e9 steps each (hours), it refuses it at once."""
    setup = jg.presets.get("fig2")
    with pytest.raises(ValueError, match=r"needs 1e\+12 fixed steps .*more than max_steps = 100 .*max_steps >= 1e\+12"):
        jg.simulate(setup, 1e-3, dt=1e-15, max_steps=100)
    cfg = make_config(setup, 1e-3, dt=1e-7, max_steps=10_000)  # exactly 1000 x 10 steps: allowed
    assert cfg.substeps * (cfg.n_saves - 1) == 10_000
    with pytest.raises(ValueError, match="more than max_steps = 9,999"):
        make_config(setup, 1e-3, dt=1e-7, max_steps=9_999)


@pytest.mark.parametrize("solver", ["verlet", "pefrl"])
def test_the_estimate_matches_a_real_run(solver):
    setup = steel_chain(6, 0.3)
    cfg = make_config(setup, 1e-4, save_every=1e-5, solver=solver)
    est = estimate.estimate(setup, cfg)
    sol = jg.simulate(setup, 1e-4, save_every=1e-5, solver=solver, throw=False)
    assert est.steps == int(sol.n_steps) * cfg.substeps
    assert est.force_evals == est.steps * estimate.FORCE_EVALS[solver]
    assert est.saved_bytes == sum(np.asarray(v).nbytes for v in sol.fields.values())
    assert est.n_bodies == setup.n_bodies and est.n_saves == len(sol.ts)
    assert est.output_bytes == est.saved_bytes + np.asarray(sol.ts).nbytes
    assert not est.large
    assert str(est).startswith(f"estimate: {est.steps:,} steps x 7 bodies, saves ")
