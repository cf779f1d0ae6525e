"""Shared helpers for the tests (SI units)."""

import struct
import zlib

import numpy as np

import jaxgran as jg
from jaxgran.model import materials

BEAD = 4.76e-3


def steel_chain(n, velocity, preload=0.0, wall=None):
    """A homogeneous 316 chain struck by an equal 316 sphere (no gravity)."""
    mat = materials.ss316()
    striker = jg.Striker(jg.model.chain.sphere_mass(BEAD, mat.density), velocity, mat, shape="sphere", diameter=BEAD)
    if wall is None:
        wall = preload > 0
    return jg.Setup(striker, [jg.Segment(mat, n, BEAD)], jg.Wall(mat) if wall else None, magnetic_force=preload)


def peak_time(t, f):
    """Time and height of the maximum of a sampled signal (parabolic refinement)."""
    k = int(np.argmax(f))
    y0, y1, y2 = f[k - 1], f[k], f[k + 1]
    d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return t[k] + d * (t[1] - t[0]), y1 - 0.25 * (y0 - y2) * d


def png_size(path):
    """(width, height) of a PNG, after checking it is one: the signature, every
    chunk's CRC, IHDR first and IEND last, and an image stream that inflates to
    exactly the size the header implies (the file is complete and consistent)."""
    b = path.read_bytes()
    assert b[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name}: not a PNG signature"
    pos, chunks = 8, []
    while pos < len(b):
        n, kind = struct.unpack(">I4s", b[pos:pos + 8])
        data = b[pos + 8:pos + 8 + n]
        (crc,) = struct.unpack(">I", b[pos + 8 + n:pos + 12 + n])
        assert zlib.crc32(kind + data) == crc, f"{path.name}: bad CRC in {kind}"
        chunks.append((kind, data))
        pos += 12 + n
    assert pos == len(b) and chunks[0][0] == b"IHDR" and chunks[-1][0] == b"IEND", path.name
    w, h, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", chunks[0][1])
    channels = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}[colour]
    raw = zlib.decompress(b"".join(d for k, d in chunks if k == b"IDAT"))
    if interlace == 0:  # one filter byte per row, then the row's pixels
        assert len(raw) == h * (1 + (w * channels * depth + 7) // 8), f"{path.name}: truncated image data"
    return w, h


#: A law and a coefficient of each dissipation family, moderate on fig2: dashpot N s/m,
#: viscoelastic eta 1/(m s), Hunt-Crossley alpha s/m.
DAMPING_LAWS = {"dashpot": (jg.LinearDashpot, 0.05), "viscoelastic": (jg.Viscoelastic, 5e7),
                "hunt_crossley": (jg.HuntCrossley, 0.1)}


def damped_fig2(law, coef, allow_pull=False):
    """fig2 with the dissipation law `law` (a key of DAMPING_LAWS) of coefficient coef on every contact."""
    s = jg.presets.fig2()
    return jg.Setup(s.striker, s.segments, s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force,
                    interface=s.interface, dissipation=DAMPING_LAWS[law][0](coef, allow_pull=allow_pull))
