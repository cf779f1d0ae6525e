"""Resumable sweeps (`jaxgran.workflows.checkpoint`): finished chunks kept in a
checkpoint directory, read back bit for bit against an uninterrupted sweep;
other inputs refused; the directory removed after the final write; a real kill
-9; the progress bar only on a terminal.

Every default-marked test here runs one sweep shape (fig2, 10 lanes, chunks of
2, 2e-4 s, energy_error), so they share one compiled program. A Ctrl-C is a
KeyboardInterrupt raised from the compiled call (as Python raises it there
after a SIGINT); the slow test kills a real subprocess with SIGKILL.
"""

import io
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.cli import main
from jaxgran.workflows import sweep as sweeps

FIG2 = jg.presets.fig2()
T = 2e-4
AXES = {"magnetic_force": np.linspace(0.0, 5.0, 10)}
OBS = ["energy_error"]
KW = dict(chunk_size=2, progress_meter=jg.NoProgressMeter())
N_CHUNKS = 5
CLI = ["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:5:10", "--chunk-size", "2",
       "--observable", "energy_error", "--t-end", str(T)]


@pytest.fixture(scope="module")
def uninterrupted():
    return jg.sweep(FIG2, AXES, OBS, T, **KW)


def interrupt_at(monkeypatch, call):
    """Raise KeyboardInterrupt at the `call`-th compiled chunk call (0-based)."""
    real = sweeps._compiled

    def compiled(plan, devices):
        fn, calls = real(plan, devices), []

        def run(part):
            if len(calls) == call:
                raise KeyboardInterrupt
            calls.append(1)
            return fn(part)

        return run

    monkeypatch.setattr(sweeps, "_compiled", compiled)


def assert_same_bits(a, b):
    """Every array bit for bit, with its type; metadata equal; timings may differ."""
    assert (a.axes, a.grid, a.units, a.metadata) == (b.axes, b.grid, b.units, b.metadata)
    pairs = [(a.coords[k], b.coords[k]) for k in a.axes] + [(a.result, b.result)]
    assert list(a.observables) == list(b.observables)
    pairs += [(a.observables[k], b.observables[k]) for k in a.observables]
    for x, y in pairs:
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape
        assert np.array_equal(x, y) and x.tobytes() == y.tobytes()


def chunks_in(directory):
    return sorted(n for n in os.listdir(directory) if n.startswith("lanes-"))


def test_interrupted_then_resumed_is_bit_identical(uninterrupted, tmp_path, monkeypatch, capsys):
    ck = tmp_path / "ck"
    with monkeypatch.context() as m:
        interrupt_at(m, 2)
        with pytest.raises(KeyboardInterrupt):
            jg.sweep(FIG2, AXES, OBS, T, checkpoint=ck, **KW)
    assert chunks_in(ck) == ["lanes-000000000-000000002.npz", "lanes-000000002-000000004.npz"]
    assert (ck / "manifest.json").exists()
    resumed = jg.sweep(FIG2, AXES, OBS, T, checkpoint=ck, resume=True, **KW)
    assert resumed.timings["chunks_resumed"] == 2 and len(resumed.timings["chunks_s"]) == N_CHUNKS
    assert_same_bits(resumed, uninterrupted)
    assert resumed.checkpoint == str(ck) and len(chunks_in(ck)) == N_CHUNKS  # kept until saved

    out = tmp_path / "s.nc"
    resumed.save(out)
    assert not ck.exists()  # the file holds everything now
    assert_same_bits(jg.load_sweep(out), uninterrupted)

    # a chunk file damaged on disk is run again, and said so
    with monkeypatch.context() as m:
        interrupt_at(m, 2)
        with pytest.raises(KeyboardInterrupt):
            jg.sweep(FIG2, AXES, OBS, T, checkpoint=ck, **KW)
    (ck / chunks_in(ck)[0]).write_bytes(b"PK\x03\x04 cut short")
    capsys.readouterr()
    again = jg.sweep(FIG2, AXES, OBS, T, checkpoint=ck, resume=True, **KW)
    assert "running that chunk again" in capsys.readouterr().err
    assert again.timings["chunks_resumed"] == 1
    assert_same_bits(again, uninterrupted)


def _full_disk(monkeypatch, name, after=0):
    """Make the checkpoint's `name` (a writer) fail with ENOSPC from its `after`-th call on."""
    import errno

    from jaxgran.workflows import checkpoint as checkpoint_mod

    real, calls = getattr(checkpoint_mod, name), []

    def write(*a, **k):
        calls.append(1)
        if len(calls) > after:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(*a, **k)

    monkeypatch.setattr(checkpoint_mod, name, write)


