"""Long checks, run by `.ci/run` after the default suite (`pytest -m slow`)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from notebook_runner import run_notebook

import jaxgran as jg
from jaxgran.model import materials, presets
from jaxgran.paper.analysis import analyse_fig3

pytestmark = pytest.mark.slow
ROOT = Path(__file__).parent.parent


FIG3_T_END, FIG3_SAVE = 20e-3, 5e-6  # as `reproduce` runs Fig. 3
FIG3_FIELDS = ("contact_force", "energy_error")


@pytest.fixture(scope="module")
def fig3():
    """The full Fig. 3 run (1900 steel + 100 PTFE beads, 20 ms, default step, saved
    every 5 us, as `reproduce` runs it) and its `analyse_fig3` analysis."""
    sol = jg.simulate(jg.presets.fig3(), FIG3_T_END, save_every=FIG3_SAVE, fields=FIG3_FIELDS)
    return {"dt": float(sol.dt), "analysis": analyse_fig3(sol)}


def sound_speed_beads_per_s():
    """Linear sound speed of the Fig. 3 steel chain, beads per second: every steel
    contact carries F_m (no gravity), k0 = (3/2) A^(2/3) F_m^(1/3), c0 = sqrt(k0 / m),
    A = E sqrt(a) / (3 (1 - nu^2)) (docs/physics.md, "Hertz law"). 0.1131 beads/us (539 m/s)."""
    steel = materials.ss316()
    A = float(steel.E) * np.sqrt(presets.BEAD_DIAMETER) / (3 * (1 - float(steel.nu) ** 2))
    return np.sqrt(1.5 * A ** (2 / 3) * presets.MAGNETIC_FORCE ** (1 / 3) / presets.STEEL_BEAD_MASS)


def front_kinematics(an, post=1e-3):
    """Straight-line fits x = V t + b of the two fronts of `analyse_fig3`'s track:
    the rarefaction front from 10 beads out up to the overtaking, and the
    compression front over `post` seconds after it (once it runs ahead in the
    undisturbed chain). Returns the speeds with their standard errors, where the
    lines cross, and the rarefaction front's rms scatter about its line."""
    tr = an["track"]
    t, comp, rare = (np.asarray(tr[k], dtype=float) for k in ("t", "compression_front", "rarefaction_front"))
    t_over = an["overtake_time"]
    pre = (t > an["t_hit"]) & (t < t_over) & (rare >= 10)
    after = (t >= t_over) & (t <= t_over + post)
    (vr, br), cov_r = np.polyfit(t[pre], rare[pre], 1, cov=True)
    (vc, bc), cov_c = np.polyfit(t[after], comp[after], 1, cov=True)
    t_cross = (br - bc) / (vc - vr)
    return {"v_rare": vr, "se_rare": np.sqrt(cov_r[0, 0]), "v_comp": vc, "se_comp": np.sqrt(cov_c[0, 0]),
            "d_cross": vr * t_cross + br, "t_cross": t_cross,
            "scatter_rare": float(np.std(rare[pre] - (vr * t[pre] + br)))}


