"""Observables reduced inside the time loop (the running forms of
`jaxgran.observe.reductions`, run by `jaxgran.integrate.solve.solve_reduced`)
give the values, result codes and forward derivatives of the saved-frames path
to rounding, and a lane that reduces in the loop is counted smaller."""

import jax
import numpy as np
import pytest

import jaxgran as jg
from jaxgran.integrate.estimate import estimate
from jaxgran.integrate.solve import make_config
from jaxgran.observe import observables as obs
from jaxgran.workflows import sweep as sweeps

T_END = 6e-4
DT = 1e-7
# relative 1e-12; absolute 1e-15 for values near zero (energy errors ~1e-8,
# a dissipated share of an undamped lane, a flag)
TOL = {"rtol": 1e-12, "atol": 1e-15}

REDUCIBLE = [name for name, o in obs.REGISTRY.items() if o.reducible]
FRAMES_ONLY = [name for name, o in obs.REGISTRY.items() if not o.reducible]
EXTRA = [
    obs.SmoothPeakGauge(("steel", 4, True), 0.05, window=(1e-4, 3e-4)),
    obs.EnergyFraction("near", window=(60.0, 90.0), time_unit="natural"),  # tau = 5.6-6 us here
    obs.EnergyFraction("transmitted", at=50.0, time_unit="natural"),
    obs.EnergyFraction("near", kinetic=True),  # at the last save
    obs.EnergyFraction("striker"),
    obs.EnergyFraction("interface", window=(1e-4, 2e-4)),
    obs.EnergyFraction("near", at=T_END),  # on the last save itself
    obs.EnergyFraction("dissipated", window=(4e-4, 6e-4)),
    obs.EnergyFraction("dissipated"),
    obs.EnergyFraction("dissipated", at=3e-4),
    obs.PeakGauge(("steel", 8, True), dynamic=False),
    obs.ArrivalCentroid(("steel", 4, True), (0.0, 2e-4), power=1.0),
    obs.GapOpened(0, 1),  # the striker bounces off
]
LABELS = REDUCIBLE + [o.name for o in EXTRA]


def damped_fig2():
    base = jg.presets.fig2()
    return jg.Setup(base.striker, base.segments, base.wall, gravity=base.gravity, magnetic_force=base.magnetic_force,
                    interface=base.interface, dissipation=jg.Viscoelastic(0.0))


@pytest.fixture(scope="module")
def both():
    """A lane without and one with damping (eta, as in tests/model/test_dissipation.py),
    both on the damped path, in the loop and on frames."""
    kw = {"axes": {"eta": [0.0, 3e6], "velocity": [0.3, 0.44]}, "observables": REDUCIBLE + EXTRA, "t_end": T_END,
          "grid": "zip", "dt": DT, "progress_meter": jg.NoProgressMeter()}
    return jg.sweep(damped_fig2(), **kw), jg.sweep(damped_fig2(), in_loop=False, **kw)


@pytest.mark.slow  # compiles both paths of several sweeps: ~20-45 s on 2 cores
def test_every_reducible_observable_agrees_with_the_frames(both):
    loop, frames = both
    assert loop.metadata["reduction"] == "in-loop" and frames.metadata["reduction"] == "frames"
    assert not loop.failed.any() and not frames.failed.any()
    assert frames.observables["energy_fraction_dissipated_final"][1] > 1e-3  # the damping acts
    for label in LABELS:
        np.testing.assert_allclose(loop.observables[label], frames.observables[label], **TOL, err_msg=label)


