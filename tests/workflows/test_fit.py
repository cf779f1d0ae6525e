"""`jaxgran.workflows.fit`, identification from gauge traces (docs/physics.md,
"Identification from gauge traces"): synthetic recovery with seeded noise
(the truth within 3 standard errors), the 1/sqrt(points) law of the standard
errors, the identifiability diagnostics, the model comparison of interface
positions, and clear errors for wrong inputs before any simulation (the fit's
solve stubbed to raise)."""

import importlib
import json
import math
import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgran as jg
from jaxgran.integrate.solution import SolverError
from jaxgran.model import materials
from jaxgran.workflows.fit import FitWarning, IdentifiabilityWarning, ModelComparison

PAPER_GAUGES = ("steel:8", "steel:4", "ptfe:4", "ptfe:8")
NOISE = 0.05  # N, about what the paper's traces show on a ~15 N pulse
T_END = 4e-4  # s: every gauge has seen its first pulse (ptfe:8 at ~350 us)
TRUE_T0 = 20e-6  # s, the impact on the data's clock: 20 us of data before it
#: The truth, and a start 30 % away in every parameter.
TRUTH = {"ptfe.E": 1.46e9, "velocity": 0.44, "magnetic_force": 2.38, "t0": TRUE_T0}
START = {k: 1.3 * v for k, v in TRUTH.items()}
BOUNDS = {"t0": (0.0, 50e-6)}
#: The fit's model is saved every 0.25 us and linearly interpolated: its error on a ~20 us pulse is
#: ~(0.25/20)^2 / 8 ~ 2e-5 of the pulse height, far below what moves an estimate by one standard error.
SAVE_EVERY = 0.25e-6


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


def within(res, truth, k=3.0):
    return {n: abs(res.estimates[n] - truth[n]) / res.stderr[n] for n in truth}


@pytest.mark.slow  # two fits of ~2400 and ~9600 points (~15 s)
def test_synthetic_recovery_and_stderr_shrink_as_one_over_sqrt_points(truth_run):
    """PTFE modulus, striker speed, preload and the impact time, from four noisy gauges and a start
    30 % away: the truth lies within 3 standard errors; four times denser data (same span, same
    noise per sample) halve the standard errors (Gauss-Newton covariance: C = s^2 (J^T J)^-1 and
    J^T J grows with the points). Tolerance 10 %: s^2 is estimated from ~2400 and ~9600 residuals
    (relative error ~2 %), and the interpolated model makes the dense Jacobian slightly smoother."""
    setup = jg.presets.fig2()
    errs = {}
    for spacing in (1e-6, 0.25e-6):
        with warnings.catch_warnings():
            warnings.simplefilter("error", FitWarning)  # identifiable, interior, no failed solves
            data = measured(truth_run, spacing, seed=7)
            res = jg.fit(setup, data, START, BOUNDS, save_every=SAVE_EVERY)
        assert res.converged, res.message
        assert res.n_solves <= 25 and res.n_failed_solves == 0
        z = within(res, TRUTH)
        assert max(z.values()) < 3.0, (spacing, z, res.summary())
        assert all(res.identifiable.values()) and not res.warnings
        # the residuals are the noise: RMS and estimated noise per gauge within 10 % of it
        for g in PAPER_GAUGES:
            assert abs(res.rms_residual[g] / NOISE - 1) < 0.1 and abs(res.noise[g] / NOISE - 1) < 0.1
        assert res.n_points["ptfe:8"] < res.n_points["steel:8"]  # the short column, as given
        gap = np.count_nonzero(np.isnan(data["steel:4"]))
        assert gap > 0 and res.n_points["steel:4"] == res.n_points["steel:8"] - gap  # the NaN gap left out
        errs[spacing] = res
    sparse, dense = errs[1e-6], errs[0.25e-6]
    denser = dense.total_points / sparse.total_points
    assert abs(denser - 4) < 0.02  # 4x the samples, up to the ends of the columns
    for n in TRUTH:
        ratio = sparse.stderr[n] / dense.stderr[n]
        assert abs(ratio / math.sqrt(denser) - 1) < 0.1, (n, ratio)

    # what FIT.json holds, and the fitted traces are the model at the data times
    d = json.loads(json.dumps(dense.to_dict()))
    assert set(d["estimates"]) == set(TRUTH) and d["converged"] is True and d["n_solves"] == dense.n_solves
    assert d["correlation"]["names"] == list(TRUTH) and len(d["rms_residual"]) == 4
    tr = dense.traces["steel:8"]
    assert np.allclose(np.interp(tr["t"], dense.model_t, dense.model["steel:8"]), tr["fitted"], atol=1e-9)
    # the estimates are set on the returned set-up
    assert float(dense.setup.segments[2].material.E) == dense.estimates["ptfe.E"]
    assert float(dense.setup.striker.velocity) == dense.estimates["velocity"]


