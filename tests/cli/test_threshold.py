"""`jaxgran threshold` (`jaxgran.cli.threshold`): the CLI's numbers are the
library's numbers (`jaxgran.find_threshold` and `jaxgran.switching_curve`
called here with the same arguments), its files hold them, and every bad input
is refused, naming its flag, before any simulation. SI units (N, m/s, s).

The searches run at a given --level with a coarse pass of 6 lanes, --tol
1e-3 N and one fixed --dt, so that every one-velocity run (and the curve's
coarse pass, 2 velocities x 3) reuses the same compiled programs and the whole
file stays near half a minute; the library's own accuracy is tested in
tests/workflows/test_threshold.py."""

import functools
import json
import re

import numpy as np
import pytest

import jaxgran as jg
from jaxgran import cli
from jaxgran.model import params
from jaxgran.workflows import refine as refine_mod
from jaxgran.workflows import threshold as threshold_mod

LEVEL, TOL, N_COARSE, DT = 0.3, 1e-3, 6, 6e-8
FAST = ("--level", str(LEVEL), "--tol", str(TOL), "--n-coarse", str(N_COARSE), "--dt", str(DT))
#: The curve's options: 2 velocities x 3 coarse lanes = the 6 lanes of one velocity's coarse pass.
CURVE = ("--level", str(LEVEL), "--tol", str(TOL), "--n-coarse", "3", "--dt", str(DT), "--bracket", "0:2")

#: The one-velocity line: value, derivative and solves (see cli.threshold.THRESHOLD_EPILOG).
LINE = re.compile(r"^threshold (?P<param>\S+) = (?P<value>\S+) (?P<unit>\S+)  d\((?P<obs>\S+)\)/d\((?P=param)\) = "
                  r"(?P<derivative>\S+) (?P<dunit>\S+)  solves (?P<solves>\d+)  level (?P<level>\S+)"
                  r"  velocity (?P<velocity>\S+) m/s$")
#: A switching-curve line, one per velocity.
CURVE_LINE = re.compile(r"^threshold (?P<param>\S+) = (?P<value>\S+) (?P<unit>\S+)  d\((?P<obs>\S+)\)/d\((?P=param)\) = "
                        r"(?P<derivative>\S+) (?P<dunit>\S+)  velocity (?P<velocity>\S+) m/s$")


def run(capsys, *args):
    """`jaxgran threshold ARGS` in this process (compiled programs are shared
    with the direct library calls): (exit status, stdout, stderr)."""
    capsys.readouterr()
    try:
        code = cli.main(["threshold", *args])
    except SystemExit as e:
        code = e.code
        if isinstance(code, str):  # what Python would print before exiting 1
            print(code, file=__import__("sys").stderr)
            code = 1
    out = capsys.readouterr()
    return code or 0, out.out, out.err


def no_simulation(monkeypatch):
    """Make any simulation of the search fail the test: checks must come first."""
    def boom(*a, **k):
        raise AssertionError("a simulation ran before the inputs were checked")

    monkeypatch.setattr(refine_mod, "sweep", boom)
    monkeypatch.setattr(refine_mod, "sensitivity", boom)


@pytest.fixture(scope="module")
def one_velocity(tmp_path_factory):
    """The CLI at fig2's own velocity (0.44 m/s), with its JSON, and
    find_threshold called directly with the same arguments."""
    path = tmp_path_factory.mktemp("thr") / "fig2.json"
    # capsys is function-scoped: capture by hand here
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(["threshold", "--preset", "fig2", *FAST, "--out", str(path)])
    direct = jg.find_threshold(jg.presets.get("fig2"), "reflected_fraction", LEVEL, "magnetic_force", (0.0, 5.0),
                               n_coarse=N_COARSE, tol=TOL, save_every=1e-6, dt=DT)
    return code, out.getvalue(), err.getvalue(), json.loads(path.read_text()), direct


