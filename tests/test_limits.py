"""Issue 13, sections 2 and 3: runs that would hang or exhaust memory are
refused before any compiling, large ones say so first, and results whose
final write fails are kept in a recovery file."""

import time

import numpy as np
import pytest

import jaxgran as jg
from jaxgran import cli
from jaxgran.integrate import estimate
from jaxgran.io import results, scenario
from jaxgran.workflows import checkpoint as checkpoint_mod
from jaxgran.workflows import sweep as sweeps
from jaxgran.integrate.solve import make_config

from helpers import steel_chain


def _fig2_toml(tmp_path, **replace):
    text = scenario.dumps(jg.presets.get("fig2"), jg.presets.run_defaults("fig2"))
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "s.toml"
    path.write_text(text)
    return str(path)


def test_tiny_dt_is_refused_at_once():
    setup = jg.presets.get("fig2")
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"1e\+12 fixed steps.*raise dt, lower t_end, or pass max_steps"):
        jg.simulate(setup, 1e-3, dt=1e-15)
    assert time.perf_counter() - t0 < 1.0
    # a larger max_steps is the stated way past the limit: the config is made (not run here)
    cfg = make_config(setup, 1e-3, dt=1e-15, max_steps=10**12)
    assert cfg.substeps * (cfg.n_saves - 1) == 10**12


def test_a_fixed_step_run_longer_than_max_steps_is_refused_not_run():
    """The fixed step count is known before the run: (t_end / save_every) x
    ceil(save_every / dt) = 1000 x 1e9 here. max_steps = 100 does not cap the
    run at 100 saves of 1e9 steps each (hours), it refuses it at once."""
    setup = jg.presets.get("fig2")
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"needs 1e\+12 fixed steps .*more than max_steps = 100 .*max_steps >= 1e\+12"):
        jg.simulate(setup, 1e-3, dt=1e-15, max_steps=100)
    assert time.perf_counter() - t0 < 1.0
    cfg = make_config(setup, 1e-3, dt=1e-7, max_steps=10_000)  # exactly 1000 x 10 steps: allowed
    assert cfg.substeps * (cfg.n_saves - 1) == 10_000
    with pytest.raises(ValueError, match="more than max_steps = 9,999"):
        make_config(setup, 1e-3, dt=1e-7, max_steps=9_999)


def test_tiny_dt_is_refused_by_the_cli(tmp_path, capsys):
    path = _fig2_toml(tmp_path, **{"save_every = 1e-06": "save_every = 1e-06\ndt = 1e-15"})
    t0 = time.perf_counter()
    with pytest.raises(SystemExit, match=r"^error: this run needs 1e\+12 fixed steps"):
        cli.main(["simulate", path, "--out", str(tmp_path / "r.npz")])
    assert time.perf_counter() - t0 < 1.0
    assert not (tmp_path / "r.npz").exists()


def test_a_billion_beads_are_refused_without_allocating(tmp_path):
    path = _fig2_toml(tmp_path, **{"count = 20": "count = 1000000000"})
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"1,000,000,022 beads .*steel: 1,000,000,000.*check the segments' counts"):
        scenario.load(path)
    with pytest.raises(SystemExit, match="^error: .*more than the limit of 1,000,000"):
        cli.main(["simulate", path, "--out", str(tmp_path / "r.npz")])
    assert time.perf_counter() - t0 < 1.0  # 8 GB of zeros would take far longer (or fail)


def test_t_end_one_second_prints_an_estimate_first(monkeypatch, tmp_path, capsys):
    """t_end = 1.0 (a slip for 1 ms) on fig2: 4e6 steps and 2.1 GB of saves,
    under the limits, so it runs, but the CLI says so before it starts. The run
    itself is stubbed here: the note must come before any solving."""
    path = _fig2_toml(tmp_path, **{"t_end = 0.001": "t_end = 1.0"})

    class Stop(Exception):
        pass

    def no_run(*a, **k):
        raise Stop

    monkeypatch.setattr(jg.integrate.simulate, "simulate", no_run)
    with pytest.raises(Stop):
        cli.main(["simulate", path, "--out", str(tmp_path / "r.npz")])
    err = capsys.readouterr().err
    assert "jaxgran: large run: estimate: 4,000,000 steps x 43 bodies, saves 2.12 GB per run" in err
    # ten times longer passes the 4 GB limit of the saves: refused, saying what to change
    with pytest.raises(ValueError, match=r"save 21.2 GB .*raise save_every, lower t_end"):
        make_config(jg.presets.get("fig2"), 10.0, save_every=1e-6)
    make_config(jg.presets.get("fig2"), 10.0, save_every=1e-6, memory_limit=3e10)  # explicitly beyond


