"""The paper revisited (issue 12, `jaxgran.paper.dissipation`): `jaxgran
reproduce --only dissipation --fast`.

Fig. 2 swept over the viscoelastic coefficient eta (Kuwabara-Kono,
F_d = eta m_eff sqrt(R* delta) d(delta)/dt), calibrated by the share of its
amplitude the incident pulse loses over 20 steel beads. Checked here against
runs made here: the elastic fig2 run analysed by the report's own function, a
calibration chain built and run here at the chosen coefficients, and the
energy identity with the dissipated work."""

import json
import subprocess
import sys

import numpy as np
import pytest
from helpers import png_size

import jaxgran as jg
from jaxgran.model import materials, presets
from jaxgran.observe import signals as obs
from jaxgran.paper.analysis import analyse_column
from jaxgran.paper.dissipation import LOSS_BEADS, LOSS_SHARES, LOSS_T_END

pytestmark = pytest.mark.slow  # the part runs ~25 s of simulations (CI runs the slow checks)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The dissipation part alone in fast mode (3 lanes; measured 12 s, 21 s on a busy machine)."""
    out = tmp_path_factory.mktemp("revisited")
    p = subprocess.run([sys.executable, "-m", "jaxgran", "reproduce", "--fast", "--only", "dissipation",
                        "--out", str(out)], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    return out, json.loads((out / "report.json").read_text())


def lanes(rep):
    return [r for r in rep["rows"] if r["id"] == "8" and r["case"].startswith("dissipation: fig2")]


def test_the_part_writes_its_rows_figure_and_verdict(report):
    out, rep = report
    assert rep["parts"] == ["dissipation"] and rep["fast"]
    w, h = png_size(out / "dissipation.png")
    assert 300 <= w <= 5000 and 200 <= h <= 4000
    assert rep["figures"] == ["dissipation.png"]
    cal = next(r for r in rep["rows"] if r["case"] == "dissipation: calibration")
    assert cal["ours"]["converged"] is True and cal["definition"]
    rows = lanes(rep)
    assert len(rows) == 3 and rows[0]["case"].endswith("eta = 0 (elastic)")  # fast: 0 and the two levels
    for r in rows:
        assert r["paper"] and r["definition"] and r["ours"]
    md = (out / "report.md").read_text()
    assert "## The paper revisited: viscoelastic dissipation" in md
    verdict = rep["dissipation"]["verdict"]
    assert verdict in md and "0.5" in verdict and "The defaults stay elastic." in verdict


def test_elastic_lane_equals_the_elastic_fig2_run(report, fig2_run):
    """The eta = 0 lane (a vmapped program with the dissipation kept in, its
    coefficient zero) against the plain elastic fig2 run, analysed here by the
    report's function: a zero coefficient adds exact zeros, so they agree to
    rounding (the lane's fields differ from the plain run's by at most 1e-15
    relative in energy_error, docs/physics.md)."""
    _, rep = report
    ours = lanes(rep)[0]["ours"]
    an = analyse_column(fig2_run, "steel", "ptfe")
    e, r = an["energy"], an["reflected"]
    expect = {
        "ratio_4th_gauge": r["incident_4"]["ratio_same_gauge"],
        "ratio_8th_gauge": r["incident_8"]["ratio_same_gauge"],
        "largest_after_incident_4th": r["incident_4"]["largest_after_incident"],
        "delay_s": an["reflection_delay"],
        "incident_amplitude_8th_N": an["incident"]["incident_8"]["amplitude"],
        "near_500us": e["reflected_exact_500us"],
        "interface_500us": e["interface_exact_500us"],
        "transmitted_500us": e["transmitted_exact_500us"],
        "transmitted_paper_accounting_500us": e["transmitted_paper_accounting_500us"],
        "striker_500us": e["striker_exact_500us"],
    }
    for k, v in expect.items():
        assert ours[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    assert ours["dissipated_500us"] == 0


def calibration_chain_here(eta):
    """Built here from the presets' parts: fig2's striker, magnetic bead, magnet,
    gravity and wall over 60 stainless beads, Viscoelastic(eta) on every contact."""
    s = presets.fig2()
    steel = jg.Segment(materials.ss316(), 60, presets.BEAD_DIAMETER, presets.STEEL_BEAD_MASS, name="steel")
    return jg.Setup(s.striker, (s.segments[0], steel), s.wall, gravity=presets.GRAVITY,
                    magnetic_force=presets.MAGNETIC_FORCE, dissipation=jg.Viscoelastic(eta))


def test_chosen_eta_loses_the_stated_share_over_20_beads(report):
    """Rerun (unbatched, a set-up built here) at each chosen eta: the incident
    pulse's peak at steel bead 40 over its peak at bead 20 is 1 - share, within
    the root find's tolerance (plus rounding between a vmapped and a plain run).
    The levels are ordered and the elastic chain loses far less (pulse already
    formed by bead 20; observed 0.6 %)."""
    _, rep = report
    cal = rep["dissipation"]["calibration"]
    assert cal["shares"] == list(LOSS_SHARES) and cal["beads"] == list(LOSS_BEADS) == [20, 40]
    assert 0 < cal["eta"][0] < cal["eta"][1]
    assert cal["loss_elastic"] < 0.02
    for share, eta in zip(cal["shares"], cal["eta"]):
        setup = calibration_chain_here(eta)
        sol = jg.simulate(setup, LOSS_T_END, save_every=1e-6, fields=("gauge",))
        t = np.asarray(sol.ts)
        p20, p40 = (float(obs.incident_pulse(t, np.asarray(sol.gauge_at(setup.bead("steel", k))))[1])
                    for k in (20, 40))
        assert abs(1 - p40 / p20 - share) <= cal["tolerance"] + 1e-9, (share, eta, 1 - p40 / p20)


def test_dissipated_share_grows_with_eta_and_the_partition_closes(report):
    """W / E_in at 500 us grows with eta (from 0); with it the five shares
    (striker, steel side, interface, PTFE side, dissipated) sum to 1 within the
    energy error (< 1e-5 at the default step); the incident pulse weakens."""
    _, rep = report
    tab = rep["dissipation"]["table"]
    eta = [t["eta_per_m_s"] for t in tab]
    W = [t["dissipated_500us"] for t in tab]
    assert eta[0] == 0 and np.all(np.diff(eta) > 0)
    assert W[0] == 0 and np.all(np.diff(W) > 0), W
    for t in tab:
        total = sum(t[k] for k in ("striker_500us", "near_500us", "interface_500us", "transmitted_500us",
                                   "dissipated_500us"))
        assert total == pytest.approx(1, abs=1e-5)
    amp = [t["incident_amplitude_8th_N"] for t in tab]
    assert np.all(np.diff(amp) < 0), amp
