"""Issue 13's examples that had no test (or a partial one): refusals before any
work that name what to change, the [run] table with flags over it in every
command, the large-sweep note, the package's exports, and the progress bars on
a real pseudo-terminal. Each test fails if its bug comes back; the work that a
refusal must precede is stubbed to raise, so that a refusal that came after it
fails the test too."""

import functools
import importlib
import math
import os
import pty
import select
import subprocess
import sys
import threading
import time

import jax
import numpy as np
import pytest

import jaxgran as jg
from jaxgran.workflows import sweep as sweeps
from jaxgran.cli import main
from jaxgran.io.files import read_npz

FIG2 = jg.presets.fig2()
T = 2e-4  # s: short runs; `energy_error` is the observable such a run covers
REPO = os.path.dirname(os.path.dirname(os.path.abspath(jg.__file__)))

fit_mod = importlib.import_module("jaxgran.workflows.fit")
optimise_mod = importlib.import_module("jaxgran.workflows.optimise")
refine_mod = importlib.import_module("jaxgran.workflows.refine")
reproduce_mod = importlib.import_module("jaxgran.paper.reproduce")
solve_mod = importlib.import_module("jaxgran.integrate.simulate")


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


# ---- 5: a fit whose t_end does not cover the data --------------------------------------------


def _traces():
    """90 flat readings, every 1 us from 10 us on; ptfe:4 only from 50 us on (NaN before)."""
    t = 1e-5 + 1e-6 * np.arange(90)
    return {"t": t, "steel:8": np.full(t.size, 2.4), "ptfe:4": np.where(t < 5e-5, np.nan, 2.5)}


def test_fit_refuses_a_t_end_that_does_not_cover_the_data_before_any_solve(monkeypatch):
    monkeypatch.setattr(fit_mod, "_run", _work_started)
    data = _traces()
    # before every data point: said as t_end's fault (it was 'fewer data points (0) than parameters (1)')
    with pytest.raises(ValueError, match=r"t_end = 5e-06 s does not cover the data: gauge\(s\) \['steel:8', "
                                         r"'ptfe:4'\] have no data points .* steel:8 at t = 1e-05 s"):
        jg.fit(FIG2, data, ["velocity"], t_end=5e-6)
    # before one gauge's data: that gauge is not silently dropped from the fit
    with pytest.raises(ValueError, match=r"t_end = 3e-05 s does not cover the data: gauge\(s\) \['ptfe:4'\]"):
        jg.fit(FIG2, data, ["velocity"], t_end=3e-5)
    # too few points left: the message says that t_end left the others out
    with pytest.raises(ValueError, match=r"fewer data points \(1\) than parameters \(1\).*t_end = 1\.05e-05 s "
                                         r"leaves out the 89 points"):
        jg.fit(FIG2, data, ["velocity"], t_end=1.05e-5, gauges=["steel:8"])
    # the stub is on the path a covered fit takes: the refusals above came before any solve
    with pytest.raises(AssertionError, match="the work started"):
        jg.fit(FIG2, data, ["velocity"], t_end=1e-4)


def test_fit_cli_refuses_a_t_end_that_does_not_cover_the_data(monkeypatch, tmp_path):
    monkeypatch.setattr(fit_mod, "_run", _work_started)
    csv = tmp_path / "traces.csv"
    jg.io.traces.write_traces(csv, _traces())
    out = tmp_path / "fit.json"
    args = ["fit", "--preset", "fig2", "--data", str(csv), "--param", "velocity=0.3:0.6", "--out", str(out)]
    with pytest.raises(SystemExit, match=r"^error: t_end = 5e-06 s does not cover the data"):
        main([*args, "--t-end", "5e-6"])
    assert not out.exists()


# ---- 6: one leaf named twice by two axes ------------------------------------------------------


