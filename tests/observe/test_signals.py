"""`jaxgran.observe.signals`, the pure signal functions: the smooth maximum
against its bounds max - T log(n) <= m <= max, and the incident and reflected
pulses of two Gaussians of known times and heights."""

import numpy as np
import pytest

from jaxgran.observe import signals
from jaxgran.observe import signals as obs


def test_incident_pulse_picks_the_first_pulse():
    t = np.linspace(0, 1, 1001)
    y = np.exp(-((t - 0.2) / 0.02) ** 2) + 1.5 * np.exp(-((t - 0.6) / 0.02) ** 2)
    tp, amp = obs.incident_pulse(t, y)
    assert float(tp) == pytest.approx(0.2, abs=1e-3) and float(amp) == pytest.approx(1.0, rel=1e-3)
    ratio, tr, largest = obs.reflected_pulse(t, y)
    assert float(tr) == pytest.approx(0.6, abs=1e-3) and float(ratio) == pytest.approx(1.5, rel=1e-3)


def test_smooth_max_bounds():
    x = np.array([0.0, 1.0, 3.0, 2.9])
    for T in (0.01, 0.1, 1.0):
        m = float(signals.smooth_max(x, T))
        assert 3.0 - T * np.log(4) - 1e-12 <= m <= 3.0 + 1e-12
    assert float(signals.smooth_max(x, 1e-3)) == pytest.approx(3.0, abs=2e-3)
