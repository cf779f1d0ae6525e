"""Design by gradient against the alternatives, on the documented problems
(`jaxgran.paper.design`): the cost of one gradient step against a forward solve (time
and compiled peak memory), and the protector designed by jaxgran's optimiser,
by a taper sweep and by CMA-ES with the same and with 10x the solves.

    python -m benchmarks.design_bench [--quick]

`design_rows(bench)` adds the rows to the main benchmark (`python -m benchmarks`).
"""

from __future__ import annotations

import argparse
import importlib
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxgran as jg
from jaxgran.paper import design

from .timing import at_most, fmt_ratio, interleaved, round_ratios

opt_mod = importlib.import_module("jaxgran.workflows.optimise")


def _peak_bytes(fn, *args) -> float:
    """Compiled peak memory of fn(*args), bytes: XLA's temporaries plus the
    arguments and outputs (`memory_analysis` of the compiled program)."""
    m = fn.lower(*args).compile().memory_analysis()
    return float(m.temp_size_in_bytes + m.argument_size_in_bytes + m.output_size_in_bytes)


def gradient_step_cost(repeats: int) -> dict:
    """One gradient of the 20-parameter protector (reverse mode) against one
    forward solve of the same program (one start), and one optimisation step
    as `optimise` takes it (`optimise(steps=1)`: the gradients of the
    problem's 4 starts, vmapped, and the Adam update, with the call's own
    preparation) against a forward solve of the same 4 starts; all four
    interleaved, every repeat kept, and the compiled peak memory of the
    one-start forward solve and gradient."""
    spec = design.protector_problem()
    pb = spec.problem()
    Z = jnp.asarray(pb.z0[:1])
    Zall = jnp.asarray(pb.z0)
    fns = {"forward solve": lambda: pb.values(Z), "gradient (reverse mode)": lambda: pb.values_and_grads(Z),
           "forward solve, all starts": lambda: pb.values(Zall),
           "optimisation step": lambda: spec.optimise(steps=1, progress_meter=jg.NoProgressMeter())}
    res = interleaved(fns, repeats)
    args = (pb.setup, Z, pb.reparam, pb.objective, pb.cfg, pb.sign)
    mem_f = _peak_bytes(jax.jit(opt_mod._values_only.__wrapped__, static_argnums=(3, 4, 5)), *args)
    mem_g = _peak_bytes(jax.jit(opt_mod._step_values.__wrapped__, static_argnums=(3, 4, 5, 6)), *args, pb.mode)
    return {"timings": {k: {kk: vv for kk, vv in r.items() if kk != "value"} for k, r in res.items()},
            "ratios": round_ratios(res["gradient (reverse mode)"], res["forward solve"]),
            "step_ratios": round_ratios(res["optimisation step"], res["forward solve, all starts"]),
            "mem_forward": mem_f, "mem_gradient": mem_g, "mode": pb.mode, "n_params": pb.reparam.n,
            "n_starts": int(pb.z0.shape[0]), "dt": pb.cfg.dt}


