"""`jaxgran.io.files`, the files jaxgran writes: atomic (a failed write keeps the
old file, no temporary is left, a stale one of a dead process is removed), with
the mode a plain open() would give or the one of the file they replace (checked
with os.stat on sweeps, runs and figures); a broken .npz is refused naming it."""

import json
import os

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.io import files as io
from jaxgran.io.files import write_text
from jaxgran.io.results import save_solution


def test_written_files_respect_the_umask_and_keep_their_mode(tmp_path):
    old = os.umask(0o022)
    try:
        write_text(tmp_path / "a.txt", "x")
        assert (os.stat(tmp_path / "a.txt").st_mode & 0o777) == 0o644
        os.chmod(tmp_path / "a.txt", 0o640)
        write_text(tmp_path / "a.txt", "y")
        assert (os.stat(tmp_path / "a.txt").st_mode & 0o777) == 0o640
    finally:
        os.umask(old)


def test_temporaries_are_named_and_stale_ones_removed(tmp_path):
    """A temporary left by a process killed during a save is named after its
    target and its process, and the next write of that target removes it;
    one of a live process is left alone."""
    import subprocess
    import sys

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = tmp_path / f".report.md.jaxgran-tmp-{dead}-abc123.md"
    live = tmp_path / f".report.md.jaxgran-tmp-{os.getppid()}-def456.md"
    other = tmp_path / f".other.md.jaxgran-tmp-{dead}-ghi789.md"
    for f in (stale, live, other):
        f.write_text("partial")
    write_text(tmp_path / "report.md", "done")
    assert (tmp_path / "report.md").read_text() == "done"
    assert not stale.exists() and live.exists() and other.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".report.md.jaxgran-tmp-") and p != live]


def test_load_sweep_on_broken_or_foreign_files(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, metadata=np.asarray("{not json"))
    with pytest.raises(ValueError, match="metadata entry is not valid JSON"):
        jg.load_sweep(bad)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(ValueError, match="a damaged or truncated zip archive.*expected a jaxgran sweep file"):
        jg.load_sweep(junk)


T = 2e-4


@pytest.fixture(scope="module")
def grid():
    """A 2 x 2 fig2 sweep in which the two lanes at 0.44 m/s fail: their
    |energy_error| (1.37e-6, 1.55e-6) exceeds energy_tol, those at 0.1 m/s
    (6.5e-7, 6.6e-7) do not."""
    return jg.sweep(jg.presets.fig2(), {"magnetic_force": [0.0, 2.38], "velocity": [0.1, 0.44]},
                    ["peak_gauge_ptfe4", "energy_error"], T, energy_tol=1e-6, progress_meter=jg.NoProgressMeter())


@pytest.fixture(scope="module")
def run():
    """A fig2 run with 2001 saves (every 0.1 us to 200 us)."""
    return jg.simulate(jg.presets.fig2(), T, save_every=1e-7)


def _mode(path) -> int:
    return os.stat(path).st_mode & 0o7777


def test_output_files_respect_the_umask_and_keep_their_mode(tmp_path, grid, run):
    """Under umask 022 a sweep .nc and .npz, a run .nc and .npz and a figure
    .png come out 0644 (mkstemp alone would give 0600). Overwriting keeps the
    mode of the file replaced: a 0644 file stays 0644 even under umask 077, a
    0640 file stays 0640 under umask 022. Each overwrite is a new file (a new
    inode, by the atomic rename), so the mode is kept, not left alone."""
    from jaxgran.plots.figures import sweep_map

    writers = {
        "sweep.nc": grid.save,
        "sweep.npz": grid.save,
        "run.nc": lambda p: save_solution(p, run),
        "run.npz": lambda p: save_solution(p, run),
        "map.png": lambda p: sweep_map(grid, p),
    }
    old = os.umask(0o022)
    try:
        for name, write in writers.items():
            path = tmp_path / name
            os.umask(0o022)
            write(path)
            assert _mode(path) == 0o644, (name, oct(_mode(path)))
            inode = os.stat(path).st_ino
            os.umask(0o077)
            write(path)
            assert os.stat(path).st_ino != inode, name
            assert _mode(path) == 0o644, (name, oct(_mode(path)))
            os.chmod(path, 0o640)
            os.umask(0o022)
            write(path)
            assert _mode(path) == 0o640, (name, oct(_mode(path)))
        assert sorted(os.listdir(tmp_path)) == sorted(writers)  # no temporaries left
        assert jg.load_sweep(tmp_path / "sweep.nc").result.tobytes() == grid.result.tobytes()
    finally:
        os.umask(old)


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    target = tmp_path / "x.json"
    io.write_json(target, {"a": 1})
    with pytest.raises(TypeError):
        io.write_json(target, {"a": object()})
    assert json.loads(target.read_text()) == {"a": 1}
    assert not list(tmp_path.glob(".*.jaxgran-tmp-*"))
