"""`jaxgran.cli.interrupt`, Ctrl-C on the command line, and `jaxgran.io.files.all_or_none`.

A real SIGINT is sent to real `jaxgran` processes at three moments: while XLA
compiles a jaxgran program (JAX_LOG_COMPILES says when), while the command runs
(after that program compiled), and while the output is being written (its
temporary file exists). Each command and moment is repeated five times and must
end the same way every time: status 130, no traceback, the last line of stderr
"jaxgran: interrupted...", nothing at the output paths and no temporary left.
Before this, three identical Ctrl-C's to `jaxgran fit` ended three ways
(a segmentation fault, 130, and a swallowed interrupt after which the fit ran on
and wrote its files)."""

import glob
import os
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.io import files

REPEATS = 5
BIG_COMPILE = re.compile(r"Compiling jit\((\w+)\).{300,}")  # a jaxgran program, not a lone primitive


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    """Four gauges of fig2 over 0.6 ms with 0.05 N noise, 20 us of data before the impact."""
    setup = jg.presets.fig2()
    sol = jg.simulate(setup, 6e-4, save_every=0.5e-6, fields=("gauge",))
    rng = np.random.default_rng(0)
    cols = {"t": np.asarray(sol.ts) + 20e-6}
    for g in ("steel:8", "steel:4", "ptfe:4", "ptfe:8"):
        reading = np.asarray(sol.gauge_at(jg.io.traces.gauge_body(setup, g)))
        cols[g] = reading + 0.05 * rng.standard_normal(reading.size)
    path = tmp_path_factory.mktemp("data") / "tr.csv"
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols), comments="")
    return path


def commands(data):
    """(arguments, the outputs it would write) of each long command."""
    return {
        "fit": (["fit", "--preset", "fig2", "--data", str(data), "--param", "ptfe.E=0.5e9:3e9", "--param",
                 "velocity=0.3:0.6", "--param", "t0=0:4e-5", "--t-end", "5e-4", "--out", "fit.json",
                 "--plot", "fit.png"], ["fit.json", "fit.png"]),
        "optimise": (["optimise", "--preset", "fig2", "--objective", "reflected_fraction", "--param",
                      "magnetic_force=0:5", "--t-end", "6.5e-4", "--steps", "3", "--out", "opt.json",
                      "--scenario-out", "opt.toml"], ["opt.json", "opt.toml"]),
        "sweep": (["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:5:400", "--chunk-size", "8",
                   "--observable", "energy_error", "--t-end", "2e-4", "--out", "s.nc"], ["s.nc"]),
        # two velocities: the switching curve, whose record and figure are written together (a lone
        # threshold's JSON is written in well under the time a signal takes to arrive)
        "threshold": (["threshold", "--preset", "fig2", "--velocity", "0.35,0.44", "--level", "0.35", "--out", "th.json",
                       "--plot", "th.png"], ["th.json", "th.png"]),
        "reproduce": (["reproduce", "--fast", "--only", "fig2", "--out", "rep"], ["rep/report.json"]),
    }