def test_wrong_inputs_are_refused_before_any_simulation(tmp_path):
    setup = jg.presets.fig2()
    t = np.arange(0, 1e-4, 1e-6)
    data = _pulsed()  # a pulse at each gauge: data a parameter can move

    def refused(match, *args, **kwargs):
        with pytest.raises(ValueError, match=match):
            jg.fit(setup, *args, **kwargs)

    refused("no time column 't'", {"time": t, "steel:8": t}, ["velocity"])
    refused("times must increase strictly", {"t": t[::-1], "steel:8": t}, ["velocity"])
    refused("gauge name 'steel8'", {"t": t, "steel8": t}, ["velocity"])
    refused("unknown segment 'brass'", {"t": t, "brass:2": t}, ["velocity"])
    refused(r"gauge\(s\) \['ptfe:8'\] have no column in the data", data, ["velocity"], gauges=["ptfe:8"])
    refused(r"fewer data points \(2\) than parameters \(2\)", {"t": t[:2], "steel:8": t[:2]},
            ["velocity", "ptfe.E"])
    refused(r"fewer data points \(1\) than parameters \(2\)", {"t": t[1:2], "steel:8": t[1:2]},
            ["velocity", "ptfe.E"], noise=0.05)
    refused("unknown parameter 'ptfe.G'", data, ["ptfe.G"])
    refused("'velocity' and 'striker.velocity' address the same parameter", data, ["velocity", "striker.velocity"])
    refused("fit its entries one by one", data, ["forces"])
    refused("fitting 't0' needs bounds", data, ["t0", "velocity"])
    refused("t0 is both given", data, ["t0", "velocity"], {"t0": (0, 1e-5)}, t0=1e-6)
    refused("must lie strictly inside its bounds", data, ["velocity"], {"velocity": (0.5, 1.0)})
    refused(r"bounds\['ptfe.E'\]: not among the fitted parameters", data, ["velocity"], {"ptfe.E": (1e9, 2e9)})
    refused(r"bounds\['velocity'\]: lo must be < hi", data, ["velocity"], {"velocity": (1.0, 0.1)})
    refused(r"bounds\['ptfe.E'\] lo must be > 0", data, ["ptfe.E"], {"ptfe.E": (-1e9, 2e9)})
    refused("starts at 0 and has no bounds", data, ["damping"])
    refused("give weights .* or noise .*, not both", data, ["velocity"], weights=1.0, noise=0.05)
    refused(r"noise\['steel:8'\] must be > 0", data, ["velocity"], noise={"steel:8": -1.0, "ptfe:4": 1.0})
    refused("max_solves must be a positive integer", data, ["velocity"], max_solves=0)
    refused("mode must be", data, ["velocity"], mode="central")
    refused("the data end .* before the impact", data, {"t0": 2e-4, "velocity": 0.44}, {"t0": (1.5e-4, 3e-4)})
    with pytest.raises(ValueError, match="gauge 'steel:8': SEGMENT:K counts from the interface"):
        jg.fit(jg.Setup(jg.presets._alumina_striker(), [jg.presets._steel(9)], jg.Wall(materials.ss316())),
               data, ["velocity"], gauges=["steel:8"])
    with pytest.raises(ValueError, match="criterion must be"):
        jg.compare_models([setup], data, ["velocity"], criterion="r2")
    with pytest.raises(ValueError, match=r"candidate 'b': gauge 'steel:8': SEGMENT:K counts from the interface"):
        jg.compare_models({"a": setup, "b": jg.Setup(jg.presets._alumina_striker(), [jg.presets._steel(20)])},
                          data, ["velocity"])