@pytest.mark.parametrize("first, second", [("velocity", "striker.velocity"), ("striker.velocity", "velocity")])
def test_sweep_cli_refuses_two_axes_on_one_leaf(tmp_path, no_chunks, first, second):
    out = tmp_path / "s.nc"
    with pytest.raises(SystemExit) as e:
        main(["sweep", "--preset", "fig2", "--axis", f"{first}=0.3,0.4", "--axis", f"{second}=0.3,0.4",
              "--out", str(out)])
    msg = str(e.value)
    assert f"'{first}' and '{second}' address the same parameter (striker.velocity)" in msg, msg
    assert list(tmp_path.iterdir()) == []


# ---- 9: the [run] table in every command, the flags over it -----------------------------------


def test_sweep_flags_override_the_run_table(tmp_path):
    """(tests/test_bad_inputs.py checks that sweep takes the table's values.)"""
    toml = _toml(tmp_path, {"t_end": T, "save_every": 2e-5, "solver": "verlet", "dt": 4e-8})
    out = tmp_path / "s.npz"
    assert main(["sweep", str(toml), "--axis", "magnetic_force=1,2", "--observable", "energy_error",
                 "--dt", "5e-8", "--save-every", "1e-5", "--t-end", "1e-4", "--quiet", "--out", str(out)]) == 0
    meta = jg.load_sweep(out).metadata
    assert meta["dt"] == pytest.approx(5e-8, rel=1e-12) and meta["save_every"] == 1e-5 and meta["t_end"] == 1e-4
    assert meta["solver"] == "verlet"  # no --solver: the table's


#: the [run] table of the simulate tests (one compiled program for all their quiet runs)
RUN = {"t_end": T, "save_every": 2e-5, "solver": "verlet", "dt": 4e-8}


def test_simulate_uses_the_run_table_and_flags_override_it(monkeypatch, tmp_path):
    toml = _toml(tmp_path, RUN)
    table = tmp_path / "table.npz"
    assert main(["simulate", str(toml), "--out", str(table)]) == 0
    arrays, meta = read_npz(table)
    np.testing.assert_allclose(np.diff(arrays["t"]), 2e-5, rtol=1e-9)
    assert arrays["t"][-1] == pytest.approx(T, rel=1e-12)
    assert meta["dt"] == pytest.approx(4e-8, rel=1e-12)
    assert meta["run"] == RUN  # what the file says it ran with
    # the flags win (what reaches simulate is what the file records, as above; no second compile)
    calls = []

    def spy(setup, **kwargs):
        calls.append({k: getattr(kwargs["options"], k) for k in RUN})
        raise Stop

    monkeypatch.setattr(solve_mod, "simulate", spy)
    with pytest.raises(Stop):
        main(["simulate", str(toml), "--dt", "5e-8", "--save-every", "1e-5", "--t-end", "1e-4",
              "--out", str(tmp_path / "flags.npz")])
    got = {k: calls[-1][k] for k in RUN}
    assert got == {"t_end": 1e-4, "save_every": 1e-5, "solver": "verlet", "dt": 5e-8}
    with pytest.raises(Stop):
        main(["simulate", str(toml), "--solver", "pefrl", "--out", str(tmp_path / "flags.npz")])
    assert {k: calls[-1][k] for k in RUN} == RUN | {"solver": "pefrl"}


def test_optimise_takes_the_run_table_and_t_end_flag_overrides_it(monkeypatch, tmp_path):
    """(tests/test_cli_threshold.py covers threshold.)"""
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


