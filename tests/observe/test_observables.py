"""Observables as values (`jaxgran.observe.observables`): each registry
observable against an independent numpy computation from the raw saved arrays,
names, value equality and compile reuse, t_required, windows past t_end refused
before any work, the former 'incident' side refused."""

import functools
import warnings

import equinox as eqx
import jax
import numpy as np
import pytest

import jaxgran as jg
from jaxgran.observe import observables as obs
from jaxgran.observe import signals

T_END = 6e-4
W = (4e-4, 6e-4)


@pytest.fixture(scope="module")
def sol():
    return jg.simulate(jg.presets.fig2(), T_END, save_every=1e-6)


def first_body(setup):
    """{segment: body index of its first bead}; bodies 1..N from the impacted end."""
    out, b = {}, 1
    for s in setup.segments:
        out[s.name] = b
        b += s.count
    return out


def body(setup, seg, k, from_end):
    count = {s.name: s.count for s in setup.segments}[seg]
    return first_body(setup)[seg] + (count - k if from_end else k - 1)


def near_groups(setup):
    """Energy groups on the impacted side of the interface: its segments and the
    contacts between them (docs/physics.md, "Energy partition")."""
    names = [s.name for s in setup.segments][: setup.interface]
    return names + [f"{a}|{b}" for a, b in zip(names[:-1], names[1:])]


def far_groups(setup):
    names = [s.name for s in setup.segments][setup.interface :]
    return names + [f"{a}|{b}" for a, b in zip(names[:-1], names[1:])]


def side_fraction(sol, groups):
    e = np.asarray(sol.fields["segment_energy"])
    cols = [list(sol.groups).index(g) for g in groups]
    return e[:, cols].sum(axis=1) / float(sol.input_energy)


def side_kinetic(sol, segments):
    ke = np.asarray(sol.fields["ke"])
    fb, count = first_body(sol.setup), {s.name: s.count for s in sol.setup.segments}
    idx = [b for s in segments for b in range(fb[s], fb[s] + count[s])]
    return ke[:, idx].sum(axis=1) / float(sol.input_energy)


def mean_over(t, y, t0, t1):
    """Mean of the piecewise-linear interpolant of y over [t0, t1] (trapezoid on
    the saves inside plus the interpolated ends)."""
    inside = (t > t0) & (t < t1)
    tt = np.concatenate([[t0], t[inside], [t1]])
    yy = np.concatenate([[np.interp(t0, t, y)], y[inside], [np.interp(t1, t, y)]])
    return np.trapezoid(yy, tt) / (t1 - t0)


def reading(sol, b):
    """Gauge in body b from the saved contact forces: the mean of its two contact
    forces; contact c joins bodies c and c + 1 (docs/physics.md, "Gauges")."""
    F = np.asarray(sol.fields["contact_force"])
    below = F[:, b] if b < F.shape[1] else np.zeros(F.shape[0])
    return 0.5 * (F[:, b - 1] + below)


def vertex(t, y, k):
    """Time and height of the parabola through samples k-1, k, k+1."""
    y0, y1, y2 = y[k - 1], y[k], y[k + 1]
    d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return t[k] + d * (t[1] - t[0]), y1 - 0.25 * (y0 - y2) * d


def local_max(y):
    return [k for k in range(1, len(y) - 1) if y[k] >= y[k - 1] and y[k] > y[k + 1]]


def incident_peak(y):
    """First local maximum above half the largest value."""
    return next(k for k in local_max(y) if y[k] > 0.5 * y.max())


def reflected_ratio(y, threshold):
    k = incident_peak(y)
    end = next(j for j in range(k + 1, len(y)) if y[j] < 0.05 * y[k])
    later = [j for j in local_max(y) if j >= end and y[j] > threshold * y[k]]
    return vertex(np.arange(len(y)), y, later[0])[1] / y[k] if later else 0.0