def test_full_reproduction(tmp_path, fig3):
    """The full `reproduce` run completes; its Fig. 3 row is the analysis of the
    run the other Fig. 3 tests below check (same set-up, step and saves), and
    energy is conserved over the 20 ms to the default step's design criterion
    (max |energy_error| < 1e-5; observed 3.5e-6)."""
    p = subprocess.run([sys.executable, "-m", "jaxgran", "reproduce", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    rep = json.loads((tmp_path / "report.json").read_text())
    rows = {(r["id"], r["case"].split(" ")[0]): r for r in rep["rows"]}
    r6 = rows[("6", "fig3")]["ours"]
    assert r6["max_abs_energy_error"] < 1e-5
    assert r6["distance_beads"] == fig3["analysis"]["overtake_distance_beads"]
    assert r6["time_s"] == pytest.approx(fig3["analysis"]["overtake_time"], rel=1e-12)
    # the fig1/fig2 runs are those of --fast (tests/paper/test_reproduce.py checks them in
    # detail): no reflected compression pulse above the report's 10 % detection level
    # without preload, one smaller than the incident pulse with it
    assert rows[("4", "fig1")]["ours"]["ratio_4th_gauge"] is None
    assert rows[("4", "fig1")]["ours"]["largest_after_incident_4th"] < 0.1
    assert 0.1 < rows[("4", "fig2")]["ours"]["ratio_4th_gauge"] < 1
    sens = rows[("1", "fig2")]["sensitivity"]
    assert set(sens) == {"fig2_ptfe_static", "fig2_ptfe_2x", "fig2_sphere_striker"}


def test_fig3_fronts_bracket_the_sound_speed(fig3):
    """Why the reflected compression overtakes at all: the rarefaction lowers the
    contact forces, hence the local stiffness, and runs below the linear sound speed
    c0 of the preloaded chain (closed form); the compression pulse, once ahead of it
    in the undisturbed chain, raises them and runs above c0, as a compression pulse
    on a preload does. Observed V_rare = 0.910 c0, V_comp = 1.027 c0, fit standard
    errors 0.0021 c0 and 0.0006 c0 (they understate the uncertainty, the residuals
    being correlated); required: each separated from c0 by > 5 standard errors
    (observed: 42 each)."""
    k = front_kinematics(fig3["analysis"])
    c0 = sound_speed_beads_per_s()
    assert k["v_rare"] + 5 * k["se_rare"] < c0 < k["v_comp"] - 5 * k["se_comp"], (k, c0)


def test_fig3_overtaking_where_the_front_trajectories_cross(fig3):
    """The overtaking distance is a kinematic event: the straight line of the
    rarefaction front (fitted before the overtaking) and that of the compression
    front (fitted over 1 ms after it) cross at d_cross, and the reported distance
    must lie there. The rarefaction front is ragged (its leading ramp hovers near the
    5 % threshold, so contacts flicker in and out): with rms scatter s about its line,
    a front closing in at V_comp - V_rare crosses that band over s / (V_comp - V_rare),
    i.e. over V_comp s / (V_comp - V_rare) beads; that, plus one bead for integer
    positions, is the tolerance, and it must itself be under 20 % of d_cross for the
    check to mean something. Observed: reported 185 beads, d_cross 177.8, tolerance 19.9
    (s = 2.15 beads). (Fitting 2 or 3 ms after it: d_cross 179.9, 182.2.)"""
    an = fig3["analysis"]
    d = an["overtake_distance_beads"]
    assert d is not None and an["max_abs_energy_error"] < 1e-5
    k = front_kinematics(an)
    tol = k["v_comp"] * k["scatter_rare"] / (k["v_comp"] - k["v_rare"]) + 1
    assert tol < 0.2 * k["d_cross"], (k, tol)
    assert abs(d - k["d_cross"]) <= tol, (d, k, tol)


def test_fig3_overtaking_resolved_in_step_and_save_interval(fig3):
    """The overtaking distance is a property of the dynamics, not of the numerics:
    halving the step leaves it within one bead (observed: the same 185, with
    max |energy_error| 3.5e-6 -> 2.9e-7, the time integration converged), and so does
    halving the save interval when the fronts are defined at the same force level.
    `analyse_fig3` sets that level at 5 % of the *sampled* incident peak, which the
    5 us saves under-sample (18.19 N; 19.25 N at 2.5 us): the 2.5 us run is analysed
    at the 5 us run's force level, threshold 0.05 x 18.19 / 19.25 (observed: the same
    185; at its own 5 % it would give 170, a threshold effect, not a resolution one)."""
    base = fig3["analysis"]
    s = jg.presets.fig3()
    fine_step = analyse_fig3(jg.simulate(s, FIG3_T_END, save_every=FIG3_SAVE, dt=fig3["dt"] / 2, fields=FIG3_FIELDS))
    assert abs(fine_step["overtake_distance_beads"] - base["overtake_distance_beads"]) <= 1
    fine = jg.simulate(s, FIG3_T_END, save_every=FIG3_SAVE / 2, fields=FIG3_FIELDS)
    a = analyse_fig3(fine)
    same_level = analyse_fig3(fine, threshold=0.05 * base["incident_amplitude"] / a["incident_amplitude"])
    assert abs(same_level["overtake_distance_beads"] - base["overtake_distance_beads"]) <= 1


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
