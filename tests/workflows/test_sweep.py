"""`jaxgran.sweep` (`jaxgran.workflows.sweep`): the same numbers as single
simulations, chunking and sharding (over two CPU devices, over two processes on
loopback) change nothing, failed lanes are flagged, results round-trip; bad
options are refused, a huge sweep before its lanes are stacked
(`no_allocation` in tests/conftest.py); the default chunks and the bar's moves."""

import math
import os
import socket
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from helpers import steel_chain

import jaxgran as jg
from jaxgran.observe import observables as obs
from jaxgran.workflows import sweep as sweeps

TESTS = Path(__file__).parent.parent  # tests/, where distributed_worker.py is
T_END = 6e-4
DT = 4e-8
AXES = {"magnetic_force": np.array([0.0, 1.0, 2.38]), "velocity": np.array([0.2, 0.44])}
NAMES = ["reflected_fraction", "reflected_kinetic_fraction", "peak_gauge_steel8", "reflected_pulse_ratio",
         "arrival_steel4", "gap_opened_interface", "energy_error", "reflected_fraction_500us"]


@pytest.fixture(scope="module")
def result():
    return jg.sweep(jg.presets.fig2(), AXES, NAMES, T_END, dt=DT, progress_meter=jg.NoProgressMeter())


def test_sweep_matches_single_simulations(result):
    assert result.shape == (3, 2) and not result.failed.any()
    base = jg.presets.fig2()
    for i, F in enumerate(AXES["magnetic_force"]):
        for j, v in enumerate(AXES["velocity"]):
            setup = jg.model.params.set_params(base, {"magnetic_force": F, "velocity": v})
            sol = jg.simulate(setup, T_END, save_every=1e-6, dt=DT)
            for name in NAMES:
                expect = float(obs.resolve(name)[1](sol))
                assert result.observables[name][i, j] == pytest.approx(expect, rel=1e-12, abs=1e-15), name


# Lanes are independent, but XLA may vectorise a reduction differently for another
# batch width, which reorders a sum: agreement is to a few ulp, not bit for bit.
ULP = dict(rtol=1e-14, atol=1e-18)


def test_chunked_equals_unchunked(result):
    again = jg.sweep(jg.presets.fig2(), AXES, NAMES, T_END, dt=DT, chunk_size=4, progress_meter=jg.NoProgressMeter())
    assert again.metadata["chunk_size"] == 4
    for k in NAMES:
        np.testing.assert_allclose(again.observables[k], result.observables[k], **ULP)
    rerun = jg.sweep(jg.presets.fig2(), AXES, NAMES, T_END, dt=DT, chunk_size=4, progress_meter=jg.NoProgressMeter())
    for k in NAMES:  # the same inputs and chunks give the same bits
        np.testing.assert_array_equal(rerun.observables[k], again.observables[k])


def test_zip_mode_and_errors():
    early = obs.EnergyFraction("near", window=(2e-4, 3e-4))
    r = jg.sweep(jg.presets.fig2(), {"magnetic_force": [0.0, 2.38], "velocity": [0.3, 0.44]},
                 [early], 3e-4, grid="zip", dt=DT, progress_meter=jg.NoProgressMeter())
    assert r.shape == (2,)
    with pytest.raises(ValueError, match="unknown parameter 'preload'"):
        jg.sweep(jg.presets.fig2(), {"preload": [1.0]}, ["reflected_fraction"], 3e-4)
    with pytest.raises(ValueError, match="unknown observable 'colour'"):
        jg.sweep(jg.presets.fig2(), {"velocity": [1.0]}, ["colour"], 3e-4)
    with pytest.raises(ValueError, match="ptfe.E must be > 0"):
        jg.sweep(jg.presets.fig2(), {"ptfe.E": [1e9, -1.0]}, ["reflected_fraction"], 3e-4)
    with pytest.raises(ValueError, match="grid='zip' needs axes of one length"):
        jg.sweep(jg.presets.fig2(), {"velocity": [1.0], "gravity": [0.0, 9.81]}, ["energy_error"], 3e-4, grid="zip")