@pytest.mark.slow  # two compiled programs with the dissipative force (~30 s)
def test_viscoelastic_coefficient_is_recovered():
    """A dissipation coefficient fits like any parameter of the table: fig2 with viscoelastic
    contacts (eta = 3e6 1/(m s), ~10 % of E_in dissipated over 1 ms), four noisy gauges, eta, the
    PTFE modulus and the striker speed fitted from 30 % away; the truth within 3 standard errors."""
    truth = {"eta": 3e6, "ptfe.E": 1.46e9, "velocity": 0.44}
    base = jg.presets.fig2()
    setup = jg.Setup(base.striker, base.segments, base.wall, gravity=base.gravity,
                     magnetic_force=base.magnetic_force, interface=base.interface,
                     dissipation=jg.Viscoelastic(truth["eta"]))
    sol = jg.simulate(setup, T_END, save_every=0.125e-6, fields=("gauge",), dt=0.1 * jg.choose_dt(setup))
    data = measured(sol, 1e-6, seed=3, t0=0.0)
    start = {k: 1.3 * v for k, v in truth.items()}
    bounds = {"eta": (1e5, 1e8), "ptfe.E": (0.3e9, 5e9), "velocity": (0.1, 1.0)}
    res = jg.fit(setup, data, start, bounds, save_every=SAVE_EVERY)
    assert res.converged, res.message
    z = within(res, truth)
    assert max(z.values()) < 3.0, (z, res.summary())
    assert res.stderr["eta"] < 0.1 * truth["eta"]  # measured, not merely bounded


def _column(n_steel, n_ptfe, magnetic_force=2.0):
    """A short steel-on-PTFE column under gravity and a magnet, struck like the paper's."""
    return jg.Setup(jg.presets._alumina_striker(), [jg.presets._steel(n_steel), jg.presets._ptfe(n_ptfe)],
                    jg.Wall(materials.ss316()), gravity=9.81, magnetic_force=magnetic_force)


def _measured_on(setup, gauges, t_end, spacing=1e-6, seed=0, noise=NOISE):
    sol = jg.simulate(setup, t_end, save_every=0.25e-6, fields=("gauge",), dt=0.1 * jg.choose_dt(setup))
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, t_end, spacing)
    cols = {"t": t}
    for g in gauges:
        clean = np.interp(t, np.asarray(sol.ts), np.asarray(sol.gauge_at(jg.io.traces.gauge_body(setup, g))))
        cols[g] = clean + noise * rng.standard_normal(t.size)
    return cols


@pytest.mark.slow  # ~1 min: five compiled fits
def test_model_comparison_picks_the_true_interface_position():
    """The paper's interface identification: a 41-bead steel-PTFE column whose interface lies after
    20 steel beads, read at four fixed beads (bead:I, the gauges do not move with the hypothesis);
    the candidates put it after 18..22 steel beads. Each is fitted (PTFE modulus, striker speed) and
    the true position has the lowest AIC by a wide margin (the others misplace the reflection)."""
    n = 41
    truth = _column(20, n - 20)
    gauges = ("bead:13", "bead:17", "bead:24", "bead:28")
    data = _measured_on(truth, gauges, 4e-4, seed=3)
    candidates = {f"after {k} steel": _column(k, n - k) for k in (18, 19, 20, 21, 22)}
    start = {"ptfe.E": 1.3 * 1.46e9, "velocity": 1.3 * 0.44}
    cmp = jg.compare_models(candidates, data, start, {"ptfe.E": (0.3e9, 6e9), "velocity": (0.2, 1.0)})
    assert isinstance(cmp, ModelComparison)
    assert cmp.best == "after 20 steel", cmp.summary()
    assert min(d for lab, d in cmp.delta.items() if lab != cmp.best) > 10, cmp.summary()
    assert len(cmp.groups) == 5  # different structures: fitted one by one
    best = cmp.results[cmp.best]
    assert best.converged and max(within(best, {"ptfe.E": 1.46e9, "velocity": 0.44}).values()) < 3
    assert cmp.ranking[0] == cmp.best and abs(sum(cmp.weights.values()) - 1) < 1e-12
    json.dumps(cmp.to_dict())


