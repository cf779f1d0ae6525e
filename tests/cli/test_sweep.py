"""`jaxgran sweep` (`jaxgran.cli.sweep`): axes, observables and the [run] table
with the flags over it reach the library (read back from the file it writes);
malformed axes, two axes on one leaf, a bad --chunk-memory and dt = 1e-15 are
refused before any chunk runs (the chunk program and the run starts made to
raise) and write nothing; a large sweep prints its estimate before compiling;
a failed final write is recovered and its finished chunks kept for --resume;
.nc and .npz outputs, --accuracy and `jaxgran plot` of the result."""

import functools
import os

import numpy as np
import pytest

import jaxgran as jg
from jaxgran import cli
from jaxgran.cli import main
from jaxgran.io import scenario
from jaxgran.workflows import checkpoint as checkpoint_mod
from jaxgran.workflows import sweep as sweeps

FIG2 = jg.presets.fig2()
T = 2e-4  # s: short runs; `energy_error` is the observable such a run covers


class Stop(Exception):
    """Raised by a stub where the work would start."""


def _work_started(*args, **kwargs):
    raise AssertionError("the work started before the refusal")


@pytest.fixture
def no_chunks(monkeypatch):
    """A sweep that reaches its compiled chunk program fails the test."""
    monkeypatch.setattr(sweeps, "_compiled", _work_started)


def _toml(tmp_path, run, name="s.toml"):
    path = tmp_path / name
    path.write_text(jg.io.scenario.dumps(FIG2, run))
    return path


def _sweep_args(*extra, out):
    return ["sweep", "--preset", "fig2", "--t-end", str(T), "--observable", "energy_error",
            "--axis", "velocity=0.3,0.4", *extra, "--out", str(out)]


@pytest.mark.parametrize("first, second", [("velocity", "striker.velocity"), ("striker.velocity", "velocity")])
def test_sweep_cli_refuses_two_axes_on_one_leaf(tmp_path, no_chunks, first, second):
    out = tmp_path / "s.nc"
    with pytest.raises(SystemExit) as e:
        main(["sweep", "--preset", "fig2", "--axis", f"{first}=0.3,0.4", "--axis", f"{second}=0.3,0.4",
              "--out", str(out)])
    msg = str(e.value)
    assert f"'{first}' and '{second}' address the same parameter (striker.velocity)" in msg, msg
    assert list(tmp_path.iterdir()) == []


def test_sweep_flags_override_the_run_table(tmp_path):
    """(test_cli_uses_the_run_table_and_refuses_save_every_zero checks that sweep takes the table's values.)"""
    toml = _toml(tmp_path, {"t_end": T, "save_every": 2e-5, "solver": "verlet", "dt": 4e-8})
    out = tmp_path / "s.npz"
    assert main(["sweep", str(toml), "--axis", "magnetic_force=1,2", "--observable", "energy_error",
                 "--dt", "5e-8", "--save-every", "1e-5", "--t-end", "1e-4", "--quiet", "--out", str(out)]) == 0
    meta = jg.load_sweep(out).metadata
    assert meta["dt"] == pytest.approx(5e-8, rel=1e-12) and meta["save_every"] == 1e-5 and meta["t_end"] == 1e-4
    assert meta["solver"] == "verlet"  # no --solver: the table's


@pytest.mark.parametrize("where", ["flag", "run table"])
def test_sweep_refuses_dt_1e_15_at_once_writing_nothing(tmp_path, no_chunks, no_solve, where):
    out_dir = tmp_path / "results"  # does not exist: the refusal must not create it
    out = out_dir / "s.nc"
    if where == "flag":
        args = _sweep_args("--dt", "1e-15", out=out)
    else:
        toml = _toml(tmp_path, {"t_end": T, "save_every": 1e-6, "dt": 1e-15})
        args = ["sweep", str(toml), "--observable", "energy_error", "--axis", "velocity=0.3,0.4", "--out", str(out)]
    with pytest.raises(SystemExit, match=r"needs 2e\+11 fixed steps \(t_end 0\.0002 s / dt 1e-15 s\).*raise dt"):
        main(args)
    assert not out_dir.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ([] if where == "flag" else ["s.toml"])


def test_a_large_sweep_prints_its_estimate_before_compiling(monkeypatch, tmp_path, capsys):
    seen = []

    def compiled(*args, **kwargs):  # where the chunk program is compiled: note what stderr holds
        seen.append(capsys.readouterr().err)
        raise Stop

    monkeypatch.setattr(sweeps, "_compiled", compiled)
    out = tmp_path / "s.nc"
    # 2 lanes of 5 s of fig2: ~7.6e6 fixed steps each, over a minute estimated
    with pytest.raises(Stop):
        main(["sweep", "--preset", "fig2", "--t-end", "5", "--save-every", "1e-4", "--observable", "energy_error",
              "--axis", "velocity=0.3,0.4", "--out", str(out)])
    assert len(seen) == 1
    note = [line for line in seen[0].splitlines() if "large sweep" in line]
    assert len(note) == 1 and note[0].startswith("jaxgran.sweep: large sweep: estimate: "), seen[0]
    assert "x 2 lanes" in note[0] and "steps" in note[0]
    assert list(tmp_path.iterdir()) == []  # no file, and the empty checkpoint removed