def protector_comparison() -> dict:
    """The protector designed four ways on the documented problem (single runs
    after a first call that compiles)."""
    spec = design.protector_problem()
    spec.optimise(steps=1, starts=spec.options["starts"], progress_meter=jg.NoProgressMeter())  # compile the step
    r = spec.optimise(progress_meter=jg.NoProgressMeter())
    budget = r.n_solves
    pb = spec.problem()
    design.cma_es(pb, pb.z0.shape[0] * 2)  # compile the vmapped values
    design.tapered_scan(spec)  # compiles its batch
    taper = design.tapered_scan(spec)
    t = time.perf_counter()
    pb.values(pb.z0[:1])
    # every design compared on the surrogate the searches minimise (CMA-ES and the taper scan see it too)
    smooth = r.surrogate or {"objective": r.objective, "initial": r.initial}
    out = {"uniform": {"objective": smooth["initial"], "n_solves": 1, "wall_time": time.perf_counter() - t},
           "taper": {"objective": taper["best"], "n_solves": taper["n_solves"], "wall_time": taper["wall_time"],
                     "ratio": taper["best_ratio"]},
           "jaxgran": {"objective": smooth["objective"], "n_solves": r.n_solves, "wall_time": r.wall_time, "mode": r.mode,
                       "masses": (r.params["protector.mass"] / jg.presets.STEEL_BEAD_MASS).tolist(),
                       "E_GPa": (r.params["protector.E"] / 1e9).tolist()}}
    for k in (1, 10):
        c = design.cma_es(pb, k * budget)
        out[f"cma x{k}"] = {"objective": c["best"], "n_solves": c["n_solves"], "wall_time": c["wall_time"],
                            "masses": (c["params"]["protector.mass"] / jg.presets.STEEL_BEAD_MASS).tolist(),
                            "E_GPa": (c["params"]["protector.E"] / 1e9).tolist()}
    for key in ("jaxgran", "cma x10"):
        print(f"  {key} design: masses / steel bead {np.round(out[key]['masses'], 2).tolist()}, "
              f"E (GPa) {np.round(out[key]['E_GPa'], 1).tolist()}; starts' best {np.round(r.starts['best'], 3).tolist()}"
              if key == "jaxgran" else f"  {key} design: masses / steel bead {np.round(out[key]['masses'], 2).tolist()}, "
              f"E (GPa) {np.round(out[key]['E_GPa'], 1).tolist()}")
    return out


def problem_rows() -> dict:
    """Problems 1, 3 and 4: value, solves, wall time, and the independent
    check; single runs, each after a first call that compiles (the full run
    only)."""
    out = {}
    spec = design.reflection_target(0.30)
    spec.optimise(steps=1, progress_meter=jg.NoProgressMeter())  # compiles the step
    r = spec.optimise(steps=100, progress_meter=jg.NoProgressMeter())
    jg.find_threshold(spec.setup, level=0.30)  # compiles
    t = time.perf_counter()
    th = jg.find_threshold(spec.setup, level=0.30)
    out["target reflection"] = {"optimise_s": r.wall_time, "n_solves": r.n_solves, "F": r.params["magnetic_force"],
                                "threshold_F": th.value, "threshold_s": time.perf_counter() - t,
                                "threshold_solves": th.n_solves}
    spec = design.diode_problem()
    spec.optimise(steps=1, progress_meter=jg.NoProgressMeter())
    r = spec.optimise(progress_meter=jg.NoProgressMeter())
    axes = (np.linspace(0, 5, 21), np.geomspace(0.5e9, 5e9, 16))
    design.diode_map(spec, *axes)  # compiles
    grid = design.diode_map(spec, *axes)
    out["diode"] = {"optimise_s": r.wall_time, "n_solves": r.n_solves, "value": r.objective,
                    "params": r.params, "grid_best": grid["best"], "grid_params": grid["best_params"],
                    "grid_s": grid["wall_time"], "grid_solves": grid["n_solves"]}
    spec = design.delay_problem(20e-6)
    spec.optimise(steps=1, progress_meter=jg.NoProgressMeter())
    r = spec.optimise(steps=40, progress_meter=jg.NoProgressMeter())
    t_new = design.reflected_arrival(r.setup, dt=r.dt)
    out["delay"] = {"optimise_s": r.wall_time, "n_solves": r.n_solves, "F": r.params["magnetic_force"],
                    "delay_us": (t_new - spec.reference["t_ref"]) * 1e6}
    return out