def test_printed_threshold_is_find_thresholds(one_velocity):
    code, out, err, _, th = one_velocity
    assert code == 0 and err == "", err
    lines = out.splitlines()
    assert len(lines) == 2 and lines[1].startswith("wrote ")
    m = LINE.match(lines[0])
    assert m, lines[0]
    assert th.found, th.message
    assert m["param"] == "magnetic_force" and m["obs"] == "reflected_fraction"
    # units from the parameter table; the derivative's is the observable's (1) per N
    assert m["unit"] == params.resolve(jg.presets.get("fig2"), "magnetic_force").unit == "N"
    assert m["dunit"] == "1/N"
    # printed to enough digits to resolve the tolerance
    assert float(m["value"]) == pytest.approx(th.value, abs=TOL / 10)
    assert float(m["derivative"]) == pytest.approx(th.derivative, rel=1e-5)
    assert int(m["solves"]) == th.n_solves
    assert float(m["level"]) == LEVEL and float(m["velocity"]) == 0.44


def test_json_round_trips_the_same_numbers(one_velocity):
    _, _, _, doc, th = one_velocity
    assert doc["format"] == "jaxgran-threshold-1" and doc["found"] is True
    assert doc["value"] == th.value and doc["derivative"] == th.derivative  # same process: bit for bit
    assert doc["n_solves"] == th.n_solves and doc["iterations"] == th.iterations
    assert doc["level"] == LEVEL and doc["bracket"] == [0.0, 5.0] and doc["tolerance"] == TOL
    assert doc["final_bracket"] == list(th.bracket) and doc["message"] == th.message
    assert doc["param"] == "magnetic_force" and doc["unit"] == "N" and doc["derivative_unit"] == "1/N"
    assert doc["observable"] == "reflected_fraction" and doc["units"]["value"] == "N"
    assert doc["t_end"] == 6.5e-4 and doc["save_every"] == 1e-6 and doc["velocity"] == 0.44
    # --dt reached the refinement: its step is the largest <= DT that divides save_every
    assert doc["dt"] == th.dt == 1e-6 / np.ceil(1e-6 / DT - 1e-9)
    # the recorded set-up rebuilds the one searched
    setup, _ = jg.io.scenario.from_dict(doc["setup"])
    assert float(setup.striker.velocity) == 0.44 and setup.n_beads == jg.presets.get("fig2").n_beads


def test_derivative_agrees_with_the_final_bracket(one_velocity):
    """Independent of the forward-mode derivative: the observable at the two
    ends of the final bracket lies on either side of the level, and the
    secant through them has the derivative's sign."""
    _, _, _, doc, _ = one_velocity
    (a, b), (ra, rb) = doc["final_bracket"], doc["bracket_values"]
    assert a <= doc["value"] <= b
    assert (ra - LEVEL) * (rb - LEVEL) <= 0
    assert doc["derivative"] > 0 and (rb - ra) / (b - a) > 0  # more preload, more energy reflected


def test_velocity_flag_sets_the_velocity(capsys, tmp_path):
    """--velocity V is the set-up at V: the same number as find_threshold on
    set_params(setup, velocity=V)."""
    code, out, err = run(capsys, "--preset", "fig2", *FAST, "--velocity", "0.3")
    assert code == 0, err
    m = LINE.match(out.strip())
    assert m and float(m["velocity"]) == 0.3, out
    setup = params.set_params(jg.presets.get("fig2"), {"velocity": 0.3})
    th = jg.find_threshold(setup, level=LEVEL, n_coarse=N_COARSE, tol=TOL, dt=DT)
    assert float(m["value"]) == pytest.approx(th.value, abs=TOL / 10)
    assert int(m["solves"]) == th.n_solves


def test_not_found_is_reported_not_invented(capsys, tmp_path):
    """No crossing in the bracket: a 'not found' threshold line, the reason on
    stderr, exit 1, and a JSON that says so (no value)."""
    path = tmp_path / "nf.json"
    code, out, err = run(capsys, "--preset", "fig2", "--level", "0.99", "--bracket", "0:1", "--n-coarse",
                         str(N_COARSE), "--dt", str(DT), "--out", str(path))
    assert code == 1
    first = out.splitlines()[0]
    assert first.startswith("threshold magnetic_force not found in [0, 1] N  solves 6"), first
    assert "=" not in first  # no number printed as a threshold
    assert err.startswith("error: no crossing of level 0.99") and len(err.splitlines()) == 1
    doc = json.loads(path.read_text())
    assert doc["found"] is False and doc["value"] is None and doc["derivative"] is None
    assert "no crossing" in doc["message"]