class Process:
    """A `jaxgran` command in `cwd` whose stderr is read as it comes."""

    def __init__(self, args, cwd):
        # compile for real: the interrupt must find XLA compiling (no cache, neither the session's nor the
        # command line's own in the user's cache directory)
        env = dict(os.environ, JAX_LOG_COMPILES="1", JAXGRAN_CACHE_DIR="off")
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        self.p = subprocess.Popen([sys.executable, "-m", "jaxgran", *args], cwd=cwd, env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.lines = []
        self.reader = threading.Thread(target=lambda: self.lines.extend(self.p.stderr), daemon=True)
        self.reader.start()

    def wait_for(self, ready, what, timeout=300):
        deadline = time.time() + timeout
        while not ready():
            assert self.p.poll() is None, f"ended (status {self.p.returncode}) before {what}: {self.lines[-5:]}"
            assert time.time() < deadline, f"no {what} in {timeout} s"
            time.sleep(0.001)

    def interrupt(self):
        self.p.send_signal(signal.SIGINT)
        self.p.wait(timeout=60)
        self.reader.join(timeout=10)
        return self.p.returncode, "".join(self.lines)


def compiling(proc):
    return any(BIG_COMPILE.search(line) for line in proc.lines)


def compiled(proc):
    names = [m.group(1) for line in proc.lines if (m := BIG_COMPILE.search(line))]
    return any(f"Finished XLA compilation of jit({n})" in line for n in names for line in proc.lines)


@pytest.mark.slow  # 75 real processes, about 6 minutes on 2 cores
@pytest.mark.parametrize("moment", ["compile", "run", "write"])
@pytest.mark.parametrize("name", ["fit", "optimise", "sweep", "threshold", "reproduce"])
def test_ctrl_c_ends_every_long_command_the_same_way_at_every_moment(name, moment, traces, tmp_path):
    args, outputs = commands(traces)[name]
    for i in range(REPEATS):
        cwd = tmp_path / f"run{i}"
        cwd.mkdir()
        proc = Process(args, cwd)
        if moment == "compile":
            proc.wait_for(lambda: compiling(proc), "compile of a jaxgran program")
        elif moment == "run":
            proc.wait_for(lambda: compiled(proc), "compiled program")
            time.sleep(0.1)
        else:
            temporaries = str(cwd / "**" / ".*.jaxgran-tmp-*")
            proc.wait_for(lambda: glob.glob(temporaries, recursive=True), "temporary output file")
        rc, err = proc.interrupt()
        last = [line for line in err.splitlines() if line.strip()][-1]
        left = [os.path.relpath(p, cwd) for p in glob.glob(str(cwd / "**" / "*"), recursive=True)]
        assert rc == 130, (i, err[-2000:])
        assert "Traceback" not in err and last.startswith("jaxgran: interrupted"), (i, err[-2000:])
        assert not [o for o in outputs if (cwd / o).exists()], (i, left)
        assert not glob.glob(str(cwd / "**" / ".*jaxgran-tmp-*"), recursive=True), (i, left)
        if name == "sweep" and "kept in" in last:  # the finished chunks stay, and the line says how to use them
            assert "--resume" in last and (cwd / "s.nc.jaxgran-chunks").is_dir()


@pytest.mark.slow  # a real SIGINT to a running sweep: ~10 s
def test_an_interrupted_sweep_keeps_its_chunks_and_resumes_from_them(tmp_path):
    out = tmp_path / "s.npz"
    chunks = tmp_path / "s.npz.jaxgran-chunks"  # the sweep's default checkpoint
    args = ["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:5:4000", "--chunk-size", "2",
            "--observable", "energy_error", "--t-end", "2e-4", "--out", str(out)]
    proc = Process(args, tmp_path)
    proc.wait_for(lambda: chunks.is_dir() and any(n.startswith("lanes-") for n in os.listdir(chunks)),
                  "finished chunk")
    rc, err = proc.interrupt()
    last = err.strip().splitlines()[-1]
    assert rc == 130 and "Traceback" not in err and not out.exists()
    n = int(re.search(r"jaxgran: interrupted; (\d+) finished chunks? kept in ", last).group(1))
    assert n >= 1 and "rerun the same command with --resume" in last


# ---- the pieces, in-process --------------------------------------------------------------------


def test_writes_in_an_all_or_none_block_land_together(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    b.write_text("earlier")
    with files.all_or_none():
        files.write_text(a, "A")
        files.write_text(b, "B")
        assert not a.exists() and b.read_text() == "earlier"  # written to temporaries, not yet in place
        assert len(files.pending_temporaries()) == 2
    assert a.read_text() == "A" and b.read_text() == "B" and files.pending_temporaries() == []
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "b.txt"]


def test_a_block_that_raises_lands_nothing_and_removes_its_temporaries(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    b.write_text("earlier")
    with pytest.raises(RuntimeError, match="the figure failed"), files.all_or_none():
        files.write_text(a, "A")
        files.write_text(b, "B")
        raise RuntimeError("the figure failed")
    assert sorted(os.listdir(tmp_path)) == ["b.txt"] and b.read_text() == "earlier"
    assert files.pending_temporaries() == []


def test_nested_blocks_land_with_the_outermost(tmp_path):
    with files.all_or_none():
        with files.all_or_none():
            files.write_text(tmp_path / "inner.txt", "x")
        assert not (tmp_path / "inner.txt").exists()
    assert (tmp_path / "inner.txt").read_text() == "x"


def test_the_line_carries_the_notes_of_the_blocks_it_is_in():
    from jaxgran.cli import interrupt

    assert interrupt.line() == "jaxgran: interrupted"
    with interrupt.noting(lambda: "3 finished chunks kept in c"), interrupt.noting(lambda: ""):
        with interrupt.noting(lambda: 1 / 0):  # a note that fails is left out
            assert interrupt.line() == "jaxgran: interrupted; 3 finished chunks kept in c"
    assert interrupt.line() == "jaxgran: interrupted"


END = """
import os, signal, sys, time
from jaxgran.cli import interrupt
from jaxgran.io import files
interrupt.install()
with files.atomic_path(sys.argv[1]) as tmp:
    open(tmp, "w").write("half")
    print(tmp, flush=True)
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(30)
"""


def test_the_watcher_ends_the_process_removing_the_unfinished_temporary(tmp_path):
    out = tmp_path / "r.json"
    p = subprocess.run([sys.executable, "-c", END, str(out)], capture_output=True, text=True, timeout=60,
                       check=False)
    tmp = p.stdout.strip()
    assert p.returncode == 130 and p.stderr.strip() == "jaxgran: interrupted"
    assert tmp and not os.path.exists(tmp) and os.listdir(tmp_path) == []
