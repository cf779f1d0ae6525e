"""A transmission sweep (issue 24): a frequency x amplitude grid of a driven
chain, 200 periods of the lowest drive frequency, each lane reduced to the
wall force amplitude at its drive frequency (`jaxgran.WallForceAmplitude`,
in the time loop), in lanes/s; against a numba PEFRL loop with the same
drive (F_a r(t) sin(2 pi f t) on bead 1, r the smootherstep ramp), the same
step and the same reduction (the trapezoid of F_wall e^(-i w t) over the
whole periods, at the same saves), prange over the lanes.

The chain: 8 steel beads on a wall under a 1 N magnet, no gravity; the drive
0.05-0.2 mN (linear regime) at 5-10 kHz, ramp over 20 periods. By default
(and in `python -m benchmarks --quick`) 8 x 8 = 64 lanes; --full (and the
full `python -m benchmarks`) 32 x 32 = 1024 lanes: the same chain, t_end, step
and reduction. Prints the time per call (median of the repeats, after
a first call that compiles), lanes/s, the ratio numba / jaxgran per round,
and the largest relative difference of the two values. The numba row is
skipped when numba is not installed.

    python -m benchmarks.driven_bench [--full]
"""

from __future__ import annotations

import argparse
import math

import jax
import numpy as np

import jaxgran as jg

from .baselines import chain_arrays
from .timing import interleaved, round_ratios

F_LO, F_HI = 5e3, 10e3  # Hz
A_LO, A_HI = 5e-5, 2e-4  # N
PERIODS = 200  # of F_LO: t_end
RAMP = 20.0  # periods of each lane's own frequency
BEADS = 8


def setup():
    steel, d, m = jg.materials.ss316(), 4.76e-3, 0.45e-3
    return jg.Setup(jg.Striker(m, 0.0, steel), [jg.Segment(steel, BEADS, d, m, name="steel")], jg.Wall(steel),
                    magnetic_force=1.0, drives=(jg.Force(1e-4, F_LO, ramp_cycles=RAMP, body=1),))


def grid(n: int):
    f, a = np.linspace(F_LO, F_HI, n), np.linspace(A_LO, A_HI, n)
    return f, a


def _numba_sweep():
    import numba

    from jaxgran.integrate.solvers import PEFRL

    drifts, kicks = PEFRL.drifts, PEFRL.kicks
    D = np.array(drifts)
    Kc = np.array(kicks)
    tk = np.cumsum(D)[:4]  # each kick's time, in steps: the drifts before it

    @numba.njit(cache=False)
    def accel(u, m, A, fext, body, force, out):
        n = u.shape[0]
        for i in range(n):
            out[i] = fext[i]
        out[body] += force
        for c in range(n - 1):
            dd = u[c] - u[c + 1]
            if dd > 0.0:
                F = A[c] * dd * np.sqrt(dd)
                out[c] -= F
                out[c + 1] += F
        dd = u[n - 1]
        if dd > 0.0:
            out[n - 1] -= A[n - 1] * dd * np.sqrt(dd)
        for i in range(n):
            out[i] /= m[i]

    @numba.njit(cache=False)
    def drive(t, Fa, freq, cycles):
        x = min(t * freq / cycles, 1.0)
        return Fa * x**3 * (10.0 - 15.0 * x + 6.0 * x * x) * np.sin(2.0 * np.pi * freq * t)

    @numba.njit(cache=False)
    def lane(u0, v0, m, A, fext, body, Fa, freq, cycles, dt, n_steps, stride, a, b):
        u, v = u0.copy(), v0.copy()
        acc = np.empty_like(u)
        n = u.shape[0]
        w = 2.0 * np.pi * freq
        y0 = A[n - 1] * u[n - 1] ** 1.5
        t_prev, y_prev = 0.0, 0.0
        re, im = 0.0, 0.0
        for s in range(n_steps):
            t = s * dt
            for j in range(4):
                for i in range(n):
                    u[i] += D[j] * dt * v[i]
                accel(u, m, A, fext, body, drive(t + tk[j] * dt, Fa, freq, cycles), acc)
                for i in range(n):
                    v[i] += Kc[j] * dt * acc[i]
            for i in range(n):
                u[i] += D[4] * dt * v[i]
            if (s + 1) % stride == 0:  # a save: fold it in, as WholePeriods.add
                t = (s + 1) * dt
                dd = u[n - 1]
                y = (A[n - 1] * dd * np.sqrt(dd) if dd > 0 else 0.0) - y0
                lo, hi = min(max(a, t_prev), t), min(max(b, t_prev), t)
                y_lo = y_prev + (lo - t_prev) / (t - t_prev) * (y - y_prev)
                y_hi = y_prev + (hi - t_prev) / (t - t_prev) * (y - y_prev)
                h = 0.5 * (hi - lo)
                re += h * (y_lo * np.cos(w * (lo - a)) + y_hi * np.cos(w * (hi - a)))
                im += h * (y_lo * np.sin(w * (lo - a)) + y_hi * np.sin(w * (hi - a)))
                t_prev, y_prev = t, y
        return 2.0 / (b - a) * np.sqrt(re * re + im * im)

    @numba.njit(parallel=True, cache=False)
    def sweep(u0, v0, m, A, fext, body, Fa, freq, cycles, dt, n_steps, stride, a, b):
        out = np.empty(Fa.shape[0])
        for k in numba.prange(Fa.shape[0]):
            out[k] = lane(u0, v0, m, A, fext, body, Fa[k], freq[k], cycles, dt, n_steps, stride, a[k], b)
        return out

    return sweep


