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


@pytest.mark.parametrize("spec", ["magnetic_force=0:1:2.5", "magnetic_force=0:x:3", "magnetic_force=0:1",
                                  "magnetic_force=0,abc", "magnetic_force="])
def test_a_malformed_cli_axis_names_the_flag_and_its_form(spec, tmp_path):
    """A NUM that is not an integer was reported as int()'s own message."""
    with pytest.raises(SystemExit, match=rf"^error: --axis '{spec}': expected NAME=START:STOP:NUM or NAME=V1,V2"):
        main(["sweep", "--preset", "fig2", "--axis", spec, "--out", str(tmp_path / "s.nc")])
    assert list(tmp_path.iterdir()) == []


def test_a_single_observable_name_is_accepted():
    r = jg.sweep(FIG2, {"magnetic_force": [1.0]}, "energy_error", T, progress_meter=jg.NoProgressMeter())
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
    toml.write_text(jg.io.scenario.dumps(FIG2, {"t_end": T, "save_every": 2e-5, "solver": "verlet", "dt": 4e-8}))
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


def test_shapes_that_cannot_be_right_are_refused():
    """Per-bead values only where a segment allows them; one value elsewhere."""
    from jaxgran.model.materials import Material, ss316

    seg = FIG2.segments
    with pytest.raises(ValueError, match="has no effect for shape='flat'"):
        jg.Striker(4.7e-4, 0.44, ss316(), shape="flat", diameter=5e-3)
    with pytest.raises(ValueError, match="striker.E must be one value"):
        jg.Setup(jg.Striker(4.7e-4, 0.44, Material([3e11, 3e11, 3e11], 0.2, 3900.0)), seg, FIG2.wall)
    with pytest.raises(ValueError, match="wall.E must be one value"):
        jg.Setup(FIG2.striker, seg, jg.Wall(Material([2e11, 2e11], 0.3, 8000.0)))
    three = jg.Segment(Material(2e11, [0.3, 0.3, 0.3], 8000.0), 3, 4.76e-3)
    with pytest.raises(ValueError, match="custom.nu must be one value"):
        jg.Setup(FIG2.striker, [three], FIG2.wall)
    bad = jg.Setup(FIG2.striker, seg, FIG2.wall, interface=2)
    bad = __import__("equinox").tree_at(lambda s: s.gravity, bad, np.array([9.81, 9.81]))
    with pytest.raises(ValueError, match="gravity must be one value, got shape"):
        jg.simulate(bad, T)


def test_sensitivity_inputs():
    with pytest.raises(ValueError, match="params must be a parameter name or a sequence"):
        jg.sensitivity(FIG2, "energy_error", 123, T)
    with pytest.raises(ValueError, match="at must be a dict"):
        jg.sensitivity(FIG2, "energy_error", "velocity", T, at=[0.3])
    with pytest.raises(ValueError, match=r"at\['velocity'\] is empty"):
        jg.sensitivity(FIG2, "energy_error", "velocity", T, at={"velocity": []})


@pytest.mark.slow  # moved with the default suite at 4 min 45 s; .ci/run still runs it
def test_whole_per_bead_derivative_has_one_entry_per_bead():
    """d/d(steel.mass) of a segment whose mass is one value is still one
    derivative per bead (whose sum is the derivative of the common value)."""
    obs = jg.observe.observables.PeakGauge(("ptfe", 4, False))
    s = jg.sensitivity(FIG2, obs, "steel.mass", T, mode="reverse")
    one = jg.sensitivity(FIG2, obs, "steel.mass[0]", T, dt=s.dt)
    g = np.asarray(s.gradient["steel.mass"])
    assert g.shape == (20,) and g[0] == pytest.approx(float(one.gradient["steel.mass[0]"]), rel=1e-8)


def test_output_path_checked_before_the_work(tmp_path):
    (tmp_path / "d.npz").mkdir()
    with pytest.raises(SystemExit, match="is a directory"):
        main(["simulate", "--preset", "fig2", "--t-end", str(T), "--out", str(tmp_path / "d.npz")])
    (tmp_path / "f").write_text("")
    with pytest.raises(SystemExit, match="is a file, not a directory"):
        main(["simulate", "--preset", "fig2", "--t-end", str(T), "--out", str(tmp_path / "f" / "sub" / "x.npz")])


def test_a_refused_run_leaves_no_new_directory(tmp_path):
    # the early check of --out creates nothing: the missing directory is made by the write
    with pytest.raises(SystemExit, match="t_end must be finite"):
        main(["simulate", "--preset", "fig2", "--t-end", "nan", "--out", str(tmp_path / "newdir" / "run.npz")])
    with pytest.raises(SystemExit, match="unknown parameter 'nope'"):
        main(["sweep", "--preset", "fig2", "--axis", "nope=1,2", "--out", str(tmp_path / "newdir" / "s.npz")])
    assert not (tmp_path / "newdir").exists()


def test_reproduce_refuses_a_file_as_its_output_directory(tmp_path):
    (tmp_path / "rep").write_text("")
    with pytest.raises(SystemExit, match="is a file; reproduce writes a directory"):
        main(["reproduce", "--fast", "--only", "fig2", "--out", str(tmp_path / "rep")])