def expected(name, sol):
    s, t = sol.setup, np.asarray(sol.ts)
    near, far = near_groups(s), far_groups(s)
    near_segs = [x.name for x in s.segments][: s.interface]
    far_segs = [x.name for x in s.segments][s.interface :]
    dyn = lambda b: reading(sol, b) - reading(sol, b)[0]  # noqa: E731
    if name == "reflected_fraction":
        return mean_over(t, side_fraction(sol, near), *W)
    if name == "transmitted_fraction":
        return mean_over(t, side_fraction(sol, far), *W)
    if name == "reflected_fraction_500us":
        return np.interp(5e-4, t, side_fraction(sol, near))
    if name == "reflected_kinetic_fraction":
        return mean_over(t, side_kinetic(sol, near_segs), *W)
    if name == "transmitted_kinetic_fraction":
        return mean_over(t, side_kinetic(sol, far_segs), *W)
    if name == "peak_gauge_steel8":
        return dyn(body(s, "steel", 8, True)).max()
    if name == "peak_gauge_ptfe4":
        return dyn(body(s, "ptfe", 4, False)).max()
    if name == "reflected_pulse_ratio":
        return reflected_ratio(dyn(body(s, "steel", 4, True)), 0.1)
    if name in ("arrival_steel4", "arrival_ptfe4"):
        y = dyn(body(s, "steel", 4, True) if name == "arrival_steel4" else body(s, "ptfe", 4, False))
        return vertex(t, y, incident_peak(y))[0]
    if name == "gap_opened_interface":
        u = np.asarray(sol.fields["u"])
        upper, lower = body(s, "steel", 2, True), body(s, "steel", 1, True)
        return float((u[:, upper] - u[:, lower]).min() < 0)
    if name == "energy_error":
        return np.abs(np.asarray(sol.fields["energy_error"])).max()
    if name == "smooth_peak_gauge_steel4":
        y, T = dyn(body(s, "steel", 4, True)), 0.05
        m = y.max()
        return m + T * np.log(np.mean(np.exp((y - m) / T)))
    if name == "arrival_centroid_ptfe4":
        y = dyn(body(s, "ptfe", 4, False))
        w = np.where((t >= 1e-4) & (t <= 5e-4), np.maximum(y, 0.0), 0.0) ** 2
        return (w * t).sum() / w.sum()
    raise KeyError(name)


@pytest.mark.parametrize("name", list(obs.REGISTRY))
def test_registry_matches_independent_numpy(sol, name):
    label, o = obs.resolve(name)
    assert label == name and isinstance(o, obs.Observable)
    got = float(o(sol))
    want = float(expected(name, sol))
    assert np.isfinite(want) and want != 0.0 or name == "reflected_pulse_ratio"
    assert got == pytest.approx(want, rel=1e-10, abs=1e-300), name


def test_registry_names_distinct_and_fields_saved():
    names = [o.name for o in obs.REGISTRY.values()]
    assert len(set(names)) == len(names)
    for o in obs.REGISTRY.values():
        assert set(o.fields) <= set(jg.FIELDS) and isinstance(o.unit, str)


def test_derived_names_tell_observables_apart():
    a, b = obs.ArrivalTime(("steel", 4, True)), obs.ArrivalTime(("steel", 4, False))
    assert a != b and a.name != b.name
    g1 = obs.GapOpened(("steel", 2, True), ("steel", 1, True))
    g2 = obs.GapOpened(("steel", 3, True), ("steel", 2, True))
    g3 = obs.GapOpened(1, 2)
    assert len({g1.name, g2.name, g3.name}) == 3
    # values that a 6-digit format would merge keep their own names
    w1, w2 = obs.EnergyFraction("near", window=(4e-4, 6e-4)), obs.EnergyFraction("near", window=(4e-4, 6.0000001e-4))
    assert w1 != w2 and w1.name != w2.name
    variants = [
        obs.EnergyFraction("near", window=W), obs.EnergyFraction("near", window=W, kinetic=True),
        obs.EnergyFraction("near", at=6e-4), obs.EnergyFraction("near", window=W, time_unit="natural"),
        obs.EnergyFraction("near"), obs.EnergyFraction("transmitted", window=W),
        obs.PeakGauge(18), obs.PeakGauge(18, dynamic=False), obs.PeakGauge(("steel", 4, True)),
        obs.SmoothPeakGauge(18, 0.05), obs.SmoothPeakGauge(18, 0.1), obs.SmoothPeakGauge(18, 0.05, window=W),
        obs.ArrivalCentroid(18, W), obs.ArrivalCentroid(18, W, 3.0), obs.ReflectedPulseRatio(18, 0.2),
        obs.ReflectedPulseRatio(18), obs.ArrivalTime(18), obs.MaxEnergyError(),
    ]
    assert len({v.name for v in variants}) == len(variants)


def test_value_equality_hash_and_one_compile(sol):
    a = obs.EnergyFraction("near", window=W)
    b = obs.EnergyFraction("near", window=[4e-4, 6e-4])  # a list, built anew
    assert a is not b and a == b and hash(a) == hash(b) and a.name == b.name
    assert a == obs.REGISTRY["reflected_fraction"]
    assert obs.PeakGauge(("steel", 8, True)) == obs.PeakGauge(["steel", 8, True])

    traces = []

    @functools.partial(jax.jit, static_argnums=0)
    def value(o, s):
        traces.append(o.name)
        return o(s)

    va, vb = value(a, sol), value(b, sol)
    assert len(traces) == 1 and float(va) == float(vb)
    value(obs.EnergyFraction("near", window=(4e-4, 5e-4)), sol)
    assert len(traces) == 2

    # as an ordinary (leafless) argument of eqx.filter_jit, as in sensitivity
    filtered = []

    @eqx.filter_jit
    def value2(o, s):
        filtered.append(1)
        return o(s)

    value2(obs.ArrivalTime(("ptfe", 4, False)), sol)
    value2(obs.ArrivalTime(("ptfe", 4, False)), sol)
    assert len(filtered) == 1