def driven_rows(n: int, repeats: int) -> list[dict]:
    s = setup()
    f, a = grid(n)
    t_end = PERIODS / F_LO
    transient = RAMP / F_LO
    save_every = 1.0 / (16 * F_HI)
    obs = jg.WallForceAmplitude((transient, t_end))
    axes = {"force.frequency": f, "force.amplitude": a}
    probe = jg.sweep(s, {"force.frequency": f[:1]}, [obs], t_end, save_every=save_every,
                     progress_meter=jg.NoProgressMeter())
    dt = probe.metadata["dt"]
    n_steps = round(t_end / dt)
    stride = round(save_every / dt)
    if not (math.isclose(n_steps * dt, t_end, rel_tol=1e-9) and math.isclose(stride * dt, save_every, rel_tol=1e-9)):
        # the saves and the end must fall on steps for the two to read the same samples
        save_every = stride * dt
    fns = {"jaxgran": lambda: np.asarray(jg.sweep(s, axes, [obs], t_end, save_every=save_every, dt=dt,
                                                  progress_meter=jg.NoProgressMeter()).observables[obs.name])}
    try:
        kernel = _numba_sweep()
    except ImportError:
        kernel = None
    if kernel is not None:
        mass, A, fext, u0, v0, _ = chain_arrays(s)
        F2, A2 = np.meshgrid(f, a, indexing="ij")
        Fa, fr = A2.ravel(), F2.ravel()
        start = t_end - np.floor((t_end - transient) * fr * (1 + 1e-9)) / fr
        fns["numba"] = lambda: kernel(u0, v0, mass, A, fext, 1, Fa, fr, RAMP, dt, n_steps, stride, start,
                                      t_end).reshape(n, n)
    t = interleaved(fns, repeats)
    lanes = n * n
    rows = [{"case": f"transmission sweep, {lanes} lanes x {PERIODS} periods, {BEADS} beads", "method": "jaxgran",
             "timing": t["jaxgran"], "lanes_per_s": lanes / t["jaxgran"]["median_s"], "ratio": None, "error": None}]
    if kernel is not None:
        ours, theirs = t["jaxgran"]["value"], t["numba"]["value"]
        err = float(np.max(np.abs(ours / theirs - 1)))
        rows.append({"case": rows[0]["case"], "method": "numba PEFRL prange", "timing": t["numba"],
                     "lanes_per_s": lanes / t["numba"]["median_s"], "ratio": round_ratios(t["numba"], t["jaxgran"]),
                     "error": err})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.driven_bench")
    ap.add_argument("--full", action="store_true", help="32 x 32 = 1024 lanes and 3 repeats instead of 8 x 8 and 2")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    rows = driven_rows(32 if args.full else 8, 3 if args.full else 2)
    for r in rows:
        t, q = r["timing"], r["ratio"]
        ratio = "" if q is None else f"  numba / jaxgran time x{q['median']:.2f} ({q['min']:.2f}-{q['max']:.2f})"
        err = "" if r["error"] is None else f"  max |rel. difference| {r['error']:.1e}"
        print(f"{r['case']:<55} {r['method']:<20} {t['median_s']:8.2f} s (first call {t['first_s']:.1f} s) "
              f"{r['lanes_per_s']:8.1f} lanes/s{ratio}{err}")
    if len(rows) == 1:
        print("numba is not installed: its row is skipped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
