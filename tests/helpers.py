"""Shared helpers for the tests (SI units)."""

import numpy as np

import jaxgran as jg
from jaxgran import materials

BEAD = 4.76e-3


def steel_chain(n, velocity, preload=0.0, wall=None):
    """A homogeneous 316 chain struck by an equal 316 sphere (no gravity)."""
    mat = materials.ss316()
    striker = jg.Striker(jg.chain.sphere_mass(BEAD, mat.density), velocity, mat, shape="sphere", diameter=BEAD)
    if wall is None:
        wall = preload > 0
    return jg.Setup(striker, [jg.Segment(mat, n, BEAD)], jg.Wall(mat) if wall else None, magnetic_force=preload)


def peak_time(t, f):
    """Time and height of the maximum of a sampled signal (parabolic refinement)."""
    k = int(np.argmax(f))
    y0, y1, y2 = f[k - 1], f[k], f[k + 1]
    d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return t[k] + d * (t[1] - t[0]), y1 - 0.25 * (y0 - y2) * d
