"""`jaxgran.workflows.continuation`, the global strategy of `fit`: windows read
from the data, Latin-hypercube starts, and fits on traces that jaxgran did not
make (tests/reference_column.py: numpy and scipy DOP853).

The data: the fig2 column with the PTFE modulus 30 % above and the striker
speed 15 % below the set-up's values, four gauges over 1 ms every 1 us, with
seeded Gaussian noise of 1 % of each gauge's peak. Fitted over the whole
trace from the set-up's values, LM stops in a local minimum (E 33 % low, v 11 %
high: the late arrivals are off by an oscillation) and its verdict says so; the
default continuation recovers both."""

import math

import numpy as np
import pytest
from reference_column import Column

import jaxgran as jg
from jaxgran.workflows import continuation
from jaxgran.workflows.fit import FitWarning

GAUGES = ("steel:8", "steel:4", "ptfe:4", "ptfe:8")
BOUNDS = {"ptfe.E": (0.3e9, 5e9), "velocity": (0.1, 1.0)}
FIG2 = jg.presets.fig2()
E0, V0 = float(jg.model.params.get(FIG2, "ptfe.E")), float(FIG2.striker.velocity)
E_TRUE, V_TRUE = 1.3 * E0, 0.85 * V0


def independent_traces(setup, law=None, coef=0.0, seed=0, t_end=1e-3, spacing=1e-6, noise=0.01):
    """Gauge readings of `setup` from the independent column, every `spacing` s, with Gaussian noise of
    `noise` times each gauge's peak dynamic reading."""
    t = np.arange(0.0, t_end, spacing)
    g, _, _ = Column.of(setup).run(t_end, t, law, coef, False, rtol=1e-9)
    rng = np.random.default_rng(seed)
    cols = {}
    for name in GAUGES:
        y = g[:, jg.io.traces.gauge_body(setup, name) - 1]
        cols[name] = y + noise * (y.max() - y[0]) * rng.standard_normal(y.size)
    return jg.Traces(t, cols)


@pytest.fixture(scope="module")
def data():
    return independent_traces(jg.set_params(FIG2, {"ptfe.E": E_TRUE, "velocity": V_TRUE}))


def recovered(estimates, stderr, truth, tol):
    return all(abs(estimates[n] / truth[n] - 1) < tol[n] and abs(estimates[n] - truth[n]) < 3 * stderr[n]
               for n in truth)


TRUTH = {"ptfe.E": E_TRUE, "velocity": V_TRUE}
TOL = {"ptfe.E": 0.01, "velocity": 0.005}


# ---- the pieces ------------------------------------------------------------------------------


def test_windows_end_where_the_leading_pulses_have_passed():
    t = np.linspace(0.0, 1e-3, 2001)
    w = 2e-5

    def pulse(t0, h=10.0):
        return h * np.exp(-(((t - t0) / w) ** 2))

    # a Gaussian pulse falls below a quarter of its height at t0 + w sqrt(ln 4)
    ends = continuation.data_windows({"a": (t, 2.0 + pulse(1e-4) + pulse(6e-4)), "b": (t, pulse(2e-4) + pulse(8e-4))})
    w1 = 2e-4 + w * math.sqrt(math.log(4))
    assert ends[0] == pytest.approx(w1, abs=t[1] - t[0])
    assert ends[1] == pytest.approx(0.5 * (ends[0] + 1e-3)) and ends[2] == math.inf
    # no pulse at a gauge, or a leading pulse that ends late in the data: the whole trace at once
    assert continuation.data_windows({"a": (t, pulse(1e-4)), "b": (t, np.full(t.size, 2.0))}) == [math.inf]
    assert continuation.data_windows({"a": (t, pulse(9e-4))}) == [math.inf]


def test_latin_hypercube_puts_one_point_in_every_stratum_and_is_seeded():
    u = continuation.latin_hypercube(16, 3, seed=4)
    assert u.shape == (16, 3) and np.all((u > 0) & (u < 1))
    for j in range(3):
        assert sorted(np.floor(u[:, j] * 16).astype(int)) == list(range(16))
    np.testing.assert_array_equal(u, continuation.latin_hypercube(16, 3, seed=4))
    assert not np.array_equal(u, continuation.latin_hypercube(16, 3, seed=5))


def test_starts_begin_at_the_given_start_and_spread_over_the_bounds():
    z0 = np.array([0.3, -1.0])
    Z = continuation.latin_hypercube_starts(z0, ("sigmoid", "exp"), 9, seed=0)
    np.testing.assert_array_equal(Z[0], z0)
    # a sigmoid parameter is spread uniformly over (lo, hi): sigmoid(z) of the other 8, one in each eighth
    s = 1 / (1 + np.exp(-Z[1:, 0]))
    assert sorted(np.floor(s * 8).astype(int)) == list(range(8))
    assert np.all(np.abs(Z[1:, 1] - z0[1]) < 1)  # an exp parameter within a factor e of its start


