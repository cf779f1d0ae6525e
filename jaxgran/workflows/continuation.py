"""The global strategy of `fit`: time-window continuation and quasi-random
starts.

Cycle skipping: a modelled trace whose late arrivals are off by one
oscillation sits in a local minimum of the least-squares cost, however good
the early arrivals (Bunks, Saleck, Zaleski and Chavent, Geophysics 60, 1457
(1995); Virieux and Operto, Geophysics 74, WCC1 (2009)). The leading pulse at
each gauge has no earlier oscillation to skip, so a fit to the leading
arrivals alone lands in the basin of the truth, and growing the window from
there carries it to the whole trace.

- `data_windows`: the window ends (on the data's clock, s) from the data: the
  end of the leading pulse at every gauge, then halfway to the data's end,
  then the whole trace.
- `latin_hypercube_starts`: starting points spread over the bounds (Latin
  hypercube sampling, McKay, Beckman and Conover, Technometrics 21, 239
  (1979)), in the fit's reparametrised coordinates z.
"""

from __future__ import annotations

import math

import numpy as np

#: A leading pulse is where a gauge's dynamic reading |d - d_before| first
#: reaches this fraction of its largest value ...
ARRIVAL_FRACTION = 0.5
#: ... up to where it falls back below this fraction.
END_FRACTION = 0.25
#: The data before any pulse: this share of each gauge's first samples gives its static reading.
BEFORE_SHARE = 0.02
#: With a leading window past this share of the data, the continuation is one window (the whole trace).
LEADING_SHARE_MAX = 0.7


def leading_pulse(t, d) -> tuple[float, float]:
    """(arrival, end) of the leading pulse of one gauge's trace, s: the first
    time the reading reaches ARRIVAL_FRACTION of its largest dynamic value,
    and the first time after it that it falls back below END_FRACTION of it
    (the dynamic value is measured from the median of the first BEFORE_SHARE
    of the samples). NaN where the trace shows no pulse (the end NaN too
    where it has not passed by the trace's end)."""
    t, d = np.asarray(t, float), np.asarray(d, float)
    ok = np.isfinite(d)
    t, d = t[ok], d[ok]
    if t.size < 10:
        return math.nan, math.nan
    k = max(3, int(BEFORE_SHARE * t.size))
    y = np.abs(d - np.median(d[:k]))
    peak = float(y.max())
    if not peak > 0:
        return math.nan, math.nan
    above = np.flatnonzero(y >= ARRIVAL_FRACTION * peak)
    if above.size == 0:
        return math.nan, math.nan
    after = np.flatnonzero(y[above[0]:] < END_FRACTION * peak)
    return float(t[above[0]]), (float(t[above[0] + after[0]]) if after.size else math.nan)


def leading_pulse_end(t, d) -> float:
    """The time the leading pulse of one gauge's trace has passed, s (`leading_pulse`); NaN without one."""
    return leading_pulse(t, d)[1]


def data_windows(samples: dict) -> list[float]:
    """Window ends on the data's clock, s, ascending, the last `math.inf` (the
    whole trace): [W1, (W1 + T) / 2, inf] with W1 the latest end of a leading
    pulse over the gauges (`leading_pulse_end`) and T the data's end; [inf]
    when a gauge shows no pulse or W1 is past LEADING_SHARE_MAX of the data.

    Args:
        samples: {gauge: (t, d)}, each gauge's data times (s) and readings (N).

    Example:
        ```python
        from jaxgran.workflows.continuation import data_windows
        t = np.linspace(0.0, 1e-3, 1001)
        pulse = lambda t0: 10 * np.exp(-((t - t0) / 2e-5) ** 2)  # a 20 us pulse arriving at t0
        ends = data_windows({"a": (t, pulse(1e-4) + pulse(6e-4)), "b": (t, pulse(2e-4) + pulse(8e-4))})
        print([f"{x * 1e6:.0f} us" for x in ends])  # the leading pulses, halfway, the whole trace
        ```
    """
    ends = [leading_pulse_end(t, d) for t, d in samples.values()]
    t_first = min(float(np.min(t)) for t, _ in samples.values())
    t_last = max(float(np.max(t)) for t, _ in samples.values())
    if not ends or not all(math.isfinite(e) for e in ends):
        return [math.inf]
    w1 = max(ends)
    if w1 - t_first > LEADING_SHARE_MAX * (t_last - t_first):
        return [math.inf]
    return [w1, 0.5 * (w1 + t_last), math.inf]


def latin_hypercube(n: int, dim: int, seed: int = 0) -> np.ndarray:
    """(n, dim) points in (0, 1): one in each of the n strata of every
    coordinate, at a uniform place inside it, the strata paired at random
    (McKay et al. 1979). Seeded: the same seed gives the same points."""
    rng = np.random.default_rng(seed)
    u = (np.argsort(rng.random((dim, n)), axis=1).T + rng.random((n, dim))) / n
    return u


def latin_hypercube_starts(z0, kinds, n: int, seed: int = 0) -> np.ndarray:
    """(n, p) starts in the reparametrised coordinates z of a fit: the first is
    `z0` (the given start), the others a Latin hypercube over the bounds. A
    parameter between two bounds (kind "sigmoid", theta = lo + (hi - lo)
    sigmoid(z)) is spread uniformly in theta over (lo, hi); one with one bound
    or none over z0 +- 1 (a factor e, or +- |start|, around its start).

    Example:
        ```python
        from jaxgran.workflows.continuation import latin_hypercube_starts
        Z = latin_hypercube_starts(np.zeros(2), ("sigmoid", "exp"), 5, seed=1)
        print(Z.shape, Z[0])  # (5, 2) and the given start first
        ```
    """
    z0 = np.asarray(z0, float)
    if n < 1:
        raise ValueError(f"starts must be >= 1, got {n!r}")
    if n == 1:
        return z0[None, :]
    u = latin_hypercube(n - 1, z0.size, seed)
    z = np.empty_like(u)
    for j, kind in enumerate(kinds):
        z[:, j] = np.log(u[:, j] / (1 - u[:, j])) if kind == "sigmoid" else z0[j] + (2 * u[:, j] - 1)
    return np.vstack([z0[None, :], z])


__all__ = ["ARRIVAL_FRACTION", "BEFORE_SHARE", "END_FRACTION", "LEADING_SHARE_MAX", "data_windows", "latin_hypercube",
           "latin_hypercube_starts", "leading_pulse", "leading_pulse_end"]