@pytest.fixture(scope="module")
def curve_run(tmp_path_factory):
    import contextlib
    import io

    path = tmp_path_factory.mktemp("curve") / "curve.json"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(["threshold", "--preset", "fig2", *CURVE, "--velocity", "0.3", "--velocity", "0.44",
                         "--out", str(path)])
    curve = jg.switching_curve(jg.presets.get("fig2"), [0.3, 0.44], LEVEL, bracket=(0.0, 2.0),
                               observable="reflected_fraction", t_end=6.5e-4, n_coarse=3, tol=TOL, dt=DT)
    return code, out.getvalue(), err.getvalue(), path, curve


def test_switching_curve_lines_file_and_plot(curve_run, one_velocity):
    code, out, err, path, curve = curve_run
    assert code == 0 and err == "", err
    lines = out.splitlines()
    assert len(lines) == 5, out  # two thresholds, the fit, two files
    for j, v in enumerate((0.3, 0.44)):
        m = CURVE_LINE.match(lines[j])
        assert m and float(m["velocity"]) == v and m["unit"] == "N" and m["dunit"] == "1/N", lines[j]
        assert float(m["value"]) == pytest.approx(curve.thresholds[j], abs=TOL / 10)
        assert float(m["derivative"]) == pytest.approx(curve.derivative[j], rel=1e-5)
    assert lines[2].startswith("switching curve: 2 of 2 found  magnetic_force = ")
    assert f"solves {curve.n_solves}" in lines[2]
    doc = json.loads(path.read_text())
    assert doc["format"] == "jaxgran-switching-curve-1"
    assert doc["velocities"] == [0.3, 0.44] and doc["found"] == [True, True]
    assert doc["thresholds"] == curve.thresholds.tolist() and doc["n_solves"] == curve.n_solves
    assert doc["power_law"]["C"] == curve.power_law[0] and doc["power_law"]["exponent"] == curve.power_law[1]
    assert doc["units"]["thresholds"] == "N" and doc["units"]["velocities"] == "m/s"
    assert doc["level"] == LEVEL
    png = path.with_suffix(".png")
    assert doc["plot"] == str(png) and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the same threshold as one velocity alone, searched from another coarse
    # grid and bracket (agreement to the tolerance)
    assert abs(doc["thresholds"][1] - one_velocity[3]["value"]) < 2 * TOL


def test_comma_list_is_the_repeated_flag(capsys, tmp_path, curve_run):
    code, out, err = run(capsys, "--preset", "fig2", *CURVE, "--velocity", "0.3,0.44", "--out",
                         str(tmp_path / "c.json"), "--plot", str(tmp_path / "c.svg"))
    assert code == 0, err
    assert out.splitlines()[:3] == curve_run[1].splitlines()[:3]
    assert (tmp_path / "c.svg").read_text().lstrip().startswith("<?xml")


def test_scenario_run_table_is_honoured(monkeypatch, tmp_path, capsys):
    """dt, save_every and the solver of the [run] table reach the search (flags
    override); its t_end, a simulation's length, does not."""
    calls = []

    class Stop(Exception):
        pass

    real = threshold_mod.find_threshold

    @functools.wraps(real)  # the CLI reads its defaults from this signature
    def spy(*a, **k):
        calls.append(k)
        raise Stop

    monkeypatch.setattr(threshold_mod, "find_threshold", spy)
    toml = tmp_path / "fig2.toml"
    text = jg.io.scenario.dumps(jg.presets.get("fig2"), {"t_end": 1e-3, "save_every": 2e-6, "dt": 5e-8,
                                                       "solver": "verlet"})
    toml.write_text(text)
    with pytest.raises(Stop):
        cli.main(["threshold", str(toml)])
    opts = calls[-1]["options"]
    assert opts.save_every == 2e-6 and opts.dt == 5e-8 and opts.solver == "verlet"
    assert opts.t_end == 6.5e-4  # the [run] t_end is a simulation's length, not the search's
    with pytest.raises(Stop):
        cli.main(["threshold", str(toml), "--save-every", "1e-6", "--dt", "4e-8", "--t-end", "7e-4"])
    opts = calls[-1]["options"]
    assert opts.save_every == 1e-6 and opts.dt == 4e-8 and opts.t_end == 7e-4