def test_bad_strategy_options_are_refused_before_any_solve(data, no_solve):
    cases = [({"starts": 0}, "starts must be an integer >= 1"),
             ({"starts": 2.5}, "starts must be an integer >= 1"),
             ({"windows": "leading"}, "windows must be 'auto', None or a sequence"),
             ({"windows": [5e-4, 3e-4]}, "windows must be ascending window ends"),
             ({"windows": [-1e-4]}, "windows must be ascending window ends after the first data time"),
             ({"max_solves": 5}, r"max_solves = 5 is fewer than 2 solves for each of the 3 windows")]
    for kwargs, match in cases:
        with pytest.raises(ValueError, match=match):
            jg.fit(FIG2, data, ["ptfe.E", "velocity"], BOUNDS, **kwargs)


# ---- fits on independent data ---------------------------------------------------------------


@pytest.mark.slow  # two fits of 4000 points over 1 ms (~20 s)
def test_the_default_fit_recovers_what_the_whole_trace_misses(data):
    with pytest.warns(FitWarning, match="fails its goodness-of-fit verdict: the residuals are structured"):
        trapped = jg.fit(FIG2, data, ["ptfe.E", "velocity"], BOUNDS, windows=None, max_solves=50)
    assert not recovered(trapped.estimates, trapped.stderr, TRUTH, TOL)  # the local minimum ...
    assert not trapped.verdict.passed and min(trapped.verdict.lag1.values()) > 0.9  # ... and it says so
    assert trapped.summary().startswith("WARNING: the residuals are structured")
    res = jg.fit(FIG2, data, ["ptfe.E", "velocity"], BOUNDS)
    assert res.converged and res.verdict.passed and len(res.windows) == 3
    assert recovered(res.estimates, res.stderr, TRUTH, TOL), res.summary()
    assert res.n_solves <= jg.workflows.fit.MAX_SOLVES
    assert "WARNING" not in res.summary() and "verdict: passed" in res.summary()


@pytest.mark.slow  # 16 lanes of one vmapped program, three windows (~40 s)
def test_every_start_over_the_bounds_recovers_the_truth_or_says_it_failed(data):
    res = jg.fit(FIG2, data, ["ptfe.E", "velocity"], BOUNDS, starts=16, seed=0)
    assert len(res.starts) == 16 and res.starts[0]["start"]["ptfe.E"] == pytest.approx(E0)
    for s in res.starts:  # each recovers the truth, or its verdict says it failed
        assert "failed" in s or not s["verdict"] or recovered(s["estimates"], s["stderr"], TRUTH, TOL), s
    assert sum(1 for s in res.starts if s.get("verdict")) >= 8  # most starts find the truth
    assert recovered(res.estimates, res.stderr, TRUTH, TOL) and res.verdict.passed
    # the minima: the truth first (lowest cost), every other one failing its verdict
    assert res.minima[0]["verdict"] and not any(m["verdict"] for m in res.minima[1:])
    assert sum(m["starts"] for m in res.minima) == sum(1 for s in res.starts if "failed" not in s)
    assert res.n_solves_all == sum(s.get("n_solves", 0) for s in res.starts)


@pytest.mark.slow  # a damped column, three parameters (~30 s)
def test_the_viscoelastic_coefficient_as_a_third_parameter(data):
    def with_eta(s, eta):
        return jg.Setup(s.striker, s.segments, s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force,
                        interface=s.interface, dissipation=jg.Viscoelastic(eta))

    eta = 5e7  # 1/(m s)
    truth = with_eta(jg.set_params(FIG2, {"ptfe.E": E_TRUE, "velocity": V_TRUE}), eta)
    damped = independent_traces(truth, "viscoelastic", eta, seed=1)
    res = jg.fit(with_eta(FIG2, 2e7), damped, ["ptfe.E", "velocity", "eta"], BOUNDS | {"eta": (1e6, 1e9)})
    assert res.converged and res.verdict.passed
    assert recovered(res.estimates, res.stderr, TRUTH | {"eta": eta}, TOL | {"eta": 0.02}), res.summary()


@pytest.mark.slow  # the command line on the same data (~30 s)
def test_the_command_line_prints_the_verdict_and_the_minima(data, tmp_path, capsys):
    import json

    from jaxgran.cli import main

    csv = tmp_path / "tr.csv"
    np.savetxt(csv, np.column_stack([data.t] + [data.columns[g] for g in GAUGES]), delimiter=",",
               header=",".join(("t",) + GAUGES), comments="")
    base = ["fit", "--preset", "fig2", "--data", str(csv), "--param", "ptfe.E=0.3e9:5e9", "--param",
            "velocity=0.1:1.0"]
    assert main(base + ["--starts", "3", "--out", str(tmp_path / "f.json")]) == 0
    out = capsys.readouterr().out
    assert "verdict: passed" in out and "windows: " in out and "starts: 3" in out and "distinct minima" in out
    record = json.loads((tmp_path / "f.json").read_text())
    assert record["verdict"]["passed"] and record["windows"][-1] == "end" and len(record["starts"]) == 3
    assert recovered(record["estimates"], record["stderr"], TRUTH, TOL)
    # the whole trace at once: the local minimum, said in words and by the exit status
    assert main(base + ["--windows", "none", "--max-solves", "50", "--out", str(tmp_path / "g.json")]) == 1
    captured = capsys.readouterr()
    assert captured.out.splitlines()[1].startswith("WARNING: the residuals are structured")
    assert "error: the fit fails its goodness-of-fit verdict" in captured.err
    assert not json.loads((tmp_path / "g.json").read_text())["verdict"]["passed"]
