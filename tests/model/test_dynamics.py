"""`jaxgran.model.dynamics`, the equations of motion: the static state is in
equilibrium; the force is minus the gradient of the energy (jax.grad of the
potential) and the Hertz law's; a two-bead collision exchanges velocities; and
the solitary wave's speed and width against the long-wave theory; in damped runs
the saved forces are the total force of an independent integrator (tests/reference_column.py).

Theory (docs/physics.md, "Long-wave theory"; Nesterenko 2001, ch. 1):
  no preload:  V_s = 0.6802 (2E / (a rho^(3/2) (1 - nu^2)))^(1/3) F_m^(1/6),
  preload F_0, f_r = F_m / F_0:
  V_s = 0.9314 (4 E^2 F_0 / (a^2 rho^3 (1 - nu^2)^2))^(1/6) (f_r^(2/3) - 1)^(-1)
        {(4/15) [3 + 2 f_r^(5/3) - 5 f_r^(2/3)]}^(1/2).
The discrete chain runs ~1-2 % faster than the long-wave formula.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import BEAD, DAMPING_LAWS, damped_fig2, peak_time, steel_chain
from reference_column import Column

import jaxgran as jg
from jaxgran.model import materials

E, NU, RHO = 193e9, 0.30, 8000.0


def vs_free(Fm):
    return 0.6802 * (2 * E / (BEAD * RHO**1.5 * (1 - NU**2))) ** (1 / 3) * Fm ** (1 / 6)


def vs_preloaded(Fm, F0):
    fr = Fm / F0
    c0 = 0.9314 * (4 * E**2 * F0 / (BEAD**2 * RHO**3 * (1 - NU**2) ** 2)) ** (1 / 6)
    return c0 / (fr ** (2 / 3) - 1) * np.sqrt(4 / 15 * (3 + 2 * fr ** (5 / 3) - 5 * fr ** (2 / 3)))


def measure(velocity, preload, i=40, j=100, n=130, t_end=1.3e-3):
    setup = steel_chain(n, velocity, preload)
    sol = jg.simulate(setup, t_end, save_every=2e-7, fields=("contact_force",), energy_tol=None)
    F, t = np.asarray(sol.contact_force), np.asarray(sol.ts)
    ti, Fi = peak_time(t, F[:, i])
    tj, Fj = peak_time(t, F[:, j])
    return (j - i) * BEAD / (tj - ti), 0.5 * (Fi + Fj), F, t, ti


@pytest.mark.parametrize("velocity", [0.01, 0.1, 1.0])
def test_speed_without_preload(velocity):
    V, Fm, F, t, ti = measure(velocity, 0.0, t_end=1.4e-3 * (0.44 / velocity) ** 0.2)
    ratio = V / vs_free(Fm)
    assert 1.0 < ratio < 1.02, ratio  # discrete chain a little faster than long-wave theory
    # width: the long-wave pulse is F ~ cos^6(pi x / L) on |x| < L/2, L = 5 pi a / sqrt(10),
    # whose force-weighted standard deviation is 0.1199 L.
    prof = F[np.argmin(np.abs(t - ti))]
    x = np.arange(prof.size) * BEAD
    mean = np.sum(x * prof) / prof.sum()
    sigma = np.sqrt(np.sum((x - mean) ** 2 * prof) / prof.sum())
    width = sigma / 0.1199 / BEAD
    assert width == pytest.approx(5 * np.pi / np.sqrt(10), rel=0.1), width


@pytest.mark.parametrize("velocity,preload,fr_target", [(0.05, 1.0, 2.0), (0.15, 1.0, 5.0), (0.3, 0.5, 20.0)])
def test_speed_with_preload(velocity, preload, fr_target):
    V, Fm, *_ = measure(velocity, preload)
    fr = Fm / preload
    assert fr == pytest.approx(fr_target, rel=0.15)
    assert V / vs_preloaded(Fm, preload) == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize("name", ["fig1", "fig2", "fig3", "fig2_reversed"])
def test_static_residual(name):
    setup = jg.presets.get(name)
    dyn = jg.dynamics(setup)
    force = np.asarray(dyn.conservative_force(dyn.u0))[1:]  # beads; the striker falls freely
    load = float(np.asarray(dyn.F0).max())
    assert np.abs(force).max() < 1e-9 * load
    # overlaps at rest reproduce F0 = A delta0^(3/2); overlaps are differences of
    # displacements that add up over the chain (2 mm for fig3's 2000 contacts
    # against 1 um overlaps), which costs about three of float64's 16 digits.
    np.testing.assert_allclose(np.asarray(dyn.elastic_force(dyn.u0))[1:], np.asarray(dyn.F0)[1:], rtol=1e-11)
    # the interface of fig2 carries F_m + weight of the 21 beads above it (docs/physics.md, "Loads and the static state": 2.473 N)
    if name == "fig2":
        iface = setup.interface_contact()
        assert float(dyn.F0[iface]) == pytest.approx(2.38 + 21 * 0.45e-3 * 9.81, rel=1e-12)


def test_head_on_collision_exchanges_velocities():
    mat = materials.ss316()
    d = 4.76e-3
    m = jg.model.chain.sphere_mass(d, mat.density)
    setup = jg.Setup(jg.Striker(m, 0.3, mat, shape="sphere", diameter=d), [jg.Segment(mat, 1, d)], wall=None)
    sol = jg.simulate(setup, 3e-5, save_every=1e-6, fields=("v", "contact_force"))
    v = np.asarray(sol.v)
    assert np.asarray(sol.contact_force)[-1].max() == 0.0  # separated again
    np.testing.assert_allclose(v[-1], [0.0, 0.3], atol=1e-6 * 0.3)


def test_force_is_minus_gradient_and_matches_hertz():
    dyn = jg.dynamics(jg.presets.fig2())
    u = dyn.u0 + 1e-7 * jnp.sin(jnp.arange(dyn.u0.size))
    F = dyn.elastic_force(u)
    net = -jnp.concatenate([F[:1], F[1:] - F[:-1]]) + dyn.f_ext  # bodies 0..N, wall contact last
    np.testing.assert_allclose(np.asarray(dyn.conservative_force(u)), np.asarray(net), rtol=1e-10, atol=1e-12)
    delta = dyn.overlaps(u)
    np.testing.assert_allclose(np.asarray(F), np.asarray(dyn.law.A * jnp.maximum(delta, 0) ** 1.5), rtol=1e-14)
    # the trap of docs/physics.md ("Finite gradients at zero overlap"): the gradient of the force law is finite for separated contacts
    g = jax.grad(lambda d: jg.model.contact.hertz_force(d, 1.0))(jnp.asarray(-1e-7))
    assert float(g) == 0.0


def test_hot_path_force_equals_autodiff_of_the_energy():
    """The integrator's assembled force equals -dV/du (jax.grad of the potential)
    plus the dashpot, for touching and separated contacts alike."""
    base = jg.presets.fig2()
    for damping in (0.0, 0.07):
        setup = jg.Setup(base.striker, base.segments, base.wall, gravity=9.81, magnetic_force=2.38,
                         damping=damping, interface=2)
        dyn = jg.dynamics(setup)
        k = jnp.arange(dyn.u0.size)
        u = dyn.u0 + 2e-6 * jnp.sin(1.7 * k)  # some contacts open, some pressed
        v = 0.1 * jnp.cos(0.9 * k)
        assert bool(jnp.any(dyn.overlaps(u) < 0)) and bool(jnp.any(dyn.overlaps(u) > 0))
        expect = dyn.conservative_force(u) + dyn.dissipative_force(u, v)
        np.testing.assert_allclose(np.asarray(dyn.force(u, v)), np.asarray(expect), rtol=1e-12, atol=1e-12)


# ---- damped runs save the total force (docs/physics.md, "What the saved forces hold") -------


def gauge_errors(law, allow_pull, t_end=1e-3):
    """Largest |gauge - reference| of each bead over its peak |reference|,
    and the same for the total and the elastic force of each contact, at a
    quarter of the default step (docs/physics.md, "What the saved forces hold")."""
    coef = DAMPING_LAWS[law][1]
    s = damped_fig2(law, coef, allow_pull)
    save = 1e-6
    dt = save / np.ceil(save / (jg.choose_dt(s) / 4))
    sol = jg.simulate(s, t_end, save_every=save, dt=dt, fields=("gauge", "contact_force", "elastic_force"))
    g_ref, total_ref, elastic_ref = Column.of(s).run(t_end, np.asarray(sol.ts), law, coef, allow_pull)
    err = np.abs(np.asarray(sol.gauge) - g_ref).max(0) / np.abs(g_ref).max(0)
    err_total = np.abs(np.asarray(sol.contact_force) - total_ref).max(0) / np.abs(total_ref).max(0)
    err_el = np.abs(np.asarray(sol.fields["elastic_force"]) - elastic_ref).max(0) / np.abs(elastic_ref).max(0)
    return s, sol, g_ref, err, err_total, err_el


def test_damped_gauges_are_the_total_force_of_an_independent_integrator():
    """The issue's case: Kuwabara-Kono damping on every contact of fig2, eta =
    5e7 1/(m s), allow_pull. Every gauge, contact force and elastic part agrees
    within 1e-4 of its peak; the elastic part alone (what was saved before)
    misses the 4th PTFE gauge by over 1 %."""
    s, sol, g_ref, err, err_total, err_el = gauge_errors("viscoelastic", True)
    assert err.max() < 1e-4 and err_total.max() < 1e-4 and err_el.max() < 1e-4  # measured 1.3e-5, 1.9e-5, 1.9e-5
    k = s.bead("ptfe", 4) - 1
    elastic = np.asarray(sol.fields["elastic_force"])
    elastic_gauge = 0.5 * (elastic[:, k] + elastic[:, k + 1])
    assert np.abs(elastic_gauge - g_ref[:, k]).max() / np.abs(g_ref[:, k]).max() > 0.01


@pytest.mark.slow
@pytest.mark.parametrize("allow_pull", [False, True])
@pytest.mark.parametrize("law", sorted(DAMPING_LAWS))
def test_every_law_clipped_or_pulling_matches_the_independent_integrator(law, allow_pull):
    """Every gauge and the wall force (a load cell under the wall) within 1e-4
    of its peak. The dashpot's force jumps when a contact closes, and its
    worst single contact force, pulling, errs by 1.4e-4 at this step (its
    gauges by 8.4e-5): docs/physics.md, "Accuracy" under "Dissipation"."""
    _, _, _, err, err_total, _ = gauge_errors(law, allow_pull)
    assert err.max() < 1e-4 and err_total[-1] < 1e-4


def test_the_elastic_part_is_saved_by_default_in_damped_runs_only():
    damped = jg.simulate(damped_fig2("viscoelastic", 5e7, False), 1e-4)
    elastic = jg.simulate(jg.presets.fig2(), 1e-4)
    assert "elastic_force" in damped.fields and "elastic_force" not in elastic.fields
    F, Fe = np.asarray(damped.contact_force), np.asarray(damped.fields["elastic_force"])
    assert np.all(F >= 0) and np.abs(F - Fe).max() > 0.005 * Fe.max()  # the viscous part, 0.23 N of 27 N
    # a zero coefficient compiled in (a sweep lane at eta = 0) adds exact zeros
    zero = jg.simulate(damped_fig2("viscoelastic", 0.0, False), 1e-4, fields=("contact_force", "elastic_force"))
    np.testing.assert_array_equal(np.asarray(zero.contact_force), np.asarray(zero.fields["elastic_force"]))