def test_fit_takes_a_scenario_files_run_table_and_the_flags_override_it(monkeypatch, tmp_path):
    """A preset's run defaults are its figure's (the fit's times come from the
    data); a scenario file's [run] table is the user's, as in every command."""
    calls = []

    def spy(*args, **kwargs):
        calls.append(kwargs)
        raise Stop

    monkeypatch.setattr(fit_mod, "fit", spy)
    csv = tmp_path / "traces.csv"
    jg.io.traces.write_traces(csv, _traces())
    toml = _toml(tmp_path, {"t_end": 9e-5, "save_every": 2e-6, "solver": "verlet", "dt": 5e-8})
    args = ["fit", str(toml), "--data", str(csv), "--param", "velocity=0.3:0.6", "--out", str(tmp_path / "f.json")]
    pick = lambda: {k: getattr(calls[-1]["options"], k) for k in ("t_end", "save_every", "solver", "dt")}  # noqa: E731
    with pytest.raises(Stop):
        main(args)
    assert pick() == {"t_end": 9e-5, "save_every": 2e-6, "solver": "verlet", "dt": 5e-8}
    with pytest.raises(Stop):
        main([*args, "--t-end", "8e-5", "--save-every", "1e-6"])
    assert pick() == {"t_end": 8e-5, "save_every": 1e-6, "solver": "verlet", "dt": 5e-8}
    with pytest.raises(Stop):
        main([*args, "--accuracy", "1e-3"])  # accuracy chooses the step: the table's dt yields
    assert pick()["dt"] is None and calls[-1]["options"].accuracy is not None
    with pytest.raises(Stop):  # a preset: the data decide t_end, the default save interval stays
        main(["fit", "--preset", "fig2", *args[2:]])
    assert {k: pick()[k] for k in ("t_end", "save_every", "dt")} == {"t_end": None, "save_every": None, "dt": None}


# ---- 11: dt = 1e-15 is refused by sweep at once ----------------------------------------------


@pytest.mark.parametrize("where", ["flag", "run table"])
def test_sweep_refuses_dt_1e_15_at_once_writing_nothing(tmp_path, no_chunks, where):
    out_dir = tmp_path / "results"  # does not exist: the refusal must not create it
    out = out_dir / "s.nc"
    if where == "flag":
        args = _sweep_args("--dt", "1e-15", out=out)
    else:
        toml = _toml(tmp_path, {"t_end": T, "save_every": 1e-6, "dt": 1e-15})
        args = ["sweep", str(toml), "--observable", "energy_error", "--axis", "velocity=0.3,0.4", "--out", str(out)]
    start = time.perf_counter()
    with pytest.raises(SystemExit, match=r"needs 2e\+11 fixed steps \(t_end 0\.0002 s / dt 1e-15 s\).*raise dt"):
        main(args)
    assert time.perf_counter() - start < 1.0
    assert not out_dir.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ([] if where == "flag" else ["s.toml"])


# ---- 14: a large sweep shows its estimate before the first chunk ------------------------------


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


# ---- 36: --chunk-memory nan -------------------------------------------------------------------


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


# ---- 41: find_threshold(level=nan) -------------------------------------------------------------


def test_find_threshold_refuses_a_non_finite_level_before_any_work(monkeypatch):
    monkeypatch.setattr(refine_mod, "sweep", _work_started)
    monkeypatch.setattr(refine_mod, "sensitivity", _work_started)
    for level in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match=rf"^level must be finite, got {level}$"):
            jg.find_threshold(FIG2, level=level)
    with pytest.raises(ValueError, match="^level must be finite"):
        jg.switching_curve(FIG2, [0.3, 0.4], level=float("nan"))
    # the stubs are on the path: a finite level reaches the coarse sweep
    with pytest.raises(AssertionError, match="the work started"):
        jg.find_threshold(FIG2, level=0.5)


# ---- 48, 49: jg.io.scenario, and loads of bytes ----------------------------------------------------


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


# ---- 52: --quiet, and bars on a terminal ----------------------------------------------------------


def _drain(fd) -> str:
    out = b""
    while select.select([fd], [], [], 0.05)[0]:
        try:
            data = os.read(fd, 65536)
        except OSError:  # EIO: the other side is closed
            break
        if not data:
            break
        out += data
    return out.decode(errors="replace")


@pytest.fixture
def terminal_stderr(monkeypatch):
    """A fresh pseudo-terminal (0 x 0 in size): `attach()` puts sys.stderr on it (in
    the test's body: pytest's capture resets sys.stderr between setup and call),
    `written()` returns what was written since the last call."""
    master, slave = pty.openpty()
    stream = os.fdopen(slave, "w")

    class Terminal:
        @staticmethod
        def attach():
            assert stream.isatty() and os.get_terminal_size(slave).columns == 0
            monkeypatch.setattr(sys, "stderr", stream)

        @staticmethod
        def written() -> str:
            stream.flush()
            return _drain(master)

    yield Terminal
    monkeypatch.undo()
    stream.close()
    os.close(master)


