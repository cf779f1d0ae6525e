"""The impulse a gauge reads: the time integral of its dynamic force.

    J_k = integral of (g_k(t) - g_k(0)) dt over [t0, t1],  N s,

with g_k the gauge reading of bead k (the mean of its two contact forces), the
integral taken exactly over the piecewise-linear interpolant of the saves
(the trapezoid rule, clipped to the window at its ends). Where the pulse has
passed bead k and no static force acts, momentum balance gives it without a
simulation: the contact below bead k has passed on the momentum of every body
beyond it, so J_k = (P_k + P_(k+1)) / 2, P_j the momentum of bodies j..N
(Nesterenko, *Dynamics of Heterogeneous Materials*, 2001, sec. 1.1: the pulse
carries momentum; docs/physics.md, "Gauges").
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from .observables import Observable, body_label, check_gauge, number_name, sample_gauge, time_window

__all__ = ["GaugeImpulse"]


class GaugeImpulse(Observable):
    """Impulse of the dynamic gauge reading in a bead, N s: the integral of
    reading(t) - reading(0) over the run, or over a time `window` (s), on the
    piecewise-linear interpolant of the saves.

    Attributes:
        gauge: the bead, as a body index or (segment, k, from_end).
        window: (t0, t1) in s, or None for the whole run.

    Example:
        ```python
        sol = jg.simulate(jg.presets.fig2(), 4e-4, fields=("gauge",))
        J = jg.GaugeImpulse(("ptfe", 4), window=(0.0, 4e-4))
        print(f"{float(J(sol)):.4g} N s")
        ```
    """

    gauge: int | tuple = eqx.field(static=True)
    window: tuple[float, float] | None = eqx.field(static=True)

    fields: ClassVar[tuple[str, ...]] = ("gauge",)
    unit: ClassVar[str] = "N s"
    reducible: ClassVar[bool] = True  # carry: (reading at t = 0, previous save's t and reading, integral)

    def __init__(self, gauge, window=None):
        self.gauge = check_gauge(gauge)
        self.window = None if window is None else time_window(window)

    @property
    def name(self) -> str:
        w = "" if self.window is None else f"_in_{number_name(self.window[0])}_{number_name(self.window[1])}s"
        return f"gauge_impulse_{body_label(self.gauge)}{w}"

    def t_required(self, setup) -> float | None:
        return None if self.window is None else self.window[1]

    def reduce_init(self, setup, t, sample):
        g0 = sample_gauge(setup, sample, self.gauge)
        return g0, t, g0 - g0, g0 - g0

    def reduce_update(self, setup, carry, t, sample):
        g0, ta, xa, total = carry
        xb = sample_gauge(setup, sample, self.gauge) - g0
        lo, hi = (ta, t) if self.window is None else (jnp.maximum(ta, self.window[0]), jnp.minimum(t, self.window[1]))
        slope = (xb - xa) / jnp.where(t > ta, t - ta, 1.0)
        x_lo, x_hi = xa + slope * (lo - ta), xa + slope * (hi - ta)
        area = jnp.where(hi > lo, 0.5 * (hi - lo) * (x_lo + x_hi), 0.0)
        return g0, t, xb, total + area

    def reduce_finish(self, setup, carry):
        return carry[3]
