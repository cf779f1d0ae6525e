"""Long checks, run by `.ci/run` after the default suite (`pytest -m slow`)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from notebook_runner import run_notebook

pytestmark = pytest.mark.slow
ROOT = Path(__file__).parent.parent


def test_full_reproduction(tmp_path):
    p = subprocess.run([sys.executable, "-m", "jaxgran", "reproduce", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    rep = json.loads((tmp_path / "report.json").read_text())
    rows = {(r["id"], r["case"].split(" ")[0]): r for r in rep["rows"]}
    # Fig. 3 over 20 ms, 2000 beads, default step: energy is conserved and the
    # reflected compression pulse overtakes the rarefaction somewhere in the steel
    r6 = rows[("6", "fig3")]["ours"]
    assert r6["max_abs_energy_error"] < 1e-5
    assert r6["distance_beads"] is not None and 10 < r6["distance_beads"] < 1900
    assert rows[("4", "fig1")]["ours"]["largest_after_incident_4th"] < 0.05
    assert rows[("4", "fig2")]["ours"]["ratio_4th_gauge"] > 0.2
    sens = rows[("1", "fig2")]["sensitivity"]
    assert set(sens) == {"fig2_ptfe_static", "fig2_ptfe_2x", "fig2_sphere_striker"}


@pytest.mark.parametrize("name", ["preload_sweep.ipynb", "switch_threshold.ipynb"])
def test_notebooks_full_size(name, tmp_path):
    run_notebook(ROOT / "notebooks" / name, tmp_path, {"JAXGRAN_NOTEBOOK_FAST": "0"})


def test_benchmark_quick_runs(tmp_path):
    pytest.importorskip("numba")
    pytest.importorskip("scipy")
    p = subprocess.run([sys.executable, "-m", "benchmarks", "--quick", "--no-readme", "--out", str(tmp_path)],
                       capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    res = json.loads(next(tmp_path.glob("*.json")).read_text())
    assert res["rows"] and res["targets"]