def test_duplicated_toml_key_is_quoted():
    text = jg.io.scenario.dumps(FIG2).replace("[striker]\n", "[striker]\nmass = 1e-3\n", 1)
    with pytest.raises(jg.io.scenario.ScenarioError, match=r"Cannot overwrite a value .*: `mass = .*` \(a key given twice\?\)"):
        jg.io.scenario.loads(text)


def test_plot_a_run_and_refuse_foreign_files(tmp_path, capsys):
    """`jaxgran plot` draws a run's gauge traces (.npz or .nc), and says what
    a foreign, empty or truncated file is and what it expected."""
    for ext in (".npz", ".nc"):
        run = tmp_path / f"run{ext}"
        assert main(["simulate", "--preset", "fig2", "--t-end", str(T), "--out", str(run)]) == 0
        png = tmp_path / f"run{ext}.png"
        assert main(["plot", str(run), "--out", str(png)]) == 0
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name, content in (("empty.npz", b""), ("cut.nc", b"\x89HDF\r\n"), ("notes.npz", b"hello")):
        f = tmp_path / name
        f.write_bytes(content)
        with pytest.raises(SystemExit, match=f"{name}: .*expected a jaxgran sweep or run"):
            main(["plot", str(f)])
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, x=np.arange(3))
    with pytest.raises(SystemExit, match="neither a jaxgran sweep nor a run"):
        main(["plot", str(foreign)])


@pytest.mark.slow  # a real SIGINT to a running sweep: ~10 s, run by .ci/run after the default suite
def test_ctrl_c_exits_130_with_one_line(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "s.npz"
    p = subprocess.Popen([sys.executable, "-m", "jaxgran", "sweep", "--preset", "fig2", "--axis",
                          "magnetic_force=0:5:4000", "--chunk-size", "2", "--observable", "energy_error",
                          "--t-end", "2e-4", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    time.sleep(6)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err[-2000:]
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("jaxgran: interrupted")
    assert not out.exists()


# ---- messages that name the argument (issue: clean failures) -----------------------------


def _viscoelastic_fig2():
    base = jg.presets.fig2()
    return jg.Setup(base.striker, base.segments, base.wall, dissipation=jg.Viscoelastic(1.0))


@pytest.mark.parametrize("make, match", [
    (lambda: jg.Segment(jg.materials.ss316(), 3, 4.76e-3, ["a", "b", "c"]), r"Segment 'ss316': mass must be a number"),
    (lambda: jg.Striker(None, 0.44, jg.materials.ss316()), "Striker.mass must be a number"),
    (lambda: jg.Material("hard", 0.3, 7800.0), "Material 'custom': E must be a number"),
    (lambda: jg.presets.tapered(jg.materials.ss316(), 5, 4.76e-3, "abc"), "ratio must be a number"),
    (lambda: jg.presets.tapered(jg.materials.ss316(), 2000, 4.76e-3, 0.9), "last bead's diameter"),
    (lambda: jg.sweep(jg.presets.fig2(), {"forces": [0.0, 1.0]}, ["energy_error"], 1e-5),
     r"for one bead give forces\[k\]"),
    (lambda: jg.sweep(jg.presets.fig2(), {"magnetic_force": [0.0, None]}, ["energy_error"], 1e-5),
     "values must be numbers"),
    (lambda: jg.simulate(jg.presets.fig2(), 1e-5, save_every=1e-6, dt=3e-6), "exceeds save_every"),
    (lambda: jg.model.params.resolve(_viscoelastic_fig2(), "damping"),
     "belongs to the LinearDashpot dissipation, but this set-up's is Viscoelastic, whose coefficients are eta"),
])
def test_messages_name_the_argument(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_whitespace_inside_a_parameter_name_is_ignored():
    s = jg.presets.fig2()
    assert jg.model.params.resolve(s, " steel.mass [3] ").name == "steel.mass[3]"


def test_a_keyword_that_is_no_option_is_refused_naming_it():
    """memory_budget, chunk_memory's name before 0.1.0, is gone: it is refused by
    name (not swallowed), as is any keyword that is no run option."""
    s = jg.presets.fig2()
    with pytest.raises(TypeError, match=r"unknown run option\(s\) \['memory_budget'\]"):
        jg.sweep(s, {"magnetic_force": [1.0]}, ["reflected_fraction"], 6.2e-4, memory_budget=1e9)
    with pytest.raises(ValueError, match="chunk_memory must be a positive number of bytes"):
        jg.sweep(s, {"magnetic_force": [1.0]}, ["reflected_fraction"], 6.2e-4, chunk_memory=float("nan"))


@pytest.mark.parametrize("argv, flag", [
    (["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:3:1000000000"], "--axis magnetic_force: NUM"),
    (["threshold", "--preset", "fig2", "--n-coarse", "1000000000"], "n_coarse x lanes"),
    (["optimise", "--preset", "fig2", "--objective", "reflected_fraction", "--param", "magnetic_force=0:3",
      "--out", "o.json", "--starts", "1000000000"], "starts"),
])
def test_a_billion_lanes_is_refused_before_anything_is_built(argv, flag, tmp_path, monkeypatch, capsys):
    # each of these once grew past 6 GB before any message (the probe's cases 2.16, 2.18, 2.19)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        code = main(argv)
        raise SystemExit(code)
    text = str(e.value.code) + capsys.readouterr().err
    assert flag in text and "MEMORY_LIMIT" in text
