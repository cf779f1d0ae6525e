"""The documented design problems (`jaxgran.paper.design`) at reduced size: the
optimiser improves each, keeps its bounds and constraint, and agrees with an
independent route where one exists (find_threshold, a vmapped grid, CMA-ES on
the same budget, the arrival read from a simulated gauge)."""

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.model import presets
from jaxgran.paper import design

pytestmark = pytest.mark.slow  # each problem runs tens of solves


def test_target_reflection_agrees_with_find_threshold():
    spec = design.reflection_target(0.30)
    r = spec.optimise(steps=100, progress_meter=jg.NoProgressMeter())
    th = jg.find_threshold(spec.setup, level=0.30)
    assert th.found
    assert abs(r.params["magnetic_force"] - th.value) < 1e-3, (r.params, th.value)
    assert r.objective < r.initial


def test_protector_improves_on_the_uniform_start_and_cma_runs_on_the_same_budget():
    spec = design.protector_problem(n_chain=5, n_protector=6, t_end=1e-3, starts=2, steps=15)
    r = spec.optimise(progress_meter=jg.NoProgressMeter())
    m = presets.STEEL_BEAD_MASS
    assert r.objective < 0.8 * r.initial
    masses = r.history["params"]["protector.mass"]
    assert np.all(masses >= 0.2 * m) and np.all(masses <= 3 * m)
    assert np.max(np.abs(masses.sum(axis=-1) - 6 * m)) <= 1e-12 * 6 * m
    taper = design.tapered_scan(spec, n_ratios=5)
    lo, hi = taper["admissible"]
    assert np.all(taper["masses"] >= 0.2 * m * (1 - 1e-9)) and np.all(taper["masses"] <= 3 * m * (1 + 1e-9))
    start = design.tapered_scan(spec, [0.0])  # q = 0 is the uniform start
    # the scan minimises the surrogate, as the optimiser does: at q = 0 it is the optimiser's start
    assert lo < 0 < hi and abs(start["best"] - r.surrogate["initial"]) < 1e-3 * r.initial
    with pytest.raises(ValueError, match="taper ratios must lie"):
        design.tapered_scan(spec, [hi + 0.01])
    c = design.cma_es(spec.problem(), r.n_solves)
    assert c["n_solves"] == r.n_solves
    assert np.isfinite(c["best"])


def test_diode_asymmetry_rises_and_matches_the_grid():
    spec = design.diode_problem(steps=8, starts=2)
    r = spec.optimise(progress_meter=jg.NoProgressMeter())
    assert r.mode == "forward" and r.maximise
    assert r.objective > r.initial
    # the reported value is the grid's value at the same point (an independent vmapped evaluation)
    grid = design.diode_map(spec, [r.params["magnetic_force"]], [r.params["ptfe.E"]])
    assert abs(grid["asymmetry"][0, 0] - r.objective) < 1e-9


def test_delay_line_reaches_its_target_delay():
    spec = design.delay_problem(20e-6)
    r = spec.optimise(steps=40, progress_meter=jg.NoProgressMeter())
    t_ref = spec.reference["t_ref"]
    assert r.objective < r.initial
    # an independent check: simulate the design and read the arrival from the gauge
    t = design.reflected_arrival(r.setup, dt=r.dt)
    assert abs(t - (t_ref + 20e-6)) < 1e-6, (t, t_ref)
    assert abs(t_ref - design.reflected_arrival(presets.fig2(), dt=r.dt)) < 1e-9
