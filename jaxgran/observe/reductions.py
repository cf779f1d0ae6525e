"""Running forms of the reductions in `jaxgran.observe.signals`, for observables
reduced inside the time loop.

A sweep lane can reduce its observables as the integration runs
(`jaxgran.integrate.solve.solve_reduced`) instead of saving every field at every save
and reducing the frames afterwards. The running forms take the samples one at
a time, at the same save times the frames would hold, and keep a small carry
(a NamedTuple, so a pytree) that remembers the last sample where the next
step needs it. Finished, each gives its `signals` (or `jnp`) counterpart over
those samples up to rounding (sums taken in another order):

- `Interp`: jnp.interp(x, ts, ys), the linear interpolant between the two
  saves around x (the last value beyond the last save);
- `WindowMean`: `signals.window_mean(ts, ys, a, b)`, the running trapezoid
  c_k = c_{k-1} + (y_k + y_{k-1}) (t_k - t_{k-1}) / 2 (c_0 = 0) read at a and
  b by `Interp`: (c(b) - c(a)) / (b - a), exact for the piecewise-linear
  interpolant of the saves;
- `LogSumExp`: log sum_k exp(x_k) over the samples added, kept as
  (m, s) = (max_k x_k, sum_k exp(x_k - m)) and rescaled when m grows, so no
  exponential overflows (the "online normaliser" of M. Milakov and
  N. Gimelshein, arXiv:1805.02867, 2018).

Everything is `jax.numpy` and traceable (jit, vmap, jvp). Times in s.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

__all__ = ["Interp", "LogSumExp", "WholePeriods", "WindowMean"]


class Interp(NamedTuple):
    """Running jnp.interp(x, ts, ys) (default `left`/`right`) as (t_k, y_k) arrive.

    Each interval [t_prev, t] with t_prev <= x gives
    y_prev + ((x - t_prev) / (t - t_prev)) (y - y_prev), jnp.interp's formula;
    the last such interval wins, which is the interval jnp.interp picks
    (searchsorted side="right": t_prev <= x < t, or the last one); beyond the
    last save, `result` is the last value. Needs x >= ts[0].
    """

    x: object
    t: object  # the last sample
    y: object
    value: object

    @classmethod
    def start(cls, x, t, y) -> Interp:
        return cls(x, t, y, y)

    def add(self, t, y) -> Interp:
        step = self.y + ((self.x - self.t) / (t - self.t)) * (y - self.y)
        return Interp(self.x, t, y, jnp.where(self.x >= self.t, step, self.value))

    def result(self):
        return jnp.where(self.x > self.t, self.y, self.value)


class WindowMean(NamedTuple):
    """Running `signals.window_mean(ts, ys, a, b)`: the running trapezoid
    c (c_0 = 0; module doc) read at a and b by `Interp`, then
    (c(b) - c(a)) / (b - a)."""

    y: object  # the last sample (its time is in ca, cb)
    ca: Interp  # the interpolant of c at a
    cb: Interp  # and at b

    @classmethod
    def start(cls, a, b, t, y) -> WindowMean:
        zero = jnp.zeros_like(y)
        return cls(y, Interp.start(a, t, zero), Interp.start(b, t, zero))

    def add(self, t, y) -> WindowMean:
        c = self.ca.y + 0.5 * (y + self.y) * (t - self.ca.t)
        return WindowMean(y, self.ca.add(t, c), self.cb.add(t, c))

    def result(self):
        return (self.cb.result() - self.ca.result()) / (self.cb.x - self.ca.x)


class LogSumExp(NamedTuple):
    """Running log sum exp(x_k) over the samples added where `where` holds,
    as (m, s) = (max x_k, sum exp(x_k - m)): m' = max(m, x),
    s' = s exp(m - m') + exp(x - m'). Empty: m = -inf, s = 0 (`result` -inf)."""

    m: object
    s: object

    @classmethod
    def empty(cls, like) -> LogSumExp:
        return cls(jnp.full_like(like, -jnp.inf), jnp.zeros_like(like))

    def add(self, x, where=True) -> LogSumExp:
        m = jnp.maximum(self.m, x)
        s = self.s * jnp.exp(self.m - m) + jnp.exp(x - m)
        return LogSumExp(jnp.where(where, m, self.m), jnp.where(where, s, self.s))

    def result(self):
        return jnp.log(self.s) + self.m


class WholePeriods(NamedTuple):
    """Running trapezoid of y(t) e^(-i k w t), k = 0..K, and of y(t)^2 over a
    window [a, b] of whole periods (`jaxgran.observe.response`), as (t_k, y_k)
    arrive. Each interval [t_prev, t] adds its part inside [a, b], [lo, hi],
    by the trapezoid rule on the products, y at lo and hi linear between the
    two saves: (hi - lo) / 2 (g(lo) + g(hi)). Where a and b are saves this is
    the plain trapezoid over the saves in [a, b]. Phases are taken from a
    (e^(-i k w (t - a))): the moduli are those of the module doc's
    coefficients, with less round-off in k w t."""

    a: object
    b: object
    w: object  # 2 pi f, rad/s
    k: object  # harmonic numbers 0..K
    t: object  # the last sample
    y: object
    re: object  # sum of the integrals of y cos(k w (t - a)), k = 0..K
    im: object  # and of y sin(k w (t - a))
    sq: object  # integral of y^2

    @classmethod
    def start(cls, a, b, w, harmonics: int, t, y) -> WholePeriods:
        k = jnp.arange(harmonics + 1, dtype=jnp.result_type(float))
        zero = jnp.zeros_like(y * k)
        return cls(a, b, w, k, t, y, zero, zero, jnp.zeros_like(y))

    def _at(self, s, t, y):
        dt = t - self.t
        frac = (s - self.t) / jnp.where(dt > 0, dt, 1.0)
        return self.y + frac * (y - self.y)

    def add(self, t, y) -> WholePeriods:
        lo = jnp.clip(self.a, self.t, t)
        hi = jnp.clip(self.b, self.t, t)
        y_lo, y_hi = self._at(lo, t, y), self._at(hi, t, y)
        h = 0.5 * (hi - lo)
        p_lo, p_hi = self.k * self.w * (lo - self.a), self.k * self.w * (hi - self.a)
        re = self.re + h * (y_lo * jnp.cos(p_lo) + y_hi * jnp.cos(p_hi))
        im = self.im + h * (y_lo * jnp.sin(p_lo) + y_hi * jnp.sin(p_hi))
        sq = self.sq + h * (y_lo**2 + y_hi**2)
        return WholePeriods(self.a, self.b, self.w, self.k, t, y, re, im, sq)

    def result(self):
        """(mean, |c_k| for k = 1..K, mean square of y - mean) over [a, b]:
        mean = (1/T_w) int y dt, c_k = (2/T_w) int y e^(-i k w t) dt,
        T_w = b - a."""
        T = self.b - self.a
        mean = self.re[0] / T
        p = self.re[1:] ** 2 + self.im[1:] ** 2
        amp = (2.0 / T) * jnp.where(p > 0, jnp.sqrt(jnp.where(p > 0, p, 1.0)), 0.0)
        var = self.sq / T - mean**2
        return mean, amp, var
