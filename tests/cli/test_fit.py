"""`jaxgran fit` (`jaxgran.cli.fit`): the table it prints and the JSON and PNG
it writes for traces simulated here (the truth within 3 standard errors), a
scenario's [run] table with the flags over it, and bad arguments (a t_end that
does not cover the data among them) refused before any simulation, the fit's
solve stubbed to raise."""

import importlib
import json

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.cli import main

PAPER_GAUGES = ("steel:8", "steel:4", "ptfe:4", "ptfe:8")
NOISE = 0.05  # N, about what the paper's traces show on a ~15 N pulse
T_END = 4e-4  # s: every gauge has seen its first pulse (ptfe:8 at ~350 us)
TRUE_T0 = 20e-6  # s, the impact on the data's clock: 20 us of data before it


@pytest.fixture(scope="module")
def truth_run():
    """The data's generator: fig2 at a tenth of the default step (finer than the fit's quarter), saved
    every 0.125 us, so that the fit does not meet exactly its own discretisation."""
    setup = jg.presets.fig2()
    return jg.simulate(setup, T_END, save_every=0.125e-6, fields=("gauge",), dt=0.1 * jg.choose_dt(setup))


def measured(sol, spacing, seed, noise=NOISE, t0=TRUE_T0, gauges=PAPER_GAUGES):
    """Gauge readings sampled every `spacing` s on a clock on which the impact is at t0 (data start
    at 0, before it), off the save grid, with seeded Gaussian noise; the last gauge ends 10 us early
    and the second has a 20 us NaN gap, as measured columns do."""
    rng = np.random.default_rng(seed)
    t = 0.37 * spacing + np.arange(0.0, T_END + t0 - spacing, spacing)
    cols = {"t": t}
    for g in gauges:
        clean = np.interp(t - t0, np.asarray(sol.ts), np.asarray(sol.gauge_at(jg.io.traces.gauge_body(sol.setup, g))))
        cols[g] = clean + noise * rng.standard_normal(t.size)
    cols[gauges[1]][(t >= 100e-6) & (t < 120e-6)] = np.nan
    cols[gauges[-1]] = cols[gauges[-1]][: np.searchsorted(t, t[-1] - 10e-6)]
    return cols


def _cli(*argv):
    from jaxgran.cli import main

    return main(list(argv))


def test_cli_refuses_bad_arguments_before_any_work(tmp_path):
    data = tmp_path / "d.csv"
    data.write_text("t,steel:8\n0,2.4\n1e-6,2.5\n2e-6,2.6\n")
    (tmp_path / "dir.json").mkdir()
    base = ["fit", "--preset", "fig2", "--data", str(data)]
    cases = [
        ([], "give at least one --param"),
        (["--param", "ptfe.E"], "expected NAME=LO:HI"),
        (["--param", "ptfe.E=1e9"], "expected NAME=LO:HI"),
        (["--param", "ptfe.E=a:b"], "expected NAME=LO:HI"),
        (["--param", "ptfe.E=2e9:1e9"], "LO must be < HI"),
        (["--param", "velocity=0.1:1", "--param", "velocity=0.2:2"], "given more than once"),
        (["--param", "velocity=0.5:1"], r"the set-up's value 0.44 lies outside 0.5:1.0; .*velocity=0.5:1.0:START"),
        (["--param", "velocity=0.1:1", "--out", str(tmp_path / "fit.txt")], "written as .json"),
        (["--param", "velocity=0.1:1", "--out", str(tmp_path / "dir.json")], "is a directory"),
        (["--param", "velocity=0.1:1", "--plot", str(tmp_path / "fit.gif")], "--plot: .*cannot write a figure"),
        (["--param", "ptfe.G=1:2"], "unknown parameter 'ptfe.G'"),
        (["--param", "velocity=0.1:1", "--gauges", "ptfe:4"], r"\['ptfe:4'\] have no column"),
    ]
    for extra, match in cases:
        with pytest.raises(SystemExit, match=match):
            _cli(*base, *extra)
    with pytest.raises(SystemExit, match="--data: .*no such file"):
        _cli("fit", "--preset", "fig2", "--data", str(tmp_path / "none.csv"), "--param", "velocity=0.1:1")


@pytest.mark.slow  # ~20 s: one compiled fit
def test_cli_fit_prints_the_table_and_writes_json_and_png(truth_run, tmp_path, capsys):
    """jaxgran fit on traces whose impact is at 20 us on their clock (--t0 given), with the noise given:
    the table of estimate +- standard error, the residual RMS per gauge and the solves; FIT.json with
    estimates, stderr, correlation, rms_residual, n_solves and converged; FIT.png."""
    path = tmp_path / "traces.csv"
    jg.io.traces.write_traces(path, measured(truth_run, 1e-6, seed=11))
    out, plot = tmp_path / "fit.json", tmp_path / "fit.png"
    rc = _cli("fit", "--preset", "fig2", "--data", str(path), "--param", "ptfe.E=0.5e9:3e9:1.9e9",
              "--param", "velocity=0.2:0.8:0.57", "--t0", str(TRUE_T0), "--noise", str(NOISE),
              "--gauges", "steel:8,steel:4,ptfe:4", "--out", str(out), "--plot", str(plot))
    text = capsys.readouterr().out
    assert rc == 0, text
    for needle in ("ptfe.E", "velocity", "+-", "RMS residual (N)", "steel:8", "ptfe:4", "solves:",
                   "converged: yes", "noise given; chi2"):
        assert needle in text, (needle, text)
    assert "ptfe:8" not in text.split("correlation:")[1]  # not among the gauges fitted
    d = json.loads(out.read_text())
    for key in ("estimates", "stderr", "correlation", "rms_residual", "n_solves", "converged"):
        assert key in d
    assert d["converged"] and set(d["rms_residual"]) == {"steel:8", "steel:4", "ptfe:4"}
    for name, true in (("ptfe.E", 1.46e9), ("velocity", 0.44)):
        assert abs(d["estimates"][name] - true) < 3 * d["stderr"][name], (name, d)
    assert plot.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