@pytest.mark.slow  # ~30 s: two compiled fits
def test_candidates_of_one_structure_run_vmapped_and_agree_with_single_fits():
    """Candidates that differ only in parameter values (here the magnet's force) are fitted as lanes
    of one vmapped program; each lane gives what fitting it alone gives, and the true one ranks first
    (the wrong ones fail their verdict: their residuals are structured). In one LM run the lanes
    agree with the single fits to 1e-9; through the continuation's three windows, rounding-level
    differences between the batched and the single program carry through three stopping tests, and
    they agree to a thousandth of a standard error."""
    gauges = ("steel:3", "ptfe:2")
    truth = _column(6, 6, magnetic_force=2.0)
    data = _measured_on(truth, gauges, 2e-4, seed=5)
    candidates = {F: _column(6, 6, magnetic_force=F) for F in (1.5, 2.0, 2.5)}
    start = {"ptfe.E": 1.2e9, "velocity": 0.5}
    with pytest.warns(FitWarning, match="goodness-of-fit verdict"):
        cmp = jg.compare_models(candidates, data, start, criterion="bic")
    assert cmp.groups == [[1.5, 2.0, 2.5]] and cmp.best == 2.0
    assert [cmp.results[F].verdict.passed for F in candidates] == [False, True, False]
    one_run = jg.compare_models(candidates, data, start, criterion="bic", windows=None)
    for F, setup in candidates.items():
        for batch, windows, rel in ((one_run, None, 1e-9), (cmp, "auto", None)):
            alone = jg.fit(setup, data, start, windows=windows)
            lane = batch.results[F]
            assert lane.n_solves == alone.n_solves
            for n in start:
                if rel is None:
                    assert abs(lane.estimates[n] - alone.estimates[n]) < 1e-3 * alone.stderr[n], (F, n)
                else:
                    assert math.isclose(lane.estimates[n], alone.estimates[n], rel_tol=rel), (F, n)
                assert math.isclose(lane.stderr[n], alone.stderr[n], rel_tol=1e-6 if rel else 1e-3), (F, n)


@pytest.mark.slow  # ~40 s: three compiled fits
def test_identifiability_warning_and_reverse_mode():
    """The wall's modulus cannot act on a steel gauge before the wave reaches the wall: its Jacobian
    column is zero, the fit says so (IdentifiabilityWarning, infinite standard error) and keeps the
    identifiable parameter. Reverse-mode Jacobians give the forward-mode fit."""
    setup = _column(5, 6)
    data = _measured_on(setup, ("steel:3", "ptfe:2"), 2e-4, spacing=4e-6, seed=2)
    with pytest.warns(IdentifiabilityWarning, match="'wall.E' is not identifiable from gauges steel:3 at all"):
        res = jg.fit(setup, data, {"velocity": 0.5, "wall.E": 150e9}, gauges=["steel:3"], t_end=4e-5)
    assert res.identifiable == {"velocity": True, "wall.E": False}
    assert res.stderr["wall.E"] == math.inf and res.singular_values[-1] == 0
    assert abs(res.estimates["velocity"] - 0.44) < 3 * res.stderr["velocity"]

    fwd = jg.fit(setup, data, {"ptfe.E": 1.2e9, "velocity": 0.5}, max_solves=20)
    bwd = jg.fit(setup, data, {"ptfe.E": 1.2e9, "velocity": 0.5}, max_solves=20, mode="reverse")
    assert bwd.mode == "reverse" and bwd.n_solves == fwd.n_solves
    for n in fwd.names:
        assert math.isclose(bwd.estimates[n], fwd.estimates[n], rel_tol=1e-8)
        assert math.isclose(bwd.stderr[n], fwd.stderr[n], rel_tol=1e-6)


