"""`jaxgran optimise` (`jaxgran.cli.optimise`): a result written and its
scenario simulated again, the objective recomputed from that run's own saved
wall force; the [run] table with --t-end and --dt over it (the optimiser
stubbed); bad flags refused before anything is written."""

import importlib
import json

import numpy as np
import pytest

import jaxgran as jg
from jaxgran import cli
from jaxgran.cli import main
from jaxgran.io import scenario
from jaxgran.model import presets

M = presets.STEEL_BEAD_MASS


def small_protector():
    return presets.protector(n_chain=3, n_protector=4)


@pytest.mark.slow  # an optimisation and a simulation through the CLI (~12 s)
def test_cli_optimise_round_trips_through_simulate(tmp_path, capsys):
    out, best = tmp_path / "r.json", tmp_path / "best.toml"
    src = tmp_path / "p.toml"
    src.write_text(scenario.dumps(small_protector(), {"t_end": 2e-4, "save_every": 1e-6}))
    rc = cli.main(["optimise", str(src), "--objective", "peak_wall_force", "--param", f"protector.mass={0.2 * M}:{3 * M}",
                   "--fix-total", "protector.mass", "--steps", "4", "--optimiser", "adam", "--quiet", "--out", str(out),
                   "--scenario-out", str(best)])
    assert rc == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("optimise peak_wall_force")
    res = json.loads(out.read_text())
    assert {"objective", "initial", "params", "n_solves", "history", "stopped"} <= set(res)
    # 4 steps of the 4 default starts, the peak at the best and start
    assert res["n_solves"] == 4 * 4 + 2 and res["objective"] <= res["initial"]
    assert abs(sum(res["params"]["protector.mass"]) - 4 * M) <= 1e-12 * 4 * M
    # simulate the written scenario and compute the objective from its own output
    run_nc = tmp_path / "run.nc"
    assert cli.main(["simulate", str(best), "--fields", "contact_force,peak_force", "--out", str(run_nc)]) == 0
    import xarray as xr

    with xr.open_dataset(run_nc, engine="h5netcdf") as ds:
        F = ds["contact_force"].values[:, -1]
        peak = ds["peak_force"].values[-1, -1] - F[0]
    F = F - F[0]
    # objective is the peak wall force itself, the plain maximum over every step (was the surrogate under its
    # name, then the maximum over the saves), which no save exceeds
    assert abs(peak - res["objective"]) < 1e-9 * res["objective"]
    assert F.max() <= res["objective"] * (1 + 1e-12)
    T = 0.05  # and the smooth surrogate the optimiser minimised, under its own name
    value = T * (np.log(np.sum(np.exp((F - F.max()) / T))) + F.max() / T - np.log(F.size))
    assert res["surrogate"]["name"] == "peak_wall_force_T0.05"
    assert abs(value - res["surrogate"]["objective"]) < 1e-9 * res["objective"]


@pytest.mark.parametrize("argv, match", [
    (["--param", "protector.E=5:1"], "finite LO < HI"),
    (["--param", "protector.E"], "NAME=LO:HI"),
    (["--param", "protector.E=1e9:2e11", "--out", "r.txt"], ".json"),
    (["--param", "protector.E=1e9:2e11", "--fix-total", "protector.E"], "SEGMENT.mass"),
    (["--param", "protector.E=1e9:2e11", "--param", "protector.E=1e9:3e11"], "more than once"),
    (["--param", "nope=1:2"], "unknown parameter"),
    (["--param", "protector.E=1e9:2e11", "--optimiser", "lbfgs", "--learning-rate", "0.3"],
     "--learning-rate sets Adam's step"),
    (["--param", "protector.E=1e9:2e11", "--optimiser", "cmaes", "--learning-rate", "0.3"],
     "--optimiser cmaes takes no learning rate"),
    (["--param", "protector.E=1e9:2e11", "--smoothing", "1,10"], "decreasing and end at 1"),
    (["--param", "protector.E=1e9:2e11", "--learning-rate", "-1"], "Adam.learning_rate must be"),
    (["--param", "protector.E=1e9:2e11", "--starts", "1", "--seed", "7"],
     "--seed places the starts after the first, and --starts is 1"),
])
def test_cli_optimise_refuses_bad_flags(tmp_path, argv, match, capsys):
    base = ["optimise", "--preset", "protector", "--objective", "peak_wall_force", "--quiet"]
    if "--out" not in argv:
        argv = argv + ["--out", str(tmp_path / "r.json")]
    with pytest.raises(SystemExit) as e:
        cli.main(base + argv)
    assert match in str(e.value)
    assert not (tmp_path / "r.json").exists()


FIG2 = jg.presets.fig2()
optimise_mod = importlib.import_module("jaxgran.workflows.optimise")


class Stop(Exception):
    """Raised by a stub where the work would start."""


def _toml(tmp_path, run, name="s.toml"):
    path = tmp_path / name
    path.write_text(jg.io.scenario.dumps(FIG2, run))
    return path


def test_optimise_takes_the_run_table_and_t_end_flag_overrides_it(monkeypatch, tmp_path):
    """(tests/cli/test_threshold.py covers threshold.)"""
    calls = []

    def spy(*args, **kwargs):
        calls.append(kwargs)
        raise Stop

    monkeypatch.setattr(optimise_mod, "optimise", spy)
    toml = _toml(tmp_path, {"t_end": 3e-4, "save_every": 2e-6, "solver": "verlet", "dt": 5e-8})
    args = ["optimise", str(toml), "--objective", "peak_wall_force", "--param", "magnetic_force=0:5",
            "--steps", "1", "--quiet", "--out", str(tmp_path / "o.json")]
    with pytest.raises(Stop):
        main(args)
    got = {k: getattr(calls[-1]["options"], k) for k in ("t_end", "save_every", "solver", "dt")}
    assert got == {"t_end": 3e-4, "save_every": 2e-6, "solver": "verlet", "dt": 5e-8}
    with pytest.raises(Stop):
        main([*args, "--t-end", "4e-4", "--dt", "4e-8"])
    got = {k: getattr(calls[-1]["options"], k) for k in ("t_end", "save_every", "solver", "dt")}
    assert got == {"t_end": 4e-4, "save_every": 2e-6, "solver": "verlet", "dt": 4e-8}