@pytest.mark.parametrize("flag", ["--chunk-memory"])
@pytest.mark.parametrize("value", ["nan", "inf", "0", "-1"])
def test_sweep_cli_refuses_a_bad_chunk_memory_naming_the_flag(tmp_path, no_chunks, flag, value):
    out = tmp_path / "s.nc"
    with pytest.raises(SystemExit) as e:
        main(_sweep_args(flag, value, out=out))
    assert str(e.value) == f"error: {flag}: must be a positive number of bytes, got {float(value)!r}"
    assert list(tmp_path.iterdir()) == []


def test_sweep_cli_passes_chunk_memory_and_the_former_flag_is_gone(monkeypatch, tmp_path, capsys):
    calls = []

    @functools.wraps(sweeps.sweep)
    def spy(*args, **kwargs):
        calls.append(kwargs)
        raise Stop

    monkeypatch.setattr(sweeps, "sweep", spy)
    out = tmp_path / "s.nc"
    for extra, expect in ((("--chunk-memory", "5e7"), 5e7), ((), 2e9)):
        with pytest.raises(Stop):
            main(_sweep_args(*extra, out=out))
        assert calls[-1]["chunk_memory"] == expect, extra
    with pytest.raises(SystemExit):  # --memory-budget, its name before 0.1.0: argparse's usage error
        main(_sweep_args("--memory-budget", "1e8", out=out))
    assert "unrecognized arguments: --memory-budget" in capsys.readouterr().err


@pytest.mark.parametrize("spec", ["magnetic_force=0:1:2.5", "magnetic_force=0:x:3", "magnetic_force=0:1",
                                  "magnetic_force=0,abc", "magnetic_force="])
def test_a_malformed_cli_axis_names_the_flag_and_its_form(spec, tmp_path):
    """A NUM that is not an integer was reported as int()'s own message."""
    with pytest.raises(SystemExit, match=rf"^error: --axis '{spec}': expected NAME=START:STOP:NUM or NAME=V1,V2"):
        main(["sweep", "--preset", "fig2", "--axis", spec, "--out", str(tmp_path / "s.nc")])
    assert list(tmp_path.iterdir()) == []


def test_cli_uses_the_run_table_and_refuses_save_every_zero(tmp_path):
    """`jaxgran sweep FILE.toml` takes dt, solver and save_every from [run];
    flags override them; `--save-every 0` is refused, as simulate refuses it."""
    toml = tmp_path / "s.toml"
    toml.write_text(jg.io.scenario.dumps(FIG2, {"t_end": T, "save_every": 2e-5, "solver": "verlet", "dt": 4e-8}))
    out = tmp_path / "s.npz"
    assert main(["sweep", str(toml), "--axis", "magnetic_force=1,2", "--observable", "energy_error",
                 "--out", str(out)]) == 0
    meta = jg.load_sweep(out).metadata
    assert meta["solver"] == "verlet" and meta["save_every"] == 2e-5 and meta["dt"] == pytest.approx(4e-8)
    assert meta["t_end"] == T
    with pytest.raises(SystemExit, match="save_every must be > 0"):
        main(["sweep", str(toml), "--axis", "magnetic_force=1,2", "--observable", "energy_error", "--save-every", "0",
              "--out", str(out)])
    with pytest.raises(SystemExit, match="a run is written as .nc"):
        main(["simulate", str(toml), "--out", str(tmp_path / "run.csv")])


ACCURACY_T = 6.2e-4  # covers the 400-600 us window of reflected_fraction


