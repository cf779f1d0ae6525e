"""accuracy= sweeps against numba at equal accuracy on every lane.

The case: a fig2 preload sweep (magnetic_force 0..5 N, 1024 lanes, in the full
run and in --quick, which takes fewer repeats), t_end 1 ms, the near-side (reflected) energy fraction at t_end, which the numba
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

jaxgran runs on every local device (`accuracy_rows` runs this module in a
process with one XLA host device per core; the device count is printed with
the rows); numba's prange uses every core. Each method's time is kept per
repeat, in interleaved rounds (`benchmarks.timing.interleaved`), so that
ratios are taken round by round.

Payback rows (issue 26, item 4: `accuracy=` must never be slower than the
default by more than the noise), `payback_measure`: on fig2 without gravity
(a 43-body steel/PTFE column), 1024 lanes, the near (steel) side's share of
E_in at 1 ms, saves at the default 1 us:

- a preload-only sweep (magnetic_force 0..5 N): the stiffness barely changes
  across lanes, the default step is close to the largest that meets 1e-4;
- a velocity sweep (0.1..1 m/s): the stiffness changes across lanes.

Each: `accuracy=1e-4` against the default, the time ratio round by round
(min-max), and "not slower than the default beyond noise" in k of n rounds, a
round counting as not slower when its ratio is at most 1 + the noise, the
noise being the default's own spread over its repeats (max / min - 1, at
least 3 %); and each one's worst lane against a converged reference (the
default step / 8).

`accuracy_rows(bench)` and `accuracy_targets(res, target)` are what the main
benchmark calls (as `design_bench.design_rows` / `design_targets`).

    python -m benchmarks.accuracy_bench [--quick]   # prints one JSON line last
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

import jaxgran as jg  # noqa: E402

from . import baselines  # noqa: E402
from .timing import at_least, fmt_ratio, interleaved, round_ratios, verdict  # noqa: E402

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
        names, _, _ = jg.model.energy.energy_groups(s)
        parts = jax.numpy.concatenate([d.body_excess_energy(u, v), d.contact_excess_energy(u)])
        e = jg.model.energy.group_matrix(s) @ parts
        return jg.model.energy.side_sum(e, names, s, "near") / d.input_energy()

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
    lanes = 1024
    repeats = 2 if quick else 5
    setup = jg.presets.fig2()
    F = np.linspace(0.0, 5.0, lanes)
    o = jg.observe.observables.EnergyFraction("near", at=T_END)
    axes = {"magnetic_force": F}
    stacked = jg.model.params.stack(setup, axes)
    ref = jg.sweep(setup, axes, [o], T_END, dt=jg.choose_dt(setup) / 4, save_every=T_END / 10, progress_meter=jg.NoProgressMeter(),
                   energy_tol=None).observables[o.name]

    dyn = jax.vmap(jg.dynamics)(stacked)
    arr = [np.ascontiguousarray(np.asarray(x)) for x in (dyn.u0, dyn.v0, dyn.mass, dyn.law.A, dyn.f_ext)]
    _, verlet_fm = baselines.numba_kernels(True)
    _, pefrl = baselines.numba_kernels(False, "pefrl")

    fns, errors, notes = {}, {}, {}

    def jg_run(**kw):
        return jg.sweep(setup, axes, [o], T_END, progress_meter=jg.NoProgressMeter(), **kw)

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
    # first calls (compiles, the pilot's programs too), then interleaved rounds
    res = interleaved(fns, repeats)
    for k, r in res.items():
        out = r.pop("value")
        if k.startswith("jaxgran"):
            errors[k] = float(np.max(np.abs(out.observables[o.name] - ref)))
            md = out.metadata
            notes[k] = f"dt={md['dt']:.3g}s"
            if "accuracy" in md:
                p = md["accuracy"]
                notes[k] += f", pilot {len(p['lanes'])} lanes x {len(p['steps'])} steps ({p['seconds']:.2f} s)"
    return {"lanes": lanes, "devices": len(jax.devices()), "tolerances": list(TOLERANCES), "rows": res,
            "errors": errors, "notes": notes}


PAYBACK_TOL = 1e-4
#: the least noise allowed a ratio against the default (the machine is shared)
NOISE_FLOOR = 0.03


def payback_cases(lanes: int = 1024) -> dict:
    """{name: axes} of the payback rows (module doc)."""
    return {"preload-only sweep, share at 1 ms": {"magnetic_force": np.linspace(0.0, 5.0, lanes)},
            "velocity sweep, share at 1 ms": {"velocity": np.linspace(0.1, 1.0, lanes)}}


def payback_measure(quick: bool, lanes: int = 1024) -> dict:
    """The payback rows (module doc): per case, the rounds of the default and of
    accuracy=1e-4, their ratios, the noise, the verdict counts, the worst lanes."""
    repeats = 3 if quick else 5
    setup = jg.model.params.set_params(jg.presets.fig2(), {"gravity": 0.0})
    o = jg.observe.observables.EnergyFraction("near", at=T_END)
    out = {}
    for case, axes in payback_cases(lanes).items():
        def run(axes=axes, **kw):
            return jg.sweep(setup, axes, [o], T_END, progress_meter=jg.NoProgressMeter(), **kw)

        res = interleaved({"default": run, f"accuracy={PAYBACK_TOL:g}": lambda: run(accuracy=PAYBACK_TOL)}, repeats)
        d, a = res["default"], res[f"accuracy={PAYBACK_TOL:g}"]
        ref = run(dt=d["value"].metadata["dt"] / 8, energy_tol=None).observables[o.name]
        ratio = round_ratios(a, d)
        noise = max(NOISE_FLOOR, d["max_s"] / d["min_s"] - 1)
        ok = sum(r <= 1 + noise for r in ratio["rounds"])
        md = a["value"].metadata
        out[case] = {
            "lanes": lanes, "ratio": ratio, "noise": noise, "not_slower": ok, "rounds": len(ratio["rounds"]),
            "default": {k: v for k, v in d.items() if k != "value"},
            "accuracy": {k: v for k, v in a.items() if k != "value"},
            "dt_default": d["value"].metadata["dt"], "dt_accuracy": md["dt"],
            "pilot": jg.PilotReport.from_dict(md["accuracy"]).__str__() if "accuracy" in md else None,
            "error_default": float(np.max(np.abs(d["value"].observables[o.name] - ref))),
            "error_accuracy": float(np.max(np.abs(a["value"].observables[o.name] - ref))),
            "load": os.getloadavg(),
        }
    return out


SAFETIES = (0.25, 0.5)


def safety_cases(lanes: int = 1024) -> dict:
    """{name: (setup, axes, save_every)} of the safety rows (issue 26: would
    `Accuracy.safety` 0.5, with the pilot's screen, keep every lane within
    1e-4?)."""
    fig2 = jg.presets.fig2()
    nograv = jg.model.params.set_params(fig2, {"gravity": 0.0})
    side = int(round(np.sqrt(lanes)))  # sweep's axes make a grid (their outer product)
    return {
        "fig2 preload 0..5 N, gravity, saves 1e-4": (fig2, {"magnetic_force": np.linspace(0.0, 5.0, lanes)}, 1e-4),
        "fig2 preload 0..5 N, no gravity, saves 1e-6": (nograv, {"magnetic_force": np.linspace(0.0, 5.0, lanes)},
                                                        1e-6),
        "fig2 velocity 0.1..1 m/s, no gravity, saves 1e-6": (nograv, {"velocity": np.linspace(0.1, 1.0, lanes)},
                                                             1e-6),
        f"fig2 grid F 0..5 N x v 0.1..1 m/s ({side}x{side}), no gravity, saves 1e-6":
            (nograv, {"magnetic_force": np.linspace(0.0, 5.0, side), "velocity": np.linspace(0.1, 1.0, side)}, 1e-6),
        # fig1 over the preload is this first case (fig1 is fig2 at 0 N): the column struck from its PTFE end
        "fig2_reversed preload 0..5 N, gravity, saves 1e-4":
            (jg.presets.fig2_reversed(), {"magnetic_force": np.linspace(0.0, 5.0, lanes)}, 1e-4),
    }


def safety_measure(lanes: int = 1024, repeats: int = 1, tol: float = PAYBACK_TOL, cases=None) -> dict:
    """Per safety case (`safety_cases`) and `Accuracy.safety` in SAFETIES: the
    chosen step, the pilot's estimate, the true worst lane of each observable
    (the near and transmitted shares at t_end) against a reference at the
    default step / 8 (energy_tol=None, the same saves), and the time of the
    sweep (pilot included; the first calls, which compile, not counted) against
    the default step's, `repeats` interleaved rounds."""
    obs = [jg.observe.observables.EnergyFraction("near", at=T_END),
           jg.observe.observables.EnergyFraction("transmitted", at=T_END)]
    out = {}
    for case, (setup, axes, every) in safety_cases(lanes).items():
        if cases is not None and not any(c in case for c in cases):
            continue

        def run(setup=setup, axes=axes, every=every, **kw):
            return jg.sweep(setup, axes, obs, T_END, save_every=every, progress_meter=jg.NoProgressMeter(), **kw)

        fns = {"default": run}
        for s in SAFETIES:
            fns[f"safety={s:g}"] = lambda s=s: run(accuracy=jg.Accuracy(tol, safety=s))
        t0 = time.perf_counter()
        res = interleaved(fns, repeats)
        dt_default = res["default"]["value"].metadata["dt"]
        ref = run(dt=dt_default / 8, energy_tol=None)
        row = {"lanes": int(np.prod([len(x) for x in axes.values()])), "save_every": every, "dt_default": dt_default,
               "default_s": res["default"]["median_s"], "default_times_s": res["default"]["times_s"]}
        d = res["default"]["value"]
        row["error_default"] = {o.name: float(np.max(np.abs(d.observables[o.name] - ref.observables[o.name])))
                                for o in obs}
        for s in SAFETIES:
            r = res[f"safety={s:g}"]
            v, md = r["value"], r["value"].metadata
            errs = {o.name: np.abs(v.observables[o.name] - ref.observables[o.name]) for o in obs}
            worst = {k: int(np.argmax(e)) for k, e in errs.items()}
            rep = md.get("accuracy")
            row[f"safety={s:g}"] = {
                "dt": md["dt"], "estimate": (max(rep["estimate"].values()) if rep and rep.get("estimate") else None),
                "pilot": str(jg.PilotReport.from_dict(rep)) if rep else None,
                "worst": {k: float(e.max()) for k, e in errs.items()},
                "worst_lane": {k: {"lane": i, **{a: float(np.asarray(x)[j]) for (a, x), j in
                                                 zip(axes.items(), np.unravel_index(i, errs[k].shape))}}
                               for k, i in worst.items()},
                "over_tol": {k: int(np.sum(e > tol)) for k, e in errs.items()},
                "seconds": r["median_s"], "times_s": r["times_s"], "first_s": r["first_s"],
                "ratio": round_ratios(r, res["default"]),
            }
        row["case_seconds"] = time.perf_counter() - t0
        row["load"] = os.getloadavg()
        out[case] = row
        print_safety({case: row}, tol)
        print("CASE " + json.dumps({case: row}), flush=True)  # kept line by line, should a later case not finish
    return out


