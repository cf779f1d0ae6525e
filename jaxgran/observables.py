"""Observables of a solution: gauge pulses, arrival times, gaps, energy shares.

Every function here is written in `jax.numpy`, so it works on saved numpy
arrays, inside a compiled sweep, and under differentiation. Time is the first
axis of every signal; times in s, forces in N.

Gauge convention: a piezo gauge inside bead i reads the mean of its two contact
forces (physics.md); real piezo gauges read the dynamic part only, so pulse
amplitudes here are measured on reading(t) - reading(0), the "dynamic" part.
"""

from __future__ import annotations

import functools

import jax.numpy as jnp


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


def _local_maxima(y):
    idx = jnp.arange(y.shape[0])
    inner = (idx > 0) & (idx < y.shape[0] - 1)
    return inner & (y >= jnp.roll(y, 1)) & (y > jnp.roll(y, -1))


def incident_index(reading, fraction: float = 0.5):
    """Sample of the incident pulse's peak: the first local maximum of the
    dynamic reading above `fraction` of its largest value."""
    y = dynamic(reading)
    big = _local_maxima(y) & (y > fraction * jnp.max(y))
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
    is_peak = window & _local_maxima(y) & (y > threshold * amp)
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


# ---- reduced observables for sweeps ----------------------------------------------
#
# An `Observable` maps the `Solution` of one lane to a scalar inside the compiled
# sweep, so that only reduced numbers leave it. Each declares the saved fields it
# needs. `REGISTRY` holds the named ones the CLI offers.

from collections.abc import Callable  # noqa: E402

import equinox as eqx  # noqa: E402
import jax  # noqa: E402


def _reused(make):
    """Return the same `Observable` for the same (hashable) arguments, so that
    compiled sweeps and sensitivities keyed on it are reused, not recompiled."""
    cached = functools.lru_cache(maxsize=256)(make)

    @functools.wraps(make)
    def wrapper(*args, **kwargs):
        try:
            return cached(*args, **kwargs)
        except TypeError:  # unhashable arguments (e.g. a list window): build anew
            return make(*args, **kwargs)

    return wrapper


class Observable(eqx.Module):
    """A named scalar function of one lane's `Solution`.

    Attributes:
        name: label in results (static).
        fields: saved fields it needs (static).
        fn: `Solution -> scalar` (static; must be traceable).
        unit: SI unit of the value.
    """

    name: str = eqx.field(static=True)
    fields: tuple[str, ...] = eqx.field(static=True)
    fn: Callable = eqx.field(static=True)
    unit: str = eqx.field(static=True, default="1")

    def __call__(self, sol):
        return self.fn(sol)


def natural_time(setup):
    """The impact's natural time unit, s: tau = (m_s / A_0)^(2/5) v^(-1/5), the
    duration scale of the Hertzian impact of the striker (mass m_s, velocity v,
    striker-contact prefactor A_0). Under the self-similarity of pure Hertz
    chains without gravity (velocity x mu, static forces x mu^(6/5)), time
    scales as tau. Source: Nesterenko (2001), sec. 1.1; `physics.md`, scaling."""
    from .chain import contact_law

    return contact_law(setup)[0].impact_time(setup.striker.mass, setup.striker.velocity)


def _cumulative(ts, y):
    return jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (y[1:] + y[:-1]) * jnp.diff(ts))])


def window_mean(ts, y, t0, t1):
    """(1 / (t1 - t0)) * integral of the piecewise-linear interpolant of y over
    [t0, t1]: continuous (and differentiable almost everywhere) in t0, t1 and in
    y, unlike a mean over the saves that happen to fall inside."""
    c = _cumulative(ts, y)
    return (jnp.interp(t1, ts, c) - jnp.interp(t0, ts, c)) / (t1 - t0)


def _reduce_in_time(sol, series, at, window, time_unit):
    scale = natural_time(sol.setup) if time_unit == "natural" else 1.0
    if at is not None:
        return jnp.interp(at * scale, sol.ts, series)
    return window_mean(sol.ts, series, window[0] * scale, window[1] * scale)


def _check_when(at, window, time_unit):
    if time_unit not in ("s", "natural"):
        raise ValueError(f"time_unit must be 's' or 'natural', got {time_unit!r}")
    if at is not None:
        return None
    t0, t1 = window
    if not t1 > t0 >= 0:
        raise ValueError(f"window must satisfy 0 <= t0 < t1, got {window!r}")
    return (float(t0), float(t1))