@pytest.mark.slow  # ~25 s: two compiled fits
def test_failed_solves_are_reported_not_swallowed(monkeypatch):
    """Hertz chains under PEFRL do not blow up even at absurd steps, so the failure is staged: the
    simulation returns NaN wherever the PTFE modulus is below 1.6 GPa. A start there raises
    SolverError; from a start above it, every LM step toward the truth (1.46 GPa) fails, is rejected,
    counted and reported (FitWarning), and the fit does not claim the truth."""
    fitmod = importlib.import_module("jaxgran.workflows.fit")
    real = fitmod._gauges

    def failing(setup, table, theta_s, cfg, bodies):
        G, code = real(setup, table, theta_s, cfg, bodies)
        return jnp.where(theta_s[0] < 1.6e9, jnp.nan, G), code

    monkeypatch.setattr(fitmod, "_gauges", failing)
    monkeypatch.setattr(fitmod, "_fit_one", eqx.filter_jit(fitmod._fit_core))  # a fresh compile cache
    setup = _column(5, 6)
    data = _measured_on(setup, ("steel:3", "ptfe:2"), 1.5e-4, spacing=2e-6, seed=4)
    with pytest.raises(SolverError, match="the simulation at the start failed"):
        jg.fit(setup, data, {"ptfe.E": 1.2e9, "velocity": 0.5}, max_solves=8)
    with pytest.warns(FitWarning, match="trial solves failed"):
        res = jg.fit(setup, data, {"ptfe.E": 1.9e9, "velocity": 0.5}, max_solves=8)
    assert res.n_failed_solves > 0 and res.estimates["ptfe.E"] >= 1.6e9


FIG2 = jg.presets.fig2()
fit_mod = importlib.import_module("jaxgran.workflows.fit")


def _work_started(*args, **kwargs):
    raise AssertionError("the work started before the refusal")


def _traces():
    """90 readings, every 1 us from 10 us on, a 10 N pulse at steel:8 at 30 us and at ptfe:4 at
    70 us; ptfe:4 only from 50 us on (NaN before)."""
    t = 1e-5 + 1e-6 * np.arange(90)
    pulse = lambda c: 10.0 * np.exp(-(((t - c) / 5e-6) ** 2))  # noqa: E731
    return {"t": t, "steel:8": 2.4 + pulse(3e-5), "ptfe:4": np.where(t < 5e-5, np.nan, 2.5 + pulse(7e-5))}


def test_fit_refuses_a_t_end_that_does_not_cover_the_data_before_any_solve(monkeypatch):
    monkeypatch.setattr(fit_mod, "_run", _work_started)
    data = _traces()
    # before every data point: said as t_end's fault (it was 'fewer data points (0) than parameters (1)')
    with pytest.raises(ValueError, match=r"t_end = 5e-06 s does not cover the data: gauge\(s\) \['steel:8', "
                                         r"'ptfe:4'\] have no data points .* steel:8 at t = 1e-05 s"):
        jg.fit(FIG2, data, ["velocity"], t_end=5e-6)
    # before one gauge's data: that gauge is not silently dropped from the fit
    with pytest.raises(ValueError, match=r"t_end = 3e-05 s does not cover the data: gauge\(s\) \['ptfe:4'\]"):
        jg.fit(FIG2, data, ["velocity"], t_end=3e-5)
    # too few points left: the message says that t_end left the others out
    with pytest.raises(ValueError, match=r"fewer data points \(1\) than parameters \(1\).*t_end = 1\.05e-05 s "
                                         r"leaves out the 89 points"):
        jg.fit(FIG2, data, ["velocity"], t_end=1.05e-5, gauges=["steel:8"])
    # the stub is on the path a covered fit takes: the refusals above came before any solve
    with pytest.raises(AssertionError, match="the work started"):
        jg.fit(FIG2, data, ["velocity"], t_end=1e-4)