def test_simulate_bar_on_a_terminal_and_quiet(monkeypatch, tmp_path, terminal_stderr):
    """A run the estimate calls long (here: every run, LARGE_SECONDS patched to -1) shows
    its bar on a terminal; --quiet hides it; a short one shows none."""
    args = ["simulate", str(_toml(tmp_path, RUN)), "--out", str(tmp_path / "run.npz")]
    monkeypatch.setattr(solve_mod, "LARGE_SECONDS", -1.0)
    terminal_stderr.attach()
    assert main(args) == 0
    shown = terminal_stderr.written()
    assert "simulate: 100%|" in shown, shown
    assert main([*args, "--quiet"]) == 0
    quiet = terminal_stderr.written()
    assert "simulate:" not in quiet and "%|" not in quiet, quiet
    monkeypatch.setattr(solve_mod, "LARGE_SECONDS", 10.0)
    assert main(args) == 0
    short = terminal_stderr.written()
    assert "simulate:" not in short and "%|" not in short, short


def test_reproduce_bar_on_a_terminal_and_quiet(monkeypatch, tmp_path, terminal_stderr):
    """reproduce's bar appears on a terminal whatever the length, and --quiet hides it
    (the reproduction itself stubbed: two logged steps)."""
    def fake(out, parts, fast, pdf, show):
        assert parts == ("fig2",) and fast
        reproduce_mod._log("fig2: 20 beads, 1 ms")
        reproduce_mod._log("drawing figures")
        return {}

    monkeypatch.setattr(reproduce_mod, "_reproduce", fake)
    args = ["reproduce", "--fast", "--only", "fig2", "--out", str(tmp_path / "r")]
    terminal_stderr.attach()
    assert main(args) == 0
    shown = terminal_stderr.written()
    assert "reproduce:" in shown and "100%|" in shown, shown
    assert main([*args, "--quiet"]) == 0
    quiet = terminal_stderr.written()
    assert "reproduce:" not in quiet and "%|" not in quiet, quiet


def _on_terminal(argv, cwd, timeout=300):
    """Run `python ARGV` with stderr on a fresh pseudo-terminal; (status, stderr text)."""
    master, slave = pty.openpty()
    chunks = []
    try:
        proc = subprocess.Popen([sys.executable, *argv], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=slave, cwd=cwd, env={**os.environ, "PYTHONPATH": REPO})
        os.close(slave)
        slave = None
        reader = threading.Thread(target=lambda: chunks.append(_drain_until_closed(master)), daemon=True)
        reader.start()
        status = proc.wait(timeout=timeout)
        reader.join(timeout=10)
    finally:
        if slave is not None:
            os.close(slave)
        os.close(master)
    return status, "".join(chunks)


def _drain_until_closed(fd) -> str:
    out = b""
    while True:
        try:
            data = os.read(fd, 65536)
        except OSError:  # EIO once the child has closed the terminal
            break
        if not data:
            break
        out += data
    return out.decode(errors="replace")


@pytest.mark.slow  # two processes of ~5 s
def test_simulate_bar_in_a_real_process_on_a_terminal(tmp_path):
    code = ("import sys; import jaxgran.integrate.simulate as s; s.LARGE_SECONDS = -1.0; "
            "from jaxgran.cli import main; sys.exit(main())")
    args = ["-c", code, "simulate", "--preset", "fig2", "--t-end", str(T), "--out", str(tmp_path / "run.npz")]
    status, shown = _on_terminal(args, tmp_path)
    assert status == 0 and "simulate: 100%|" in shown, shown
    status, quiet = _on_terminal([*args, "--quiet"], tmp_path)
    assert status == 0 and "simulate:" not in quiet and "%|" not in quiet, quiet


