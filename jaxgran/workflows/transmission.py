"""Transmission spectra of a harmonically driven chain: one vmapped sweep over
the drive's frequency (and amplitude), reduced in the time loop to the wall
force at the drive frequency, the broadband share and the energy in the wall
contact (`jaxgran.observe.response`; docs/physics.md, "Driven response").

Source: N. Boechler, G. Theocharis and C. Daraio, Nature Materials 10, 665
(2011) (transmitted force against drive frequency and amplitude).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..integrate.options import RunOptions
from ..model.spectrum import modes, segment_bands
from ..observe.response import BroadbandFraction, WallContactEnergy, WallForceAmplitude, frequency_drive
from .sweep import SweepResult, sweep

__all__ = ["TransmissionResult", "transmission"]

#: Saves per period of the highest frequency by default (`transmission(save_every=None)`).
SAVES_PER_PERIOD = 16


@dataclasses.dataclass
class TransmissionResult:
    """A transmission spectrum (`transmission`): arrays of shape
    (frequencies, amplitudes).

    Attributes:
        frequencies: drive frequencies, Hz.
        amplitudes: drive amplitudes, in `amplitude_unit` (N for a `Force`, m for a `Harmonic`).
        drive: the drive's name (`DRIVE.frequency` is the swept parameter).
        amplitude_unit: "N" or "m".
        wall_force: |c_1| of the wall force at the drive frequency, N (`WallForceAmplitude`).
        transmission: wall_force / amplitude: 1 (N/N) for a force, N/m for a head displacement.
        transmission_unit: "1" or "N/m".
        broadband: `BroadbandFraction` of the wall force (K = `harmonics`).
        wall_energy: `WallContactEnergy`, J.
        window: (transient, t_end), s: each lane reads its last whole periods in it.
        highest_mode_hz: the highest linear mode of the loaded chain (`modes`), Hz, or None where it is undefined.
        band_tops_hz: {segment: (lowest, highest) top 2 sqrt(K/m) of its bulk band, Hz} (`segment_bands`).
        sweep: the underlying `SweepResult` (its `failed` lanes are NaN-free but flagged).

    Example:
        ```python
        steel, d, m = jg.materials.ss316(), 4.76e-3, 0.45e-3  # m, kg
        setup = jg.Setup(jg.Striker(m, 0.0, steel), [jg.Segment(steel, 8, d, m)], jg.Wall(steel),
                         magnetic_force=1.0, drives=(jg.Force(1e-4, 6e3, ramp_cycles=20.0, body=1),))
        res = jg.transmission(setup, [5.8e3, 36e3], t_end=8e-3, transient=4e-3, progress_meter=jg.NoProgressMeter())
        print(res.transmission[:, 0], res.transmission_unit, "band top", res.band_tops_hz)
        assert res.transmission[1, 0] < 1e-2 * res.transmission[0, 0]  # above the band: evanescent
        ```
    """

    frequencies: np.ndarray
    amplitudes: np.ndarray
    drive: str
    amplitude_unit: str
    wall_force: np.ndarray
    transmission: np.ndarray
    transmission_unit: str
    broadband: np.ndarray
    wall_energy: np.ndarray
    window: tuple[float, float]
    highest_mode_hz: float | None
    band_tops_hz: dict
    sweep: SweepResult

    @property
    def failed(self) -> np.ndarray:
        return self.sweep.failed


def _positive(name: str, values, allow_zero: bool = False) -> np.ndarray:
    try:
        v = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {values!r}") from None
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D sequence, got shape {v.shape}")
    bad = ~np.isfinite(v) | ((v < 0) if allow_zero else (v <= 0))
    if bad.any():
        raise ValueError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {v[bad][0]!r}")
    return v


def transmission(setup, frequencies, amplitudes=None, *, t_end: float, transient: float, harmonics: int = 3,
                 drive: str | None = None, save_every: float | None = None, options: RunOptions | None = None,
                 **sweep_keywords) -> TransmissionResult:
    """The transmission spectrum of a driven set-up: a `sweep` over
    `DRIVE.frequency` x `DRIVE.amplitude` (grid "product"), each lane reduced
    in the time loop to `WallForceAmplitude`, `BroadbandFraction` and
    `WallContactEnergy` over its last whole periods in [transient, t_end].

    Args:
        setup: a set-up with a `Harmonic` or `Force` drive (`drive=` names it
            where there are several); its ramp (`ramp_cycles`) is each lane's.
        frequencies: drive frequencies, Hz (> 0).
        amplitudes: drive amplitudes (N for a force, m for a head), >= 0;
            None: the drive's own.
        t_end: end of each run, s.
        transient: start of the window, s (after the ramp: without
            dissipation the ramp's free oscillations never decay, so a slow
            ramp keeps them small).
        harmonics: K of `BroadbandFraction`.
        save_every: s; default 1 / (16 max f).
        options: a `jaxgran.RunOptions`, as `jaxgran.sweep` takes it.
        **sweep_keywords: as `jaxgran.sweep` (dt, solver, devices,
            progress_meter, chunk_size, ...).

    Refused before any work (ValueError naming the argument): frequencies not
    positive, amplitudes negative, a window [transient, t_end] shorter than one
    period of the lowest frequency, saves coarser than 1/8 of the highest
    frequency's period, a set-up without a harmonic drive or a wall.

    Example:
        ```python
        steel, d, m = jg.materials.ss316(), 4.76e-3, 0.45e-3  # m, kg
        setup = jg.Setup(jg.Striker(m, 0.0, steel), [jg.Segment(steel, 8, d, m)], jg.Wall(steel),
                         magnetic_force=1.0, drives=(jg.Force(1e-4, 6e3, ramp_cycles=20.0, body=1),))
        res = jg.transmission(setup, [5.8e3, 36e3], [1e-4, 2e-4], t_end=8e-3, transient=4e-3,
                              progress_meter=jg.NoProgressMeter())
        print(np.round(res.transmission, 6))  # rows: frequency; columns: amplitude (linear: equal columns)
        ```
    """
    d = frequency_drive(setup, drive)
    name = d.name
    f = _positive("frequencies", frequencies)
    a = _positive("amplitudes", np.asarray(d.amplitude) if amplitudes is None else amplitudes, allow_zero=True)
    try:
        t_end, transient = float(t_end), float(transient)
    except (TypeError, ValueError):
        raise ValueError(f"t_end and transient must be numbers (s), got {t_end!r}, {transient!r}") from None
    if not 0 <= transient < t_end:
        raise ValueError(f"transient must satisfy 0 <= transient < t_end = {t_end:.6g} s, got {transient!r}")
    if (t_end - transient) * f.min() * (1 + 1e-9) < 1:
        raise ValueError(f"transient = {transient:.6g} s leaves {t_end - transient:.6g} s before t_end, shorter than "
                         f"one period {1 / f.min():.6g} s of the lowest frequency {f.min():.6g} Hz: lower transient "
                         "or raise t_end")
    if save_every is None and (options is None or options.save_every is None):
        save_every = 1.0 / (SAVES_PER_PERIOD * f.max())
    run = dict(sweep_keywords)
    if save_every is not None:
        run["save_every"] = save_every
    window = (transient, t_end)
    obs = [WallForceAmplitude(window, drive), BroadbandFraction(window, harmonics, drive),
           WallContactEnergy(window, drive)]
    res = sweep(setup, {f"{name}.frequency": f, f"{name}.amplitude": a}, obs, t_end, options=options, **run)
    force = np.asarray(res.observables[obs[0].name])
    is_force = not d.moves_striker()
    with np.errstate(divide="ignore", invalid="ignore"):
        trans = force / a[None, :]
    try:
        top = float(np.max(np.asarray(modes(setup, shapes=False).frequencies_hz)))
    except ValueError:  # a contact with no static force: no linear spectrum
        top = None
    bands = {k: v["band_top_hz"] for k, v in segment_bands(setup).items() if "band_top_hz" in v}
    return TransmissionResult(
        frequencies=f, amplitudes=a, drive=name, amplitude_unit="N" if is_force else "m", wall_force=force,
        transmission=trans, transmission_unit="1" if is_force else "N/m",
        broadband=np.asarray(res.observables[obs[1].name]), wall_energy=np.asarray(res.observables[obs[2].name]),
        window=window, highest_mode_hz=top, band_tops_hz=bands, sweep=res)
