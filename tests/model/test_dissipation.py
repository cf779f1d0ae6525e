"""`jaxgran.model.contact.dissipation`, dissipative contact laws and the exact
energy accounting with dissipation (docs/physics.md, "Dissipation"): zero
coefficients reproduce the elastic runs bit for bit; H + W is conserved to 1e-5
at the default step; the restitution coefficient of a two-bead impact follows
each law's known scaling with impact speed; each force is dR/d(rate); the clip
acts only where the sum would pull; derivatives with respect to the
coefficients match finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgran as jg
from jaxgran.integrate.solve import make_config, solve_setup
from jaxgran.model.contact import ContactPairs
from jaxgran.model.materials import ss316

T = 2e-4  # s: the pulse has crossed the steel and entered the PTFE

#: one law of each kind, with the coefficient name the parameter table gives it
LAWS = {"damping": jg.LinearDashpot, "eta": jg.Viscoelastic, "alpha": jg.HuntCrossley}


def fig2_with(dissipation):
    base = jg.presets.fig2()
    return jg.Setup(base.striker, base.segments, base.wall, gravity=base.gravity,
                    magnetic_force=base.magnetic_force, interface=base.interface, dissipation=dissipation)


@pytest.fixture(scope="module")
def elastic():
    return jg.simulate(jg.presets.fig2(), T, save_every=1e-6)


# one law by default, the others with the slow checks (a compilation each, ~4 s)
ONE_FAST = [pytest.param(n, marks=() if n == "eta" else pytest.mark.slow) for n in LAWS]


@pytest.mark.parametrize("name", ONE_FAST)
def test_zero_coefficient_reproduces_the_elastic_run_bit_for_bit(name, elastic):
    setup = fig2_with(LAWS[name](0.0))
    assert name in jg.model.params.names(setup)
    sol = jg.simulate(setup, T, save_every=1e-6)
    assert set(sol.fields) == set(elastic.fields)
    for k in elastic.fields:
        assert np.array_equal(np.asarray(sol.fields[k]), np.asarray(elastic.fields[k])), k
    assert not np.any(np.asarray(sol.dissipated))


@pytest.mark.slow  # three more compilations (~15 s)
@pytest.mark.parametrize("name", list(LAWS))
def test_zero_coefficient_on_the_damped_path_is_still_bit_for_bit(name, elastic):
    """A zero coefficient kept in the compiled program (a sweep with a zero
    lane, a derivative at zero) adds exact zeros: the state is still the
    elastic one bit for bit. Read from it: energy_error to rounding (2e-22:
    XLA fuses the sum in H differently beside the extra state), and the
    gauges, which are the total force (elastic plus the zero dissipative
    part), to 1 ulp (the added zero changes how XLA fuses the mean of two
    contact forces: 1886 of 8442 readings differ by 1 ulp, 3.6e-15 N at 16.6 N)."""
    setup = fig2_with(LAWS[name](0.0))
    out = solve_setup(setup, make_config(setup, T, save_every=1e-6, damped=True))[0]
    state = solve_setup(setup, make_config(setup, T, save_every=1e-6, damped=True, fields=("u", "v")))[0]
    plain = jg.simulate(jg.presets.fig2(), T, save_every=1e-6, fields=("u", "v"))
    for k in ("u", "v"):  # the state, bit for bit
        assert np.array_equal(np.asarray(state[k]), np.asarray(plain.fields[k])), k
    for k in elastic.fields:
        if k == "energy_error":
            np.testing.assert_allclose(np.asarray(out[k]), np.asarray(elastic.fields[k]), rtol=0, atol=1e-15)
        elif k in ("gauge", "contact_force"):
            np.testing.assert_array_max_ulp(np.asarray(out[k]), np.asarray(elastic.fields[k]), maxulp=1)
        else:
            assert np.array_equal(np.asarray(out[k]), np.asarray(elastic.fields[k])), k


#: coefficients that take a noticeable share of E_in on fig2 over 1 ms
#: (measured: 8.7 %, 10.4 %, 13.4 %)
STRONG = {"damping": (0.02, 0.07, 0.11), "eta": (3e6, 0.09, 0.12), "alpha": (0.01, 0.11, 0.16)}


@pytest.mark.parametrize("name", ONE_FAST)
def test_energy_balance_holds_with_dissipation(name):
    """|H + W - H(0)| / E_in < 1e-5 at the default step over the paper's 1 ms,
    the dissipated work W grows monotonically to the expected share, and the
    five shares (four sides and 'dissipated') add up to 1 + energy_error."""
    value, low, high = STRONG[name]
    sol = jg.simulate(fig2_with(LAWS[name](value)), 1e-3, save_every=1e-6)
    share = np.asarray(sol.energy_fraction("dissipated"))
    err = np.asarray(sol.energy_error)
    assert low < share[-1] < high, share[-1]
    assert np.all(np.diff(share) >= 0) and share[0] == 0
    assert np.abs(err).max() < 1e-5, np.abs(err).max()  # measured 3.3e-6, 1.5e-6, 2.9e-6
    shares = sol.side_energy()
    assert list(shares) == ["striker", "near", "interface", "transmitted", "dissipated"]
    total = sum(np.asarray(e) for e in shares.values()) / float(sol.input_energy)
    np.testing.assert_allclose(total, 1 + err, rtol=0, atol=1e-12)
    # the observable of the same share
    o = jg.observe.observables.EnergyFraction("dissipated")
    assert o.fields == ("dissipated",) and float(o(sol)) == pytest.approx(share[-1], rel=1e-14)


MAT, M, D = ss316(), 4.5e-4, 4.76e-3


def pair(velocity, dissipation):
    """A steel sphere striking one free steel bead of the same mass (no loads)."""
    striker = jg.Striker(M, velocity, MAT, shape="sphere", diameter=D)
    return jg.Setup(striker, [jg.Segment(MAT, 1, D, M)], None, dissipation=dissipation)


SPEEDS = np.geomspace(0.05, 0.5, 5)  # m/s: one decade


def restitution(speeds, dissipation):
    """e = (v_1 - v_0) / v after the impact, for each speed. One step and one
    duration for all (so one compiled program per law): the step of the
    fastest impact of SPEEDS over 4, four natural times of the slowest."""
    dt = jg.choose_dt(pair(max(SPEEDS), dissipation)) / 4
    t_end = 4 * float(jg.observe.observables.natural_time(pair(min(SPEEDS), dissipation)))
    e = []
    for v in speeds:
        sol = jg.simulate(pair(v, dissipation), t_end, save_every=t_end / 4, dt=dt,
                          fields=("v", "contact_force", "energy_error"))
        assert np.asarray(sol.contact_force)[-1, 0] == 0.0  # apart again
        assert np.abs(np.asarray(sol.energy_error)).max() < 1e-6
        v_end = np.asarray(sol.v)[-1]
        e.append((v_end[1] - v_end[0]) / v)
    return np.asarray(e)


def _impact_constants():
    s = pair(0.1, jg.LinearDashpot())
    pairs = jg.model.chain.contact_pairs(s)
    return float(pairs.R_star[0]), float(pairs.m_eff[0]), float(jg.model.chain.contact_prefactors(s)[0])


def test_viscoelastic_restitution_falls_with_eta_and_as_v_to_the_one_fifth():
    """Kuwabara-Kono damping: e falls monotonically with eta, and 1 - e grows as
    v^(1/5) (Brilliantov et al. 1996) with the prefactor of Schwager and
    Poeschel (1998), C1 eta sqrt(R*) m_eff^(3/5) A^(-3/5). Small eta, so that
    1 - e is 0.2-0.35 %: the first-order law is then exact to O(1 - e); the
    second-order term (C2 = 0.798) moves the fitted exponent by
    (1/5) (C2 / C1^2) (1 - e) < 5e-4, and the integration error of e (1e-7)
    moves it by < 1e-4. Tolerance 3e-3 (1/4 or 1/6 would be off by 0.03)."""
    etas = [0.0, 3e6, 1e7, 3e7]
    e_of_eta = [float(restitution([SPEEDS[2]], jg.Viscoelastic(eta))[0]) for eta in etas]
    assert abs(e_of_eta[0] - 1) < 1e-6  # elastic (measured 1.3e-7)
    assert np.all(np.diff(e_of_eta) < 0), e_of_eta  # measured 1, 0.99918, 0.99726, 0.99182
    eta = 1e7
    e = restitution(SPEEDS, jg.Viscoelastic(eta))
    assert np.all(np.diff(e) < 0)  # faster impacts lose more
    slope = np.polyfit(np.log(SPEEDS), np.log(1 - e), 1)[0]
    assert slope == pytest.approx(0.2, abs=3e-3)  # measured 0.19961
    predicted = jg.Viscoelastic.restitution_deficit(eta, *_impact_constants(), SPEEDS)
    np.testing.assert_allclose(1 - e, predicted, rtol=5e-3)  # measured 0.25 % low (second order)


@pytest.mark.slow  # two more compilations (~8 s)
@pytest.mark.parametrize("law, coefficient, exponent", [(jg.HuntCrossley, 0.01, 1.0), (jg.LinearDashpot, 0.01, -0.2)])
def test_restitution_scaling_of_the_other_laws(law, coefficient, exponent):
    """Hunt-Crossley: 1 - e = (2/3) alpha v (Hunt and Crossley 1975), exponent 1.
    A linear dashpot on a Hertz contact damps slow impacts more: 1 - e ~ v^(-1/5)
    (its energy loss c int (d delta/dt)^2 dt scales as v delta_max ~ v^(9/5)).
    1 - e stays below 0.4 %; measured exponents 0.9988 and -0.2010."""
    e = restitution(SPEEDS, law(coefficient))
    slope = np.polyfit(np.log(SPEEDS), np.log(1 - e), 1)[0]
    assert slope == pytest.approx(exponent, abs=5e-3)
    if law is jg.HuntCrossley:
        np.testing.assert_allclose(1 - e, 2 / 3 * coefficient * SPEEDS, rtol=5e-3)


def _pairs(n):
    """n steel contacts of assorted masses and radii."""
    k = jnp.arange(n)
    return ContactPairs(E_star=jnp.full(n, 1.06e11), R_star=1.0e-3 + 0.5e-3 * (k % 3), m_eff=1.0e-4 * (1 + k))


def _bound(law, n=4):
    """`law` bound to n contacts (`_pairs`)."""
    pairs = _pairs(n)
    return law.bind(pairs, jg.Hertz().bind(pairs))


@pytest.mark.parametrize("law", [jg.LinearDashpot(0.3), jg.Viscoelastic(2e6), jg.HuntCrossley(0.4)])
def test_force_is_the_rate_derivative_of_the_dissipation_function(law):
    """F_d = dR/d(rate) by autodiff, F_d rate = 2 R >= 0, nothing when apart,
    and finite derivatives in delta at and below contact (the NaN trap of
    docs/physics.md, "Finite gradients at zero overlap")."""
    law = _bound(law)
    delta = jnp.asarray([3e-7, 1e-6, 0.0, -2e-7])
    rate = jnp.asarray([0.3, -0.2, 0.1, 0.5])
    F = law.force(delta, rate)
    dR = jax.grad(lambda r: jnp.sum(law.dissipation_function(delta, r)))(rate)
    np.testing.assert_allclose(np.asarray(F), np.asarray(dR), rtol=1e-14, atol=0)
    R = np.asarray(law.dissipation_function(delta, rate))
    np.testing.assert_allclose(np.asarray(F * rate), 2 * R, rtol=1e-14)
    assert np.all(R >= 0) and np.all(np.asarray(F)[2:] == 0)
    dF = jax.jacfwd(lambda d: law.force(d, rate))(delta)
    assert np.all(np.isfinite(np.asarray(dF))) and np.all(np.asarray(dF)[2:, 2:] == 0)


@pytest.mark.parametrize("law, coefficient", [(jg.LinearDashpot, 0.3), (jg.Viscoelastic, 2e6), (jg.HuntCrossley, 5.0)])
def test_allow_pull_changes_the_force_only_where_the_sum_would_pull(law, coefficient):
    """The default clips the total contact force at zero (beads do not pull);
    `allow_pull=True` keeps the plain sum. The two agree wherever the sum is
    >= 0, and elsewhere the clipped total is exactly zero."""
    clipped = _bound(law(coefficient), 6)
    pulling = _bound(law(coefficient, allow_pull=True), 6)
    assert not clipped.allow_pull and pulling.allow_pull
    # unloading fast at a small overlap pulls with every law; Hunt-Crossley's
    # total A delta^(3/2) (1 + alpha rate) pulls wherever alpha rate < -1
    delta = jnp.asarray([1e-6, 1e-6, 1e-10, 1e-10, 0.0, -1e-7])
    rate = jnp.asarray([0.5, -0.5, 0.5, -0.5, -0.5, -0.5])
    F_e = jg.Hertz().bind(_pairs(6)).force(delta)
    total_clipped = np.asarray(F_e + clipped.contact_force(delta, rate, F_e))
    total_pulling = np.asarray(F_e + pulling.contact_force(delta, rate, F_e))
    pulls = total_pulling < 0
    assert pulls.any() and not pulls.all()  # the sample has both kinds
    assert np.array_equal(total_clipped[~pulls], total_pulling[~pulls])
    assert np.all(total_clipped[pulls] == 0) and np.all(total_clipped >= 0)
    # the clipped law still only dissipates
    assert np.all(np.asarray(clipped.contact_force(delta, rate, F_e) * rate) >= 0)


@pytest.mark.slow  # two compilations (~8 s)
def test_allow_pull_makes_the_beads_stick_longer():
    """In a two-bead impact the pulling dashpot holds the beads together as they
    part: e is lower than with the clipped law (measured 0.997468 against
    0.997485 at 0.2 m/s), and the energy still balances."""
    e_clip = restitution([0.2], jg.LinearDashpot(0.05))[0]
    e_pull = restitution([0.2], jg.LinearDashpot(0.05, allow_pull=True))[0]
    assert e_pull < e_clip < 1


def test_per_contact_coefficients_by_group_and_index():
    setup = fig2_with(jg.Viscoelastic({"striker": 0.0, "magnet|steel": 1e6, "steel": 1e6, "steel|ptfe": 2e6,
                                       "ptfe": 3e6, "wall": 0.0}))
    eta = np.asarray(setup.dissipation.eta)
    labels = setup.contact_labels()
    assert eta.shape == (setup.n_contacts,) and labels[0] == "striker" and labels[-1] == "wall"
    assert eta[setup.interface_contact()] == 2e6 and labels[setup.interface_contact()] == "steel|ptfe"
    assert eta[0] == 0 and eta[-1] == 0 and eta[5] == 1e6 and eta[30] == 3e6
    np.testing.assert_array_equal(jg.model.chain.per_contact(setup, dict(zip(labels, eta))), eta)
    # eta[c] addresses one contact; a whole array has one value per contact
    p = jg.model.params.resolve(setup, "eta[21]")
    assert p.unit == "1/(m s)" and p.entry.size == setup.n_contacts
    again = jg.model.params.set_params(setup, {"eta[21]": 5e6})
    assert float(jg.model.params.get(again, "eta[21]")) == 5e6 and float(jg.model.params.get(again, "eta[20]")) == 1e6
    with pytest.raises(ValueError, match=r"must have shape \(\) or \(43,\)"):
        jg.model.params.set_params(setup, {"eta": np.ones(3)})
    with pytest.raises(ValueError, match="one value or one per contact"):
        fig2_with(jg.Viscoelastic(np.ones(3)))
    with pytest.raises(ValueError, match="no value for"):
        fig2_with(jg.Viscoelastic({"steel": 1e6}))
    # one value per contact, all equal, is the scalar; a coefficient acts on its own contact only
    one, each = (jg.dynamics(fig2_with(jg.Viscoelastic(x))) for x in (3e6, np.full(43, 3e6)))
    u = one.u0 + 1e-6 * jnp.sin(jnp.arange(one.u0.size))
    v = 0.1 * jnp.cos(jnp.arange(one.u0.size))
    assert np.array_equal(np.asarray(one.force(u, v)), np.asarray(each.force(u, v)))
    only = jg.dynamics(jg.model.params.set_params(fig2_with(jg.Viscoelastic(0.0)), {"eta[21]": 3e6}))
    q = np.asarray(only.contact_dissipative_force(u, v))
    assert q[21] != 0 and np.all(np.delete(q, 21) == 0)
    assert q[21] == np.asarray(one.contact_dissipative_force(u, v))[21]


def test_scenario_round_trip():
    text = jg.io.scenario.dumps(jg.presets.fig2())
    assert 'dissipation = "dashpot"\ndamping = 0.0' in text
    text = text.replace('dissipation = "dashpot"\ndamping = 0.0',
                        'dissipation = "viscoelastic"\nallow_pull = true\n'
                        'eta = {striker = 0.0, "magnet|steel" = 1e6, steel = 1e6, "steel|ptfe" = 2e6, ptfe = 3e6, '
                        'wall = 0.0}')
    setup, _ = jg.io.scenario.loads(text)
    assert isinstance(setup.dissipation, jg.Viscoelastic) and setup.dissipation.allow_pull
    again, _ = jg.io.scenario.loads(jg.io.scenario.dumps(setup))
    assert isinstance(again.dissipation, jg.Viscoelastic) and again.dissipation.allow_pull
    np.testing.assert_array_equal(np.asarray(again.dissipation.eta), np.asarray(setup.dissipation.eta))
    assert jg.describe(again)["units"]["eta"] == "1/(m s)"
    for law, key in ((jg.HuntCrossley, "alpha"), (jg.LinearDashpot, "damping")):
        s, _ = jg.io.scenario.loads(jg.io.scenario.dumps(fig2_with(law(0.25))))
        assert type(s.dissipation) is law and float(getattr(s.dissipation, key)) == 0.25
        assert not s.dissipation.allow_pull and "allow_pull" not in jg.io.scenario.dumps(s)
    with pytest.raises(jg.io.scenario.ScenarioError, match="chain.allow_pull must be bool"):
        jg.io.scenario.loads(text.replace("allow_pull = true", "allow_pull = 1"))
    with pytest.raises(jg.io.scenario.ScenarioError, match="chain.damping has no effect"):
        jg.io.scenario.loads(text.replace("allow_pull = true", "damping = 0.1"))


def test_dissipated_share_derivative_matches_central_difference():
    """d(W(T) / E_in)/d eta by forward-mode autodiff through the solve, against
    a central difference (relative step 1e-3: truncation error ~1e-6 of the
    derivative; measured agreement 2.5e-10)."""
    setup = fig2_with(jg.Viscoelastic(3e6))
    cfg = make_config(setup, T, save_every=1e-5, fields=("dissipated",), adjoint="forward", energy_tol=None,
                      damped=True)

    def share(eta):
        s = jg.model.params.set_params(setup, {"eta": eta})
        return solve_setup(s, cfg)[0]["dissipated"][-1] / (0.5 * s.striker.mass * s.striker.velocity**2)

    eta0, h = 3e6, 3e3
    grad = float(jax.jit(jax.jacfwd(share))(jnp.asarray(eta0)))
    f = jax.jit(share)
    fd = (float(f(eta0 + h)) - float(f(eta0 - h))) / (2 * h)
    assert float(f(eta0)) > 0.005  # measured 0.0107 by 200 us
    assert grad > 0 and grad == pytest.approx(fd, rel=1e-6)


@pytest.mark.slow  # a sensitivity compile and two runs (~15 s)
def test_sensitivity_with_respect_to_eta_at_zero():
    """jg.sensitivity keeps the dissipative force for a derivative with respect
    to eta at eta = 0 (where the fast path would drop it); it matches a
    one-sided difference (Richardson: 2 D(h) - D(2h), error O(h^2); measured
    agreement 2e-9)."""
    setup = fig2_with(jg.Viscoelastic(0.0))
    o = jg.observe.observables.EnergyFraction("dissipated")
    dt = jg.choose_dt(setup) / 4
    s = jg.sensitivity(setup, o, "eta", T, dt=dt, save_every=1e-5)

    def share(eta):
        sol = jg.simulate(jg.model.params.set_params(setup, {"eta": eta}), T, save_every=1e-5, dt=dt,
                          fields=("dissipated",))
        return float(o(sol))

    h = 1e4
    D1, D2 = share(h) / h, share(2 * h) / (2 * h)
    assert float(s.value) == 0 and float(s.gradient["eta"]) > 0
    assert float(s.gradient["eta"]) == pytest.approx(2 * D1 - D2, rel=1e-6)


@pytest.mark.slow  # an adaptive solve (~10 s)
def test_adaptive_solver_agrees_on_the_dissipated_work():
    """Tsit5 integrates dW/dt as a plain ODE; PEFRL's Strang-split W agrees
    with it (measured 3.7e-7 of E_in over 200 us)."""
    setup = fig2_with(jg.Viscoelastic(3e6))
    kw = dict(save_every=1e-5, fields=("dissipated", "energy_error"))
    tsit5 = jg.simulate(setup, T, solver="tsit5", rtol=1e-10, atol=1e-15, **kw)
    pefrl = jg.simulate(setup, T, dt=jg.choose_dt(setup) / 4, **kw)
    E_in = float(tsit5.input_energy)
    assert np.abs(np.asarray(tsit5.energy_error)).max() < 1e-8
    np.testing.assert_allclose(np.asarray(pefrl.dissipated) / E_in, np.asarray(tsit5.dissipated) / E_in,
                               rtol=0, atol=2e-6)


def test_damping_dissipates():
    setup = jg.Setup(*[getattr(jg.presets.fig2(), k) for k in ("striker", "segments", "wall")],
                     gravity=9.81, magnetic_force=2.38, damping=0.05, interface=2)
    sol = jg.simulate(setup, 5e-4, save_every=1e-6, fields=("segment_energy", "energy_error", "dissipated"))
    total = sum(np.asarray(e) for e in sol.segment_energy.values())
    # the dissipated work grows and never falls; H + W is conserved (energy_error)
    E_in = float(sol.input_energy)
    W = np.asarray(sol.dissipated) / E_in
    err = np.asarray(sol.energy_error)
    assert W[-1] > 0.01
    assert np.all(np.diff(W) >= 0)
    assert np.abs(err).max() < 1e-5
    np.testing.assert_allclose(total / E_in + W - 1, err, atol=1e-10)