@pytest.mark.parametrize("solver", ["verlet", "pefrl"])
def test_the_estimate_matches_a_real_run(solver):
    setup = steel_chain(6, 0.3)
    cfg = make_config(setup, 1e-4, save_every=1e-5, solver=solver)
    est = estimate.estimate(setup, cfg)
    sol = jg.simulate(setup, 1e-4, save_every=1e-5, solver=solver, throw=False)
    assert est.steps == int(sol.n_steps) * cfg.substeps
    assert est.force_evals == est.steps * estimate.FORCE_EVALS[solver]
    assert est.saved_bytes == sum(np.asarray(v).nbytes for v in sol.fields.values())
    assert est.n_bodies == setup.n_bodies and est.n_saves == len(sol.ts)
    assert est.output_bytes == est.saved_bytes + np.asarray(sol.ts).nbytes
    assert not est.large
    assert str(est).startswith(f"estimate: {est.steps:,} steps x 7 bodies, saves ")


def test_a_huge_sweep_is_refused_before_stacking():
    setup = steel_chain(6, 0.3)
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"stacked set-up of 100,000,000 lanes .*use fewer lanes"):
        jg.sweep(setup, {"striker.velocity": np.linspace(0.1, 1, 10_000), "striker.mass": np.linspace(1e-4, 1e-3, 10_000)})
    assert time.perf_counter() - t0 < 1.0


def _fail_first_write(monkeypatch, module, name):
    real = getattr(module, name)
    calls = []

    def flaky(path, *a, **k):
        calls.append(str(path))
        if len(calls) == 1:
            raise PermissionError(13, "Permission denied", str(path))
        return real(path, *a, **k)

    monkeypatch.setattr(module, name, flaky)
    return calls


def test_a_failed_run_write_is_recovered(monkeypatch, tmp_path, capsys):
    path = _fig2_toml(tmp_path, **{"t_end = 0.001": "t_end = 5e-05"})
    out = tmp_path / "r.npz"
    calls = _fail_first_write(monkeypatch, results, "save_solution")
    with pytest.raises(SystemExit, match=r"^error: cannot write .*r\.npz \(Permission denied\); the results are in "):
        cli.main(["simulate", path, "--out", str(out)])
    assert not out.exists()
    recovered = calls[1]
    assert recovered == str(tmp_path / f"r.recovered-{__import__('os').getpid()}.npz")
    arrays, meta = jg.io.files.read_npz(recovered)
    assert arrays["u"].shape == (51, 43) and meta["run"]["t_end"] == 5e-05


def test_a_failed_sweep_write_is_recovered_and_the_chunks_kept(monkeypatch, tmp_path):
    path = _fig2_toml(tmp_path, **{"t_end = 0.001": "t_end = 0.0006", "save_every = 1e-06": "save_every = 1e-05"})
    out = tmp_path / "s.npz"
    real = sweeps.SweepResult._write
    calls = []

    def flaky(self, p):
        calls.append(p)
        if len(calls) == 1:
            raise OSError(28, "No space left on device", p)
        return real(self, p)

    monkeypatch.setattr(sweeps.SweepResult, "_write", flaky)
    ckpt = checkpoint_mod.default_checkpoint(out)
    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", path, "--axis", "striker.velocity=0.2,0.4", "--out", str(out), "--quiet"])
    msg = str(e.value)
    assert msg.startswith(f"error: cannot write {out} (No space left on device); the results are in {calls[1]}")
    assert f"the finished chunks are kept in {ckpt}: rerun the same command with --resume" in msg
    res = sweeps.load_sweep(calls[1])
    assert res.shape == (2,) and checkpoint_mod.checkpoint_chunks(ckpt) >= 1
    # the resume rebuilds the result from the chunks and then removes them
    monkeypatch.setattr(sweeps.SweepResult, "_write", real)
    assert cli.main(["sweep", path, "--axis", "striker.velocity=0.2,0.4", "--out", str(out), "--quiet",
                     "--resume"]) == 0
    np.testing.assert_array_equal(sweeps.load_sweep(out).observables["reflected_fraction"],
                                  res.observables["reflected_fraction"])
    assert checkpoint_mod.checkpoint_chunks(ckpt) == 0