def test_a_checkpoint_that_cannot_be_written_is_refused_before_the_work(tmp_path, monkeypatch):
    ck = tmp_path / "ck"
    _full_disk(monkeypatch, "write_json")
    with monkeypatch.context() as m:
        interrupt_at(m, 0)  # a refusal must come before the first chunk
        with pytest.raises(ValueError, match=r"checkpoint .*ck': cannot write its manifest.json \(No space left"):
            jg.sweep(FIG2, AXES, OBS, T, checkpoint=ck, **KW)
    assert not ck.exists()  # it made the directory, and took it away again


def test_a_chunk_that_cannot_be_written_warns_once_and_the_sweep_goes_on(uninterrupted, tmp_path, monkeypatch,
                                                                          capsys):
    ck = tmp_path / "ck"
    _full_disk(monkeypatch, "write_npz", after=2)  # the disk fills after two chunks
    res = jg.sweep(FIG2, AXES, OBS, T, checkpoint=ck, **KW)
    err = capsys.readouterr().err
    assert err.count("cannot write a chunk (No space left on device); going on without checkpoints") == 1
    assert chunks_in(ck) == ["lanes-000000000-000000002.npz", "lanes-000000002-000000004.npz"]
    assert_same_bits(res, uninterrupted)


def test_other_inputs_or_no_resume_are_refused_and_nothing_is_lost(tmp_path, monkeypatch):
    ck = tmp_path / "ck"
    with monkeypatch.context() as m:
        interrupt_at(m, 2)
        with pytest.raises(KeyboardInterrupt):
            jg.sweep(FIG2, AXES, OBS, T, checkpoint=ck, **KW)
    kept = {n: (ck / n).read_bytes() for n in os.listdir(ck)}
    changes = [
        (dict(t_end=3e-4), r"config\.t_end: 0\.0002 -> 0\.0003"),
        (dict(axes={"magnetic_force": np.linspace(0.0, 5.0, 11)}), r"axes\.magnetic_force"),
        (dict(setup=jg.model.params.set_params(FIG2, {"velocity": 0.3})), r"setup\.striker\.velocity"),
        (dict(observables=["energy_error", "peak_gauge_ptfe4"]), "observables"),
        (dict(chunk_size=4), "chunk_size: 2 -> 4"),
    ]
    for change, what in changes:
        args = dict(setup=FIG2, axes=AXES, observables=OBS, t_end=T, **KW) | change
        for resume in (True, False):
            with pytest.raises(ValueError, match=f"finished chunks of a different sweep .*{what}.*remove"):
                jg.sweep(checkpoint=ck, resume=resume, **args)
    with pytest.raises(ValueError, match="2 of 5 finished chunks of this same sweep: rerun with --resume"):
        jg.sweep(FIG2, AXES, OBS, T, checkpoint=ck, **KW)
    with pytest.raises(SystemExit, match="same sweep: rerun with --resume"):
        main(CLI + ["--out", str(tmp_path / "s.npz"), "--checkpoint", str(ck)])
    assert {n: (ck / n).read_bytes() for n in os.listdir(ck)} == kept  # nothing touched

    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    with pytest.raises(ValueError, match=r"not a jaxgran checkpoint's \(notes.txt\)"):
        jg.sweep(FIG2, AXES, OBS, T, checkpoint=foreign, resume=True, **KW)
    assert os.listdir(foreign) == ["notes.txt"]
    with pytest.raises(ValueError, match="resume=True needs checkpoint="):
        jg.sweep(FIG2, AXES, OBS, T, resume=True, **KW)


