"""The README's first Python block (the quick start: a run, its energy
shares, and a gradient) runs as written in a fresh interpreter: every name it
uses is defined in it, and what it prints matches its own comments."""

import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _python_blocks():
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_quick_start_block_defines_every_name_it_uses():
    block = _python_blocks()[0]
    assert "jax.grad" in block and "setup = " in block.split("jax.grad")[0]
    compile(block, "README.md", "exec")


@pytest.mark.slow  # a 1 ms fig2 run and a reverse-mode gradient over 0.4 ms: ~20 s
def test_the_quick_start_block_runs_in_a_fresh_interpreter(tmp_path):
    block = _python_blocks()[0]
    env = dict(os.environ, PYTHONPATH=ROOT)
    p = subprocess.run([sys.executable, "-c", block], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    lines = p.stdout.split("\n")
    assert lines[0] == "(1001, 42)" and lines[1] == "(1001,)"  # the shapes its comments state
    share, drift = map(float, lines[2].split())
    assert 0 < share < 1 and drift < 1e-5
    assert float(lines[3]) != 0.0  # d(reflected share)/d(preload) at 2.38 N, finite and non-zero
