"""Velocity Verlet converges at second order (issue 2, test 2)."""

import numpy as np

import jaxgran as jg


def test_verlet_order_two():
    """Observed order from three steps h, h/2, h/4: log2(|y_h - y_h/2| / |y_h/2 - y_h/4|),
    on the whole state (u, v) of fig2 after 300 us (gaps open and close by then)."""
    setup = jg.presets.fig2()
    states = []
    for dt in (1e-7, 5e-8, 2.5e-8):
        sol = jg.simulate(setup, 3e-4, save_every=1e-5, dt=dt, fields=("u", "v"))
        u, v = np.asarray(sol.u[-1]), np.asarray(sol.v[-1])
        states.append((u, v))
    for k, scale in ((0, 1e-6), (1, 1e-2)):
        d1 = np.linalg.norm(states[0][k] - states[1][k])
        d2 = np.linalg.norm(states[1][k] - states[2][k])
        order = np.log2(d1 / d2)
        assert abs(order - 2.0) < 0.15, ("uv"[k], order)