def print_safety(res: dict, tol: float = PAYBACK_TOL) -> None:
    for case, r in res.items():
        print(f"{case} ({r['lanes']} lanes): default dt {r['dt_default']:.3g} s, {r['default_s']:.3f} s, "
              f"worst {max(r['error_default'].values()):.2e}", flush=True)
        for k, v in r.items():
            if not k.startswith("safety="):
                continue
            est = "-" if v["estimate"] is None else f"{v['estimate']:.2e}"
            worst = ", ".join(f"{n} {e:.2e}" for n, e in v["worst"].items())
            ok = "ok" if max(v["worst"].values()) <= tol else "MISS"
            print(f"  {k:<12} dt {v['dt']:.3g} s  estimate {est}  true worst {worst}  [{ok}]  "
                  f"{v['seconds']:.3f} s = {v['ratio']['median']:.2f}x default", flush=True)


def pilot_cost_measure(lanes: int = 1024, repeats: int = 3, widths=(15, 64), counts=(1, 2, 4, 8)) -> dict:
    """Where a pilot's time goes (issue 26, item 4), per payback case (module
    doc): the pilot's own calls as it ran them (lanes, sub-steps per save n,
    seconds) against its `PilotReport.seconds` and the main run's time; then
    its compiled program alone on `widths` lanes at `counts` sub-steps per
    save, `repeats` rounds interleaved with the main run at the default step
    (n_d sub-steps per save) and at half of it (2 n_d). Per round, the main
    run's cost per lane-step is its time's slope in n,

        u = (t_main(2 n_d) - t_main(n_d)) / (L n_d S)

    (L lanes, S saves), its per-save part t_main(n_d) / (L S) - n_d u, and
    the pilot's calls are fitted by least squares to

        t(M, n) = S (c + n o + M (n a + b))

    (M lanes: c per run and save interval, the call's and the loop's fixed
    costs; o per step; a per lane-step; b per lane-save), every cost in main
    run lane-steps u: what `jaxgran.integrate.accuracy.Payback` counts."""
    setup = jg.model.params.set_params(jg.presets.fig2(), {"gravity": 0.0})
    o = jg.observe.observables.EnergyFraction("near", at=T_END)
    return {case: _pilot_cost_case(setup, o, axes, lanes, repeats, widths, counts)
            for case, axes in payback_cases(lanes).items()}


