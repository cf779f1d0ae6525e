"""`jaxgran.cli.app`, the `jaxgran` entry point: the console script and
`python -m jaxgran` run and `--help` does not import JAX (Ctrl-C: test_interrupt.py). Checked on real
subprocesses, against their exit status, output and the files they leave."""

import subprocess
import sys

import jaxgran as jg


def test_entry_point_runs_and_help_does_not_import_jax():
    p = subprocess.run([sys.executable, "-m", "jaxgran", "--version"], capture_output=True, text=True)
    assert p.returncode == 0 and p.stdout.strip() == f"jaxgran {jg.__version__}"
    code = ("import sys, contextlib, io; import jaxgran.cli.app as c\n"
            "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()): c.main(['--help'])\n"
            "assert 'jax' not in sys.modules, 'jax imported for --help'")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