def test_bad_lane_is_flagged_and_others_survive():
    # one step for all lanes, too large for the hardest impact only
    # (max |energy_error| 3.9e-5, 4.7e-4 and 3.2e-3 with PEFRL at 2 us)
    r = jg.sweep(jg.presets.fig2(), {"velocity": [0.01, 0.44, 5.0]}, ["reflected_fraction", "energy_error"],
                 T_END, dt=2e-6, save_every=2e-6, progress_meter=jg.NoProgressMeter())
    assert r.failed.tolist() == [False, False, True]
    assert r.result[2] == int(jg.Result.energy_drift._value)
    assert r.failures()[0]["velocity"] == 5.0 and "energy_tol" in r.failures()[0]["message"]
    sol = jg.simulate(jg.model.params.set_params(jg.presets.fig2(), {"velocity": 0.44}), T_END, save_every=2e-6, dt=2e-6)
    assert r.observables["reflected_fraction"][1] == pytest.approx(float(obs.resolve("reflected_fraction")[1](sol)),
                                                                   rel=1e-12)


def test_custom_observable():
    """A custom observable of the dynamics: the striker's velocity at t_end, after
    it has left the column (contact with the magnetic bead ends at ~15 us; checked:
    its velocity is the same at t_end / 2).

    Independent expectations:
    - self-similarity of power-law contacts (docs/physics.md, "Self-similar scaling"): with g = 0,
      velocity x mu and every static force x mu^(6/5) map one solution onto
      another with time x mu^(-1/5); a freely flying striker keeps its velocity,
      so v_final / v_0 is the same in both lanes. Exact for the ODE; the lanes
      share one fixed step (not scaled by mu^(-1/5)), which breaks it at the
      integration-error level (observed 7e-8 relative, with max |energy_error|
      1e-8 and 2e-8 in the lanes), hence rtol 1e-6 and energy errors < 1e-7;
    - two-body limits: energy from the loaded static state is non-negative in
      every part, so the striker cannot leave faster than it came (v_final > -v_0);
      and the chain behind the bead makes the target heavier than a free bead,
      so the striker keeps less forward velocity than the free elastic two-body
      result (m_s - m_b) / (m_s + m_b) v_0 (observed -0.0416 v_0, i.e. it bounces back, vs +0.0217 v_0);
    - the sweep's value for a lane equals one `jg.simulate` run of it (1e-12).
    """
    mine = obs.Custom("striker_final_velocity", ("v",), lambda sol: sol.v[-1, 0], "m/s")
    half = obs.Custom("striker_velocity_half_time", ("v",), lambda sol: sol.v[sol.v.shape[0] // 2, 0], "m/s")
    v0 = np.array([0.2, 0.44])
    mu = v0 / v0[1]
    axes = {"velocity": v0, "magnetic_force": jg.presets.MAGNETIC_FORCE * mu ** 1.2, "gravity": np.zeros(2)}
    t_end = 2e-4
    r = jg.sweep(jg.presets.fig2(), axes, [mine, half, "energy_error"], t_end, grid="zip", dt=DT,
                 progress_meter=jg.NoProgressMeter())
    assert not r.failed.any()
    vf = r.observables["striker_final_velocity"]
    # free flight (g = 0, no contact) from t_end / 2 on: the velocity does not change
    np.testing.assert_allclose(r.observables["striker_velocity_half_time"], vf, rtol=1e-12)
    assert np.abs(r.observables["energy_error"]).max() < 1e-7
    np.testing.assert_allclose(vf / v0, vf[1] / v0[1], rtol=1e-6)
    m_s, m_b = jg.presets.STRIKER_MASS, jg.presets.STEEL_BEAD_MASS
    assert np.all(-1 < vf / v0) and np.all(vf / v0 < (m_s - m_b) / (m_s + m_b))
    lane = jg.model.params.set_params(jg.presets.fig2(), {k: a[0] for k, a in axes.items()})
    sol = jg.simulate(lane, t_end, save_every=1e-6, dt=DT)
    assert vf[0] == pytest.approx(float(mine(sol)), rel=1e-12)


def test_save_load_round_trip(result, tmp_path):
    path = tmp_path / "s.npz"
    result.save(path)
    back = jg.load_sweep(path)
    assert back.axes == result.axes and back.grid == result.grid and back.units == result.units
    for a in result.axes:
        np.testing.assert_array_equal(back.coords[a], result.coords[a])
    for k in NAMES:
        assert back.observables[k].tobytes() == result.observables[k].tobytes()
    np.testing.assert_array_equal(back.result, result.result)
    assert back.metadata["setup"]["load"]["magnetic_force"] == 2.38  # a scenario document (jaxgran.io.scenario)
    with pytest.raises(ValueError, match=r"written as .nc .* or .npz"):
        result.save(tmp_path / "s.csv")


SHARDED = """
import os, sys, numpy as np, jax
jax.config.update("jax_enable_x64", True)
import jaxgran as jg
assert len(jax.devices()) == 2, jax.devices()
kw = dict(axes={"magnetic_force": np.linspace(0, 4, 6)}, observables=["peak_gauge_ptfe4", "energy_error"],
          t_end=3e-4, save_every=5e-6, dt=4e-8, progress_meter=jg.NoProgressMeter())
a = jg.sweep(jg.presets.fig2(), **kw)
b = jg.sweep(jg.presets.fig2(), devices=jax.devices()[:1], **kw)
assert a.metadata["devices"] == 2 and b.metadata["devices"] == 1
for k in a.observables:
    np.testing.assert_allclose(a.observables[k], b.observables[k], rtol=1e-14, atol=1e-18)
print("sharded ok")
"""


@pytest.mark.slow  # 8-30 s: run by .ci/run after the default suite
def test_sharded_over_two_cpu_devices_equals_one():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    p = subprocess.run([sys.executable, "-c", SHARDED], capture_output=True, text=True, env=env)
    assert p.returncode == 0 and "sharded ok" in p.stdout, p.stdout + p.stderr


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow  # ~10 s: run by .ci/run after the default suite
def test_two_processes_on_loopback_equal_one(tmp_path):
    out = tmp_path / "dist.npz"
    port = str(_free_port())
    env = dict(os.environ)
    env.pop("XLA_FLAGS", None)
    procs = [subprocess.Popen([sys.executable, str(TESTS / "distributed_worker.py"), port, "2", str(i), str(out)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
             for i in range(2)]
    logs = [p.communicate(timeout=300)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), "\n".join(logs)
    dist = jg.load_sweep(out)
    assert dist.metadata["processes"] == 2
    single = jg.sweep(jg.presets.fig2(), {"magnetic_force": np.linspace(0.0, 4.0, 5)},
                      ["peak_gauge_ptfe4", "energy_error"], 3e-4, save_every=5e-6, dt=4e-8, progress_meter=jg.NoProgressMeter())
    for k in single.observables:
        np.testing.assert_allclose(dist.observables[k], single.observables[k], **ULP)


FIG2 = jg.presets.fig2()
T = 2e-4


@pytest.mark.parametrize("kwargs, match", [
    ({"devices": []}, "devices must name at least one device"),
    ({"chunk_memory": float("nan")}, "chunk_memory must be a positive number of bytes"),
    ({"chunk_size": 0}, "chunk_size must be a positive integer"),
    ({"save_every": 0.0}, "save_every must be > 0"),
])
def test_sweep_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jg.sweep(FIG2, {"magnetic_force": [1.0]}, ["energy_error"], T, progress_meter=jg.NoProgressMeter(), **kwargs)


def test_axis_values_must_be_numbers():
    with pytest.raises(ValueError, match="axis 'magnetic_force': values must be numbers"):
        jg.sweep(FIG2, {"magnetic_force": ["a", "b"]}, ["energy_error"], T, progress_meter=jg.NoProgressMeter())


def test_a_single_observable_name_is_accepted():
    r = jg.sweep(FIG2, {"magnetic_force": [1.0]}, "energy_error", T, progress_meter=jg.NoProgressMeter())
    assert list(r.observables) == ["energy_error"]


def test_a_1024_lane_cpu_sweep_moves_its_bar_before_the_end(monkeypatch):
    """The real sweep driver at its default chunking, on one CPU device (a plain
    process's default), with the chunk program stubbed: the bar moves after every
    chunk, and there is more than one."""
    chunks = []

    def compiled(plan, devices):
        def run(part):
            n = jax.tree_util.tree_leaves(part)[0].shape[0]
            chunks.append(n)
            return {"reflected_fraction": np.zeros(n)}, np.zeros(n, np.int64)
        return run

    moves = []

    class Recording(jg.AbstractProgressMeter):
        """Records how far each step moves the meter."""

        def init(self, total, desc, unit="it", done=0.0):
            return [done]

        def step(self, state, done, note=None):
            if done != state[0]:
                moves.append(done - state[0])
            state[0] = done

        def close(self, state):
            pass

    monkeypatch.setattr(sweeps, "_compiled", compiled)
    res = jg.sweep(FIG2, {"magnetic_force": np.linspace(0.0, 5.0, 1024)}, "reflected_fraction", 1e-3,
                   progress_meter=Recording(), devices=jax.devices("cpu")[:1])
    assert res.shape == (1024,) and res.metadata["chunk_size"] < 1024
    assert len(chunks) >= 2 and moves == [min(res.metadata["chunk_size"], 1024 - i * res.metadata["chunk_size"])
                                          for i in range(len(chunks))]
    assert moves[0] < 1024  # a move before the end


def test_default_chunks_hold_about_two_seconds_of_cpu_work_per_device():
    """Whatever the device count, a default CPU chunk is at most ~2 s of estimated
    work per device (sweeps._CHUNK_WORK body-force evaluations), so the bar moves at
    least that often; on one device 1024 fig2 lanes of 1 ms take more than one chunk."""
    from jaxgran.integrate.solution import FIELDS
    from jaxgran.integrate.solve import make_config
    from jaxgran.integrate.solvers import DEFAULT_SOLVER
    from jaxgran.integrate.stepping import choose_dt_batch
    from jaxgran.model.params import lane, stack
    from jaxgran.observe.observables import resolve_many

    # the configuration sweep() builds for these lanes
    stacked = stack(FIG2, {"magnetic_force": np.linspace(0.0, 5.0, 1024)})
    obs = resolve_many(["reflected_fraction"])
    fields = tuple(f for f in FIELDS if any(f in o.fields for _, o in obs) or f == "energy_error")
    cfg = make_config(lane(stacked, 0), 1e-3, save_every=1e-6, fields=fields, dt=choose_dt_batch(stacked),
                      in_loop=sweeps._in_loop(None, obs, DEFAULT_SOLVER))
    per_lane = math.ceil(cfg.t_end / cfg.dt * (1 - 1e-9)) * sweeps._FORCE_EVALS[cfg.solver] * FIG2.n_bodies
    for n_dev in (1, 2, 4, 8, 16):
        chunk = sweeps._default_chunk(FIG2, cfg, 1024, n_dev, 2e9, "cpu")
        assert math.ceil(chunk / n_dev) * per_lane <= sweeps._CHUNK_WORK["cpu"], n_dev
    assert math.ceil(1024 / sweeps._default_chunk(FIG2, cfg, 1024, 1, 2e9, "cpu")) > 1


def test_a_huge_sweep_is_refused_before_stacking(no_solve, no_allocation):
    setup = steel_chain(6, 0.3)
    with pytest.raises(ValueError, match=r"stacked set-up of 100,000,000 lanes .*use fewer lanes"):
        jg.sweep(setup, {"striker.velocity": np.linspace(0.1, 1, 10_000), "striker.mass": np.linspace(1e-4, 1e-3, 10_000)})


def test_no_allocation_fails_a_sweep_when_it_builds_its_lanes(monkeypatch, no_allocation):
    """The `no_allocation` fixture of tests/conftest.py: a sweep of 1.1e7 lanes
    (the memory limit raised past it) fails when it builds its lanes' values."""
    monkeypatch.setattr(sweeps, "MEMORY_LIMIT", 1e15)
    with pytest.raises(AssertionError, match="an array of 11,000,000 elements was built"):
        jg.sweep(steel_chain(1, 0.3), {"striker.velocity": np.linspace(0.1, 1, 1100),
                                       "striker.mass": np.linspace(1e-4, 1e-3, 10_000)}, "energy_error", 1e-5)