def _pilot_cost_case(setup, o, axes, lanes, repeats, widths, counts) -> dict:
    """`pilot_cost_measure` on one payback case."""
    from jaxgran.integrate import solve as solve_mod

    def run(**kw):
        return jg.sweep(setup, axes, [o], T_END, progress_meter=jg.NoProgressMeter(), **kw)

    calls, programs = [], []
    built = solve_mod._observe_lanes

    def timed_program(*key, **kw):  # the pilot's program, each call timed (the benchmark's hook only)
        fn = built(*key, **kw)
        programs.append(fn)

        def call(stacked, substeps):
            t = time.perf_counter()
            res = jax.block_until_ready(fn(stacked, substeps))
            calls.append((len(substeps), int(np.max(substeps)), time.perf_counter() - t))
            return res
        return call

    solve_mod._observe_lanes = timed_program
    try:
        run(accuracy=PAYBACK_TOL)  # compiles
        calls.clear()
        t0 = time.perf_counter()
        acc = run(accuracy=PAYBACK_TOL)
        t_acc = time.perf_counter() - t0
    finally:
        solve_mod._observe_lanes = built
    report = jg.PilotReport.from_dict(acc.metadata["accuracy"])
    fn = programs[-1]
    dt = run(save_every=1e-6).metadata["dt"]
    stacked = jg.model.params.stack(setup, axes)
    idx = np.linspace(0, lanes - 1, max(widths)).round().astype(int)
    rows = {m: jax.tree_util.tree_map(lambda x, m=m: np.asarray(x)[idx[:m]], stacked) for m in widths}
    fns = {"main": run, "main at half the step": lambda: run(dt=dt / 2)}
    for m in widths:
        for n in counts:
            fns[str((m, n))] = lambda m=m, n=n: jax.block_until_ready(fn(rows[m], np.full(m, n)))
    res = interleaved(fns, repeats)
    main, half = res.pop("main"), res.pop("main at half the step")
    n_d = jg.integrate.accuracy.substeps(1e-6, dt)
    saves = round(T_END / 1e-6)
    X = np.array([[saves, saves * n, saves * m * n, saves * m] for m in widths for n in counts])
    fits, main_saves = [], []
    # the least pilot that finds the worst lane: the screen at the two coarsest rungs, the third on the
    # pilot's own lanes and the screen's kept (the ladder's 1, 2 and 4 sub-steps per save here)
    least = [(res[str((max(widths), 1))]["times_s"][r] + res[str((max(widths), 2))]["times_s"][r]
              + res[str((min(widths), 4))]["times_s"][r]) / t for r, t in enumerate(main["times_s"])]
    for r, (t1, t2) in enumerate(zip(main["times_s"], half["times_s"])):
        unit = (t2 - t1) / (lanes * n_d * saves)
        main_saves.append(t1 / (lanes * saves) / unit - n_d)
        y = np.array([res[str((m, n))]["times_s"][r] for m in widths for n in counts]) / unit
        fits.append(np.linalg.lstsq(X, y, rcond=None)[0])
    fit = np.median(fits, axis=0)
    return {
        "pilot_calls": calls, "pilot_seconds": report.seconds, "accuracy_seconds": t_acc,
        "main_seconds": main["median_s"], "main_half_step_seconds": half["median_s"], "n_default": n_d,
        "saves": saves, "report": str(report), "grid_seconds": {k: v["median_s"] for k, v in res.items()},
        "main_per_lane_save": float(np.median(main_saves)), "least_pilot": least, "widths": list(widths),
        "per_run": float(fit[0]), "per_step": float(fit[1]), "per_lane_step": float(fit[2]),
        "per_lane_save": float(fit[3]), "fits": [list(map(float, f)) for f in fits], "load": os.getloadavg(),
    }


