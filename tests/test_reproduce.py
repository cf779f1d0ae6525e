"""The paper's phenomena, from `jaxgran reproduce --fast` (issue 3). These check
the physics qualitatively, not pixels or exact numbers."""

import json
import subprocess
import sys

import numpy as np
import pytest

import jaxgran as jg
from jaxgran import observables as obs
from jaxgran.reproduce import analyse_column


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    p = subprocess.run([sys.executable, "-m", "jaxgran", "reproduce", "--fast", "--out", str(out)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    return out, json.loads((out / "report.json").read_text())


def row(rep, rid, case):
    return next(r for r in rep["rows"] if r["id"] == rid and r["case"].startswith(case))


def test_every_promised_file_and_the_report_parses(report):
    out, rep = report
    for name in ("fig1.png", "fig2.png", "fig3.png", "reverse.png", "energy.png", "threshold.png",
                 "report.md", "report.json"):
        assert (out / name).stat().st_size > 1000, name
    assert {r["id"] for r in rep["rows"]} == {"1", "2", "3", "4", "5", "6", "7"}
    for r in rep["rows"]:
        assert r["paper"] and r["definition"] and r["ours"]
    md = (out / "report.md").read_text()
    assert md.count("\n| ") >= 10 and "Where we differ" in md


def test_no_reflected_compression_without_preload(report):
    _, rep = report
    ours = row(rep, "4", "fig1")["ours"]
    assert ours["largest_after_incident_4th"] < 0.05


def test_reflected_compression_with_preload(report):
    _, rep = report
    ours = row(rep, "4", "fig2")["ours"]
    assert ours["ratio_4th_gauge"] > 0.2
    assert ours["delay_s"] > 0  # it arrives late


def test_more_energy_into_ptfe_without_preload(report):
    _, rep = report
    assert row(rep, "1", "fig1")["ours"]["exact_partition"] > row(rep, "1", "fig2")["ours"]["exact_partition"]
    assert row(rep, "1", "fig1")["ours"]["kinetic_only"] > row(rep, "1", "fig2")["ours"]["kinetic_only"]


def test_gaps_open_near_interface_in_both_cases(fig1_run, fig2_run):
    for sol in (fig1_run, fig2_run):
        an = analyse_column(sol, "steel", "ptfe")
        assert any(g["opened"] for g in an["gaps"])


def test_reverse_runs_complete_and_partition_sums(report):
    for name in ("fig1_reversed", "fig2_reversed"):
        sol = jg.simulate(jg.presets.get(name), 1e-3, save_every=5e-6, fields=("segment_energy", "energy_error"))
        assert bool(sol.ok)
        total = sum(np.asarray(e) for e in sol.side_energy().values()) / float(sol.input_energy)
        assert np.abs(total - 1).max() < 1e-5
    _, rep = report
    r7 = row(rep, "7", "reverse")["ours"]
    # the diode: preload changes the reflection a lot from the steel side, little from the PTFE side
    assert abs(r7["forward_preload"] - r7["forward_no_preload"]) > 3 * abs(r7["reversed_preload"] - r7["reversed_no_preload"])


def test_incident_pulse_picks_the_first_pulse():
    t = np.linspace(0, 1, 1001)
    y = np.exp(-((t - 0.2) / 0.02) ** 2) + 1.5 * np.exp(-((t - 0.6) / 0.02) ** 2)
    tp, amp = obs.incident_pulse(t, y)
    assert float(tp) == pytest.approx(0.2, abs=1e-3) and float(amp) == pytest.approx(1.0, rel=1e-3)
    ratio, tr, largest = obs.reflected_pulse(t, y)
    assert float(tr) == pytest.approx(0.6, abs=1e-3) and float(ratio) == pytest.approx(1.5, rel=1e-3)


def test_plotting_is_lazy_and_headless():
    code = ("import sys, jaxgran, jaxgran.reproduce, jaxgran.cli; "
            "assert 'matplotlib' not in sys.modules, 'imported eagerly'; "
            "import jaxgran.plots as p; p._plt(); import matplotlib; "
            "assert matplotlib.get_backend().lower() == 'agg', matplotlib.get_backend()")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
