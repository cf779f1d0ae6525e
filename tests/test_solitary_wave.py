"""Solitary-wave speed and width against the long-wave theory.

Theory (docs/physics.md, "Long-wave theory"; Nesterenko 2001, ch. 1):
  no preload:  V_s = 0.6802 (2E / (a rho^(3/2) (1 - nu^2)))^(1/3) F_m^(1/6),
  preload F_0, f_r = F_m / F_0:
  V_s = 0.9314 (4 E^2 F_0 / (a^2 rho^3 (1 - nu^2)^2))^(1/6) (f_r^(2/3) - 1)^(-1)
        {(4/15) [3 + 2 f_r^(5/3) - 5 f_r^(2/3)]}^(1/2).
The discrete chain runs ~1-2 % faster than the long-wave formula.
"""

import numpy as np
import pytest

import jaxgran as jg

from helpers import BEAD, peak_time, steel_chain

E, NU, RHO = 193e9, 0.30, 8000.0


def vs_free(Fm):
    return 0.6802 * (2 * E / (BEAD * RHO**1.5 * (1 - NU**2))) ** (1 / 3) * Fm ** (1 / 6)


def vs_preloaded(Fm, F0):
    fr = Fm / F0
    c0 = 0.9314 * (4 * E**2 * F0 / (BEAD**2 * RHO**3 * (1 - NU**2) ** 2)) ** (1 / 6)
    return c0 / (fr ** (2 / 3) - 1) * np.sqrt(4 / 15 * (3 + 2 * fr ** (5 / 3) - 5 * fr ** (2 / 3)))


def measure(velocity, preload, i=40, j=100, n=130, t_end=1.3e-3):
    setup = steel_chain(n, velocity, preload)
    sol = jg.simulate(setup, t_end, save_every=2e-7, fields=("contact_force",), energy_tol=None)
    F, t = np.asarray(sol.contact_force), np.asarray(sol.ts)
    ti, Fi = peak_time(t, F[:, i])
    tj, Fj = peak_time(t, F[:, j])
    return (j - i) * BEAD / (tj - ti), 0.5 * (Fi + Fj), F, t, ti


@pytest.mark.parametrize("velocity", [0.01, 0.1, 1.0])
def test_speed_without_preload(velocity):
    V, Fm, F, t, ti = measure(velocity, 0.0, t_end=1.4e-3 * (0.44 / velocity) ** 0.2)
    ratio = V / vs_free(Fm)
    assert 1.0 < ratio < 1.02, ratio  # discrete chain a little faster than long-wave theory
    # width: the long-wave pulse is F ~ cos^6(pi x / L) on |x| < L/2, L = 5 pi a / sqrt(10),
    # whose force-weighted standard deviation is 0.1199 L.
    prof = F[np.argmin(np.abs(t - ti))]
    x = np.arange(prof.size) * BEAD
    mean = np.sum(x * prof) / prof.sum()
    sigma = np.sqrt(np.sum((x - mean) ** 2 * prof) / prof.sum())
    width = sigma / 0.1199 / BEAD
    assert width == pytest.approx(5 * np.pi / np.sqrt(10), rel=0.1), width


@pytest.mark.parametrize("velocity,preload,fr_target", [(0.05, 1.0, 2.0), (0.15, 1.0, 5.0), (0.3, 0.5, 20.0)])
def test_speed_with_preload(velocity, preload, fr_target):
    V, Fm, *_ = measure(velocity, preload)
    fr = Fm / preload
    assert fr == pytest.approx(fr_target, rel=0.15)
    assert V / vs_preloaded(Fm, preload) == pytest.approx(1.0, abs=0.02)