def test_t_required():
    setup = jg.presets.fig2()
    tau = float(obs.natural_time(setup))
    assert obs.EnergyFraction("near", window=W).t_required(setup) == 6e-4
    assert obs.EnergyFraction("near", at=5e-4).t_required(setup) == 5e-4
    assert obs.EnergyFraction("near", window=(10.0, 20.0), time_unit="natural").t_required(setup) == \
        pytest.approx(20.0 * tau, rel=1e-14)
    assert obs.EnergyFraction("near", at=30.0, time_unit="natural", kinetic=True).t_required(setup) == \
        pytest.approx(30.0 * tau, rel=1e-14)
    # a stacked set-up: the latest over the lanes (tau grows as v^(-1/5))
    v = np.array([0.2, 0.44, 1.0])
    lanes = jg.model.params.stack(setup, {"velocity": v})
    taus = [float(obs.natural_time(jg.model.params.set_params(setup, {"velocity": x}))) for x in v]
    got = obs.EnergyFraction("near", window=(1.0, 2.0), time_unit="natural").t_required(lanes)
    assert got == pytest.approx(2.0 * max(taus), rel=1e-14)
    assert obs.ArrivalCentroid(18, (1e-4, 5e-4)).t_required(setup) == 5e-4
    assert obs.SmoothPeakGauge(18, 0.05, window=(1e-4, 3e-4)).t_required(setup) == 3e-4
    assert obs.Custom("c", ("v",), lambda s: 0.0, reads_until=2e-4).t_required(setup) == 2e-4
    for o in (obs.EnergyFraction("near"), obs.PeakGauge(18), obs.SmoothPeakGauge(18, 0.05), obs.ArrivalTime(18),
              obs.ReflectedPulseRatio(18), obs.GapOpened(1, 2), obs.MaxEnergyError(),
              obs.Custom("c", ("v",), lambda s: 0.0)):
        assert o.t_required(setup) is None, o
    for o in obs.REGISTRY.values():  # the fixture's run covers every registry observable
        assert o.t_required(setup) is None or o.t_required(setup) <= T_END


def test_the_former_incident_side_is_refused_naming_the_sides(sol):
    """'incident', the near side's name before 0.1.0, is gone: refused, naming 'near'."""
    with pytest.raises(ValueError, match="unknown side 'incident'; valid: striker, near"):
        obs.EnergyFraction(side="incident", window=W)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        obs.EnergyFraction("near", window=W)
        obs.EnergyFraction()
    with pytest.raises(ValueError, match="unknown side 'reflected'; valid: striker, near"):
        obs.EnergyFraction("reflected", window=W)


def test_resolve():
    ef = obs.REGISTRY["reflected_fraction"]
    assert obs.resolve("reflected_fraction") == ("reflected_fraction", ef)
    mine = obs.PeakGauge(("ptfe", 2, False))
    assert obs.resolve(mine) == (mine.name, mine)
    assert obs.resolve_many("energy_error") == (("energy_error", obs.MaxEnergyError()),)
    assert obs.resolve_many(mine) == ((mine.name, mine),)
    assert [label for label, _ in obs.resolve_many(["reflected_fraction", mine])] == ["reflected_fraction", mine.name]
    with pytest.raises(ValueError, match="unknown observable 'colour'; valid: reflected_fraction, "):
        obs.resolve("colour")
    with pytest.raises(ValueError, match="must not be empty"):
        obs.resolve_many([])
    with pytest.raises(ValueError, match="unique"):
        obs.resolve_many([mine, obs.PeakGauge(("ptfe", 2, False))])
    with pytest.raises(TypeError):
        obs.resolve(3)


def test_a_custom_observable(sol):
    fn = lambda s: abs(s.v[:, 0]).max()  # noqa: E731
    o = obs.Custom("max_striker_speed", ("v",), fn, "m/s")
    assert isinstance(o, obs.Custom) and isinstance(o, obs.Observable)
    assert (o.name, o.fields, o.unit) == ("max_striker_speed", ("v",), "m/s")
    assert o == obs.Custom("max_striker_speed", ("v",), fn, "m/s")
    assert float(o(sol)) == pytest.approx(float(np.abs(np.asarray(sol.fields["v"])[:, 0]).max()))

    class Incomplete(obs.Observable):
        def __call__(self, s):
            return 0.0

    with pytest.raises(TypeError):
        Incomplete()