@_reused
def energy_fraction(side: str = "incident", *, at=None, window=(4e-4, 6e-4), kinetic: bool = False,
                    time_unit: str = "s") -> Observable:
    """Share of E_in on `side` ('incident' = reflected, 'transmitted', 'interface',
    'striker'), at time `at` or averaged over `window` (`window_mean`; default
    400-600 us, around the paper's 500 us). Times are in seconds, or with
    `time_unit="natural"` in units of `natural_time`. With `kinetic=True`, only
    the kinetic energy of that side's beads counts.

    Averaging over a window smooths the wiggles that gap opening and closing put
    into an instantaneous reading as the preload varies, at the cost of blurring
    features shorter than the window: a wider window gives smoother derivatives
    and a less sharp switch."""
    window = _check_when(at, window, time_unit)
    sides = ("striker", "incident", "interface", "transmitted")
    if side not in sides:
        raise ValueError(f"unknown side {side!r}; valid: {', '.join(sides)}")
    u = "" if time_unit == "s" else "tau"
    when = f"at_{at:g}{u or 's'}" if at is not None else f"mean_{window[0]:g}_{window[1]:g}{u or 's'}"
    name = f"{'kinetic' if kinetic else 'energy'}_fraction_{side}_{when}"
    if kinetic:
        if side == "interface":
            raise ValueError("kinetic fractions exist for 'incident', 'transmitted' and 'striker'")

        def fn(sol):
            from .energy import side_bodies
            idx = jnp.asarray(side_bodies(sol.setup, side))
            ke = sol.ke[:, idx].sum(axis=1) / sol.input_energy
            return _reduce_in_time(sol, ke, at, window, time_unit)

        return Observable(name, ("ke",), fn)

    def fn(sol):
        return _reduce_in_time(sol, sol.energy_fraction(side), at, window, time_unit)

    return Observable(name, ("segment_energy",), fn)


def smooth_max(x, temperature, axis=-1):
    """Smooth maximum T log sum exp(x / T) - T log n: within T log n of max(x)
    (below it at most by T log n, never above it), smooth in x. Smaller T is
    sharper and closer to the max; larger T averages over more of the signal."""
    n = x.shape[axis]
    return temperature * (jax.scipy.special.logsumexp(x / temperature, axis=axis) - jnp.log(n))


@_reused
def smooth_peak_gauge(gauge, temperature: float = 0.05, *, window=None) -> Observable:
    """`smooth_max` of the dynamic gauge reading at a bead (N), over the whole
    run or a time `window` (s). `temperature` is in N."""
    label = gauge if isinstance(gauge, int) else f"{gauge[0]}{gauge[1]}"

    def fn(sol):
        g = dynamic(sol.gauge[:, _gauge_column(sol.setup, gauge) - 1])
        if window is not None:
            g = jnp.where((sol.ts >= window[0]) & (sol.ts <= window[1]), g, -1e3 * temperature + jnp.min(g))
        return smooth_max(g, temperature)

    return Observable(f"smooth_peak_gauge_{label}_T{temperature:g}", ("gauge",), fn, "N")


@_reused
def arrival_centroid(gauge, window, power: float = 2.0) -> Observable:
    """Arrival time as the centroid sum t w / sum w of the positive dynamic
    reading within `window` (s), with weights w = max(reading, 0)^power: smooth,
    unlike the time of a sampled maximum. Higher powers weigh the peak more."""

    label = gauge if isinstance(gauge, int) else f"{gauge[0]}{gauge[1]}"

    def fn(sol):
        g = dynamic(sol.gauge[:, _gauge_column(sol.setup, gauge) - 1])
        inside = (sol.ts >= window[0]) & (sol.ts <= window[1])
        w = jnp.where(inside, jnp.maximum(g, 0.0), 0.0) ** power
        return jnp.sum(w * sol.ts) / jnp.maximum(jnp.sum(w), 1e-300)

    return Observable(f"arrival_centroid_{label}", ("gauge",), fn, "s")


def _gauge_column(setup, gauge):
    """Body index of a gauge given as an int (body) or (segment, k, from_end)."""
    if isinstance(gauge, int):
        return gauge
    seg, k, from_end = gauge
    return setup.bead(seg, k, from_end=from_end)


