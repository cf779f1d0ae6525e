"""What a user would otherwise write: a numba velocity-Verlet loop (serial and
prange over a batch, with and without fastmath) and a scipy solve_ivp
right-hand side. A numba loop of jaxgran's default PEFRL splitting is here too,
so that the kernels can also be compared at equal algorithm. Same physics as jaxgran: Hertz contacts without tension,
constant external forces, displacements from the touching configuration.
These live in benchmarks/, not in the package."""

from __future__ import annotations

import numpy as np


def chain_arrays(setup):
    """(mass, A, f_ext, u0, v0, has_wall) of a jaxgran set-up as numpy arrays."""
    import jaxgran as jg

    d = jg.dynamics(setup)
    return (np.asarray(d.mass), np.asarray(d.law.A), np.asarray(d.f_ext), np.asarray(d.u0), np.asarray(d.v0),
            bool(d.has_wall))


def _make_accel(fastmath: bool):
    import numba

    @numba.njit(fastmath=fastmath, cache=False)
    def accel(u, m, A, f, has_wall, out):
        n = u.shape[0]
        for i in range(n):
            out[i] = f[i]
        for c in range(n - 1):
            d = u[c] - u[c + 1]
            if d > 0.0:
                F = A[c] * d * np.sqrt(d)
                out[c] -= F
                out[c + 1] += F
        if has_wall:
            d = u[n - 1]
            if d > 0.0:
                out[n - 1] -= A[n - 1] * d * np.sqrt(d)
        for i in range(n):
            out[i] /= m[i]

    return accel


def _make_numba(fastmath: bool):
    import numba

    accel = _make_accel(fastmath)

    @numba.njit(fastmath=fastmath, cache=False)
    def verlet(u0, v0, m, A, f, has_wall, dt, n_steps):
        u = u0.copy()
        v = v0.copy()
        a = np.empty_like(u)
        accel(u, m, A, f, has_wall, a)
        h = 0.5 * dt
        for _ in range(n_steps):
            for i in range(u.shape[0]):
                v[i] += h * a[i]
                u[i] += dt * v[i]
            accel(u, m, A, f, has_wall, a)
            for i in range(u.shape[0]):
                v[i] += h * a[i]
        return u, v

    return verlet


def _make_batch(serial, fastmath: bool):
    """A prange loop running `serial` once per lane on all cores."""
    import numba

    @numba.njit(fastmath=fastmath, parallel=True, cache=False)
    def batch(U0, V0, M, A, F, has_wall, dt, n_steps):
        U = np.empty_like(U0)
        V = np.empty_like(V0)
        for b in numba.prange(U0.shape[0]):
            u, v = serial(U0[b], V0[b], M[b], A[b], F[b], has_wall, dt, n_steps)
            U[b] = u
            V[b] = v
        return U, V

    return batch


def _make_numba_pefrl(fastmath: bool):
    """PEFRL (Omelyan, Mryglod, Folk 2002): drift D0 kick K0 drift D1 ... kick K3
    drift D4, with jaxgran's coefficients."""
    import numba

    from jaxgran.integrate.solvers import PEFRL

    accel = _make_accel(fastmath)
    D0, D1, D2, D3, D4 = PEFRL.drifts
    K0, K1, K2, K3 = PEFRL.kicks

    @numba.njit(fastmath=fastmath, cache=False)
    def drift(u, v, c):
        for i in range(u.shape[0]):
            u[i] += c * v[i]

    @numba.njit(fastmath=fastmath, cache=False)
    def kick(v, a, c):
        for i in range(v.shape[0]):
            v[i] += c * a[i]

    @numba.njit(fastmath=fastmath, cache=False)
    def pefrl(u0, v0, m, A, f, has_wall, dt, n_steps):
        u = u0.copy()
        v = v0.copy()
        a = np.empty_like(u)
        for _ in range(n_steps):
            drift(u, v, D0 * dt)
            accel(u, m, A, f, has_wall, a)
            kick(v, a, K0 * dt)
            drift(u, v, D1 * dt)
            accel(u, m, A, f, has_wall, a)
            kick(v, a, K1 * dt)
            drift(u, v, D2 * dt)
            accel(u, m, A, f, has_wall, a)
            kick(v, a, K2 * dt)
            drift(u, v, D3 * dt)
            accel(u, m, A, f, has_wall, a)
            kick(v, a, K3 * dt)
            drift(u, v, D4 * dt)
        return u, v

    return pefrl


_KERNELS = {}
_SERIAL = {"verlet": _make_numba, "pefrl": _make_numba_pefrl}


def numba_kernels(fastmath: bool, method: str = "verlet"):
    """(serial, prange-batch) numba kernels of `method` ("verlet" or "pefrl"),
    compiled on first use."""
    key = (method, fastmath)
    if key not in _KERNELS:
        serial = _SERIAL[method](fastmath)
        _KERNELS[key] = serial, _make_batch(serial, fastmath)
    return _KERNELS[key]


def scipy_rhs(m, A, f, has_wall):
    """A vectorised numpy right-hand side y = (u, v) -> (v, a) for solve_ivp."""
    n = m.size

    def rhs(t, y):
        u, v = y[:n], y[n:]
        d = np.maximum(u[:-1] - u[1:], 0.0)
        F = A[: n - 1] * d * np.sqrt(d)
        acc = f.copy()
        acc[:-1] -= F
        acc[1:] += F
        if has_wall:
            dw = max(u[-1], 0.0)
            acc[-1] -= A[n - 1] * dw * np.sqrt(dw)
        return np.concatenate([v, acc / m])

    return rhs
