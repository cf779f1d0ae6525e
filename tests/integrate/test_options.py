"""`jaxgran.integrate.options`, the run options every entry point shares: bad
values (negative or non-finite times, a save interval past t_end, unknown
solvers and fields, max_steps) and keywords that are no option are refused
with a message that names the argument and the value."""

import math

import pytest

import jaxgran as jg
from jaxgran.model import materials

FIG2 = jg.presets.fig2()
T = 2e-4


def test_max_steps_must_be_a_positive_integer():
    with pytest.raises(ValueError, match="max_steps must be a positive integer, got -5"):
        jg.simulate(FIG2, T, max_steps=-5, solver="tsit5")


def test_a_keyword_that_is_no_option_is_refused_naming_it():
    """memory_budget, chunk_memory's name before 0.1.0, is gone: it is refused by
    name (not swallowed), as is any keyword that is no run option."""
    s = jg.presets.fig2()
    with pytest.raises(TypeError, match=r"unknown run option\(s\) \['memory_budget'\]"):
        jg.sweep(s, {"magnetic_force": [1.0]}, ["reflected_fraction"], 6.2e-4, memory_budget=1e9)
    with pytest.raises(ValueError, match="chunk_memory must be a positive number of bytes"):
        jg.sweep(s, {"magnetic_force": [1.0]}, ["reflected_fraction"], 6.2e-4, chunk_memory=float("nan"))


D = 4.76e-3


def good_setup(**kw):
    mat = materials.ss316()
    st = kw.pop("striker", jg.Striker(0.45e-3, 0.44, mat))
    segs = kw.pop("segments", [jg.Segment(mat, 3, D)])
    return jg.Setup(st, segs, jg.Wall(mat), **kw)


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