@pytest.mark.parametrize("args,flag,words", [
    (("--bracket", "5:1"), "--bracket", "lo < hi"),
    (("--bracket", "1"), "--bracket", "expected LO:HI"),
    (("--bracket", "a:b"), "--bracket", "expected LO:HI"),
    (("--bracket", "0:inf"), "--bracket", "finite"),
    (("--bracket", "0:nan"), "--bracket", "finite"),
    (("--level", "nan"), "--level", "finite"),
    (("--level", "inf"), "--level", "finite"),
    (("--param", "nope"), "--param", "unknown parameter 'nope'; valid: gravity, magnetic_force"),
    (("--param", "striker.density"), "--param", "has no effect"),
    (("--velocity", "0"), "--velocity", "> 0 m/s"),
    (("--velocity=-0.4",), "--velocity", "> 0 m/s"),
    (("--velocity", "nan"), "--velocity", "finite"),
    (("--velocity", "fast"), "--velocity", "expected numbers in m/s"),
    (("--velocity", "0.3,0.3", "--level", "0.3"), "--velocity", "more than once"),
    (("--velocity", "0.3", "--velocity", "0.44"), "--level", "one level for all velocities"),
    (("--param", "velocity", "--velocity", "1"), "--velocity", "is the velocity"),
    (("--param", "velocity"), "--bracket", "bracket (0, 5): striker.velocity = 0 cannot be searched"),
    (("--param", "velocity", "--bracket", "0:2"), "--bracket", "striker.velocity must be > 0"),
    (("--observable", "nope"), "--observable", "unknown observable 'nope'"),
    (("--t-end", "5e-4"), "--t-end", "reads the run up to t = 0.0006 s"),
    (("--t-end", "-1"), "--t-end", "must be > 0"),
    (("--save-every", "1e-3"), "--save-every", "must be <= t_end"),
    (("--dt", "0"), "--dt", "must be > 0"),
    (("--tol", "0"), "--tol", "> 0"),
    (("--n-coarse", "1"), "--n-coarse", ">= 2"),
    (("--max-iter", "0"), "--max-iter", ">= 1"),
    (("--out", "x.txt"), "--out", ".json"),
    (("--plot", "x.png"), "--plot", "two or more velocities"),
    (("--velocity", "0.3,0.44", "--level", "0.3", "--plot", "x.txt"), "--plot", "extension '.txt'"),
])
def test_bad_input_is_refused_naming_the_flag(monkeypatch, capsys, tmp_path, args, flag, words):
    no_simulation(monkeypatch)
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "--preset", "fig2", *args)
    assert code == 2, (code, out, err)
    assert out == "" and len(err.splitlines()) == 1, err  # one line, no traceback
    assert err.startswith(f"error: {flag}") and words in err, err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_out_and_set_up_refusals(monkeypatch, capsys, tmp_path):
    no_simulation(monkeypatch)
    (tmp_path / "d.json").mkdir()
    code, _, err = run(capsys, "--preset", "fig2", "--out", str(tmp_path / "d.json"))
    assert code == 2 and err.startswith("error: --out:") and "is a directory" in err
    code, _, err = run(capsys)
    assert code == 2 and "give exactly one of --preset NAME or FILE.toml" in err
    code, _, err = run(capsys, "--preset", "fig9")
    assert code == 2 and "unknown preset 'fig9'" in err