def test_observables_that_need_the_whole_trace_run_on_frames():
    # which peak is the incident one depends on the largest reading, known only at the end
    assert set(FRAMES_ONLY) == {"reflected_pulse_ratio", "arrival_steel4", "arrival_ptfe4"}
    assert not obs.Custom("c", ("v",), lambda sol: sol.v[-1, 0]).reducible
    pairs = obs.resolve_many(REDUCIBLE)
    assert sweeps._in_loop(None, pairs, "pefrl") and not sweeps._in_loop(False, pairs, "pefrl")
    assert not sweeps._in_loop(None, pairs, "tsit5")  # adaptive steps do not land on the saves
    mixed = obs.resolve_many(["reflected_fraction", "arrival_steel4"])
    assert not sweeps._in_loop(None, mixed, "pefrl")  # one needs frames: all run on frames
    with pytest.raises(ValueError, match=r"in_loop=True: the observables \['arrival_steel4'\] read the whole"):
        jg.sweep(jg.presets.fig2(), {"velocity": [0.44]}, ["reflected_fraction", "arrival_steel4"], T_END,
                 in_loop=True)
    with pytest.raises(ValueError, match="in_loop needs a fixed-step solver"):
        make_config(jg.presets.fig2(), T_END, solver="tsit5", in_loop=True)


@pytest.mark.slow  # compiles both paths of several sweeps: ~20-45 s on 2 cores
def test_result_codes_agree_drift_and_nonfinite():
    # at a 10 us step: lane 0.44 m/s drifts by 0.31 (under energy_tol), 5 m/s by
    # 0.69 (flagged), and 50 m/s becomes non-finite. (Saves every 10 us cannot resolve a pulse,
    # 5.6 us at 0.44 m/s, and a peak read from them is refused: energy shares and the drift only.)
    kw = {"axes": {"velocity": [0.44, 5.0, 50.0]}, "observables": ["reflected_fraction", "transmitted_fraction",
          "energy_error"], "t_end": T_END, "dt": 1e-5, "save_every": 1e-5, "energy_tol": 0.5, "progress_meter": jg.NoProgressMeter()}
    loop = jg.sweep(jg.presets.fig2(), **kw)
    frames = jg.sweep(jg.presets.fig2(), in_loop=False, **kw)
    assert loop.metadata["reduction"] == "in-loop"
    codes = [int(jg.Result.success._value), int(jg.Result.energy_drift._value), int(jg.Result.nonfinite._value)]
    assert frames.result.tolist() == codes and loop.result.tolist() == codes
    for k in kw["observables"]:
        np.testing.assert_allclose(loop.observables[k][:2], frames.observables[k][:2], **TOL, err_msg=k)
        assert np.isnan(loop.observables[k][2]) and np.isnan(frames.observables[k][2])


@pytest.mark.slow  # compiles both paths of several sweeps: ~20-45 s on 2 cores
def test_forward_derivative_agrees():
    """d/d(velocity) by jax.jvp through a sweep's lane, as `jaxgran.sensitivity`
    takes it (forward adjoint), in the loop and on frames."""
    pairs = obs.resolve_many([obs.EnergyFraction("near", window=(1e-4, 2e-4)),
                              obs.SmoothPeakGauge(("steel", 4, True), 0.05)])
    setup = jg.presets.fig2()
    fields = ("gauge", "segment_energy", "energy_error")

    def lane(in_loop):
        cfg = make_config(setup, 2e-4, save_every=1e-6, fields=fields, dt=2e-7, adjoint="forward", in_loop=in_loop)

        @jax.jit
        def f(v):
            return jg.integrate.solve.observe(jg.model.params.set_params(setup, {"velocity": v}), cfg, pairs)

        return jax.jvp(f, (0.44,), (1.0,))

    (v_loop, code_loop), (dv_loop, _) = lane(True)
    (v_frames, code_frames), (dv_frames, _) = lane(False)
    assert int(code_loop) == int(code_frames) == 0
    for label, _ in pairs:
        np.testing.assert_allclose(v_loop[label], v_frames[label], **TOL, err_msg=label)
        assert np.isfinite(dv_frames[label]) and dv_frames[label] != 0, label
        np.testing.assert_allclose(dv_loop[label], dv_frames[label], rtol=1e-12, err_msg=label)  # measured 1e-15