def _pulsed(noise=0.0, seed=0):
    """Two gauges, every 1 us to 150 us: a 10 N pulse at steel:8 centred at 40 us and at ptfe:4 at
    80 us (Gaussian, 5 us wide) on static readings of 2.4 and 2.5 N, with Gaussian noise."""
    t = 1e-6 * np.arange(151)
    rng = np.random.default_rng(seed)
    pulse = lambda c: 10.0 * np.exp(-(((t - c) / 5e-6) ** 2))  # noqa: E731
    return {"t": t, "steel:8": 2.4 + pulse(4e-5) + noise * rng.standard_normal(t.size),
            "ptfe:4": 2.5 + pulse(8e-5) + noise * rng.standard_normal(t.size)}


def test_fit_refuses_data_no_parameter_moves_and_spans_shorter_than_a_pulse(monkeypatch):
    """Before any solve: traces that never leave their static reading (constant, or within 5 noise
    levels with `noise` given) hold nothing a parameter could be fitted to; an explicit t_end or a
    first continuation window that ends inside a gauge's leading pulse fits part of a pulse. The
    pulse times come from the data (`continuation.leading_pulse`), here 40 and 80 us +- 5 us."""
    monkeypatch.setattr(fit_mod, "_run", _work_started)
    t = 1e-6 * np.arange(151)
    flat = {"t": t, "steel:8": np.full(t.size, 2.4), "ptfe:4": np.full(t.size, 2.5)}
    with pytest.raises(ValueError, match=r"the data show no pulse before .*every fitted gauge \(steel:8, ptfe:4\) "
                                         r"stays within 5 noise levels \(estimated from its sample-to-sample "
                                         r"scatter\) of its static reading"):
        jg.fit(FIG2, flat, ["velocity"])
    quiet = {"t": t, "steel:8": 2.4 + 0.01 * np.sin(1e5 * t), "ptfe:4": np.full(t.size, 2.5)}
    with pytest.raises(ValueError, match=r"stays within 5 noise levels \(noise\) of its static reading"):
        jg.fit(FIG2, quiet, ["velocity"], noise=0.05)
    # only the data before t_end count: before either pulse arrives only the noise moves (given, or estimated)
    for noise in (0.05, None):
        with pytest.raises(ValueError, match="the data show no pulse before t_end"):
            jg.fit(FIG2, _pulsed(0.05), ["velocity"], t_end=2e-5, noise=noise)
    # t_end inside steel:8's pulse (it reaches half its peak at 36 us and passes a quarter at 46 us)
    with pytest.raises(ValueError, match=r"inside the leading pulse at steel:8 \(its leading pulse passes at "
                                         r"t = 4\.6e-05 s\)"):
        jg.fit(FIG2, _pulsed(0.05), ["velocity"], t_end=4e-5)
    with pytest.raises(ValueError, match=r"windows: the first window ends at 8e-05 s, inside the leading pulse of "
                                         r"ptfe:4 \(it passes at t = 8\.6e-05 s\)"):
        jg.fit(FIG2, _pulsed(0.05), ["velocity"], windows=[8e-5])
    with pytest.raises(ValueError, match="inside the leading pulse of every gauge"):
        jg.fit(FIG2, _pulsed(0.05), ["velocity"], windows=[3e-5])
    # the same data with a span past the pulse, and a window past both pulses, reach the work
    for kwargs in ({"t_end": 5e-5}, {"windows": [1e-4]}, {"noise": 0.05}):
        with pytest.raises(AssertionError, match="the work started"):
            jg.fit(FIG2, _pulsed(0.05), ["velocity"], **kwargs)