@pytest.mark.slow  # two reproductions of ~15 s each
def test_reproduce_bar_in_a_real_process_on_a_terminal(tmp_path):
    args = ["-m", "jaxgran", "reproduce", "--fast", "--only", "fig2"]
    status, shown = _on_terminal([*args, "--out", str(tmp_path / "a")], tmp_path)
    assert status == 0 and "reproduce: 100%|" in shown, shown
    status, quiet = _on_terminal([*args, "--quiet", "--out", str(tmp_path / "b")], tmp_path)
    assert status == 0 and "reproduce:" not in quiet and "%|" not in quiet, quiet


# ---- 51: the sweep's bar moves before the end of a 1024-lane CPU sweep ----------------------------


def test_a_1024_lane_cpu_sweep_moves_its_bar_before_the_end(monkeypatch):
    """The real sweep driver at its default chunking, on one CPU device (a plain
    process's default), with the chunk program stubbed: the bar moves after every
    chunk, and there is more than one."""
    chunks = []

    def compiled(plan, devices):
        def run(part):
            n = jax.tree_util.tree_leaves(part)[0].shape[0]
            chunks.append(n)
            return {"reflected_fraction": np.zeros(n)}, np.zeros(n, np.int64)
        return run

    moves = []

    class Recording(jg.AbstractProgressMeter):
        """Records how far each step moves the meter."""

        def init(self, total, desc, unit="it", done=0.0):
            return [done]

        def step(self, state, done, note=None):
            if done != state[0]:
                moves.append(done - state[0])
            state[0] = done

        def close(self, state):
            pass

    monkeypatch.setattr(sweeps, "_compiled", compiled)
    res = jg.sweep(FIG2, {"magnetic_force": np.linspace(0.0, 5.0, 1024)}, "reflected_fraction", 1e-3,
                   progress_meter=Recording(), devices=jax.devices("cpu")[:1])
    assert res.shape == (1024,) and res.metadata["chunk_size"] < 1024
    assert len(chunks) >= 2 and moves == [min(res.metadata["chunk_size"], 1024 - i * res.metadata["chunk_size"])
                                          for i in range(len(chunks))]
    assert moves[0] < 1024  # a move before the end


def test_default_chunks_hold_about_two_seconds_of_cpu_work_per_device():
    """Whatever the device count, a default CPU chunk is at most ~2 s of estimated
    work per device (sweeps._CHUNK_WORK body-force evaluations), so the bar moves at
    least that often; on one device 1024 fig2 lanes of 1 ms take more than one chunk."""
    from jaxgran.integrate.stepping import choose_dt_batch
    from jaxgran.observe.observables import resolve_many
    from jaxgran.model.params import lane, stack
    from jaxgran.integrate.solution import FIELDS
    from jaxgran.integrate.solve import make_config
    from jaxgran.integrate.solvers import DEFAULT_SOLVER

    # the configuration sweep() builds for these lanes
    stacked = stack(FIG2, {"magnetic_force": np.linspace(0.0, 5.0, 1024)})
    obs = resolve_many(["reflected_fraction"])
    fields = tuple(f for f in FIELDS if any(f in o.fields for _, o in obs) or f == "energy_error")
    cfg = make_config(lane(stacked, 0), 1e-3, save_every=1e-6, fields=fields, dt=choose_dt_batch(stacked),
                      in_loop=sweeps._in_loop(None, obs, DEFAULT_SOLVER))
    per_lane = math.ceil(cfg.t_end / cfg.dt * (1 - 1e-9)) * sweeps._FORCE_EVALS[cfg.solver] * FIG2.n_bodies
    for n_dev in (1, 2, 4, 8, 16):
        chunk = sweeps._default_chunk(FIG2, cfg, 1024, n_dev, 2e9, "cpu")
        assert math.ceil(chunk / n_dev) * per_lane <= sweeps._CHUNK_WORK["cpu"], n_dev
    assert math.ceil(1024 / sweeps._default_chunk(FIG2, cfg, 1024, 1, 2e9, "cpu")) > 1