def print_pilot_cost(res: dict) -> None:
    for case, r in res.items():
        print(f"  {case}: pilot {r['pilot_seconds']:.3f} s of the accuracy= run's {r['accuracy_seconds']:.3f} s; "
              f"the default run {r['main_seconds']:.3f} s (n = {r['n_default']} sub-steps per save), at half the "
              f"step {r['main_half_step_seconds']:.3f} s: its saves cost {r['main_per_lane_save']:.3g} lane-steps "
              f"per lane-save")
        for m, n, s in r["pilot_calls"]:
            print(f"    pilot call: {m:3d} lanes at n = {n}: {s * 1e3:7.1f} ms")
        lp = r["least_pilot"]
        print(f"    the least pilot that finds the worst lane ({max(r['widths'])} lanes at n = 1 and 2, "
              f"{min(r['widths'])} at n = 4): "
              f"{np.median(lp) * 100:.1f} % of the default run ({min(lp) * 100:.1f}-{max(lp) * 100:.1f} over "
              f"{len(lp)} rounds)")
        print(f"    pilot, in main-run lane-steps per save interval: per run {r['per_run']:.3g}, per step "
              f"{r['per_step']:.3g}, per lane-step {r['per_lane_step']:.3g}, per lane-save {r['per_lane_save']:.3g} "
              f"(rounds: {[[round(x, 3) for x in f] for f in r['fits']]}); load {r['load']}")
        print(f"    grid (lanes, n) -> s: {{{', '.join(f'{k}: {v:.4f}' for k, v in r['grid_seconds'].items())}}}")


