"""Bad inputs are refused before any work, with a message that names them
(examples from the product's bad-input probe)."""

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.cli import main

FIG2 = jg.presets.fig2()
T = 2e-4


@pytest.mark.parametrize("kwargs, match", [
    ({"devices": []}, "devices must name at least one device"),
    ({"memory_budget": float("nan")}, "memory_budget must be a positive number of bytes"),
    ({"chunk_size": 0}, "chunk_size must be a positive integer"),
    ({"save_every": 0.0}, "save_every must be > 0"),
])
def test_sweep_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jg.sweep(FIG2, {"magnetic_force": [1.0]}, ["energy_error"], T, progress=False, **kwargs)


def test_axis_values_must_be_numbers():
    with pytest.raises(ValueError, match="axis 'magnetic_force': values must be numbers"):
        jg.sweep(FIG2, {"magnetic_force": ["a", "b"]}, ["energy_error"], T, progress=False)


def test_a_single_observable_name_is_accepted():
    r = jg.sweep(FIG2, {"magnetic_force": [1.0]}, "energy_error", T, progress=False)
    assert list(r.observables) == ["energy_error"]


def test_max_steps_must_be_a_positive_integer():
    with pytest.raises(ValueError, match="max_steps must be a positive integer, got -5"):
        jg.simulate(FIG2, T, max_steps=-5, solver="tsit5")


@pytest.mark.parametrize("kwargs, match", [
    ({"level": float("nan")}, "level must be finite"),
    ({"bracket": (0.0, float("inf"))}, r"bracket must be finite with lo < hi, got \(0.0, inf\)"),
    ({"bracket": (1.0, 1.0)}, "lo < hi"),
])
def test_threshold_inputs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jg.find_threshold(FIG2, **kwargs)


def test_load_sweep_on_broken_or_foreign_files(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, metadata=np.asarray("{not json"))
    with pytest.raises(ValueError, match="metadata entry is not valid JSON"):
        jg.load_sweep(bad)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(ValueError, match="not a readable .npz file"):
        jg.load_sweep(junk)


def test_cli_uses_the_run_table_and_refuses_save_every_zero(tmp_path):
    """`jaxgran sweep FILE.toml` takes dt, solver and save_every from [run];
    flags override them; `--save-every 0` is refused, as simulate refuses it."""
    toml = tmp_path / "s.toml"
    toml.write_text(jg.scenario.dumps(FIG2, {"t_end": T, "save_every": 2e-5, "solver": "verlet", "dt": 4e-8}))
    out = tmp_path / "s.npz"
    assert main(["sweep", str(toml), "--axis", "magnetic_force=1,2", "--observable", "energy_error",
                 "--out", str(out)]) == 0
    meta = jg.load_sweep(out).metadata
    assert meta["solver"] == "verlet" and meta["save_every"] == 2e-5 and meta["dt"] == pytest.approx(4e-8)
    assert meta["t_end"] == T
    with pytest.raises(SystemExit, match="save_every must be > 0"):
        main(["sweep", str(toml), "--axis", "magnetic_force=1,2", "--observable", "energy_error", "--save-every", "0",
              "--out", str(out)])
    with pytest.raises(SystemExit, match="a run is written as .nc"):
        main(["simulate", str(toml), "--out", str(tmp_path / "run.csv")])
