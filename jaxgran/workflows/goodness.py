"""Goodness of fit: does a least-squares fit explain the data, or only sit at
a minimum? `fit` asks it at its estimate (`FitResult.verdict`).

Two tests of the residuals r_i = m(t_i) - d_i, each gauge in time order:

- Whiteness (always): the lag-1 autocorrelation
  rho_1 = sum_i (r_i - rbar)(r_{i+1} - rbar) / sum_i (r_i - rbar)^2.
  For independent noise rho_1 is about normal with mean 0 and standard
  deviation 1/sqrt(n) (Box and Jenkins, *Time Series Analysis*, 1976,
  sec. 8.2.1), so rho_1 sqrt(n) > `WHITE_Z` says the residuals are
  structured: a model that is off by part of an oscillation leaves smooth
  residuals whose rho_1 is near 1. This is what a fit trapped by cycle
  skipping (a local minimum, Bunks et al., Geophysics 60, 1457 (1995))
  shows, whatever its cost.
- Chi-square (when the noise is given): chi2 = sum_i (r_i / sigma_i)^2 with
  nu = n - p degrees of freedom; the p-value P(chi2_nu >= chi2) =
  Q(nu/2, chi2/2), the regularised upper incomplete gamma function. Below
  `P_MIN` the misfit is larger than the noise allows.

The verdict fails if any gauge is not white or the p-value is below `P_MIN`;
then the standard errors, which assume a model that explains the data up to
white noise, do not hold.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

#: rho_1 sqrt(n) above this is not white noise: a one-sided 4-sigma test, which
#: white noise fails with probability 3e-5 per gauge.
WHITE_Z = 4.0
#: A chi-square p-value below this fails the verdict.
P_MIN = 1e-3


def lag1_autocorrelation(r) -> float:
    """rho_1 of a sequence (module doc); 0 for fewer than 3 values or a constant one."""
    r = np.asarray(r, float)
    if r.size < 3:
        return 0.0
    x = r - r.mean()
    den = float(np.dot(x, x))
    return float(np.dot(x[:-1], x[1:]) / den) if den > 0 else 0.0


def chi2_p_value(chi2: float, dof: int) -> float:
    """P(chi2_dof >= chi2) = Q(dof/2, chi2/2) (regularised upper incomplete gamma)."""
    import jax.scipy.special as jss

    if dof <= 0:
        return math.nan
    return float(jss.gammaincc(dof / 2.0, chi2 / 2.0))


@dataclasses.dataclass(frozen=True)
class Verdict:
    """The goodness-of-fit verdict of a fit (module doc).

    Attributes:
        passed: every gauge's residuals are white and, with the noise given,
            the chi-square p-value is at least `P_MIN`.
        lag1: {gauge: rho_1} of the residuals in time order.
        white: {gauge: rho_1 sqrt(n) <= WHITE_Z}.
        chi2_per_dof: chi2 / (n - p) with the noise given, else None.
        p_value: the chi-square p-value with the noise given, else None.
        message: the verdict in words.

    Example:
        ```python
        from jaxgran.workflows.goodness import verdict
        rng = np.random.default_rng(0)
        t = np.linspace(0.0, 1.0, 500)
        white = {"g": rng.standard_normal(500)}          # noise alone
        smooth = {"g": np.sin(20 * t) + 0.1 * white["g"]}  # a misfit with structure
        print(verdict(white, dof=498, chi2=float(np.sum(white["g"] ** 2))).passed)   # True
        print(verdict(smooth, dof=498).message)
        ```
    """

    passed: bool
    lag1: dict
    white: dict
    chi2_per_dof: float | None
    p_value: float | None
    message: str

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def verdict(residuals: dict, *, dof: int, chi2: float | None = None) -> Verdict:
    """The verdict on residuals {gauge: array in time order, N} of a fit with
    `dof` degrees of freedom; `chi2` (the sum of squared residuals in units of
    a known noise) when the noise is given, else None."""
    lag1 = {g: lag1_autocorrelation(r) for g, r in residuals.items()}
    white = {g: bool(lag1[g] * math.sqrt(np.size(residuals[g])) <= WHITE_Z) for g in residuals}
    per_dof = p = None
    if chi2 is not None:
        per_dof = chi2 / dof if dof > 0 else math.nan
        p = chi2_p_value(chi2, dof)
    structured = [g for g in residuals if not white[g]]
    problems = []
    if structured:
        problems.append("the residuals are structured, not white noise (lag-1 autocorrelation "
                        + ", ".join(f"{g} {lag1[g]:.2f}" for g in structured)
                        + f"; white noise stays below {WHITE_Z:g}/sqrt(points))")
    if p is not None and not p >= P_MIN:
        problems.append(f"the misfit is larger than the noise allows (chi2/dof = {per_dof:.3g}, p = {p:.2g})")
    if problems:
        message = ("; ".join(problems) + ": this is likely a local minimum or missing physics, and the standard "
                   "errors do not hold")
    else:
        message = ("the residuals are white" + (f" and chi2/dof = {per_dof:.3g} (p = {p:.2g})" if p is not None
                                                 else ""))
    return Verdict(passed=not problems, lag1=lag1, white=white, chi2_per_dof=per_dof, p_value=p, message=message)


__all__ = ["P_MIN", "Verdict", "WHITE_Z", "chi2_p_value", "lag1_autocorrelation", "verdict"]
