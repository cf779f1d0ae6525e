"""Bad input gets a clear error that names the argument and the value."""

import math

import equinox as eqx
import pytest

import jaxgran as jg
from jaxgran.model import materials

D = 4.76e-3


def good_setup(**kw):
    mat = materials.ss316()
    st = kw.pop("striker", jg.Striker(0.45e-3, 0.44, mat))
    segs = kw.pop("segments", [jg.Segment(mat, 3, D)])
    return jg.Setup(st, segs, jg.Wall(mat), **kw)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(E=0.0, nu=0.3, density=8000), "E must be > 0"),
        (dict(E=-1e9, nu=0.3, density=8000), "E must be > 0"),
        (dict(E=193e9, nu=0.5, density=8000), r"nu must lie in \(-1, 0.5\)"),
        (dict(E=193e9, nu=-1.0, density=8000), r"nu must lie in \(-1, 0.5\)"),
        (dict(E=193e9, nu=0.3, density=0.0), "density must be > 0"),
        (dict(E=math.nan, nu=0.3, density=8000), "E must be finite, got nan"),
        (dict(E=193e9, nu=math.inf, density=8000), "nu must be finite"),
    ],
)
def test_bad_material(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jg.Material(**kwargs)


@pytest.mark.parametrize("mass,match", [(0.0, "mass must be > 0, got 0.0"), (-1e-3, "mass must be > 0"),
                                        (math.nan, "mass must be finite")])
def test_bad_masses(mass, match):
    mat = materials.ss316()
    with pytest.raises(ValueError, match="Segment 'ss316': " + match):
        jg.Segment(mat, 3, D, mass=mass)
    with pytest.raises(ValueError, match="Striker." + match):
        jg.Striker(mass, 0.44, mat)


def test_bad_counts_and_empty_chain():
    mat = materials.ss316()
    with pytest.raises(ValueError, match="Segment.count must be a positive integer, got 0"):
        jg.Segment(mat, 0, D)
    with pytest.raises(ValueError, match="Segment.count must be a positive integer, got 2.5"):
        jg.Segment(mat, 2.5, D)
    with pytest.raises(ValueError, match="empty chain"):
        jg.Setup(jg.Striker(1e-3, 1.0, mat), [], jg.Wall(mat))


def test_bad_diameter_velocity_loads():
    mat = materials.ss316()
    with pytest.raises(ValueError, match="diameter must be > 0, got -0.001"):
        jg.Segment(mat, 2, -1e-3)
    with pytest.raises(ValueError, match="Striker.velocity must be finite, got inf"):
        jg.Striker(1e-3, math.inf, mat)
    with pytest.raises(ValueError, match="Setup.gravity must be finite, got nan"):
        good_setup(gravity=math.nan)
    with pytest.raises(ValueError, match="Setup.damping must be >= 0"):
        good_setup(damping=-1.0)
    with pytest.raises(ValueError, match=r"Setup.forces must have shape \(3,\)"):
        good_setup(forces=[1.0, 2.0])
    with pytest.raises(ValueError, match="no static equilibrium"):
        jg.Setup(jg.Striker(1e-3, 1.0, mat), [jg.Segment(mat, 2, D)], None, gravity=9.81)
    with pytest.raises(ValueError, match="Striker.shape must be 'flat' or 'sphere', got 'cube'"):
        jg.Striker(1e-3, 1.0, mat, shape="cube")


def test_modified_setup_is_revalidated():
    """tree_at bypasses __init__; simulate re-checks the concrete set-up."""
    bad = eqx.tree_at(lambda s: s.segments[0].material.E, good_setup(), -5.0)
    with pytest.raises(ValueError, match="E must be > 0, got -5.0"):
        jg.simulate(bad, 1e-5)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(t_end=-1e-3), "t_end must be > 0 s .time cannot run backwards., got -0.001"),
        (dict(t_end=0.0), "t_end must be > 0"),
        (dict(t_end=math.nan), "t_end must be finite, got nan"),
        (dict(t_end=1e-4, save_every=-1e-6), "save_every must be > 0"),
        (dict(t_end=1e-4, save_every=1e-3), "save_every must be <= t_end"),
        (dict(t_end=1e-4, dt=-1e-9), "dt must be > 0"),
        (dict(t_end=1e-4, solver="rk4"), "unknown solver 'rk4'"),
        (dict(t_end=1e-4, fields=("u", "stress")), "fields: unknown"),
        (dict(t_end="soon"), "t_end must be a number of seconds, got 'soon'"),
    ],
)
def test_bad_run_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jg.simulate(good_setup(), **kwargs)


def test_unknown_names():
    with pytest.raises(ValueError, match="unknown preset 'fig9'; valid names: fig1, fig2, fig3"):
        jg.presets.get("fig9")
    with pytest.raises(ValueError, match="unknown material 'unobtainium'; valid names: alumina"):
        materials.get("unobtainium")
    with pytest.raises(ValueError, match="unknown segment 'copper'"):
        good_setup().bead("copper", 1)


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