def test_signals_live_in_signals():
    for name in ("window_mean", "smooth_max", "dynamic", "peak", "incident_pulse", "reflected_pulse", "gap_opened",
                 "first_time"):
        assert hasattr(signals, name) and not hasattr(obs, name), name
    assert not hasattr(obs, "named") and not hasattr(obs, "_reused")


def test_observable_window_past_t_end_is_refused_before_work():
    """A window past t_end would be read from the last save: refused, naming
    the observable, its time and t_end (sweep, sensitivity, threshold, CLI)."""
    fig2 = jg.presets.fig2()
    msg = r"'reflected_fraction' reads the run up to t = 0.0006 s, but t_end = 0.0002 s"
    with pytest.raises(ValueError, match=msg):
        jg.sweep(fig2, {"magnetic_force": [0.0, 1.0]}, ["reflected_fraction"], 2e-4, progress_meter=jg.NoProgressMeter())
    with pytest.raises(ValueError, match=msg):
        jg.sensitivity(fig2, "reflected_fraction", "magnetic_force", 2e-4)
    with pytest.raises(ValueError, match="reads the run up to t = 0.0006 s"):
        jg.find_threshold(fig2, t_end=2e-4)
    with pytest.raises(ValueError, match="reads the run up to t = 0.0005 s"):
        jg.sweep(fig2, {"magnetic_force": [1.0]}, ["reflected_fraction_500us"], 2e-4, progress_meter=jg.NoProgressMeter())
    from jaxgran.cli import main

    with pytest.raises(SystemExit, match="reads the run up to"):
        main(["sweep", "--preset", "fig2", "--t-end", "2e-4", "--axis", "magnetic_force=0:1:2"])


# ---- saves too coarse for what is read from them are refused (issue 25, section 2) -------------


def test_a_window_holding_fewer_than_two_saves_is_refused_before_any_solve(no_solve):
    # reflected_fraction averages over 400-600 us: saves every 650 us put none in it
    with pytest.raises(jg.OptionError, match=r"'reflected_fraction' reads its window 0.0004-0.0006 s from the saves, "
                                             r"and save_every = 0.00065 s puts 0 save\(s\) in it") as e:
        jg.sweep(jg.presets.fig2(), {"magnetic_force": [1.0, 2.0]}, ["reflected_fraction"], 6.5e-4,
                 save_every=6.5e-4)
    assert e.value.option == "save_every"
    # in natural units the window scales with the impact's time: 70-72 tau of fig2 (5.62 us) is 11 us wide
    tau = float(jg.observe.natural_time(jg.presets.fig2()))
    narrow = jg.EnergyFraction("near", window=(70, 72), time_unit="natural")
    with pytest.raises(jg.OptionError, match=f"lower save_every to at most {tau:.4g} s"):
        jg.sensitivity(jg.presets.fig2(), narrow, ["magnetic_force"], t_end=5e-4, save_every=8e-6)


def test_a_pulse_sampled_more_coarsely_than_the_natural_time_is_refused(no_solve):
    fig2 = jg.presets.fig2()
    tau = float(jg.observe.natural_time(fig2))
    with pytest.raises(jg.OptionError, match=rf"'peak_gauge_steel8' reads a pulse .* longer than the impact's natural "
                                             rf"time {tau:.4g} s"):
        jg.sweep(fig2, {"magnetic_force": [1.0, 2.0]}, ["peak_gauge_steel8"], 2e-4, save_every=1.5e-4)
    with pytest.raises(jg.OptionError, match="reads a pulse"):  # an objective, and one wrapped in a Target
        jg.optimise(fig2, jg.Target("peak_gauge_steel8", 10.0), ["magnetic_force"], {"magnetic_force": (0.0, 5.0)},
                    t_end=2e-4, save_every=1e-4)
    # at the natural time itself, and for what reads no pulse (the energy balance), saves are fine
    obs.check_covered([("p", obs.resolve("peak_gauge_steel8")[1])], fig2, 2e-4, tau)
    obs.check_covered([("e", obs.resolve("energy_error")[1])], fig2, 2e-4, 1e-4)


def test_the_command_line_names_the_flag(tmp_path, capsys):
    from jaxgran.cli import main

    with pytest.raises(SystemExit) as e:
        main(["sweep", "--preset", "fig2", "--t-end", "2e-4", "--save-every", "1.5e-4", "--axis",
              "magnetic_force=1,2", "--observable", "peak_gauge_steel8", "--out", str(tmp_path / "s.nc")])
    assert "--save-every" in str(e.value) and "reads a pulse" in str(e.value)
    assert list(tmp_path.iterdir()) == []
