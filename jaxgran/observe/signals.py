"""Pure signal functions: gauge pulses, arrival times, gaps, window means.

Every function here takes and returns arrays (no `Solution`, no set-up) and is
written in `jax.numpy`, so it works on saved numpy arrays, inside a compiled
sweep, and under differentiation. Time is the first axis of every signal;
times in s, forces in N. `jaxgran.observe.observables` builds the reduced observables
of a solution on top of these.

Gauge convention: a piezo gauge inside bead i reads the mean of its two contact
forces (docs/physics.md, "Gauges"); real piezo gauges read the dynamic part only, so pulse
amplitudes here are measured on reading(t) - reading(0), the "dynamic" part.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = [
    "cumulative_integral", "dynamic", "first_time", "gap_opened", "incident_index", "incident_pulse",
    "local_maxima", "peak", "pulse_end_index", "reflected_pulse", "reflection_delay", "smooth_max", "window_mean",
]


def dynamic(signal):
    """signal(t) - signal(0): the dynamic part a piezo gauge reads."""
    return signal - signal[0]


def _refine_peak(t, y, k):
    """Parabolic refinement of a sampled maximum at index k -> (time, height)."""
    k = jnp.clip(k, 1, y.shape[0] - 2)
    y0, y1, y2 = y[k - 1], y[k], y[k + 1]
    curv = y0 - 2 * y1 + y2
    d = jnp.where(curv < 0, 0.5 * (y0 - y2) / jnp.where(curv < 0, curv, -1.0), 0.0)
    d = jnp.clip(d, -0.5, 0.5)
    dt = t[1] - t[0]
    return t[k] + d * dt, y1 - 0.25 * (y0 - y2) * d


def peak(t, signal):
    """(time, height) of the largest value of `signal`, refined between samples."""
    return _refine_peak(t, signal, jnp.argmax(signal))


def local_maxima(y):
    """Boolean mask of the interior samples that are local maxima of y
    (>= the previous sample, > the next one)."""
    idx = jnp.arange(y.shape[0])
    inner = (idx > 0) & (idx < y.shape[0] - 1)
    return inner & (y >= jnp.roll(y, 1)) & (y > jnp.roll(y, -1))


def incident_index(reading, fraction: float = 0.5):
    """Sample of the incident pulse's peak: the first local maximum of the
    dynamic reading above `fraction` of its largest value."""
    y = dynamic(reading)
    big = local_maxima(y) & (y > fraction * jnp.max(y))
    return jnp.where(jnp.any(big), jnp.argmax(big), jnp.argmax(y))


def incident_pulse(t, reading, fraction: float = 0.5):
    """(time, amplitude) of the incident pulse at a gauge (`incident_index`)."""
    return _refine_peak(t, dynamic(reading), incident_index(reading, fraction))


def pulse_end_index(t, reading, fraction: float = 0.05):
    """First sample after the incident peak where the dynamic reading has fallen
    below `fraction` of the peak: the incident pulse has passed."""
    y = dynamic(reading)
    k = incident_index(reading)
    idx = jnp.arange(y.shape[0])
    below = (idx > k) & (y < fraction * y[k])
    return jnp.where(jnp.any(below), jnp.argmax(below), y.shape[0] - 1)


def reflected_pulse(t, reading, *, threshold: float = 0.1, t_max=None):
    """The leading reflected compression pulse at a gauge after the incident one.

    Definition: after the incident pulse has passed (`pulse_end_index`), the
    first local maximum of the dynamic reading that exceeds `threshold` times
    the incident amplitude (up to `t_max`). Returns (ratio, time, largest_ratio):
    its height over the incident amplitude and its time (NaN if there is none),
    and the largest dynamic reading after the incident over the incident
    amplitude (the check "no reflected pulse" uses this one).
    """
    y = dynamic(reading)
    amp = y[incident_index(reading)]
    start = pulse_end_index(t, reading)
    idx = jnp.arange(y.shape[0])
    window = idx >= start
    if t_max is not None:
        window = window & (t <= t_max)
    largest = jnp.max(jnp.where(window, y, -jnp.inf)) / amp
    is_peak = window & local_maxima(y) & (y > threshold * amp)
    found = jnp.any(is_peak)
    k = jnp.argmax(is_peak)
    tk, yk = _refine_peak(t, y, k)
    ratio = jnp.where(found, yk / amp, jnp.nan)
    return ratio, jnp.where(found, tk, jnp.nan), largest


def reflection_delay(t, reading_near, reading_far, beads_near: int = 4, beads_far: int = 8, **kw):
    """Delay of the reflected pulse over an immediate reflection, s.

    The incident pulse takes tau = (t_near - t_far) / (beads_far - beads_near)
    per bead. A pulse reflected the moment the incident one reaches the
    interfacial bead (bead 1) would be back at the near gauge 2 (beads_near - 1)
    tau after passing it. Delay = t_reflected(near) - t_incident(near) - 2 (beads_near - 1) tau.
    """
    t_near, _ = incident_pulse(t, reading_near)
    t_far, _ = incident_pulse(t, reading_far)
    tau = (t_near - t_far) / (beads_far - beads_near)
    _, t_ref, _ = reflected_pulse(t, reading_near, **kw)
    return t_ref - t_near - 2 * (beads_near - 1) * tau


def gap_opened(u, upper: int, lower: int):
    """Whether adjacent bodies `upper` and `lower` ever separated (overlap < 0),
    and the widest gap, m, from displacements u[time, body]."""
    overlap = u[:, upper] - u[:, lower]
    return jnp.min(overlap) < 0, jnp.maximum(-jnp.min(overlap), 0.0)


def first_time(t, condition):
    """First time at which `condition` holds (NaN if never)."""
    return jnp.where(jnp.any(condition), t[jnp.argmax(condition)], jnp.nan)


def cumulative_integral(ts, y):
    """Cumulative trapezoidal integral of y over ts (0 at ts[0]), along axis 0."""
    return jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (y[1:] + y[:-1]) * jnp.diff(ts))])


def window_mean(ts, y, t0, t1):
    """(1 / (t1 - t0)) * integral of the piecewise-linear interpolant of y over
    [t0, t1]: continuous (and differentiable almost everywhere) in t0, t1 and in
    y, unlike a mean over the saves that happen to fall inside."""
    c = cumulative_integral(ts, y)
    return (jnp.interp(t1, ts, c) - jnp.interp(t0, ts, c)) / (t1 - t0)


def smooth_max(x, temperature, axis=-1):
    """Smooth maximum T log sum exp(x / T) - T log n: within T log n of max(x)
    (below it at most by T log n, never above it), smooth in x. Smaller T is
    sharper and closer to the max; larger T averages over more of the signal."""
    n = x.shape[axis]
    return temperature * (jax.scipy.special.logsumexp(x / temperature, axis=axis) - jnp.log(n))