def test_cli_resumes_says_so_and_removes_the_checkpoint(uninterrupted, tmp_path, monkeypatch, capsys):
    whole, part = tmp_path / "whole.npz", tmp_path / "part.npz"
    assert main(CLI + ["--out", str(whole)]) == 0
    assert not os.path.exists(f"{whole}.jaxgran-chunks") and whole.exists()
    assert_same_bits(jg.load_sweep(whole), uninterrupted)

    ck = f"{part}.jaxgran-chunks"
    with monkeypatch.context() as m:
        interrupt_at(m, 0)  # Ctrl-C before any chunk finished: nothing to keep, nothing left behind
        assert main(CLI + ["--out", str(part)]) == 130
    assert capsys.readouterr().err.strip().splitlines() == ["jaxgran: interrupted"]
    assert not os.path.exists(ck)
    with monkeypatch.context() as m:
        interrupt_at(m, 3)
        assert main(CLI + ["--out", str(part)]) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip().splitlines() == [
        f"jaxgran: interrupted; 3 finished chunks kept in {ck}: rerun the same command with --resume to skip them"]
    assert len(chunks_in(ck)) == 3 and not part.exists()
    assert main(CLI + ["--out", str(part), "--resume"]) == 0
    assert f"resumed 3 of 5 chunks from {ck}, ran 2" in capsys.readouterr().out
    assert not os.path.exists(ck)
    assert_same_bits(jg.load_sweep(part), jg.load_sweep(whole))

    other = tmp_path / "elsewhere"
    assert main(CLI + ["--out", str(part), "--checkpoint", str(other), "--resume"]) == 0
    assert "--resume: no finished chunks in" in capsys.readouterr().out and not other.exists()


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_bar_only_on_a_terminal_and_not_with_quiet(monkeypatch, tmp_path):
    def stderr_of(fn, stream):
        with monkeypatch.context() as m:
            m.setattr(sys, "stderr", stream)
            fn()
        return stream.getvalue()

    run = lambda **kw: lambda: jg.sweep(FIG2, AXES, OBS, T, chunk_size=2, **kw)  # noqa: E731
    bar = stderr_of(run(), Terminal())
    assert re.search(r"sweep on \d+( of \d+)? cpus?: 100%", bar)  # the label says the devices
    assert "10/10" in bar and "lane/s" in bar and "chunk 5/5" in bar
    assert stderr_of(run(), io.StringIO()) == ""  # not a terminal (a pipe, a log, a notebook)
    assert stderr_of(run(progress_meter=jg.NoProgressMeter()), Terminal()) == ""
    assert "10/10" in stderr_of(run(progress_meter=jg.TqdmProgressMeter()), io.StringIO())
    out = str(tmp_path / "q.npz")
    assert stderr_of(lambda: main(CLI + ["--out", out, "--quiet"]), Terminal()) == ""
    assert re.search(r"sweep on .*: 100%", stderr_of(lambda: main(CLI + ["--out", out]), Terminal()))


@pytest.mark.slow  # two subprocess sweeps and a reference: ~20-40 s on 2 cores
def test_kill_9_loses_at_most_the_chunk_in_flight(tmp_path):
    """A real `jaxgran sweep` killed with SIGKILL once chunks are on disk; the
    same command with --resume runs only the rest, and its file equals an
    uninterrupted run's. Neither run draws a bar: their stderr is a pipe."""
    n_lanes, chunk = 200, 2
    args = ["sweep", "--preset", "fig2", "--axis", f"magnetic_force=0:5:{n_lanes}", "--chunk-size", str(chunk),
            "--observable", "energy_error", "--t-end", str(T)]
    out = tmp_path / "s.nc"
    ck = tmp_path / "s.nc.jaxgran-chunks"
    cmd = [sys.executable, "-m", "jaxgran", *args, "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 240
    while not (ck.is_dir() and len(chunks_in(ck)) >= 2):
        assert p.poll() is None, p.communicate()
        assert time.time() < deadline, "no chunk written in 240 s"
        time.sleep(0.01)
    p.send_signal(signal.SIGKILL)
    _, err = p.communicate(timeout=60)
    assert p.returncode == -signal.SIGKILL
    assert "%|" not in err and "lane/s" not in err, err  # stderr is no terminal: no bar
    done = len(chunks_in(ck))
    assert 2 <= done < n_lanes // chunk and not out.exists()

    r = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"resumed {done} of {n_lanes // chunk} chunks" in r.stdout, r.stdout
    assert "%|" not in r.stderr and "lane/s" not in r.stderr, r.stderr
    assert not ck.exists()
    resumed = jg.load_sweep(out)
    assert resumed.timings["chunks_resumed"] == done
    ref = tmp_path / "ref.nc"
    # the reference through the same command line (it makes one CPU device per core, as the runs above did)
    r = subprocess.run([sys.executable, "-m", "jaxgran", *args, "--out", str(ref), "--quiet"], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert_same_bits(resumed, jg.load_sweep(ref))
    print(f"killed after {done} of {n_lanes // chunk} chunks; the resume ran {n_lanes // chunk - done}")
