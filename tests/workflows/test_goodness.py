"""`jaxgran.workflows.goodness`, the goodness-of-fit verdict: the lag-1
autocorrelation of white noise against its sampling law (mean 0, standard
deviation 1/sqrt(n)), of an AR(1) sequence against its coefficient, the
chi-square p-value against scipy, and the verdict on white, structured and
too-large residuals."""

import math

import numpy as np
import pytest
from scipy import stats

from jaxgran.workflows import goodness


def test_lag1_of_white_noise_follows_its_sampling_law():
    n = 1000
    rho = np.array([goodness.lag1_autocorrelation(np.random.default_rng(s).standard_normal(n)) for s in range(400)])
    # mean -1/n and standard deviation 1/sqrt(n) (Box and Jenkins 1976, sec. 8.2.1): 400 draws
    assert abs(rho.mean()) < 4 / math.sqrt(n * 400)
    assert rho.std() == pytest.approx(1 / math.sqrt(n), rel=0.15)
    # the one-sided test at WHITE_Z fails white noise with probability 3e-5: none of 400 here
    assert np.all(rho * math.sqrt(n) <= goodness.WHITE_Z)


def test_lag1_of_an_ar1_sequence_is_its_coefficient():
    rng = np.random.default_rng(0)
    e = rng.standard_normal(20000)
    x = np.empty_like(e)
    x[0] = e[0]
    for i in range(1, e.size):
        x[i] = 0.6 * x[i - 1] + e[i]
    assert goodness.lag1_autocorrelation(x) == pytest.approx(0.6, abs=3 / math.sqrt(e.size))
    assert goodness.lag1_autocorrelation([1.0, 1.0, 1.0]) == 0.0 and goodness.lag1_autocorrelation([1.0]) == 0.0


@pytest.mark.parametrize("chi2, dof", [(95.0, 100), (130.0, 100), (4100.0, 4000), (3.0, 1)])
def test_chi2_p_value_is_scipys_survival_function(chi2, dof):
    assert goodness.chi2_p_value(chi2, dof) == pytest.approx(stats.chi2.sf(chi2, dof), rel=1e-10)


def test_verdict_on_white_structured_and_too_large_residuals():
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 1.0, 800)
    white = {"a": rng.standard_normal(800), "b": rng.standard_normal(800)}
    good = goodness.verdict(white, dof=1598, chi2=sum(float(np.sum(r**2)) for r in white.values()))
    assert good.passed and good.white == {"a": True, "b": True} and 0.9 < good.chi2_per_dof < 1.1
    assert good.message.startswith("the residuals are white and chi2/dof")
    # a misfit with structure in one gauge: an oscillation off by part of a period
    structured = {"a": white["a"], "b": 3 * np.sin(30 * t) + white["b"]}
    bad = goodness.verdict(structured, dof=1598)
    assert not bad.passed and bad.white == {"a": True, "b": False} and bad.lag1["b"] > 0.8
    assert "structured" in bad.message and "local minimum or missing physics" in bad.message
    assert bad.chi2_per_dof is None and bad.p_value is None  # no noise given: whiteness alone
    # white, but twice the noise that was given: the chi-square test fails it
    loud = {g: 2 * r for g, r in white.items()}
    too_large = goodness.verdict(loud, dof=1598, chi2=sum(float(np.sum(r**2)) for r in loud.values()))
    assert not too_large.passed and too_large.p_value < 1e-100 and "larger than the noise allows" in too_large.message
