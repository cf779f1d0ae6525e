"""The linear spectrum: `jaxgran.modes` against `scipy.linalg.eigh_tridiagonal`
on the same tridiagonal matrix (M^-1/2 K M^-1/2 of the chain, assembled by
`jaxgran.model.spectrum.chain_matrices`).

- 10,000 beads (5,000 steel on 5,000 PTFE, gravity, 1 N magnet), frequencies
  only: `modes(setup, shapes=False)` (bisection, compiled once) against
  scipy's eigenvalues (LAPACK stebz).
- 2,000 beads, frequencies and shapes: `modes(setup)` (a dense eigh, O(N^3))
  against scipy's eigenvalues and vectors (LAPACK stemr, O(N^2)).

The error is max |omega_j^2 - omega_scipy,j^2| / omega_max^2: both solvers are
accurate to round-off of the largest eigenvalue, so the lowest frequencies
agree only to that absolute accuracy. Interleaved (A B A B) after a first call
(compiles, timed apart); ratios round by round.

    python -m benchmarks.spectrum_bench [--quick]
"""

from __future__ import annotations

import argparse

import jax
import numpy as np

import jaxgran as jg
from jaxgran.model import spectrum

from .timing import interleaved, round_ratios


def chain(n: int):
    steel, ptfe, d = jg.materials.ss316(), jg.materials.ptfe(), 4.76e-3
    segs = [jg.Segment(steel, n // 2, d, 0.45e-3, name="steel"), jg.Segment(ptfe, n - n // 2, d, 0.123e-3, name="ptfe")]
    return jg.Setup(jg.Striker(0.47e-3, 0.44, jg.materials.alumina()), segs, jg.Wall(steel), gravity=9.81,
                    magnetic_force=1.0)


def _tridiagonal(setup):
    m, diag, off, *_ = spectrum.chain_matrices(setup)
    s = 1.0 / np.sqrt(np.asarray(m))
    return np.asarray(diag) * s * s, np.asarray(off) * s[:-1] * s[1:]


def spectrum_rows(repeats: int, sizes=(10_000, 2_000)) -> list[dict]:
    """[{case, method, timing, error, ratio}] for the two cases."""
    from scipy.linalg import eigh_tridiagonal

    rows = []
    for n, shapes in zip(sizes, (False, True), strict=True):
        setup = chain(n)
        d, e = _tridiagonal(setup)
        fn = jax.jit(lambda s, shapes=shapes: spectrum.modes(s, shapes=shapes).omega)
        fns = {"jaxgran": lambda fn=fn, setup=setup: np.asarray(fn(setup)),
               "scipy": (lambda d=d, e=e: eigh_tridiagonal(d, e)[0]) if shapes
               else (lambda d=d, e=e: eigh_tridiagonal(d, e, eigvals_only=True))}
        t = interleaved(fns, repeats)
        omega, lam = t["jaxgran"]["value"], t["scipy"]["value"]
        err = float(np.max(np.abs(omega**2 - np.maximum(lam, 0.0))) / lam.max())
        q = round_ratios(t["jaxgran"], t["scipy"])
        what = "frequencies and shapes" if shapes else "frequencies"
        case = f"modes, {n:,} beads, {what}"
        rows.append({"case": case, "method": f"jaxgran modes(shapes={shapes})", "timing": t["jaxgran"],
                     "error": err, "ratio": q})
        rows.append({"case": case, "method": "scipy eigh_tridiagonal" + ("" if shapes else " (eigvals_only)"),
                     "timing": t["scipy"], "error": None, "ratio": None})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.spectrum_bench")
    ap.add_argument("--quick", action="store_true", help="3 repeats instead of 5")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_x64", True)
    for r in spectrum_rows(3 if args.quick else 5):
        t, q = r["timing"], r["ratio"]
        ratio = "" if q is None else f"  x{q['median']:.2f} scipy ({q['min']:.2f}-{q['max']:.2f} per round)"
        err = "" if r["error"] is None else f"  max |d omega^2| / omega_max^2 {r['error']:.1e}"
        print(f"{r['case']:<40} {r['method']:<40} {t['median_s'] * 1e3:10.1f} ms (first call "
              f"{t['first_s'] * 1e3:.0f} ms){ratio}{err}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
