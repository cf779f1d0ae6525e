"""accuracy= sweeps against numba at equal accuracy on every lane.

The case: a fig2 preload sweep (magnetic_force 0..5 N, 1024 lanes; --quick 256),
t_end 1 ms, the near-side (reflected) energy fraction at t_end, which the numba
loops can compute from their final states. The error of a lane is |value -
reference| (absolute, as accuracy= states it), the reference being jaxgran at
the default step / 4 (its own error ~1e-9).

- jaxgran at today's default step (`dt=None`), and with `accuracy=1e-4` and
  `accuracy=1e-3` (the pilot included in the time: only its compile is cached
  between repeats), all saving every t_end / 10 (the observable reads t_end
  only); and the default step with a user's default saves (every 1 us);
- numba fastmath prange Verlet and numba prange PEFRL, each at the largest
  step of a ladder (multiples of Verlet's `choose_dt`, scanned upward, stopping
  at the first miss) whose every lane meets the same accuracy.

jaxgran runs on every local device (the parent runs this module in a process
with one XLA host device per core; the device count is printed with the rows);
numba's prange uses every core. Each method's time is kept per repeat, in
interleaved rounds (A B C ... A B C ...), so that ratios can be taken round by
round.

    python -m benchmarks.accuracy_bench [--quick]   # prints one JSON line last
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jaxgran as jg  # noqa: E402

from . import baselines  # noqa: E402

T_END = 1e-3
TOLERANCES = (1e-4, 1e-3)
#: numba candidate steps in units of Verlet's choose_dt (scanned upward)
LADDER = {"verlet": (1, 1.5, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24),
          "pefrl": (2, 4, 6, 8, 10, 12, 16, 20, 24, 32, 40, 48, 56, 64, 80, 96)}


@jax.jit
def _near_fractions(stacked, U, V):
    """Near-side share of E_in of each lane from its final state, by jaxgran's partition."""
    def one(s, u, v):
        d = jg.dynamics(s)
        names, _, _ = jg.energy.energy_groups(s)
        parts = jax.numpy.concatenate([d.body_excess_energy(u, v), d.contact_excess_energy(u)])
        e = jg.energy.group_matrix(s) @ parts
        return jg.energy.side_sum(e, names, s, "near") / d.input_energy()

    return jax.vmap(one)(stacked, U, V)


def _numba_step(batch, arr, stacked, ref, tol, method):
    """The largest ladder step whose every lane meets `tol` (scan upward, stop
    at the first miss), its step count and its largest error."""
    base = jg.choose_dt(jg.presets.fig2(), solver="verlet")
    best = None
    for f in LADDER[method]:
        n = int(round(T_END / (f * base)))
        U, V = batch(*arr, True, T_END / n, n)
        if not (np.all(np.isfinite(U)) and np.all(np.isfinite(V))):
            break
        err = float(np.max(np.abs(np.asarray(_near_fractions(stacked, U, V)) - ref)))
        if err > tol:
            break
        best = (T_END / n, n, err)
    if best is None:
        raise RuntimeError(f"numba {method}: no ladder step meets {tol:g}")
    return best


def measure(quick: bool) -> dict:
    lanes = 256 if quick else 1024
    repeats = 3 if quick else 5
    setup = jg.presets.fig2()
    F = np.linspace(0.0, 5.0, lanes)
    o = jg.observables.EnergyFraction("near", at=T_END)
    axes = {"magnetic_force": F}
    stacked = jg.params.stack(setup, axes)
    ref = jg.sweep(setup, axes, [o], T_END, dt=jg.choose_dt(setup) / 4, progress=False,
                   energy_tol=None).observables[o.name]

    dyn = jax.vmap(jg.dynamics)(stacked)
    arr = [np.ascontiguousarray(np.asarray(x)) for x in (dyn.u0, dyn.v0, dyn.mass, dyn.law.A, dyn.f_ext)]
    _, verlet_fm = baselines.numba_kernels(True)
    _, pefrl = baselines.numba_kernels(False, "pefrl")

    fns, errors, notes = {}, {}, {}

    def jg_run(**kw):
        return jg.sweep(setup, axes, [o], T_END, progress=False, **kw)

    # the observable reads t_end only, as numba's final state does: saves every t_end / 10
    # (a user's default sweep saves every 1 us; that row is kept to show what it costs)
    every = T_END / 10
    fns["jaxgran default step"] = lambda: jg_run(save_every=every)
    fns["jaxgran default step, saves every 1 us"] = lambda: jg_run()
    for tol in TOLERANCES:
        fns[f"jaxgran accuracy={tol:g}"] = lambda tol=tol: jg_run(accuracy=tol, save_every=every)
        for name, batch, method in (("numba prange fastmath verlet", verlet_fm, "verlet"),
                                    ("numba prange pefrl", pefrl, "pefrl")):
            dt, n, err = _numba_step(batch, arr, stacked, ref, tol, method)
            key = f"{name} @ {tol:g}"
            fns[key] = lambda batch=batch, dt=dt, n=n: batch(*arr, True, dt, n)
            errors[key] = err
            notes[key] = f"dt={dt:.3g}s, {n} steps"
    # first calls (compiles; the pilot's programs too), then interleaved rounds
    first = {}
    for k, f in fns.items():
        t = time.perf_counter()
        out = f()
        first[k] = time.perf_counter() - t
        if k.startswith("jaxgran"):
            errors[k] = float(np.max(np.abs(out.observables[o.name] - ref)))
            md = out.metadata
            notes[k] = f"dt={md['dt']:.3g}s"
            if "accuracy" in md:
                p = md["accuracy"]
                notes[k] += f", pilot {len(p['lanes'])} lanes x {len(p['steps'])} steps"
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            t = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t)
    return {"lanes": lanes, "devices": len(jax.devices()), "tolerances": list(TOLERANCES), "times": times,
            "first": first, "errors": errors, "notes": notes}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.accuracy_bench")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    res = measure(args.quick)
    for k, ts in res["times"].items():
        print(f"  {k:<36} median {np.median(ts) * 1e3:9.1f} ms  (min {min(ts) * 1e3:.1f}, max {max(ts) * 1e3:.1f})"
              f"  max error {res['errors'][k]:.2e}  {res['notes'][k]}", flush=True)
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
