"""`jaxgran simulate` (`jaxgran.cli.simulate`): a preset written by `jaxgran
preset` simulates to the same numbers twice, with the arrays, metadata and
units the file promises; the [run] table with the flags over it (what reaches
the library is what the file records); runs that would hang or exhaust memory
are refused before any solve (the run starts are made to raise), a large one
prints its estimate first; a failed final write is recovered; the progress bar
on a real pseudo-terminal unless --quiet."""

import importlib
import os
import pty
import select
import subprocess
import sys
import threading

import numpy as np
import pytest

import jaxgran as jg
from jaxgran import cli
from jaxgran.cli import main
from jaxgran.integrate.solve import make_config
from jaxgran.io import files as io
from jaxgran.io import results, scenario
from jaxgran.io.files import read_npz


def _fig2_toml(tmp_path, **replace):
    text = scenario.dumps(jg.presets.get("fig2"), jg.presets.run_defaults("fig2"))
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "s.toml"
    path.write_text(text)
    return str(path)


def test_tiny_dt_is_refused_by_the_cli(tmp_path, capsys, no_solve):
    path = _fig2_toml(tmp_path, **{"save_every = 1e-06": "save_every = 1e-06\ndt = 1e-15"})
    with pytest.raises(SystemExit, match=r"^error: this run needs 1e\+12 fixed steps"):
        cli.main(["simulate", path, "--out", str(tmp_path / "r.npz")])
    assert not (tmp_path / "r.npz").exists()


def test_t_end_one_second_prints_an_estimate_first(monkeypatch, tmp_path, capsys):
    """t_end = 1.0 (a slip for 1 ms) on fig2: 4e6 steps and 2.1 GB of saves,
    under the limits, so it runs, but the CLI says so before it starts. The run
    itself is stubbed here: the note must come before any solving."""
    path = _fig2_toml(tmp_path, **{"t_end = 0.001": "t_end = 1.0"})

    class Stop(Exception):
        pass

    def no_run(*a, **k):
        raise Stop

    monkeypatch.setattr(jg.integrate.simulate, "simulate", no_run)
    with pytest.raises(Stop):
        cli.main(["simulate", path, "--out", str(tmp_path / "r.npz")])
    err = capsys.readouterr().err
    assert "jaxgran: large run: estimate: 4,000,000 steps x 43 bodies, saves 2.12 GB per run" in err
    # ten times longer passes the 4 GB limit of the saves: refused, saying what to change
    with pytest.raises(ValueError, match=r"save 21.2 GB .*raise save_every, lower t_end"):
        make_config(jg.presets.get("fig2"), 10.0, save_every=1e-6)
    make_config(jg.presets.get("fig2"), 10.0, save_every=1e-6, memory_limit=3e10)  # explicitly beyond


def _fail_first_write(monkeypatch, module, name):
    real = getattr(module, name)
    calls = []

    def flaky(path, *a, **k):
        calls.append(str(path))
        if len(calls) == 1:
            raise PermissionError(13, "Permission denied", str(path))
        return real(path, *a, **k)

    monkeypatch.setattr(module, name, flaky)
    return calls


def test_a_failed_run_write_is_recovered(monkeypatch, tmp_path, capsys):
    path = _fig2_toml(tmp_path, **{"t_end = 0.001": "t_end = 5e-05"})
    out = tmp_path / "r.npz"
    calls = _fail_first_write(monkeypatch, results, "save_solution")
    with pytest.raises(SystemExit, match=r"^error: cannot write .*r\.npz \(Permission denied\); the results are in "):
        cli.main(["simulate", path, "--out", str(out)])
    assert not out.exists()
    recovered = calls[1]
    assert recovered == str(tmp_path / f"r.recovered-{__import__('os').getpid()}.npz")
    arrays, meta = jg.io.files.read_npz(recovered)
    assert arrays["u"].shape == (51, 43) and meta["run"]["t_end"] == 5e-05


FIG2 = jg.presets.fig2()
T = 2e-4  # s: short runs; `energy_error` is the observable such a run covers
REPO = os.path.dirname(os.path.dirname(os.path.abspath(jg.__file__)))
solve_mod = importlib.import_module("jaxgran.integrate.simulate")


class Stop(Exception):
    """Raised by a stub where the work would start."""


def _toml(tmp_path, run, name="s.toml"):
    path = tmp_path / name
    path.write_text(jg.io.scenario.dumps(FIG2, run))
    return path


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


# ---- a failed run leaves nothing at the output path (issue 25, section 3) -----------------------


@pytest.mark.parametrize("ext", [".nc", ".npz"])
def test_a_failed_run_writes_nothing_at_out_and_keeps_the_run_as_failed(tmp_path, capsys, ext):
    out = tmp_path / f"r{ext}"
    rc = main(["simulate", "--preset", "fig2", "--t-end", "3e-4", "--save-every", "3e-6", "--dt", "3e-6",
               "--out", str(out)])
    err = capsys.readouterr().err
    failed = tmp_path / f"r.failed{ext}"
    assert rc == 1 and not out.exists() and failed.exists()
    assert "energy_tol" in err and f"the failed run is in {failed}" in err
    # the cause is the step: the message names the flag, the value and the step choose_dt takes
    default = jg.choose_dt(jg.presets.fig2())
    assert f"--dt = 3e-06 s, {3e-6 / default:.3g} times the {default:.4g} s that choose_dt takes" in err
    if ext == ".nc":  # the failed file holds the run, its failure code among the attributes, for diagnosis
        import xarray as xr
        with xr.open_dataset(failed) as ds:
            assert ds.attrs["result"] != 0 and "energy_tol" in ds.attrs["result_message"]


def test_a_failed_run_leaves_an_existing_file_at_out_untouched(tmp_path, capsys):
    out = tmp_path / "r.nc"
    out.write_bytes(b"an earlier result")
    rc = main(["simulate", "--preset", "fig2", "--t-end", "3e-4", "--save-every", "3e-6", "--dt", "3e-6",
               "--out", str(out)])
    assert rc == 1 and out.read_bytes() == b"an earlier result" and (tmp_path / "r.failed.nc").exists()
