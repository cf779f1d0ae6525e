"""`jaxgran.io.scenario`, scenario files and saved metadata: every preset, a
per-bead set-up and a sweep's metadata load back as the same set-up (every
leaf equal); errors name the key; per-bead lists of the wrong length and a key
given twice are refused; bytes load as text; `jg.io.scenario` is there in a
freshly imported package."""

import os
import subprocess
import sys

import jax
import numpy as np
import pytest

import jaxgran as jg
from jaxgran.io import scenario
from jaxgran.model import params

T = 2e-4  # s: enough for the impact to reach the first beads


def _leaves_equal(a, b):
    import jax

    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    return ta == tb and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


@pytest.mark.parametrize("name", jg.presets.names())
def test_describe_loads_back_as_the_same_setup(name):
    setup = jg.presets.get(name)
    again, run = scenario.from_dict(jg.describe(setup))
    assert run == {} and _leaves_equal(setup, again)


def test_per_bead_setup_round_trips_through_metadata_and_toml():
    seg = jg.presets.tapered(jg.materials.ss316(), 6, 4.76e-3, 0.1, name="taper")
    setup = jg.Setup(jg.presets.fig2().striker, [seg], jg.Wall(jg.materials.ss316()), gravity=9.81)
    setup = params.set_params(setup, {"taper.E": np.linspace(190e9, 200e9, 6)})
    assert _leaves_equal(setup, scenario.from_dict(jg.describe(setup))[0])
    assert _leaves_equal(setup, scenario.loads(scenario.dumps(setup))[0])


def test_sweep_metadata_loads_back_as_the_setup():
    setup = jg.presets.fig2()
    res = jg.sweep(setup, {"magnetic_force": [1.0, 2.0]}, ["energy_error"], T, progress_meter=jg.NoProgressMeter())
    assert _leaves_equal(setup, scenario.from_dict(res.metadata["setup"])[0])


@pytest.mark.parametrize("name", jg.presets.names())
def test_preset_round_trips_through_toml(name):
    setup = jg.presets.get(name)
    text = scenario.dumps(setup, jg.presets.run_defaults(name))
    again, run = scenario.loads(text)
    assert run == jg.presets.run_defaults(name)
    a, b = jax.tree_util.tree_flatten(setup), jax.tree_util.tree_flatten(again)
    assert a[1] == b[1]
    for x, y in zip(a[0], b[0]):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize(
    "text,match",
    [
        ("[striker]\nmass=1e-3\nvelocity=1.0\nmaterial='ss316'\ncolour='red'\n", "unknown key striker.colour"),
        ("[striker]\nmass='heavy'\nvelocity=1.0\nmaterial='ss316'\n", r"striker.mass must be a number \(kg\), got 'heavy'"),
        ("[striker]\nmass=1e-3\nvelocity=1.0\nmaterial='ss316'\n", "need at least one"),
        ("[striker]\nmass=1e-3\nvelocity=1.0\nmaterial='ss316'\n[[segment]]\nmaterial='x'\ncount=2\ndiameter=0.004\n",
         "unknown material 'x'"),
        ("[striker]\nmass=1e-3\nvelocity=1.0\nmaterial='ss316'\n[[segment]]\nmaterial='ss316'\ncount=2.0\n"
         "diameter=0.004\n", "segment.0..count must be int"),
        ("[strikr]\n", r"unknown table \[strikr\]"),
        ("[run]\nt_end=1e-3\n[striker]\nmass=1e-3\n", "missing key striker.velocity"),
    ],
)
def test_scenario_errors_name_the_key(text, match):
    with pytest.raises(scenario.ScenarioError, match=match):
        scenario.loads(text)


def test_custom_material_in_scenario():
    text = """
[materials.rubberish]
E = 1.0e7
nu = 0.45
density = 1100.0
[striker]
mass = 1e-4
velocity = 0.2
material = "rubberish"
[[segment]]
material = "rubberish"
count = 4
diameter = 5e-3
"""
    setup, run = scenario.loads(text)
    assert float(setup.segments[0].material.E) == 1e7 and setup.wall is None and run == {}


FIG2 = jg.presets.fig2()
REPO = os.path.dirname(os.path.dirname(os.path.abspath(jg.__file__)))


def test_scenario_is_an_attribute_of_a_freshly_imported_package():
    code = ("import jaxgran as jg; m = jg.io.scenario; "
            "print(m.__name__, callable(m.loads), callable(m.dumps), 'io' in dir(jg), 'scenario' in dir(jg.io))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=False,
                       env={**os.environ, "PYTHONPATH": REPO})
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["jaxgran.io.scenario", "True", "True", "True", "True"]


def test_scenario_loads_bytes_as_it_loads_text():
    text = "# a comment in UTF-8: 0.44 m/s, 2.38 N, 1 µs\n" + jg.io.scenario.dumps(FIG2, {"t_end": T, "dt": 5e-8})
    setup, run = jg.io.scenario.loads(text)
    for raw in (text.encode("utf-8"), bytearray(text.encode("utf-8"))):
        got, got_run = jg.io.scenario.loads(raw)
        assert got_run == run == {"t_end": T, "dt": 5e-8}
        assert jg.io.scenario.to_dict(got) == jg.io.scenario.to_dict(setup)
        assert jax.tree_util.tree_structure(got) == jax.tree_util.tree_structure(setup)
        for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(setup)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_duplicated_toml_key_is_quoted():
    text = jg.io.scenario.dumps(FIG2).replace("[striker]\n", "[striker]\nmass = 1e-3\n", 1)
    with pytest.raises(jg.io.scenario.ScenarioError, match=r"Cannot overwrite a value .*: `mass = .*` \(a key given twice\?\)"):
        jg.io.scenario.loads(text)
