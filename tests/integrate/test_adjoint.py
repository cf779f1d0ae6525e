"""`jaxgran.integrate.adjoint`, the splittings' discrete adjoint, and the
derivatives of a run that it gives: against JAX's own reverse-mode derivative
of the diffrax run (diffrax's RecursiveCheckpointAdjoint, the path
`solve_setup` takes when the discrete adjoint is off), against forward mode
(jax.jvp), and against central finite differences of the same discrete solve."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgran as jg
import jaxgran.integrate.solve as solve_mod
from jaxgran.integrate.adjoint import splitting_ops
from jaxgran.integrate.solve import make_config, solve_setup, uses_discrete_adjoint
from jaxgran.model.params import set_params


def _loss(setup, cfg, fields, values):
    """A fixed linear functional of every saved field (weights a cosine
    pattern, each field scaled by its size at `values`)."""
    def weighted(values, scales):
        out, _, _ = solve_setup(set_params(setup, values), cfg)
        total = 0.0
        for name in fields:
            x = out[name]
            w = jnp.cos(0.37 * jnp.arange(x.size)).reshape(x.shape)
            total = total + jnp.sum(w * x) / scales[name]
        return total

    out, _, _ = solve_setup(set_params(setup, values), cfg)
    scales = {name: float(jnp.max(jnp.abs(out[name]))) + 1e-30 for name in fields}
    return lambda v: weighted(v, scales)


def _values(setup):
    """Per-bead masses and moduli off uniform, and a preload where a wall holds it."""
    m = float(np.asarray(setup.segments[-1].mass).ravel()[0])
    n = setup.segments[-1].count
    values = {"protector.mass": m * (1 + 0.2 * np.sin(np.arange(n))),
              "protector.E": 193e9 * (1 + 0.1 * np.cos(np.arange(n))), "velocity": 0.5}
    return values if setup.wall is None else {**values, "magnetic_force": 1.3}


def test_splitting_ops_follow_the_class_sequences():
    assert splitting_ops(jg.VelocityVerlet) == (("kick", 0.5, 0.0), ("drift", 1.0, 0.0), ("kick", 0.5, 1.0))
    ops = splitting_ops(jg.PEFRL)
    assert [op for op, _, _ in ops] == ["drift", "kick"] * 4 + ["drift"]
    assert [c for op, c, _ in ops if op == "kick"] == list(jg.PEFRL.kicks)
    assert [c for op, c, _ in ops if op == "drift"] == list(jg.PEFRL.drifts)
    assert sum(c for op, c, _ in ops if op == "drift") == pytest.approx(1.0, abs=1e-15)
    # each kick reads the force at the time the solver's kicks do (the drifts before it)
    kicks = [at for op, _, at in ops if op == "kick"]
    assert kicks == pytest.approx(jg.PEFRL()._kick_times(), abs=1e-15)
    assert [at for op, _, at in splitting_ops(jg.VelocityVerlet) if op == "kick"] == jg.VelocityVerlet()._kick_times()


# ~23 s a case (diffrax's reverse mode compiles slowly): all in the slow pass. By default
# test_jvp_matches_finite_difference_and_grad (below) checks the adjoint against forward mode (1e-10) and differences
@pytest.mark.slow
@pytest.mark.parametrize("solver,wall", [("pefrl", True), ("verlet", True), ("pefrl", False), ("verlet", False)])
def test_discrete_adjoint_equals_autodiff_of_the_diffrax_run(solver, wall, monkeypatch):
    setup = jg.presets.protector(4, 4)
    if not wall:
        setup = jg.Setup(setup.striker, setup.segments, None, interface=1)
    # not energy_error: (H - H0) / E_in is a rounding-sized difference of large
    # terms, and its derivative, the difference of their large derivatives,
    # agrees between the two methods only to ~1e-8 (rounding in both)
    fields = ("u", "v", "contact_force", "gauge", "segment_energy")
    cfg = make_config(setup, 1e-4, save_every=1e-5, dt=1e-7, fields=fields, solver=solver)
    assert uses_discrete_adjoint(cfg)
    values = _values(setup)
    f = _loss(setup, cfg, fields, values)
    value, g_adjoint = jax.value_and_grad(f)(values)
    monkeypatch.setattr(solve_mod, "uses_discrete_adjoint", lambda *a, **k: False)
    value_ref, g_ref = jax.value_and_grad(f)(values)
    assert float(value) == pytest.approx(float(value_ref), rel=1e-14)  # the same forward run (another program)
    for name in values:
        a, b = np.asarray(g_adjoint[name]), np.asarray(g_ref[name])
        assert np.all(np.isfinite(a)) and np.any(b != 0), name
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12 * np.max(np.abs(b)), err_msg=name)


@pytest.mark.slow  # reverse mode against differences also runs by default, in test_grad_matches_finite_difference
def test_discrete_adjoint_matches_central_differences():
    setup = jg.presets.protector(4, 4)
    fields = ("contact_force", "gauge")  # smooth in the parameters; energy_error is rounding-sized
    cfg = make_config(setup, 2e-4, save_every=1e-5, dt=5e-8, fields=fields)
    values = _values(setup)
    f = _loss(setup, cfg, fields, values)
    g = jax.grad(f)(values)
    for name, k in (("protector.mass", 2), ("protector.E", 1), ("velocity", None)):
        x = np.asarray(values[name], dtype=float)
        h = 1e-6 * (np.abs(x.ravel()[0 if k is None else k]))
        plus, minus = x.copy(), x.copy()
        if k is None:
            plus, minus = x + h, x - h
        else:
            plus[k] += h
            minus[k] -= h
        fd = (f({**values, name: plus}) - f({**values, name: minus})) / (2 * h)
        got = np.asarray(g[name]).ravel()[0 if k is None else k]
        assert got == pytest.approx(float(fd), rel=1e-5), name


def test_vmapped_lanes_get_their_own_gradients():
    setup = jg.presets.protector(4, 4)
    fields = ("contact_force",)
    cfg = make_config(setup, 1e-4, save_every=1e-5, dt=1e-7, fields=fields)

    def f(v):
        out, _, _ = solve_setup(set_params(setup, {"velocity": v}), cfg)
        return jnp.sum(out["contact_force"][:, -1])

    vs = jnp.array([0.3, 0.5, 0.8])
    batched = jax.jit(jax.vmap(jax.grad(f)))(vs)
    grad = jax.jit(jax.grad(f))
    one_by_one = np.array([float(grad(v)) for v in vs])
    np.testing.assert_allclose(np.asarray(batched), one_by_one, rtol=1e-12)


def test_only_undamped_reverse_mode_splittings_take_it():
    setup = jg.presets.protector(4, 4)
    assert uses_discrete_adjoint(make_config(setup, 1e-4, save_every=1e-5))
    assert not uses_discrete_adjoint(make_config(setup, 1e-4, save_every=1e-5, adjoint="forward"))
    assert not uses_discrete_adjoint(make_config(setup, 1e-4, save_every=1e-5, solver="tsit5"))
    assert not uses_discrete_adjoint(make_config(setup, 1e-4, save_every=1e-5, damped=True))
    assert not uses_discrete_adjoint(make_config(setup, 1e-4, save_every=1e-5), substeps=jnp.asarray(3))


DT = 2e-8  # converged for the derivative: dt = 1e-8 changes it by 1e-5 relative
T_END = 4e-4  # past the interface: gaps have opened and closed


def reflected_fraction(force, adjoint="reverse"):
    setup = eqx.tree_at(lambda s: s.magnetic_force, jg.presets.fig2(), force)
    sol = jg.simulate(setup, T_END, save_every=2e-5, dt=DT, fields=("segment_energy",), mode=adjoint)
    return sol.energy_fraction("near")[-1]


@pytest.fixture(scope="module")
def finite_difference():
    # the map is only C^1 (Hertz force ~ delta^(3/2)), so the FD step must be small
    h = 1e-5
    return float((reflected_fraction(2.38 + h) - reflected_fraction(2.38 - h)) / (2 * h))


def test_grad_matches_finite_difference(finite_difference):
    g = float(jax.grad(reflected_fraction)(2.38))
    assert np.isfinite(g)
    assert g == pytest.approx(finite_difference, rel=1e-4)


def test_jvp_matches_finite_difference_and_grad(finite_difference):
    _, tangent = jax.jvp(lambda f: reflected_fraction(f, "forward"), (2.38,), (1.0,))
    assert np.isfinite(float(tangent))
    assert float(tangent) == pytest.approx(finite_difference, rel=1e-4)
    assert float(tangent) == pytest.approx(float(jax.grad(reflected_fraction)(2.38)), rel=1e-10)