FIG2 = jg.presets.fig2()
fit_mod = importlib.import_module("jaxgran.workflows.fit")


class Stop(Exception):
    """Raised by a stub where the work would start."""


def _work_started(*args, **kwargs):
    raise AssertionError("the work started before the refusal")


def _toml(tmp_path, run, name="s.toml"):
    path = tmp_path / name
    path.write_text(jg.io.scenario.dumps(FIG2, run))
    return path


def _traces():
    """90 flat readings, every 1 us from 10 us on; ptfe:4 only from 50 us on (NaN before)."""
    t = 1e-5 + 1e-6 * np.arange(90)
    return {"t": t, "steel:8": np.full(t.size, 2.4), "ptfe:4": np.where(t < 5e-5, np.nan, 2.5)}


def test_fit_cli_refuses_a_t_end_that_does_not_cover_the_data(monkeypatch, tmp_path):
    monkeypatch.setattr(fit_mod, "_run", _work_started)
    csv = tmp_path / "traces.csv"
    jg.io.traces.write_traces(csv, _traces())
    out = tmp_path / "fit.json"
    args = ["fit", "--preset", "fig2", "--data", str(csv), "--param", "velocity=0.3:0.6", "--out", str(out)]
    with pytest.raises(SystemExit, match=r"^error: t_end = 5e-06 s does not cover the data"):
        main([*args, "--t-end", "5e-6"])
    assert not out.exists()


def test_fit_takes_a_scenario_files_run_table_and_the_flags_override_it(monkeypatch, tmp_path):
    """A preset's run defaults are its figure's (the fit's times come from the
    data); a scenario file's [run] table is the user's, as in every command."""
    calls = []

    def spy(*args, **kwargs):
        calls.append(kwargs)
        raise Stop

    monkeypatch.setattr(fit_mod, "fit", spy)
    csv = tmp_path / "traces.csv"
    jg.io.traces.write_traces(csv, _traces())
    toml = _toml(tmp_path, {"t_end": 9e-5, "save_every": 2e-6, "solver": "verlet", "dt": 5e-8})
    args = ["fit", str(toml), "--data", str(csv), "--param", "velocity=0.3:0.6", "--out", str(tmp_path / "f.json")]
    pick = lambda: {k: getattr(calls[-1]["options"], k) for k in ("t_end", "save_every", "solver", "dt")}  # noqa: E731
    with pytest.raises(Stop):
        main(args)
    assert pick() == {"t_end": 9e-5, "save_every": 2e-6, "solver": "verlet", "dt": 5e-8}
    with pytest.raises(Stop):
        main([*args, "--t-end", "8e-5", "--save-every", "1e-6"])
    assert pick() == {"t_end": 8e-5, "save_every": 1e-6, "solver": "verlet", "dt": 5e-8}
    with pytest.raises(Stop):
        main([*args, "--accuracy", "1e-3"])  # accuracy chooses the step: the table's dt yields
    assert pick()["dt"] is None and calls[-1]["options"].accuracy is not None
    with pytest.raises(Stop):  # a preset: the data decide t_end, the default save interval stays
        main(["fit", "--preset", "fig2", *args[2:]])
    assert {k: pick()[k] for k in ("t_end", "save_every", "dt")} == {"t_end": None, "save_every": None, "dt": None}


def test_a_t0_outside_the_fitted_range_and_a_seed_without_starts_are_refused(tmp_path, capsys):
    data = tmp_path / "d.csv"
    data.write_text("t,steel:8\n0,2.4\n1e-6,2.5\n2e-6,2.6\n")
    base = ["fit", "--preset", "fig2", "--data", str(data), "--param", "velocity=0.3:0.6"]
    with pytest.raises(SystemExit, match=r"--t0 5e-06 lies outside --param t0=-1e-06:1e-06"):
        main(base + ["--param", "t0=-1e-6:1e-6", "--t0", "5e-6", "--out", str(tmp_path / "f.json")])
    with pytest.raises(SystemExit, match="--seed places the starts after the first, and --starts is 1"):
        main(base + ["--seed", "7", "--out", str(tmp_path / "f.json")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.csv"]


def test_a_per_bead_array_is_refused_naming_one_bead(tmp_path):
    from jaxgran.io import scenario

    s = jg.presets.fig2()
    steel = s.segments[1]
    per_bead = jg.Setup(s.striker, [s.segments[0], jg.Segment(steel.material, steel.count, steel.diameter,
                                                              np.full(steel.count, 0.45e-3), name=steel.name),
                                    *s.segments[2:]], s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force,
                        interface=s.interface)
    toml = tmp_path / "perbead.toml"
    toml.write_text(scenario.dumps(per_bead))
    data = tmp_path / "d.csv"
    data.write_text("t,steel:8\n0,2.4\n1e-6,2.5\n2e-6,2.6\n")
    with pytest.raises(SystemExit, match=rf"--param steel.mass holds one value per bead \({steel.count}\): fit one of "
                                         r"them, steel.mass\[k\]"):
        main(["fit", str(toml), "--data", str(data), "--param", "steel.mass=3e-4:6e-4", "--out",
              str(tmp_path / "f.json")])