def payback_targets(res: dict, target) -> None:
    """The payback verdicts (printed, never asserted)."""
    for case, r in res.items():
        k, n = r["not_slower"], r["rounds"]
        target(f"{case} ({r['lanes']} lanes): accuracy={PAYBACK_TOL:g} not slower than the default beyond noise "
               f"(+{r['noise'] * 100:.0f} %)", f"{fmt_ratio(r['ratio'])}; {k} of {n} rounds",
               verdict(k == n, 2 * k > n))
        target(f"{case}: accuracy={PAYBACK_TOL:g}, every lane within {PAYBACK_TOL:g} of the reference (default / 8)",
               f"worst lane {r['error_accuracy']:.2g} at dt {r['dt_accuracy']:.3g} s (the default, "
               f"{r['dt_default']:.3g} s: {r['error_default']:.2g})", verdict(r["error_accuracy"] <= PAYBACK_TOL))


def accuracy_rows(b) -> dict:
    """The accuracy= rows, measured in a subprocess with one XLA host device
    per core (numba's prange uses them all too), added to `b`."""
    print("accuracy= sweeps against numba at equal accuracy on every lane (both cores)")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={os.cpu_count() or 1}",
               PYTHONPATH=os.pathsep.join([root, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    cmd = [sys.executable, "-m", "benchmarks.accuracy_bench", *(["--quick"] if b.quick else [])]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=root, check=False)
    if p.returncode != 0:
        print(p.stderr[-2000:])
        return {}
    res = json.loads(p.stdout.strip().splitlines()[-1])
    case = f"fig2 preload sweep {res['lanes']} lanes, equal accuracy"
    for k, r in res["rows"].items():
        r["group"] = "accuracy"  # one group of rounds, apart from this process's group ids
        b.row(case, k, r, error=res["errors"][k], note=f"{res['notes'][k]}, {res['devices']} devices, max abs error")
    for case, r in res.get("payback", {}).items():
        for k in ("default", "accuracy"):
            t = dict(r[k], group=f"payback {case}")
            b.row(f"fig2 no gravity, {case}, {r['lanes']} lanes", "jaxgran default step" if k == "default" else
                  f"jaxgran accuracy={PAYBACK_TOL:g}", t, error=r[f"error_{k}"],
                  note=f"dt={r[f'dt_{k}']:.3g}s" + (f"; x{r['ratio']['median']:.2f} the default "
                                                    f"({r['ratio']['min']:.2f}-{r['ratio']['max']:.2f}); {r['pilot']}"
                                                    if k == "accuracy" else ""))
    return res


#: The blocked issue's "accuracy=1e-4 sweep >= 10x the default-step sweep" is dropped (issue 26, item 6): the
#: default step is already accurate to 1.3e-5 on this sweep, so 10x over it at 1e-4 is out of reach by that
#: issue's own arithmetic. Item 5's targets replace it.
DROPPED_NOTE = ("dropped (issue 26, item 6): 'accuracy=1e-4 sweep >= 10x the default-step sweep'; item 5's targets "
                "replace it (per contact evaluation <= 1.5x a tight numba loop, <= 1.2x with mixed precision; "
                "accuracy=1e-4 >= 3x tight numba Verlet and >= 1.5x tight numba PEFRL; Fig. 3 >= 1e9 "
                "Verlet-equivalent bead-steps/s)")


def accuracy_targets(res: dict, target) -> None:
    """The issue's accuracy= targets (goals, printed, never asserted)."""
    if not res:
        return
    payback_targets(res.get("payback", {}), target)
    rows, err = res["rows"], res["errors"]
    ours = rows["jaxgran accuracy=0.0001"]
    n = res["lanes"]
    r = round_ratios(rows["numba prange fastmath verlet @ 0.0001"], ours)
    target(f"{n}-lane fig2 sweep, accuracy=1e-4, both cores: >= 3x faster than numba fastmath prange Verlet at "
           "its 1e-4 step", fmt_ratio(r), at_least(r, 3.0))
    r = round_ratios(rows["numba prange pefrl @ 0.0001"], ours)
    target(f"{n}-lane fig2 sweep, accuracy=1e-4: >= 1.5x faster than numba prange PEFRL at equal accuracy",
           fmt_ratio(r), at_least(r, 1.5))
    print(f"  {DROPPED_NOTE}")
    for tol in res["tolerances"]:
        k = f"jaxgran accuracy={tol:g}"
        target(f"accuracy={tol:g}: every one of the {n} lanes within {tol:g} of a converged reference",
               f"worst lane {err[k]:.2g}", verdict(err[k] <= tol))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.accuracy_bench")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--payback-only", action="store_true", help="only the payback rows (module doc)")
    ap.add_argument("--pilot-cost", action="store_true", help="where the payback rows' pilot time goes")
    ap.add_argument("--safety", action="store_true", help="the safety rows: Accuracy.safety 0.25 against 0.5")
    ap.add_argument("--lanes", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--cases", nargs="*", default=None, help="substrings of the safety cases to run")
    args = ap.parse_args(argv)
    if args.safety:
        res = {"safety": safety_measure(args.lanes, args.repeats, cases=args.cases)}
        print_safety(res["safety"])
        print(json.dumps(res))
        return 0
    if args.pilot_cost:
        res = pilot_cost_measure(repeats=2 if args.quick else 5)
        print_pilot_cost(res)
        print(json.dumps(res))
        return 0
    if args.payback_only:
        res = {"payback": payback_measure(args.quick)}
        payback_targets(res["payback"], lambda t, m, v: print(f"  [{v}] {t}: {m}"))
        for case, r in res["payback"].items():
            print(f"  {case}: default {r['default']['median_s']:.3f} s ({r['default']['min_s']:.3f}-"
                  f"{r['default']['max_s']:.3f}), accuracy {r['accuracy']['median_s']:.3f} s "
                  f"({r['accuracy']['min_s']:.3f}-{r['accuracy']['max_s']:.3f}); {r['pilot']}; load {r['load']}")
        print(json.dumps(res))
        return 0
    res = measure(args.quick)
    res["payback"] = payback_measure(args.quick)
    for k, r in res["rows"].items():
        print(f"  {k:<40} median {r['median_s'] * 1e3:9.1f} ms (min {r['min_s'] * 1e3:.1f}, max "
              f"{r['max_s'] * 1e3:.1f})  max error {res['errors'][k]:.2e}  {res['notes'][k]}", flush=True)
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