def design_rows(b) -> dict:
    """Add the design rows to a `benchmarks.run.Bench` and return the numbers."""
    print("design by gradient (jaxgran.optimise, jaxgran.paper.design)")
    cost = gradient_step_cost(2 * b.repeats)
    tm, q, qs = cost["timings"], cost["ratios"], cost["step_ratios"]
    case = "protector: one optimisation step"
    b.row(case, "forward solve (1 start)", tm["forward solve"], note=f"peak {cost['mem_forward'] / 2**20:.1f} MiB")
    b.row(case, f"jaxgran gradient, 1 start x {cost['n_params']} params ({cost['mode']})",
          tm["gradient (reverse mode)"],
          note=f"x{q['median']:.2f} solve ({q['min']:.2f}-{q['max']:.2f} per round), peak "
               f"{cost['mem_gradient'] / 2**20:.1f} MiB = x{cost['mem_gradient'] / cost['mem_forward']:.2f}")
    b.row(case, f"forward solve ({cost['n_starts']} starts, vmapped)", tm["forward solve, all starts"])
    b.row(case, f"jaxgran optimise(steps=1): {cost['n_starts']} starts x {cost['n_params']} params",
          tm["optimisation step"],
          note=f"x{qs['median']:.2f} the {cost['n_starts']}-start solve ({qs['min']:.2f}-{qs['max']:.2f} per round); "
               f"the whole call: preparation, the vmapped gradients, the Adam update")
    if b.quick:
        b.skip("the protector designed four ways (optimise, taper sweep, CMA-ES x1 and x10) and its target")
        prot = None
    else:
        prot = protector_comparison()
        for key, r in prot.items():
            b.row("protector peak wall force", key, r["wall_time"],
                  note=f"{r['objective']:.3f} N, {r['n_solves']} solves")
    if b.quick:
        b.skip("the design problems 1, 3 and 4 (single runs of optimise against find_threshold and a grid)")
        return {"gradient_step": cost, "protector": prot, "problems": None}
    probs = problem_rows()
    p = probs["target reflection"]
    b.row("target reflection 0.30 (fig2)", "optimise", p["optimise_s"],
          note=f"F = {p['F']:.5f} N, {p['n_solves']} solves; find_threshold {p['threshold_F']:.5f} N")
    b.row("target reflection 0.30 (fig2)", "find_threshold", p["threshold_s"], note=f"{p['threshold_solves']} solves")
    p = probs["diode"]
    b.row("diode asymmetry (fig2, 0.44 m/s)", "optimise", p["optimise_s"],
          note=f"{p['value']:.4f} at F = {p['params']['magnetic_force']:.2f} N, "
               f"E = {p['params']['ptfe.E'] / 1e9:.2f} GPa, {p['n_solves']} solves")
    b.row("diode asymmetry (fig2, 0.44 m/s)", "dense grid", p["grid_s"],
          note=f"{p['grid_best']:.4f} at F = {p['grid_params']['magnetic_force']:.2f} N, "
               f"E = {p['grid_params']['ptfe.E'] / 1e9:.2f} GPa, {p['grid_solves']} solves")
    p = probs["delay"]
    b.row("delay line +20 us (fig2)", "optimise", p["optimise_s"],
          note=f"F = {p['F']:.4f} N, delay {p['delay_us']:.3f} us, {p['n_solves']} solves")
    return {"gradient_step": cost, "protector": prot, "problems": probs}


def design_targets(res: dict, target) -> None:
    """The issue's design targets, through the main benchmark's `target(text, measured, verdict)`."""
    cost = res["gradient_step"]
    mem = cost["mem_gradient"] / cost["mem_forward"]
    q = cost["ratios"]
    target(f"protector gradient (1 start, {cost['n_params']} params, reverse) <= 4x a forward solve in time, every "
           "round", fmt_ratio(q), at_most(q, 4))
    target("protector gradient <= 4x a forward solve in peak memory", f"{mem:.2f}x", bool(mem <= 4))
    prot = res["protector"]
    if prot is not None:
        ours, cma10 = prot["jaxgran"]["objective"], prot["cma x10"]["objective"]
        target("protector: jaxgran's optimiser reaches a lower peak wall force than CMA-ES with 10x the solves",
               f"{ours:.3f} N ({prot['jaxgran']['n_solves']} solves) vs {cma10:.3f} N "
               f"({prot['cma x10']['n_solves']} solves)", bool(ours < cma10))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.design_bench")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    from .run import Bench

    b = Bench(args.quick)
    res = design_rows(b)
    targets = []
    design_targets(res, lambda text, measured, v: targets.append((text, measured, v)))
    print("\ntargets (goals, not assertions; met: the worst round meets it, marginal: only the median does):")
    for text, measured, v in targets:
        print(f"  [{v if isinstance(v, str) else ('met' if v else 'not met')}] {text}: {measured}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
