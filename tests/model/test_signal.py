"""Sampled drives (`jaxgran.Signal`, `jaxgran.ForceSignal`,
`jaxgran.model.drives.signal`): the natural cubic spline against scipy's
CubicSpline; a Signal sampled from a harmonic motion drives the chain as the
analytic `Harmonic` does; the energy balance with each drive's work; a CSV with
a `t` column read as traces are, in the API and in scenario files; the gain in
the table and the derivatives; the refusals before any work."""

import numpy as np
import pytest
import tomli_w
from scipy.interpolate import CubicSpline

import jaxgran as jg
from jaxgran.model.drives.signal import spline, spline_second_derivatives
from jaxgran.model.materials import ss316

M, D = 0.45e-3, 4.76e-3  # kg, m: steel beads
X, F = 1e-9, 1e4  # m, Hz


def driven(drive, beads=10):
    """A steel head at rest on `beads` steel beads and a wall, every contact precompressed
    (gravity and a 2 N magnetic force on bead 1)."""
    mat = ss316()
    return jg.Setup(jg.Striker(M, 0.0, mat), [jg.Segment(mat, beads, D, M, name="steel")], jg.Wall(mat),
                    gravity=9.81, magnetic_force=2.0, drives=(drive,))


def test_the_spline_is_the_natural_cubic_spline():
    """S, S', S'' against scipy.interpolate.CubicSpline(bc_type="natural") on uneven samples."""
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.5, 1.5, 40)) * 1e-5
    y = rng.normal(size=t.size) * 1e-9
    M2 = spline_second_derivatives(t, y)
    ref = CubicSpline(t, y, bc_type="natural")
    tq = np.linspace(t[0], t[-1], 2001)
    S, dS, ddS = (np.asarray(q) for q in spline(tq, t, y, M2))
    scale = np.abs(y).max()
    errs = [np.max(np.abs(S - ref(tq))) / scale, np.max(np.abs(dS - ref(tq, 1))) / np.abs(ref(tq, 1)).max(),
            np.max(np.abs(ddS - ref(tq, 2))) / np.abs(ref(tq, 2)).max()]
    print(f"spline against scipy: relative max errors S {errs[0]:.1e}, S' {errs[1]:.1e}, S'' {errs[2]:.1e}")
    assert max(errs) < 1e-12
    assert np.allclose(np.asarray(spline(t, t, y, M2)[0]), y, rtol=0, atol=1e-15 * scale)  # through every sample


@pytest.mark.slow  # two driven runs of 0.3 ms: ~8 s with their compilation
def test_a_sampled_harmonic_drives_the_chain_as_the_analytic_one():
    """`Signal` of x(t) sampled every 1 us (30 samples a period) against `Harmonic` itself: the gauges agree to
    the spline's interpolation error in x, (w h)^4 / 384 = 4e-8 of X at w h = 0.063 (the chain responds to the
    head's displacement), within 1e-6 of the peak dynamic gauge."""
    h = jg.Harmonic(X, F, ramp_cycles=1.0)
    ts = np.arange(0.0, 3.1e-4, 1e-6)
    sig = jg.Signal(ts, np.asarray(h.motion(ts)[0]))
    g_h = np.asarray(jg.simulate(driven(h), 3e-4, save_every=1e-6, fields=("gauge",)).gauge)
    sol = jg.simulate(driven(sig), 3e-4, save_every=1e-6, fields=("gauge", "energy_error"))
    g_s = np.asarray(sol.gauge)
    peak = np.max(np.abs(g_h - g_h[0]))
    err = np.max(np.abs(g_s - g_h)) / peak
    e = float(np.max(np.abs(np.asarray(sol.energy_error))))
    print(f"Signal against Harmonic: max gauge difference {err:.2e} of the peak dynamic gauge {peak:.3e} N; "
          f"max |energy_error| {e:.2e}")
    assert peak > 1e-4 and err < 1e-6 and e < 1e-5


def test_a_force_signal_does_work_and_the_balance_holds():
    t = np.linspace(0.0, 3e-4, 301)
    pulse = 0.2 * np.exp(-(((t - 5e-5) / 1e-5) ** 2))  # N
    sol = jg.simulate(driven(jg.ForceSignal(t, pulse, body=5)), 3e-4, save_every=1e-6,
                      fields=("drive_work", "energy_error"))
    W, e = np.asarray(sol.drive_work), float(np.max(np.abs(np.asarray(sol.energy_error))))
    print(f"force signal: W_drive(t_end) {W[-1]:.3e} J, max |energy_error| {e:.2e}")
    assert W[-1] > 0 and e < 1e-5