@pytest.mark.slow
def test_cli_sweep_with_accuracy_reports_the_pilot_and_records_it(tmp_path, capsys):
    from jaxgran.cli import main

    out = tmp_path / "s.nc"
    assert main(["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:5:6", "--t-end", str(ACCURACY_T), "--accuracy",
                 "1e-3", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "accuracy 0.001: dt = " in printed
    res = jg.load_sweep(out)
    assert res.metadata["accuracy"]["tolerance"] == 1e-3 and res.metadata["dt"] == res.metadata["accuracy"]["dt"]


def test_cli_writes_netcdf(tmp_path):
    from jaxgran.cli import main

    out = tmp_path / "s.nc"
    assert main(["sweep", "--preset", "fig2", "--axis", "magnetic_force=1,2", "--observable", "energy_error",
                 "--t-end", str(T), "--out", str(out)]) == 0
    assert jg.load_sweep(out).shape == (2,)
    run = tmp_path / "run.nc"
    assert main(["simulate", "--preset", "fig1", "--t-end", str(T), "--out", str(run)]) == 0
    import xarray as xr

    with xr.open_dataset(run) as ds:
        assert ds.sizes["time"] == round(T / 1e-6) + 1 and ds.sizes["body"] == 43  # the preset saves every 1 us


def _fig2_toml(tmp_path, **replace):
    text = scenario.dumps(jg.presets.get("fig2"), jg.presets.run_defaults("fig2"))
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "s.toml"
    path.write_text(text)
    return str(path)


def test_a_failed_sweep_write_is_recovered_and_the_chunks_kept(monkeypatch, tmp_path):
    path = _fig2_toml(tmp_path, **{"t_end = 0.001": "t_end = 0.0006", "save_every = 1e-06": "save_every = 1e-05"})
    out = tmp_path / "s.npz"
    real = sweeps.SweepResult._write
    calls = []

    def flaky(self, p):
        calls.append(p)
        if len(calls) == 1:
            raise OSError(28, "No space left on device", p)
        return real(self, p)

    monkeypatch.setattr(sweeps.SweepResult, "_write", flaky)
    ckpt = checkpoint_mod.default_checkpoint(out)
    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", path, "--axis", "striker.velocity=0.2,0.4", "--out", str(out), "--quiet"])
    msg = str(e.value)
    assert msg.startswith(f"error: cannot write {out} (No space left on device); the results are in {calls[1]}")
    assert f"the finished chunks are kept in {ckpt}: rerun the same command with --resume" in msg
    res = sweeps.load_sweep(calls[1])
    assert res.shape == (2,) and checkpoint_mod.checkpoint_chunks(ckpt) >= 1
    # the resume rebuilds the result from the chunks and then removes them
    monkeypatch.setattr(sweeps.SweepResult, "_write", real)
    assert cli.main(["sweep", path, "--axis", "striker.velocity=0.2,0.4", "--out", str(out), "--quiet",
                     "--resume"]) == 0
    np.testing.assert_array_equal(sweeps.load_sweep(out).observables["reflected_fraction"],
                                  res.observables["reflected_fraction"])
    assert checkpoint_mod.checkpoint_chunks(ckpt) == 0


SWEEP_ARGS = ["sweep", "--preset", "fig2", "--t-end", str(T), "--axis", "magnetic_force=1,2",
              "--observable", "energy_error"]


def _no_work(monkeypatch):
    """Make the simulation and the sweep raise if they are ever called."""
    import jaxgran.integrate.simulate
    import jaxgran.workflows.sweep

    def ran(*args, **kwargs):
        raise AssertionError("the work started before --out was checked")

    monkeypatch.setattr(jaxgran.integrate.simulate, "simulate", ran)
    monkeypatch.setattr(jaxgran.workflows.sweep, "sweep", ran)


def _refusal(argv) -> str:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert isinstance(e.value.code, str), e.value.code  # a message, not a bare status
    return e.value.code


def test_existing_directory_as_sweep_out_is_refused_before_the_sweep(tmp_path, monkeypatch):
    """`jaxgran sweep --out DIR` where DIR exists: `error: --out: 'DIR' is a
    directory` before the sweep runs (it raises if called); the directory is
    left as it was and no checkpoint sidecar is made beside it."""
    _no_work(monkeypatch)
    for name in ("d.nc", "d.npz"):
        d = tmp_path / name
        d.mkdir()
        (d / "keep.txt").write_text("mine")
        msg = _refusal([*SWEEP_ARGS, "--out", str(d)])
        assert msg.startswith("error: --out: ") and repr(str(d)) in msg and "is a directory" in msg, msg
        assert os.listdir(d) == ["keep.txt"] and (d / "keep.txt").read_text() == "mine"
    assert sorted(os.listdir(tmp_path)) == ["d.nc", "d.npz"]  # no d.nc.jaxgran-chunks


def test_cli_refuses_an_axis_given_twice():
    from jaxgran.cli import main

    with pytest.raises(SystemExit, match="--axis magnetic_force given more than once"):
        main(["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:1:2", "--axis", "magnetic_force=1,2"])


def run_cli(*args, cwd=None):
    """`jaxgran ARGS` run in this process (the suite's compiled programs are
    reused; a subprocess would import JAX afresh each time): its exit status
    and output, as from a subprocess. `test_entry_point_runs` (tests/cli/test_app.py)
    checks the real entry point once."""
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


# ---- a sweep whose every lane failed writes nothing at --out (issue 25, section 3) ----------------


def test_a_sweep_whose_every_lane_failed_keeps_it_as_failed(tmp_path, capsys):
    out = tmp_path / "s.nc"
    rc = main(["sweep", "--preset", "fig2", "--t-end", "3e-4", "--save-every", "3e-6", "--dt", "3e-6",
               "--axis", "velocity=0.5,1.0", "--observable", "energy_error", "--out", str(out)])
    err = capsys.readouterr().err
    failed = tmp_path / "s.failed.nc"
    assert rc == 1 and not out.exists() and failed.exists()
    assert "every lane failed; the step came from --dt = 3e-06 s" in err and str(failed) in err
    assert jg.load_sweep(failed).failed.all()


def test_a_sweep_with_some_failed_lanes_writes_its_flagged_file(tmp_path, capsys):
    out = tmp_path / "s.nc"
    rc = main(["sweep", "--preset", "fig2", "--t-end", "3e-4", "--save-every", "3e-6", "--dt", "3e-6",
               "--axis", "velocity=0.4,0.5", "--observable", "energy_error", "--out", str(out)])
    res = jg.load_sweep(out)
    assert rc == 0 and res.failed.tolist() == [False, True] and not (tmp_path / "s.failed.nc").exists()


@pytest.mark.parametrize("checkpoint", ["s.npz", "./s.npz/", "s.npz/chunks"])
def test_a_checkpoint_at_or_inside_the_out_path_is_refused_up_front(tmp_path, monkeypatch, no_solve, checkpoint):
    """It ran the whole sweep, then could not write --out over the chunks' directory."""
    monkeypatch.chdir(tmp_path)
    msg = _refusal([*SWEEP_ARGS, "--checkpoint", checkpoint, "--out", "s.npz"])
    where = "is the --out path" if checkpoint != "s.npz/chunks" else "is inside the --out path 's.npz'"
    assert msg == f"error: --checkpoint {checkpoint!r} {where}; give another directory", msg
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("axes, grid, want", [
    (["magnetic_force=1:1:3"], "product",
     "error: --axis magnetic_force=1:1:3: START == STOP gives 3 identical lanes; give START != STOP, or NUM 1"),
    (["magnetic_force=1,2,1"], "product",
     "error: --axis magnetic_force=1,2,1: magnetic_force = 1 given more than once; give each value once"),
    (["magnetic_force=1,1", "velocity=0.3,0.4"], "product",
     "error: --axis magnetic_force=1,1: magnetic_force = 1 given more than once; give each value once"),
    (["magnetic_force=1,1", "velocity=0.3,0.3"], "zip",
     "error: --axis: zip lanes 0 and 1 are the same run (magnetic_force=1, velocity=0.3); give each lane once"),
])
def test_identical_lanes_are_refused(tmp_path, no_solve, axes, grid, want):
    args = ["sweep", "--preset", "fig2", "--t-end", str(T), "--observable", "energy_error", "--grid", grid]
    msg = _refusal([*args, *(x for a in axes for x in ("--axis", a)), "--out", str(tmp_path / "s.npz")])
    assert msg == want, msg
    assert list(tmp_path.iterdir()) == []


def test_distinct_lanes_reach_the_sweep(monkeypatch, tmp_path):
    """A value repeated on one zip axis beside another that varies, and NUM 1, are distinct runs."""
    calls = []

    def spy(setup, axes, *args, **kwargs):
        calls.append({k: np.asarray(v).tolist() for k, v in axes.items()})
        raise Stop

    monkeypatch.setattr(sweeps, "sweep", spy)
    base = ["sweep", "--preset", "fig2", "--t-end", str(T), "--observable", "energy_error"]
    for extra in (["--grid", "zip", "--axis", "magnetic_force=1,1", "--axis", "velocity=0.3,0.4"],
                  ["--axis", "magnetic_force=1:1:1"]):
        with pytest.raises(Stop):
            main([*base, *extra, "--out", str(tmp_path / "s.npz")])
    assert calls == [{"magnetic_force": [1.0, 1.0], "velocity": [0.3, 0.4]}, {"magnetic_force": [1.0]}]


def test_chunk_memory_with_chunk_size_is_refused_and_the_help_lists_every_solver(tmp_path, no_solve, capsys):
    msg = _refusal(_sweep_args("--chunk-size", "1", "--chunk-memory", "1e3", out=tmp_path / "s.nc"))
    assert msg == "error: --chunk-memory sets the default --chunk-size; give one of them", msg
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    from jaxgran.integrate.solvers import SOLVERS

    stated = text.split("--solver SOLVER ", 1)[1].split(" --accuracy", 1)[0]
    assert all(name in stated for name in SOLVERS), stated