def test_help_states_the_library_defaults(capsys):
    """The defaults written in --help (which must not import jax to be
    printed) are find_threshold's (its signature's, and its run options',
    T_END and SAVE_EVERY)."""
    import inspect

    with pytest.raises(SystemExit):
        cli.main(["threshold", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    d = {k: v.default for k, v in inspect.signature(jg.find_threshold).parameters.items()}
    d |= {"t_end": threshold_mod.T_END, "save_every": threshold_mod.SAVE_EVERY}

    def stated(flag):
        return re.search(rf"{flag} \S+ [^(]*\(default:? (?:\[run\] or )?([^)]+)\)", text)[1]

    assert float(stated("--t-end")) == d["t_end"] and float(stated("--tol")) == d["tol"]
    assert int(stated("--n-coarse")) == d["n_coarse"] and int(stated("--max-iter")) == d["max_iter"]
    assert float(stated("--save-every")) == d["save_every"]
    assert tuple(map(float, stated("--bracket").split(":"))) == d["bracket"]
    assert float(re.search(r"ends at --t-end \(default (\S+) s", text)[1]) == d["t_end"]  # the epilog


@pytest.mark.parametrize("num,den,want", [("1", "N", "1/N"), ("N", "N", "1"), ("1", "m/s", "1/(m/s)"),
                                          ("s", "N s/m", "s/(N s/m)"), ("N", "1", "N"), ("1", "1", "1")])
def test_derivative_units(num, den, want):
    assert cli.threshold._per_unit(num, den) == want


def _scenario(tmp_path, setup, name):
    path = tmp_path / name
    path.write_text(jg.io.scenario.dumps(setup))
    return str(path)


def test_velocity_with_a_drive_and_a_per_bead_param_are_refused_naming_the_flag(capsys, tmp_path, no_solve):
    """A drive prescribes the striker's motion (--velocity was a traceback);
    a per-bead leaf cannot be searched as one number (an IndexError after
    the coarse pass). Both exit 2 before any solve, writing nothing."""
    import equinox as eqx

    f = jg.presets.fig2()
    pushed = jg.Setup(jg.Striker(f.striker.mass, 0.0, f.striker.material, shape="flat"), f.segments, f.wall,
                      magnetic_force=f.magnetic_force, drives=(jg.Piston(0.05, 2e-5),))
    piston = _scenario(tmp_path, pushed, "piston.toml")
    assert 'kind = "piston"' in open(piston).read()
    common = ("--observable", "peak_gauge_steel8", "--t-end", "2e-4", "--n-coarse", "3")
    for velocity in ("0.3", "0.3,0.4"):
        code, out, err = run(capsys, piston, "--bracket", "0:3", "--velocity", velocity, "--level", "1", *common)
        assert (code, out) == (2, ""), (code, out, err)
        assert err == "error: --velocity: a drive prescribes the striker's motion; give no --velocity\n", err
    steel = f.segments[1]
    per_bead = eqx.tree_at(lambda s: s.segments[1].mass, f, np.full(steel.count, 4.5e-4))
    perbead = _scenario(tmp_path, per_bead, "perbead.toml")
    code, out, err = run(capsys, perbead, "--param", "steel.mass", "--bracket", "3e-4:6e-4", *common)
    assert (code, out) == (2, ""), (code, out, err)
    assert err == ("error: --param: param steel.mass holds one value per bead (20); search one bead, "
                   "steel.mass[k] (k = 0..19)\n"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["perbead.toml", "piston.toml"]


def test_tol_wider_than_the_bracket_and_an_adaptive_solver_are_refused(capsys, tmp_path, monkeypatch, no_solve):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "--preset", "fig2", "--bracket", "0:3", "--tol", "10")
    assert (code, out) == (2, "") and err == ("error: --tol: tol = 10 N is not below the width of the bracket "
                                              "(0, 3), 3 N: give a tol < 3 N\n"), err
    code, out, err = run(capsys, "--preset", "fig2", "--solver", "tsit5")
    assert (code, out) == (2, "") and err.startswith("error: --solver: the refinement's derivatives need a "
                                                     "fixed-step solver"), err
    assert list(tmp_path.iterdir()) == []


def test_a_parameter_without_effect_stops_after_the_coarse_pass(capsys, monkeypatch):
    """wall.E when the pulse never reaches the wall: the coarse values agree
    to rounding, and the search stops there (it ran 20 bisections on a zero
    derivative and ended 'not converged')."""
    def boom(*a, **k):
        raise AssertionError("a Newton iteration ran")

    monkeypatch.setattr(refine_mod, "sensitivity", boom)
    code, out, err = run(capsys, "--preset", "fig2", "--param", "wall.E", "--bracket", "1e11:3e11",
                         "--observable", "peak_gauge_steel8", "--t-end", "2e-4", "--n-coarse", "3")
    assert code == 1, (code, out, err)
    assert out.startswith("threshold wall.E not found in [1e+11, 3e+11] Pa  solves 3  level "), out
    assert re.fullmatch(r"error: the observable peak_gauge_steel8 does not vary over the bracket \[1e\+11, 3e\+11\] "
                        r"\(every coarse value is \S+(, within \S+)?\): the parameter has no effect on it here\n",
                        err), err
