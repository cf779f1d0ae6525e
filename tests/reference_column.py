"""An independent column for the tests: a plain numpy right-hand side of a flat
striker, spherical beads and a wall with Hertz contacts and a dissipation law,
integrated by scipy's DOP853. Written from the formulas (docs/physics.md,
"Contact law", "Dissipation", "Loads and the static state"), not from
jaxgran's code: it takes only the inputs (masses, diameters, materials, loads).

    col = Column.of(jg.presets.fig2())          # or Column(ms, v0, mat_s, beads, mat_w, g, f_mag)
    gauges, total, elastic = col.run(1e-3, ts, "viscoelastic", 5e7, allow_pull=True)
"""

import warnings

import numpy as np
from scipy.integrate import solve_ivp


def e_star(m1, m2):
    return 1.0 / ((1 - m1.nu**2) / m1.E + (1 - m2.nu**2) / m2.E)


class Column:
    """A flat striker (mass ms, speed v0, material mat_s) on beads (masses m,
    diameters d, materials mats, in order) on a wall of material mat_w, with
    gravity g on every body and a force f_mag on bead 1."""

    def __init__(self, ms, v0, mat_s, beads, mat_w, g=9.81, f_mag=0.0):
        self.m = np.array([ms] + [b[0] for b in beads])
        radii = np.array([b[1] / 2 for b in beads])
        mats = [b[2] for b in beads]
        n = len(beads)
        # contacts: striker-bead1 (flat on sphere: R* = R1), bead i-bead i+1, bead N-wall (flat)
        R = [radii[0]] + [radii[i] * radii[i + 1] / (radii[i] + radii[i + 1]) for i in range(n - 1)] + [radii[-1]]
        E = [e_star(mat_s, mats[0])] + [e_star(mats[i], mats[i + 1]) for i in range(n - 1)] + [e_star(mats[-1], mat_w)]
        self.R = np.array(R)
        self.A = 4.0 / 3.0 * np.array(E) * np.sqrt(self.R)
        m = self.m
        self.m_eff = np.array([m[c] * m[c + 1] / (m[c] + m[c + 1]) for c in range(n)] + [m[-1]])
        self.f_ext = g * m
        self.f_ext[1] += f_mag
        # static state: contact c >= 1 carries every load on beads 1..c; the striker just touches
        F0 = np.concatenate([[0.0], np.cumsum(self.f_ext[1:])])
        d0 = (F0 / self.A) ** (2.0 / 3.0)
        u_beads = np.cumsum(d0[1:][::-1])[::-1]
        self.u0 = np.concatenate([[u_beads[0]], u_beads])
        self.v0 = np.zeros_like(self.m)
        self.v0[0] = v0

    @classmethod
    def of(cls, setup):
        """The column of a jaxgran set-up's inputs: a flat striker, every
        segment's beads (mass, diameter, material), a wall, gravity and the
        magnetic force (no extra per-bead forces)."""
        assert setup.striker.shape == "flat" and setup.wall is not None
        beads = []
        for seg in setup.segments:
            m = np.broadcast_to(np.asarray(seg.bead_mass), (seg.count,))
            d = np.broadcast_to(np.asarray(seg.diameter), (seg.count,))
            beads += [(float(m[i]), float(d[i]), seg.material) for i in range(seg.count)]
        return cls(float(setup.striker.mass), float(setup.striker.velocity), setup.striker.material, beads,
                   setup.wall.material, g=float(setup.gravity), f_mag=float(setup.magnetic_force))

    def overlaps(self, u):
        return np.concatenate([u[:-1] - u[1:], u[-1:]])

    def rates(self, v):
        return np.concatenate([v[:-1] - v[1:], v[-1:]])

    def forces(self, u, v, law, coef, allow_pull):
        """(total, elastic) force of each contact, N, compression positive."""
        d = self.overlaps(u)
        r = self.rates(v)
        touching = d > 0
        dp = np.where(touching, d, 0.0)
        fe = self.A * dp**1.5
        if law == "dashpot":
            fd = coef * r
        elif law == "viscoelastic":
            fd = coef * self.m_eff * np.sqrt(self.R * dp) * r
        elif law == "hunt_crossley":
            fd = coef * fe * r
        else:
            fd = 0.0 * r
        fd = np.where(touching, fd, 0.0)  # a trial step far off may overflow here: it is rejected
        total = fe + fd
        if not allow_pull:
            total = np.maximum(total, 0.0)
        return total, fe

    def rhs(self, law, coef, allow_pull):
        n = self.m.size

        def f(t, y):
            u, v = y[:n], y[n:]
            q, _ = self.forces(u, v, law, coef, allow_pull)
            body = self.f_ext.copy()
            body[:-1] -= q[:-1]   # contact c pushes body c back ...
            body[1:] += q[:-1]    # ... and body c + 1 on
            body[-1] -= q[-1]     # the wall pushes the last bead back
            return np.concatenate([v, body / self.m])

        return f

    def run(self, t_end, ts, law, coef, allow_pull, rtol=1e-10, atol_scale=1e-12):
        """(gauges, total, elastic) at the times ts, N: the gauge of each bead
        (the mean of its two total contact forces), and the total and elastic
        force of each contact (compression positive)."""
        y0 = np.concatenate([self.u0, self.v0])
        atol = np.concatenate([np.full(self.m.size, atol_scale * 1e-3), np.full(self.m.size, atol_scale)])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # overflow in trial steps DOP853 rejects
            sol = solve_ivp(self.rhs(law, coef, allow_pull), (0.0, t_end), y0, method="DOP853", t_eval=ts,
                            rtol=rtol, atol=atol)
        assert sol.success, sol.message
        n = self.m.size
        total, elastic = [], []
        for y in sol.y.T:
            q, fe = self.forces(y[:n], y[n:], law, coef, allow_pull)
            total.append(q)
            elastic.append(fe)
        total, elastic = np.array(total), np.array(elastic)
        gauge = 0.5 * (total[:, :-1] + total[:, 1:])
        return gauge, total, elastic
