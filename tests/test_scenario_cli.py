"""Scenario files, presets, the CLI and its output files."""

import json
import subprocess
import sys

import jax
import numpy as np
import pytest

import jaxgran as jg
from jaxgran.io import files as io, scenario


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


def run_cli(*args, cwd=None):
    """`jaxgran ARGS` run in this process (the suite's compiled programs are
    reused; a subprocess would import JAX afresh each time): its exit status
    and output, as from a subprocess. `test_entry_point_runs` checks the real
    entry point once."""
    import contextlib
    import io
    import os
    import types

    from jaxgran.cli import main

    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(args))
            except SystemExit as e:
                code = e.code
                if isinstance(code, str):  # raise SystemExit("error: ...") prints it and exits 1
                    print(code, file=err)
                    code = 1
    finally:
        os.chdir(old)
    return types.SimpleNamespace(returncode=code or 0, stdout=out.getvalue(), stderr=err.getvalue())


def test_entry_point_runs_and_help_does_not_import_jax():
    p = subprocess.run([sys.executable, "-m", "jaxgran", "--version"], capture_output=True, text=True)
    assert p.returncode == 0 and p.stdout.strip() == f"jaxgran {jg.__version__}"
    code = ("import sys, contextlib, io; import jaxgran.cli.app as c\n"
            "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()): c.main(['--help'])\n"
            "assert 'jax' not in sys.modules, 'jax imported for --help'")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr


def test_cli_preset_and_simulate(tmp_path):
    p = run_cli("preset", "fig2")
    assert p.returncode == 0, p.stderr
    toml = tmp_path / "fig2.toml"
    toml.write_text(p.stdout)
    out = tmp_path / "run.npz"
    p = run_cli("simulate", str(toml), "--t-end", "3e-4", "--save-every", "1e-5", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "energy fractions" in p.stdout and "max |energy_error|" in p.stdout
    arrays, meta = io.read_npz(out)
    for key in ("t", "u", "v", "contact_force", "gauge", "ke", "contact_energy", "segment_energy", "energy_error",
                "dissipated"):
        assert key in arrays
    assert arrays["u"].shape == (31, 43) and arrays["contact_force"].shape == (31, 43)
    assert meta["jaxgran_version"] == jg.__version__
    assert meta["setup"]["load"]["magnetic_force"] == 2.38 and meta["units"]["u"] == "m"
    assert meta["run"]["t_end"] == 3e-4
    # the same inputs give the same numbers
    out2 = tmp_path / "run2.npz"
    assert run_cli("simulate", str(toml), "--t-end", "3e-4", "--save-every", "1e-5", "--out", str(out2)).returncode == 0
    again, _ = io.read_npz(out2)
    for k in arrays:
        np.testing.assert_array_equal(arrays[k], again[k])
    assert not list(tmp_path.glob(".*.jaxgran-tmp-*"))  # atomic writes leave no temporaries


def test_cli_errors(tmp_path):
    p = run_cli("simulate", "--preset", "fig9")
    assert p.returncode != 0 and "unknown preset 'fig9'" in p.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[striker]\nmass = -1.0\nvelocity = 1.0\nmaterial = 'ss316'\n[[segment]]\nmaterial='ss316'\n"
                   "count=2\ndiameter=0.004\n")
    p = run_cli("simulate", str(bad))
    assert p.returncode != 0 and "Striker.mass must be > 0, got -1.0" in p.stderr
    p = run_cli("simulate", "--preset", "fig2", "--t-end", "-1")
    assert p.returncode != 0 and "t_end must be > 0" in p.stderr


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    target = tmp_path / "x.json"
    io.write_json(target, {"a": 1})
    with pytest.raises(TypeError):
        io.write_json(target, {"a": object()})
    assert json.loads(target.read_text()) == {"a": 1}
    assert not list(tmp_path.glob(".*.jaxgran-tmp-*"))


def test_cli_sweep_and_plot(tmp_path):
    out = tmp_path / "s.npz"
    p = run_cli("sweep", "--preset", "fig2", "--axis", "magnetic_force=0:4:3", "--axis", "velocity=0.3,0.44",
                "--observable", "peak_gauge_ptfe4", "--observable", "energy_error", "--t-end", "4e-4",
                "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "6 lanes, 0 failed" in p.stdout
    res = jg.load_sweep(out)
    assert res.observables["peak_gauge_ptfe4"].shape == (3, 2)
    png = tmp_path / "map.png"
    p = run_cli("plot", str(out), "--out", str(png))
    assert p.returncode == 0, p.stderr
    assert png.stat().st_size > 1000
    p = run_cli("sweep", "--preset", "fig2", "--axis", "preload=0:1:2", "--out", str(out))
    assert p.returncode != 0 and "unknown parameter 'preload'" in p.stderr
