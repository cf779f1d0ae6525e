"""The optimiser's levers against CMA-ES on protector problems (issue: "better
than evolutionary search").

Problems: the documented 20-parameter protector (`jaxgran.paper.design.protector_problem`)
and three more drawn from a seed: hammer mass and speed, chain and protector
lengths, the protector's starting modulus and the bounds varied. Each is a
peak-wall-force design over the protector's per-bead masses (at their total)
and moduli. The draw is fixed by the seed, not chosen to suit a method.

Each method gets a budget of N simulations (N = 150 and 500); CMA-ES gets N and
10 N evaluations, seeded, from the same start in the same reparametrised
variables (bounds and the total mass held the same way). Every design is
scored by the true figure of merit: the peak wall force over every step
(`PeakWallForce.true_value`, the running maximum `peak_force`), evaluated once
more at its best point, not the surrogate the searches saw.

    python -m benchmarks.optimiser_bench [--quick] [--budgets 150,500] [--problems 4]

Methods (all through `jaxgran.optimise` unless said):
- default: `optimise(max_solves=N)` with its defaults (`Adam()`: learning rate
  0.5 with a cosine decay; 4 starts; no continuation);
- lbfgs: `LBFGS()` with its backtracking line search, one start;
- lbfgs+smoothing: the same with `Smoothing()` (T x 40, 10, 1);
- lbfgs+smoothing x4: the same with four starts;
- adam+smoothing: `Adam(0.1)` with `Smoothing()`, one start;
- adam 0.1: `Adam(0.1)`, one start (the default before);
- cmaes x4: `CMAES()` through `optimise`, four searches sharing the budget;
- hybrid: `Hybrid(CMAES(), Adam())`, CMA-ES for N/2 evaluations and Adam from
  each start's best, four starts (`jaxgran.optimise`);
- cma xk: CMA-ES (`jaxgran.paper.design.cma_es`, one search from the set-up's
  values, seeded) with k N evaluations: the baseline.
Measured earlier and dropped: optax's `lbfgs` with its zoom line search inside
one compiled step (10 s of compiling per temperature; from one start it
stopped in the nearest minimum: 1.309 N on the documented problem at 40 and
at 500 solves), and L-BFGS directions at a fixed step of 0.3 without a line
search (diverged: every step rejected).
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time

import jax.numpy as jnp
import numpy as np

import jaxgran as jg
from jaxgran.model import materials, presets
from jaxgran.paper import design

opt_mod = importlib.import_module("jaxgran.workflows.optimise")

T_FINAL = 0.05  # N: the objective's temperature


def drawn_problem(rng, index: int) -> design.DesignSpec:
    """A protector problem drawn from `rng` (module doc)."""
    m = presets.STEEL_BEAD_MASS
    n_chain, n_prot = int(rng.integers(4, 11)), int(rng.integers(4, 9))
    steel = materials.ss316()
    E0 = float(rng.uniform(20e9, 200e9))
    hammer = jg.Striker(float(rng.uniform(0.5, 4.0)) * m, float(rng.uniform(0.2, 1.0)), steel, shape="sphere",
                        diameter=presets.BEAD_DIAMETER)
    shield = jg.Material(np.full(n_prot, E0), steel.nu, steel.density, name="protector")
    setup = jg.Setup(hammer, (jg.Segment(steel, n_chain, presets.BEAD_DIAMETER, m, name="steel"),
                              jg.Segment(shield, n_prot, np.full(n_prot, presets.BEAD_DIAMETER), np.full(n_prot, m),
                                         name="protector")), jg.Wall(materials.ss316()), interface=1)
    lo_m, hi_m = float(rng.uniform(0.1, 0.5)), float(rng.uniform(2.0, 4.0))
    lo_E, hi_E = float(rng.uniform(0.5e9, 5e9)), float(rng.uniform(1.5, 3.0)) * E0
    bounds = {"protector.mass": (lo_m * m, hi_m * m), "protector.E": (lo_E, hi_E)}
    return design.DesignSpec(setup, jg.PeakWallForce(T_FINAL), ("protector.mass", "protector.E"), bounds,
                             {"t_end": 1.5e-3, "constraints": (jg.TotalMass("protector"),)},
                             reference={"name": f"drawn {index}: {n_chain}+{n_prot} beads, hammer "
                                                f"{float(hammer.mass) / m:.2f} m at {float(hammer.velocity):.2f} m/s"})


def problems(count: int, seed: int = 2026) -> list[design.DesignSpec]:
    spec = design.protector_problem()
    spec = design.DesignSpec(spec.setup, spec.objective, spec.params, spec.bounds,
                             {"t_end": spec.options["t_end"], "constraints": spec.options["constraints"]},
                             reference={"name": "documented: 10+10 beads"})
    rng = np.random.default_rng(seed)
    return [spec] + [drawn_problem(rng, i + 1) for i in range(count - 1)]


def true_peak(spec, pb, z) -> float:
    """The peak wall force over every step at z (the figure of merit), N."""
    v, _, code = opt_mod._true_values(pb.setup, jnp.asarray(np.atleast_2d(z)), pb.reparam, pb.objective, pb.cfg)
    return float(np.asarray(v)[0]) if int(np.asarray(code)[0]) == 0 else float("nan")


def _quiet(**kw):
    return kw | {"progress_meter": jg.NoProgressMeter()}


def run_methods(spec, N: int, quick: bool) -> dict:
    pb = spec.problem()
    out = {}

    def record(name, t0, value, solves):
        out[name] = {"peak": value, "n_solves": int(solves), "wall_time": time.perf_counter() - t0}
        print(f"    {name:>15}: {value:9.4f} N  {int(solves):5d} solves  {out[name]['wall_time']:6.1f} s", flush=True)

    one = {"starts": 1}
    methods = {"default": {}, "lbfgs": {"optimiser": jg.LBFGS(), **one},
               "lbfgs+smoothing": {"optimiser": jg.LBFGS(), "continuation": jg.Smoothing(), **one},
               "lbfgs+smoothing x4": {"optimiser": jg.LBFGS(), "continuation": jg.Smoothing(), "starts": 4},
               "adam+smoothing": {"optimiser": jg.Adam(0.1), "continuation": jg.Smoothing(), **one},
               "adam 0.1": {"optimiser": jg.Adam(0.1), **one},
               "cmaes x4": {"optimiser": jg.CMAES()}}
    for name, kw in methods.items():
        t0 = time.perf_counter()
        r = spec.optimise(**_quiet(max_solves=N, **kw))
        record(name, t0, r.objective, r.n_solves)
    t0 = time.perf_counter()
    r = spec.optimise(**_quiet(max_solves=N, optimiser=jg.Hybrid(jg.CMAES(), jg.Adam())))
    record("hybrid", t0, r.objective, r.n_solves)
    for k in ((1,) if quick else (1, 10)):
        t0 = time.perf_counter()
        c = design.cma_es(pb, k * N)
        record(f"cma x{k}", t0, true_peak(spec, pb, c["z"]), c["n_solves"])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.optimiser_bench")
    ap.add_argument("--quick", action="store_true", help="CMA-ES at N only, two problems")
    ap.add_argument("--budgets", default="150,500")
    ap.add_argument("--problems", type=int, default=4)
    ap.add_argument("--out", default=None, help="write the numbers as JSON")
    args = ap.parse_args(argv)
    budgets = [int(x) for x in args.budgets.split(",")]
    specs = problems(2 if args.quick else args.problems)
    results = []
    for spec in specs:
        name = spec.reference["name"]
        spec.optimise(**_quiet(max_solves=12, continuation=jg.Smoothing()))  # compile the three temperatures' programs
        for N in budgets:
            print(f"{name}, N = {N}:", flush=True)
            res = run_methods(spec, N, args.quick)
            results.append({"problem": name, "N": N, "methods": res})
    print("\ntargets (goals, not assertions): the default optimise with N solves below CMA-ES with 10 N")
    for row in results:
        m = row["methods"]
        if "cma x10" not in m:
            continue
        best = min((k for k in m if not k.startswith("cma")), key=lambda k: m[k]["peak"])
        ok = m["default"]["peak"] < m["cma x10"]["peak"]
        print(f"  {row['problem']}, N = {row['N']}: default {m['default']['peak']:.4f} N vs cma x10 "
              f"{m['cma x10']['peak']:.4f} N: {'met' if ok else 'NOT met'}; best lever {best} "
              f"{m[best]['peak']:.4f} N")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