def test_a_csv_signal_in_the_api_and_in_a_scenario_file(tmp_path):
    t = np.linspace(0.0, 2e-4, 201)
    u = X * np.sin(2 * np.pi * F * t) ** 3
    (tmp_path / "drive.csv").write_text("t,u\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, u)))
    tt, uu = jg.io.read_signal(tmp_path / "drive.csv", "u")
    assert np.array_equal(tt, t) and np.array_equal(uu, u)
    base = driven(jg.Signal(t, u))
    text = jg.io.scenario.dumps(base)
    inline, _ = jg.io.scenario.loads(text)  # the samples written inline
    assert np.array_equal(np.asarray(inline.drives[0].values), u)
    # a scenario file naming the CSV, relative to its own folder
    path = tmp_path / "s.toml"
    doc = jg.io.scenario.to_dict(base)
    doc["drive"] = [{"kind": "signal", "file": "drive.csv", "column": "u"}]
    path.write_text(tomli_w.dumps(doc))
    setup, _ = jg.io.scenario.load(path)
    d = setup.drives[0]
    assert isinstance(d, jg.Signal) and np.array_equal(np.asarray(d.t), t) and np.array_equal(np.asarray(d.values), u)
    with pytest.raises(jg.io.scenario.ScenarioError, match="no column 'x' besides 't'"):
        path.write_text(path.read_text().replace('column = "u"', 'column = "x"'))
        jg.io.scenario.load(path)


@pytest.mark.slow  # three reverse-mode sensitivities: ~8 s
def test_the_gain_is_a_parameter_with_a_derivative():
    t = np.linspace(0.0, 2e-4, 201)
    s = driven(jg.Signal(t, X * np.sin(2 * np.pi * F * t) ** 3))
    assert "signal.gain" in jg.model.params.names(s)
    obs = jg.PeakGauge(5)
    sens = jg.sensitivity(s, obs, "signal.gain", 1.5e-4)
    h = 1e-3
    val = [float(jg.sensitivity(jg.set_params(s, {"signal.gain": 1 + k * h}), obs, "signal.gain", 1.5e-4,
                                dt=sens.dt).value) for k in (1, -1)]
    fd = (val[0] - val[1]) / (2 * h)
    print(f"d peak / d gain = {float(sens.gradient['signal.gain']):.6e} N, central difference {fd:.6e}")
    assert float(sens.gradient["signal.gain"]) == pytest.approx(fd, rel=1e-4)


def test_bad_samples_are_refused_before_any_work(no_solve, tmp_path):
    t = np.linspace(0.0, 1e-4, 11)
    with pytest.raises(ValueError, match=r"Signal.t must increase strictly: t\[4\]"):
        jg.Signal(np.r_[t[:5], t[4], t[6:]], np.zeros(11))
    with pytest.raises(ValueError, match=r"Signal.values must be finite, got nan at sample 3"):
        jg.Signal(t, np.r_[0, 0, 0, np.nan, np.zeros(7)])
    with pytest.raises(ValueError, match=r"ForceSignal.t must start at or before t = 0"):
        jg.ForceSignal(t + 1e-6, np.zeros(11))
    with pytest.raises(ValueError, match="Signal.gain must be >= 0"):
        jg.Signal(t, np.zeros(11), gain=-1.0)
    with pytest.raises(ValueError, match=r"signal.t: the samples end at 0.0001 s, before t_end = 0.0002 s"):
        jg.simulate(driven(jg.Signal(t, 1e-9 * t / t[-1])), 2e-4)
    with pytest.raises(ValueError, match=r"force_signal.t: the samples end at 0.0001 s, before t_end = 0.0002 s"):
        jg.sweep(driven(jg.ForceSignal(t, 0.1 * t / t[-1], body=3)), {"force_signal.gain": [0.5, 1.0]},
                 [jg.PeakGauge(5)], 2e-4)
    (tmp_path / "gap.csv").write_text("t,u\n0,0\n1e-5,\n2e-5,1e-9\n")
    with pytest.raises(ValueError, match=r"column 'u' has no finite value at sample 1"):
        jg.io.read_signal(tmp_path / "gap.csv", "u")
