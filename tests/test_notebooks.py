"""Notebooks run top to bottom at a reduced size."""

from pathlib import Path

from notebook_runner import run_notebook

NOTEBOOKS = Path(__file__).parent.parent / "notebooks"


def test_preload_sweep_notebook(tmp_path):
    ns = run_notebook(NOTEBOOKS / "preload_sweep.ipynb", tmp_path, {"JAXGRAN_NOTEBOOK_FAST": "1"})
    res = ns["res"]
    assert res.shape == (6, 3) and not res.failed.any()
    assert (tmp_path / "preload_sweep_map.png").stat().st_size > 1000
    # the switch: at the paper's velocity range, preload raises the reflected share
    R = res.observables["reflected_fraction"]
    assert (R[-1] > R[0]).all()


def test_switch_threshold_notebook(tmp_path):
    ns = run_notebook(NOTEBOOKS / "switch_threshold.ipynb", tmp_path, {"JAXGRAN_NOTEBOOK_FAST": "1"})
    assert ns["th"].found
    assert (tmp_path / "switch_observables.png").exists() and (tmp_path / "switching_curve.png").exists()
