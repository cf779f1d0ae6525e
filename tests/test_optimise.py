"""Design by gradient: the reparametrisation, the objectives' gradients, the
driver's guarantees (bounds, constraints, failed solves), and the CLI."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgran as jg
from jaxgran import cli
from jaxgran.observe import objectives
from jaxgran.model import presets
from jaxgran.io import scenario
from jaxgran.model.chain import reversed_chain
from jaxgran.observe.objectives import Objective
from jaxgran.workflows.optimise import TotalMass, design_problem, optimise

M = presets.STEEL_BEAD_MASS


def small_protector():
    return presets.protector(n_chain=3, n_protector=4)


PROTECTOR_BOUNDS = {"protector.mass": (0.2 * M, 3 * M), "protector.E": (1e9, 2e11)}


# ---- the reversed chain --------------------------------------------------------------


def test_reversed_fig2_is_the_fig2_reversed_preset_and_reversing_twice_is_the_identity():
    for a, b in ((reversed_chain(presets.fig2()), presets.fig2_reversed()),
                 (reversed_chain(reversed_chain(presets.fig2())), presets.fig2())):
        la, ta = jax.tree_util.tree_flatten(a)
        lb, tb = jax.tree_util.tree_flatten(b)
        assert ta == tb
        assert all(np.array_equal(x, y) for x, y in zip(la, lb))


def test_reversed_chain_flips_per_bead_arrays():
    s = small_protector()
    masses = M * np.array([0.5, 1.0, 1.5, 2.0])
    s = jg.model.params.set_params(s, {"protector.mass": masses})
    r = reversed_chain(s)
    assert [seg.name for seg in r.segments] == ["protector", "steel"]
    assert np.array_equal(np.asarray(r.segments[0].mass), masses[::-1])
    assert np.array_equal(np.asarray(jg.model.chain.body_masses(r))[1:], np.asarray(jg.model.chain.body_masses(s))[1:][::-1])


def test_reversed_chain_keeps_the_striker_and_wall_contacts_and_reverses_the_rest():
    s = presets.fig2()
    eta = np.arange(s.n_contacts, dtype=float)
    s = jg.Setup(s.striker, s.segments, s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force,
                 interface=s.interface, dissipation=jg.Viscoelastic(eta))
    r = reversed_chain(s)
    e = np.asarray(r.dissipation.eta)
    assert e[0] == 0 and e[-1] == eta[-1] and np.array_equal(e[1:-1], eta[1:-1][::-1])
    assert np.array_equal(np.asarray(reversed_chain(r).dissipation.eta), eta)


# ---- the reparametrisation -------------------------------------------------------------


def test_reparametrisation_keeps_bounds_and_the_total_mass_for_any_z():
    s = small_protector()
    pb = design_problem(s, "peak_wall_force", list(PROTECTOR_BOUNDS), PROTECTOR_BOUNDS, constraints=[TotalMass("protector")],
                 t_end=2e-4)
    total = 4 * M
    rng = np.random.default_rng(1)
    for scale in (0.1, 3.0, 30.0):  # near the middle, and deep into the sigmoids' saturated ends
        for _ in range(20):
            z = rng.normal(scale=scale, size=pb.reparam.n)
            p = pb.params(z)
            for name, (lo, hi) in PROTECTOR_BOUNDS.items():
                assert np.all(p[name] >= lo) and np.all(p[name] <= hi), name
            assert abs(p["protector.mass"].sum() - total) <= 1e-12 * total


def test_the_shift_of_a_fixed_total_has_the_implicit_function_derivative():
    # the map z -> masses keeps sum = M, so its Jacobian's columns each sum to 0,
    # and it matches central differences
    s = small_protector()
    pb = design_problem(s, "peak_wall_force", ["protector.mass"], {"protector.mass": (0.2 * M, 3 * M)},
                 constraints=[TotalMass("protector")], t_end=2e-4)
    z = np.array([0.3, -1.2, 2.0, 0.5])
    J = np.asarray(jax.jacfwd(lambda zz: pb.reparam.params(zz)["protector.mass"])(jnp.asarray(z)))
    assert np.max(np.abs(J.sum(axis=0))) < 1e-12 * M
    h = 1e-5
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        fd = (pb.params(z + e)["protector.mass"] - pb.params(z - e)["protector.mass"]) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-6, atol=1e-9 * M)


def test_start_zero_is_the_setup_itself():
    s = presets.fig2()
    pb = design_problem(s, "reflected_fraction", ["magnetic_force"], {"magnetic_force": (0.0, 5.0)})
    assert abs(pb.params(pb.z0[0])["magnetic_force"] - 2.38) < 1e-12


# ---- each objective's gradient against a central difference --------------------------------


def _check_gradient(setup, objective, names, bounds, t_end, z=None, rtol=2e-3):
    pb = design_problem(setup, objective, names, bounds, t_end=t_end, mode="forward")
    z = pb.z0 if z is None else np.atleast_2d(z)
    f, g, code = pb.values_and_grads(z)
    assert code[0] == 0
    h = 1e-4
    for k in range(pb.reparam.n):
        e = np.zeros(pb.reparam.n)
        e[k] = h
        fp, _ = pb.values(z + e)
        fm, _ = pb.values(z - e)
        fd = (fp[0] - fm[0]) / (2 * h)
        assert abs(g[0, k] - fd) <= rtol * abs(fd) + 1e-9 * abs(f[0]), (objective, k, g[0, k], fd)
        assert abs(fd) > 0  # the parameter acts on the objective
    return f[0]


def test_peak_wall_force_gradient_matches_a_central_difference():
    s = small_protector()
    # heavier and softer beads: a design away from the uniform start
    _check_gradient(s, "peak_wall_force", ["protector.mass[1]", "protector.E[3]"],
                    {"protector.mass[1]": (0.2 * M, 3 * M), "protector.E[3]": (1e9, 2e11)}, 2e-4)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["transmitted_impulse", "transmitted_energy"])
def test_wall_objectives_gradients_match_a_central_difference(name):
    s = small_protector()
    _check_gradient(s, name, ["protector.mass[1]", "velocity"],
                    {"protector.mass[1]": (0.2 * M, 3 * M), "velocity": (0.1, 1.0)}, 2e-4)


@pytest.mark.slow
def test_diode_and_reflection_gradients_match_a_central_difference():
    s = presets.fig2()
    b = {"magnetic_force": (0.0, 5.0), "ptfe.E": (0.3e9, 5e9)}
    _check_gradient(s, "diode_asymmetry", list(b), b, 6.2e-4)
    _check_gradient(s, objectives.target("reflected_fraction", 0.3), ["magnetic_force"],
                    {"magnetic_force": (0.0, 5.0)}, 6.2e-4)
    _check_gradient(s, "reflected_fraction", ["magnetic_force", "ptfe.E"], b, 6.2e-4)


@pytest.mark.slow
def test_delay_gradient_matches_a_central_difference():
    s = presets.fig2()
    _check_gradient(s, objectives.delay(("steel", 4, True), (1.0e-4, 3.0e-4)), ["magnetic_force"],
                    {"magnetic_force": (0.5, 5.0)}, 3.1e-4)


def test_peak_wall_force_is_the_smooth_maximum_of_the_simulated_wall_force():
    # an independent evaluation from simulate's saved contact forces
    s = small_protector()
    T = 0.05
    pb = design_problem(s, objectives.PeakWallForce(T), ["velocity"], {"velocity": (0.1, 1.0)}, t_end=2e-4)
    f, _ = pb.values(pb.z0)
    sol = jg.simulate(s, 2e-4, save_every=1e-6, dt=pb.cfg.dt)
    F = np.asarray(sol.contact_force[:, -1])
    F = F - F[0]
    expected = T * (np.log(np.sum(np.exp((F - F.max()) / T))) + F.max() / T - np.log(F.size))
    assert abs(f[0] - expected) < 1e-9 * expected
    assert F.max() - T * np.log(F.size) <= f[0] <= F.max()


# ---- the driver --------------------------------------------------------------------------


@pytest.mark.slow
def test_protector_improves_within_bounds_at_a_fixed_total_mass():
    s = small_protector()
    total = 4 * M
    r = optimise(s, "peak_wall_force", list(PROTECTOR_BOUNDS), PROTECTOR_BOUNDS, constraints=[TotalMass("protector")],
                 t_end=2.5e-4, steps=12, starts=2, progress_meter=jg.NoProgressMeter())
    assert r.mode == "reverse"  # 8 scalar parameters
    assert r.objective < r.initial
    assert r.history["objective"].shape == (12, 2)
    assert r.n_solves == 24 and r.n_evaluations == 24
    for name, (lo, hi) in PROTECTOR_BOUNDS.items():
        hist = r.history["params"][name]
        assert np.all(hist >= lo) and np.all(hist <= hi)
    assert np.max(np.abs(r.history["params"]["protector.mass"].sum(axis=-1) - total)) <= 1e-12 * total
    # the reported best is what the set-up it returns gives
    pb = design_problem(r.setup, "peak_wall_force", ["velocity"], {"velocity": (0.1, 1.0)}, t_end=2.5e-4, dt=r.dt)
    assert abs(pb.values(pb.z0)[0][0] - r.objective) < 1e-9 * r.objective


class _NaNBeyond(Objective):
    """(F - 4)^2, but NaN (a failed evaluation) for F > 3: the optimiser is
    pulled into the failing region and must back off without being poisoned."""

    name = "nan_beyond_3"
    unit = "N^2"
    fields = ("segment_energy",)

    def __call__(self, sols):
        F = sols[0].setup.magnetic_force
        return jnp.where(F > 3.0, jnp.nan, (F - 4.0) ** 2)


def test_a_failed_evaluation_is_recorded_and_its_step_rejected():
    s = presets.fig2()
    r = optimise(s, _NaNBeyond(), ["magnetic_force"], {"magnetic_force": (0.0, 5.0)}, t_end=2e-5, steps=25,
                 progress_meter=jg.NoProgressMeter(), optimiser=__import__("optax").sgd(0.5))
    acc = r.history["accepted"][:, 0]
    assert not acc.all()  # it stepped into F > 3 ...
    assert np.all(np.isnan(r.history["objective"][~acc, 0]))  # ... recorded as failed
    assert np.all(r.history["params"]["magnetic_force"][~acc, 0] > 3.0)
    assert np.isfinite(r.objective) and r.params["magnetic_force"] <= 3.0
    assert r.objective == np.nanmin(r.history["objective"])


@pytest.mark.slow
def test_every_solve_failing_is_an_error_not_a_nan():
    s = presets.fig2()
    with pytest.raises(RuntimeError, match="no evaluation succeeded"):
        optimise(s, "reflected_fraction", ["magnetic_force"], {"magnetic_force": (0.0, 5.0)}, steps=3,
                 progress_meter=jg.NoProgressMeter(), energy_tol=1e-14)


@pytest.mark.slow
def test_max_solves_stops_the_run():
    s = small_protector()
    r = optimise(s, "peak_wall_force", ["velocity"], {"velocity": (0.1, 1.0)}, t_end=2e-4, steps=50, starts=2,
                 max_solves=7, progress_meter=jg.NoProgressMeter())
    assert r.n_solves == 6 and r.stopped.startswith("max_solves")


@pytest.mark.parametrize("kwargs, match", [
    ({"bounds": {}}, "bounds missing"),
    ({"bounds": {"magnetic_force": (3.0, 1.0)}}, "lo < hi"),
    ({"bounds": {"magnetic_force": (3.0, 5.0)}}, "outside bounds"),
    ({"bounds": {"magnetic_force": (0.0, 5.0), "gravity": (0, 10)}}, "not among the optimised"),
    ({"bounds": {"magnetic_force": (0.0, float("inf"))}}, "finite"),
    ({"t_end": 3e-4}, "reads the run up to"),
    ({"objective": "no_such"}, "unknown objective"),
    ({"params": ["ptfe.density"]}, "has no effect"),
    ({"constraints": [TotalMass("ptfe")]}, "needs the whole array"),
    ({"steps": 0}, "steps must be"),
    ({"starts": 2, "max_solves": 1}, "fewer than one evaluation"),
    ({"scales": {"magnetic_force": "cubic"}}, "'linear' or 'log'"),
    ({"steps": 10**9}, r"steps = 1,000,000,000 with starts = 1 would keep 40 GB of history"),
])
def test_bad_arguments_are_refused_before_any_solve(kwargs, match):
    args = {"objective": "reflected_fraction", "params": ["magnetic_force"],
            "bounds": {"magnetic_force": (0.0, 5.0)}} | kwargs
    with pytest.raises((ValueError, TypeError), match=match):
        optimise(presets.fig2(), args.pop("objective"), args.pop("params"), args.pop("bounds"), progress_meter=jg.NoProgressMeter(),
                 **args)


def test_a_large_optimisation_prints_its_estimate_first(capsys):
    """steps x starts solves, each with a forward-mode gradient (~2 solves for
    one parameter), at ~10^4 steps x 43 bodies per solve: the note comes
    before any solve and names each factor."""
    from jaxgran.workflows.optimise import _check_size

    pb = design_problem(presets.fig2(), "reflected_fraction", ["magnetic_force"], {"magnetic_force": (0.0, 5.0)})
    _check_size(pb, 3, 1, None)
    assert capsys.readouterr().err == ""
    _check_size(pb, 100_000, 4, None)
    err = capsys.readouterr().err
    assert "large optimisation: estimate: up to 400,000 solves" in err
    assert "100,000 steps x 4 starts x 1 simulation(s), forward mode, ~2x" in err
    _check_size(pb, 100_000, 4, 8)  # max_solves caps the steps: 2 per start
    assert capsys.readouterr().err == ""


def test_total_mass_out_of_reach_of_the_bounds_is_refused():
    with pytest.raises(ValueError, match="strictly between"):
        design_problem(small_protector(), "peak_wall_force", ["protector.mass"], {"protector.mass": (0.5 * M, 2 * M)},
                constraints=[TotalMass("protector", 10 * M)], t_end=2e-4)


def test_wall_objective_without_a_wall_is_refused():
    s = presets.protector(3, 3)
    free = jg.Setup(s.striker, s.segments, None, interface=1)
    with pytest.raises(ValueError, match="no wall"):
        design_problem(free, "peak_wall_force", ["velocity"], {"velocity": (0.1, 1.0)}, t_end=2e-4)


# ---- the command line --------------------------------------------------------------------


@pytest.mark.slow  # an optimisation and a simulation through the CLI (~12 s)
def test_cli_optimise_round_trips_through_simulate(tmp_path, capsys):
    out, best = tmp_path / "r.json", tmp_path / "best.toml"
    src = tmp_path / "p.toml"
    src.write_text(scenario.dumps(small_protector(), {"t_end": 2e-4, "save_every": 1e-6}))
    rc = cli.main(["optimise", str(src), "--objective", "peak_wall_force", "--param", f"protector.mass={0.2 * M}:{3 * M}",
                   "--fix-total", "protector.mass", "--steps", "4", "--quiet", "--out", str(out),
                   "--scenario-out", str(best)])
    assert rc == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("optimise peak_wall_force")
    res = json.loads(out.read_text())
    assert {"objective", "initial", "params", "n_solves", "history", "stopped"} <= set(res)
    assert res["n_solves"] == 4 and res["objective"] <= res["initial"]
    assert abs(sum(res["params"]["protector.mass"]) - 4 * M) <= 1e-12 * 4 * M
    # simulate the written scenario and compute the objective from its own output
    run_nc = tmp_path / "run.nc"
    assert cli.main(["simulate", str(best), "--out", str(run_nc)]) == 0
    import xarray as xr

    with xr.open_dataset(run_nc, engine="h5netcdf") as ds:
        F = ds["contact_force"].values[:, -1]
    F = F - F[0]
    T = 0.05
    value = T * (np.log(np.sum(np.exp((F - F.max()) / T))) + F.max() / T - np.log(F.size))
    assert abs(value - res["objective"]) < 1e-9 * res["objective"]


@pytest.mark.parametrize("argv, match", [
    (["--param", "protector.E=5:1"], "finite LO < HI"),
    (["--param", "protector.E"], "NAME=LO:HI"),
    (["--param", "protector.E=1e9:2e11", "--out", "r.txt"], ".json"),
    (["--param", "protector.E=1e9:2e11", "--fix-total", "protector.E"], "SEGMENT.mass"),
    (["--param", "protector.E=1e9:2e11", "--param", "protector.E=1e9:3e11"], "more than once"),
    (["--param", "nope=1:2"], "unknown parameter"),
])
def test_cli_optimise_refuses_bad_flags(tmp_path, argv, match, capsys):
    base = ["optimise", "--preset", "protector", "--objective", "peak_wall_force", "--quiet"]
    if "--out" not in argv:
        argv = argv + ["--out", str(tmp_path / "r.json")]
    with pytest.raises(SystemExit) as e:
        cli.main(base + argv)
    assert match in str(e.value)
    assert not (tmp_path / "r.json").exists()