def test_a_lane_reduced_in_the_loop_is_counted_smaller():
    setup = jg.presets.fig2()
    kw = {"save_every": 1e-6, "fields": ("segment_energy", "energy_error"), "dt": 2e-8}
    frames, loop = make_config(setup, 1e-3, **kw), make_config(setup, 1e-3, in_loop=True, **kw)
    assert loop.in_loop and not frames.in_loop
    small, large = sweeps._bytes_per_lane(setup, loop), sweeps._bytes_per_lane(setup, frames)
    assert small < large / 5, (small, large)  # 1001 saves of 6 floats against one
    assert estimate(setup, loop).saved_bytes == 0 < estimate(setup, frames).saved_bytes
    budget = 1e8
    assert (sweeps._default_chunk(setup, loop, 10**6, 1, budget, "gpu")
            > sweeps._default_chunk(setup, frames, 10**6, 1, budget, "gpu"))


@pytest.mark.slow  # two compiles of a 2-lane program: ~6 s on 2 cores
def test_a_traced_substep_count_reduces_in_the_loop_as_on_frames():
    """The accuracy pilot's program (each lane its own traced sub-step count,
    `observe(..., substeps=)`) reduces in the loop where its observables can:
    the values and codes of the frames path, and of a run at that static step."""
    pairs = obs.resolve_many([obs.EnergyFraction("near", at=2e-4), obs.EnergyFraction("transmitted")])
    setup = jg.presets.fig2()
    lanes = jg.model.params.stack(setup, {"velocity": np.array([0.3, 0.44])})
    counts = np.array([3, 5])
    kw = {"save_every": 1e-6, "fields": ("segment_energy", "energy_error"), "dt": 1e-6, "adjoint": "forward"}

    def run(in_loop):
        cfg = make_config(setup, 2e-4, in_loop=in_loop, **kw)
        return jax.jit(jax.vmap(lambda s, n: jg.integrate.solve.observe(s, cfg, pairs, n)))(lanes, counts)

    (v_loop, code_loop), (v_frames, code_frames) = run(True), run(False)
    assert np.asarray(code_loop).tolist() == np.asarray(code_frames).tolist() == [0, 0]
    for label, _ in pairs:
        np.testing.assert_allclose(v_loop[label], v_frames[label], **TOL, err_msg=label)
    for i, n in enumerate(counts):  # the traced count is the step save_every / n
        one = jg.sweep(setup, {"velocity": [float(lanes.striker.velocity[i])]}, [o for _, o in pairs], 2e-4,
                       dt=1e-6 / n, save_every=1e-6, progress_meter=jg.NoProgressMeter())
        for label, _ in pairs:
            np.testing.assert_allclose(v_loop[label][i], one.observables[label][0], rtol=1e-10, err_msg=label)


@pytest.mark.slow  # two compiles of a 3-lane program: ~6 s on 2 cores
def test_the_pilot_program_at_one_count_for_every_lane_agrees_with_per_lane_counts():
    """The pilot asks one step per call: its program then takes the count
    unbatched (`_observe_lanes(shared=True)`), with the values and codes of
    the per-lane counts to rounding."""
    from jaxgran.integrate.solve import _observe_lanes

    pairs = tuple(obs.resolve_many([obs.EnergyFraction("near", at=2e-4)]))
    setup = jg.presets.fig2()
    lanes = jg.model.params.stack(setup, {"velocity": np.array([0.3, 0.44, 1.0])})
    cfg = make_config(setup, 2e-4, save_every=1e-6, fields=("segment_energy", "energy_error"), dt=1e-6,
                      adjoint="forward", in_loop=True)
    devices = (jax.local_devices()[0],)
    counts = np.full(3, 4)
    (v_one, c_one), (v_per, c_per) = (_observe_lanes(cfg, pairs, devices, shared=s)(lanes, counts)
                                      for s in (True, False))
    assert np.asarray(c_one).tolist() == np.asarray(c_per).tolist() == [0, 0, 0]
    label = pairs[0][0]
    assert len(set(np.asarray(v_one[label]).tolist())) == 3  # three lanes, three values
    np.testing.assert_allclose(v_one[label], v_per[label], **TOL)