@_reused
def peak_gauge(gauge, *, dynamic_part: bool = True) -> Observable:
    """Largest gauge reading at a bead (body index, or (segment, k, from_end)), N."""
    label = gauge if isinstance(gauge, int) else f"{gauge[0]}{gauge[1]}{'_from_end' if gauge[2] else ''}"

    def fn(sol):
        g = sol.gauge[:, _gauge_column(sol.setup, gauge) - 1]
        return jnp.max(dynamic(g) if dynamic_part else g)

    return Observable(f"peak_gauge_{label}", ("gauge",), fn, "N")


@_reused
def reflected_pulse_ratio(gauge=("steel", 4, True), threshold: float = 0.1) -> Observable:
    """Leading reflected compression pulse at a gauge over the incident
    amplitude there (`reflected_pulse`); 0 where there is none."""
    label = f"{gauge[0]}{gauge[1]}" if not isinstance(gauge, int) else gauge

    def fn(sol):
        g = sol.gauge[:, _gauge_column(sol.setup, gauge) - 1]
        ratio, _, _ = reflected_pulse(sol.ts, g, threshold=threshold)
        return jnp.where(jnp.isnan(ratio), 0.0, ratio)

    return Observable(f"reflected_pulse_ratio_{label}", ("gauge",), fn)


@_reused
def arrival_time(gauge) -> Observable:
    """Arrival time of the incident pulse at a gauge (its peak), s."""
    label = gauge if isinstance(gauge, int) else f"{gauge[0]}{gauge[1]}"

    def fn(sol):
        return incident_pulse(sol.ts, sol.gauge[:, _gauge_column(sol.setup, gauge) - 1])[0]

    return Observable(f"arrival_time_{label}", ("gauge",), fn, "s")


@_reused
def gap_opened_between(upper, lower) -> Observable:
    """1.0 if bodies `upper` and `lower` (ints, or (segment, k, from_end)) ever
    separate, else 0.0."""

    def fn(sol):
        i, j = _gauge_column(sol.setup, upper), _gauge_column(sol.setup, lower)
        return gap_opened(sol.u, i, j)[0].astype(float)

    return Observable("gap_opened", ("u",), fn)


@_reused
def max_energy_error() -> Observable:
    """max |energy_error| over the run."""
    return Observable("energy_error", ("energy_error",), lambda sol: jnp.max(jnp.abs(sol.energy_error)))


REGISTRY = {
    "reflected_fraction": lambda: energy_fraction("incident", window=(4e-4, 6e-4)),
    "transmitted_fraction": lambda: energy_fraction("transmitted", window=(4e-4, 6e-4)),
    "reflected_fraction_500us": lambda: energy_fraction("incident", at=5e-4),
    "reflected_kinetic_fraction": lambda: energy_fraction("incident", window=(4e-4, 6e-4), kinetic=True),
    "transmitted_kinetic_fraction": lambda: energy_fraction("transmitted", window=(4e-4, 6e-4), kinetic=True),
    "peak_gauge_steel8": lambda: peak_gauge(("steel", 8, True)),
    "peak_gauge_ptfe4": lambda: peak_gauge(("ptfe", 4, False)),
    "reflected_pulse_ratio": lambda: reflected_pulse_ratio(("steel", 4, True)),
    "arrival_steel4": lambda: arrival_time(("steel", 4, True)),
    "arrival_ptfe4": lambda: arrival_time(("ptfe", 4, False)),
    "gap_opened_interface": lambda: gap_opened_between(("steel", 2, True), ("steel", 1, True)),
    "energy_error": max_energy_error,
    "smooth_peak_gauge_steel4": lambda: smooth_peak_gauge(("steel", 4, True)),
    "arrival_centroid_ptfe4": lambda: arrival_centroid(("ptfe", 4, False), (1e-4, 5e-4)),
}


@functools.lru_cache(maxsize=None)
def named(name: str) -> Observable:
    """The registry observable `name` (with its registry name as label). The
    same object is returned each time, so compiled sweeps are reused."""
    try:
        obs = REGISTRY[name]()
    except KeyError:
        raise ValueError(f"unknown observable {name!r}; valid: {', '.join(REGISTRY)}") from None
    return Observable(name, obs.fields, obs.fn, obs.unit)


def resolve_many(observables):
    """[(label, Observable)] for registry names or Observables (one or many)."""
    if isinstance(observables, (str, Observable)):
        observables = [observables]
    out = []
    for o in observables:
        o = named(o) if isinstance(o, str) else o
        if not isinstance(o, Observable):
            raise ValueError(f"observables must be Observable objects or registry names, got {o!r}")
        out.append((o.name, o))
    if not out:
        raise ValueError("observables must not be empty")
    return out
