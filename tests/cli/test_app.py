"""`jaxgran.cli.app`, the `jaxgran` entry point: the console script and
`python -m jaxgran` run, `--help` does not import JAX, and a real Ctrl-C (SIGINT to
a running sweep) exits 130 with one line and no file. Checked on real
subprocesses, against their exit status, output and the files they leave."""

import subprocess
import sys

import pytest

import jaxgran as jg


@pytest.mark.slow  # a real SIGINT to a running sweep: ~10 s, run by .ci/run after the default suite
def test_ctrl_c_exits_130_with_one_line(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "s.npz"
    chunks = tmp_path / "s.npz.jaxgran-chunks"  # the sweep's default checkpoint
    p = subprocess.Popen([sys.executable, "-m", "jaxgran", "sweep", "--preset", "fig2", "--axis",
                          "magnetic_force=0:5:4000", "--chunk-size", "2", "--observable", "energy_error",
                          "--t-end", "2e-4", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    # the interrupt lands in the running sweep (its first chunk is on disk), not after a fixed
    # 6 s: the whole sweep takes 8-9 s on 2 cores, ~6 s once its programs are in the compilation cache
    deadline = time.time() + 240
    while not (chunks.is_dir() and any(n.startswith("lanes-") for n in os.listdir(chunks))):
        assert p.poll() is None, p.communicate()
        assert time.time() < deadline, "no chunk written in 240 s"
        time.sleep(0.01)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err[-2000:]
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("jaxgran: interrupted")
    assert not out.exists()


def test_entry_point_runs_and_help_does_not_import_jax():
    p = subprocess.run([sys.executable, "-m", "jaxgran", "--version"], capture_output=True, text=True)
    assert p.returncode == 0 and p.stdout.strip() == f"jaxgran {jg.__version__}"
    code = ("import sys, contextlib, io; import jaxgran.cli.app as c\n"
            "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()): c.main(['--help'])\n"
            "assert 'jax' not in sys.modules, 'jax imported for --help'")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
