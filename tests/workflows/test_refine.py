"""`jaxgran.workflows.refine.safeguarded_newton`, the driver of the threshold
searches, on cheap analytic lanes (increasing, so the bracket every lane's
evaluations so far imply is known)."""

import numpy as np

import jaxgran as jg
from jaxgran.integrate.solution import SUCCESS, result_code
from jaxgran.workflows.refine import safeguarded_newton

NONFINITE = int(result_code(jg.Result.nonfinite))


def ok(code):
    return np.asarray(code) == SUCCESS


def assert_valid_bracket(value, bracket, bracket_values, level):
    """`value` in [a, b], and the observable at a and b on opposite sides of `level` (or at it)."""
    a, b = bracket
    ra, rb = bracket_values
    assert a <= value <= b, (value, bracket)
    assert (ra - level) * (rb - level) <= 0, (bracket_values, level)


def test_safeguarded_newton_keeps_brackets_and_marks_failures():
    """The driver's loop on cheap analytic lanes (increasing, so the bracket
    every lane's evaluations so far imply is known): every evaluated point lies
    inside it, a lane where Newton would leave the bracket bisects, a lane with
    a zero derivative bisects, and a lane whose solve fails is marked without
    stopping the others."""
    rng = np.random.default_rng(0)
    k = 40
    c = rng.uniform(0.5, 4.5, k)  # roots
    s = rng.uniform(0.2, 20.0, k)  # steepness: large s makes Newton overshoot from the flat tails
    level = np.zeros(k)
    fail_lane, flat_lane = 3, 5
    seen = []
    known_lo, known_hi = np.zeros(k), np.full(k, 5.0)  # last point below / above the root, per lane

    def r_of(j, x):
        return np.arctan(s[j] * (x - c[j]))

    def evaluate(idx, x):
        r = r_of(idx, x)
        dr = s[idx] / (1 + (s[idx] * (x - c[idx])) ** 2)
        dr = np.where(idx == flat_lane, 0.0, dr)
        code = np.where(idx == fail_lane, NONFINITE, SUCCESS)
        assert np.all((known_lo[idx] <= x) & (x <= known_hi[idx]))
        known_lo[idx] = np.where(r < 0, x, known_lo[idx])
        known_hi[idx] = np.where(r >= 0, x, known_hi[idx])
        seen.append(idx.copy())
        return r, dr, code

    a, b = np.zeros(k), np.full(k, 5.0)
    ra, rb = r_of(np.arange(k), a), r_of(np.arange(k), b)
    out = safeguarded_newton(evaluate, 0.5 * (a + b), a, b, ra, rb, level, tol=1e-10, max_iter=200)
    good = np.arange(k) != fail_lane
    assert out["found"][good].all() and not out["found"][fail_lane]
    assert out["result"][fail_lane] == NONFINITE and ok(out["result"][good]).all()
    assert "failed" in out["messages"][fail_lane] and np.isnan(out["value"][fail_lane])
    np.testing.assert_allclose(out["value"][good], c[good], atol=1e-9)
    assert out["n_solves"] == sum(i.size for i in seen) == out["iterations"].sum()
    assert fail_lane not in np.concatenate(seen[1:])  # dropped after its failure
    for j in np.flatnonzero(good):
        assert_valid_bracket(out["value"][j], (out["a"][j], out["b"][j]), (out["ra"][j], out["rb"][j]), 0.0)
        xs = [h["x"] for h in out["history"][j]]
        assert all(0.0 <= x <= 5.0 for x in xs)
    steps = {h["step"] for j in np.flatnonzero(good) for h in out["history"][j]}
    assert steps == {"newton", "bisect"}
    assert {h["step"] for h in out["history"][flat_lane]} == {"bisect"}
    assert out["iterations"][flat_lane] > max(out["iterations"][good & (np.arange(k) != flat_lane)])
