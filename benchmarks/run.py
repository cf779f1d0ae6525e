"""One process, every comparison: jaxgran against the tools a user would
otherwise pick, at the same accuracy, interleaved (A B A B) with medians, and
printed as ratios. Writes benchmarks/results/<date>-<host>.json and
benchmarks/results/latest.md, and refreshes the table in README.md.

    python -m benchmarks [--quick] [--no-readme]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import socket
import statistics
import subprocess
import sys
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)  # jaxgran needs float64

import jaxgran as jg  # noqa: E402
from jaxgran import observables as obs  # noqa: E402
from jaxgran.io import write_json, write_text  # noqa: E402

from . import baselines, design_bench, fit_bench  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
TARGET_ERROR = 5e-4  # relative error of the steel-side energy fraction, all rows
DEFAULT_SOLVER = jg.solvers.DEFAULT_SOLVER
# candidate steps, in units of Verlet's choose_dt, scanned upward for each solver
STEP_MULTIPLES = {"verlet": (1, 2, 4, 6, 8, 10, 12, 16), "pefrl": (8, 16, 24, 32, 40, 48, 56, 64, 80)}


def largest_step(setup, t_end, ref, solver):
    """The largest candidate step below which every candidate meets the error
    target (a scan upward that stops at the first miss, so one lucky step
    with a small error cannot be picked), s."""
    base = jg.choose_dt(setup, solver="verlet")
    best = STEP_MULTIPLES[solver][0]
    for f in STEP_MULTIPLES[solver]:
        if abs(jg_fraction(setup, t_end, f * base, solver) / ref - 1) >= TARGET_ERROR:
            break
        best = f
    return best * base


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def interleaved(fns: dict, repeats: int) -> dict:
    """Run each callable once untimed-for-steady-state (its first call, timed
    as 'first'), then `repeats` rounds A B A B...; medians per name."""
    first, times, values = {}, {k: [] for k in fns}, {}
    for k, f in fns.items():
        t = time.perf_counter()
        values[k] = f()
        first[k] = time.perf_counter() - t
    for _ in range(repeats):
        for k, f in fns.items():
            t = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t)
    return {k: {"median_s": statistics.median(times[k]), "first_s": first[k], "value": values[k]} for k in fns}


def fraction_from_state(setup, u, v) -> float:
    """Near-side (reflected) share of E_in from a state, by jaxgran's partition."""
    d = jg.dynamics(setup)
    names, bg, cg = jg.energy.energy_groups(setup)
    parts = np.concatenate([np.asarray(d.body_excess_energy(u, v)), np.asarray(d.contact_excess_energy(u))])
    e = jg.energy.group_matrix(setup) @ parts
    return float(jg.energy.side_sum(e, names, setup, "near") / float(d.input_energy()))


def jg_fraction(setup, t_end, dt, solver=DEFAULT_SOLVER, rtol=1e-8):
    sol = jg.simulate(setup, t_end, save_every=t_end / 10, dt=dt, solver=solver, rtol=rtol, atol=1e-14,
                      fields=("segment_energy",), energy_tol=None, max_steps=2_000_000)
    return float(sol.energy_fraction("near")[-1])


class Bench:
    def __init__(self, quick: bool):
        self.quick = quick
        self.repeats = 3 if quick else 5
        self.rows = []

    def row(self, case, method, seconds, *, first=None, error=None, bead_steps=None, target=None, note=""):
        r = {"case": case, "method": method, "time_s": seconds, "first_call_s": first,
             "compile_s": None if first is None else max(first - seconds, 0.0), "rel_error": error,
             "bead_steps_per_s": None if bead_steps is None else bead_steps / seconds,
             "peak_rss_mib": peak_rss_mib(), "target": target, "note": note}
        self.rows.append(r)
        err = "" if error is None else f" err {error:.1e}"
        bs = "" if bead_steps is None else f" {bead_steps / seconds:.2e} bead-steps/s"
        print(f"  {case:<34} {method:<34} {seconds * 1e3:10.2f} ms{bs}{err} {note}", flush=True)
        return r

    # -- one simulation --------------------------------------------------------------
    def single(self, name, setup, t_end, ref):
        """One simulation: each jaxgran solver at its own largest step meeting
        the target; the numba Verlet loops at Verlet's step and the numba PEFRL
        loop at PEFRL's (same algorithm, same step, same error as jaxgran's)."""
        print(f"{name}: one simulation over {t_end * 1e3:g} ms ({setup.n_beads} beads)")
        steps_of = {}
        for solver in ("pefrl", "verlet"):
            dt = largest_step(setup, t_end, ref, solver)
            n = int(round(t_end / dt))
            steps_of[solver] = (t_end / n, n)
        (dt_p, n_p), (dt_v, n_v) = steps_of["pefrl"], steps_of["verlet"]
        m, A, fe, u0, v0, wall = baselines.chain_arrays(setup)
        serial, _ = baselines.numba_kernels(False)
        serial_fm, _ = baselines.numba_kernels(True)
        serial_p, _ = baselines.numba_kernels(False, "pefrl")
        fns = {  # timed: the integration; the energy read-out of numba's state is not timed
            "jaxgran pefrl (default)": lambda: jg_fraction(setup, t_end, dt_p, "pefrl"),
            "jaxgran verlet": lambda: jg_fraction(setup, t_end, dt_v, "verlet"),
            "numba serial": lambda: serial(u0, v0, m, A, fe, wall, dt_v, n_v),
            "numba serial fastmath": lambda: serial_fm(u0, v0, m, A, fe, wall, dt_v, n_v),
            "numba serial pefrl": lambda: serial_p(u0, v0, m, A, fe, wall, dt_p, n_p),
        }
        # runs of ~1 ms are at the mercy of scheduler noise: take many rounds
        res = interleaved(fns, self.repeats if setup.n_beads > 500 else 20 * self.repeats)
        for k in ("numba serial", "numba serial fastmath", "numba serial pefrl"):
            res[k]["value"] = fraction_from_state(setup, *res[k]["value"])
        out = {}
        for k, r in res.items():
            dt, n = steps_of["pefrl" if "pefrl" in k else "verlet"]
            out[k] = self.row(name, k, r["median_s"], first=r["first_s"], error=abs(r["value"] / ref - 1),
                              bead_steps=setup.n_beads * n, note=f"dt={dt:.3g}s")
            out[k]["verlet_equivalent_bead_steps_per_s"] = veq = setup.n_beads * n_v / r["median_s"]
            out[k]["note"] += f", {veq:.2e} Verlet-equivalent bead-steps/s"
        return out, (dt_p, dt_v)

    def adaptive_rows(self, name, setup, t_end, ref):
        for rtol in (1e-6, 1e-7, 1e-8, 1e-9):
            v = jg_fraction(setup, t_end, None, solver="tsit5", rtol=rtol)
            if abs(v / ref - 1) < TARGET_ERROR:
                break
        r = interleaved({"jaxgran tsit5": lambda: jg_fraction(setup, t_end, None, solver="tsit5", rtol=rtol)}, 1)
        self.row(name, f"jaxgran tsit5+PID rtol={rtol:g}", r["jaxgran tsit5"]["median_s"],
                 first=r["jaxgran tsit5"]["first_s"], error=abs(r["jaxgran tsit5"]["value"] / ref - 1))

    def scipy_row(self, name, setup, t_end, ref):
        from scipy.integrate import solve_ivp

        m, A, fe, u0, v0, wall = baselines.chain_arrays(setup)
        rhs = baselines.scipy_rhs(m, A, fe, wall)
        t = time.perf_counter()
        sol = solve_ivp(rhs, (0.0, t_end), np.concatenate([u0, v0]), method="DOP853", rtol=1e-8, atol=1e-14)
        el = time.perf_counter() - t
        n = m.size
        val = fraction_from_state(setup, sol.y[:n, -1], sol.y[n:, -1])
        return self.row(name, "scipy solve_ivp DOP853 rtol 1e-8", el, error=abs(val / ref - 1),
                        note=f"{sol.nfev} rhs calls, 1 run")

    # -- sweeps -------------------------------------------------------------------------
    def sweep_rows(self, lanes_F, lanes_v, t_end, steps):
        """A fig2 sweep: jaxgran (PEFRL) at PEFRL's step, the numba prange
        Verlet loops at Verlet's, the numba prange PEFRL loop at PEFRL's. The
        error column is the largest over 8 lanes spread through the sweep,
        against jaxgran at Verlet's choose_dt with PEFRL (converged)."""
        (dt_p, dt_v) = steps
        setup = jg.presets.fig2()
        F = np.linspace(0.0, 5.0, lanes_F)
        v = np.linspace(0.2, 0.6, lanes_v) if lanes_v > 1 else np.array([0.44])
        label = f"fig2 sweep {lanes_F * lanes_v} lanes" + (" (F x v)" if lanes_v > 1 else " (F)")
        print(label)
        o = obs.energy_fraction("near", at=t_end)
        FF, VV = np.meshgrid(F, v, indexing="ij")
        stacked = jg.params.stack(setup, {"magnetic_force": FF.ravel(), "velocity": VV.ravel()})
        n_p, n_v = int(round(t_end / dt_p)), int(round(t_end / dt_v))
        dt_p, dt_v = t_end / n_p, t_end / n_v
        dyn = jax.vmap(jg.dynamics)(stacked)
        arr = [np.ascontiguousarray(np.asarray(x)) for x in (dyn.u0, dyn.v0, dyn.mass, dyn.law.A, dyn.f_ext)]
        _, batch = baselines.numba_kernels(False)
        _, batch_fm = baselines.numba_kernels(True)
        _, batch_p = baselines.numba_kernels(False, "pefrl")
        fns = {
            "jaxgran sweep (pefrl)": lambda: jg.sweep(setup, {"magnetic_force": F, "velocity": v}, [o], t_end,
                                                      dt=dt_p, save_every=t_end / 10, progress=False,
                                                      energy_tol=None),
            "numba prange": lambda: batch(*arr, True, dt_v, n_v),
            "numba prange fastmath": lambda: batch_fm(*arr, True, dt_v, n_v),
            "numba prange pefrl": lambda: batch_p(*arr, True, dt_p, n_p),
        }
        res = interleaved(fns, max(1, self.repeats - 2))
        # accuracy on 8 lanes spread over the sweep, against a converged reference
        idx = np.unique(np.linspace(0, FF.size - 1, 8).round().astype(int))
        ref = jg.sweep(setup, {"magnetic_force": FF.ravel()[idx], "velocity": VV.ravel()[idx]}, [o], t_end,
                       mode="zip", dt=jg.choose_dt(setup, solver="verlet"), save_every=t_end / 10,
                       progress=False, energy_tol=None).observables[o.name]
        sw = res["jaxgran sweep (pefrl)"]["value"].observables[o.name].ravel()[idx]
        errors = {"jaxgran sweep (pefrl)": np.max(np.abs(sw / ref - 1))}
        for k in ("numba prange", "numba prange fastmath", "numba prange pefrl"):
            U, V = res[k]["value"]
            vals = np.array([fraction_from_state(jg.params.lane(stacked, int(i)), U[i], V[i]) for i in idx])
            errors[k] = np.max(np.abs(vals / ref - 1))
        out = {}
        for k, r in res.items():
            dt, n = (dt_p, n_p) if "pefrl" in k else (dt_v, n_v)
            out[k] = self.row(label, k, r["median_s"], first=r["first_s"], error=errors[k],
                              bead_steps=setup.n_beads * n * FF.size, note=f"dt={dt:.3g}s, max error of 8 lanes")
        U, V = res["numba prange pefrl"]["value"]
        out["agreement"] = abs(fraction_from_state(jg.params.lane(stacked, 0), U[0], V[0])
                               - res["jaxgran sweep (pefrl)"]["value"].observables[o.name].ravel()[0])
        return out

    def sharded(self, lanes, t_end, dt):
        print(f"sweep over 2 simulated CPU devices vs 1 ({lanes} lanes)")
        code = (
            "import json, time, numpy as np, jax\n"
            "jax.config.update('jax_enable_x64', True)\n"
            "import jaxgran as jg\n"
            f"F = np.linspace(0, 5, {lanes}); kw = dict(t_end={t_end}, dt={dt}, save_every={t_end / 10}, "
            "progress=False, energy_tol=None)\n"
            "o = ['reflected_fraction_500us'] if kw['t_end'] >= 5e-4 else ['energy_error']\n"
            "out = {}\n"
            "for name, devs in (('1 device', jax.devices()[:1]), ('2 devices', jax.devices())):\n"
            "    jg.sweep(jg.presets.fig2(), {'magnetic_force': F}, o, devices=devs, **kw)\n"
            "    ts = []\n"
            "    for _ in range(3):\n"
            "        t = time.perf_counter(); jg.sweep(jg.presets.fig2(), {'magnetic_force': F}, o, devices=devs, **kw)\n"
            "        ts.append(time.perf_counter() - t)\n"
            "    out[name] = sorted(ts)[1]\n"
            "print(json.dumps(out))\n"
        )
        env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
        if p.returncode != 0:
            print(p.stderr[-2000:])
            return None
        t = json.loads(p.stdout.strip().splitlines()[-1])
        for k, v in t.items():
            self.row(f"fig2 sweep {lanes} lanes, devices", f"jaxgran, {k}", v)
        return t

    # -- scaling -------------------------------------------------------------------------
    def scaling(self, beads, lanes, steps):
        print(f"scaling (jaxgran {DEFAULT_SOLVER}, fixed step count)")
        times = []
        for n in beads:
            setup = _steel_chain(n)
            dt = jg.choose_dt(setup)
            T = steps * dt
            f = lambda: jg.simulate(setup, T, save_every=T / 2, dt=dt, fields=("energy_error",), energy_tol=None)
            r = interleaved({"x": lambda: f().result_code.block_until_ready()}, self.repeats)["x"]
            times.append(r["median_s"])
            self.row(f"scaling: {n} beads", f"jaxgran {DEFAULT_SOLVER}", r["median_s"], first=r["first_s"],
                     bead_steps=n * steps)
        kb = float(np.polyfit(np.log(beads), np.log(times), 1)[0])
        ltimes = []
        setup = jg.presets.fig2()
        dt = jg.choose_dt(setup)
        T = steps * dt
        for L in lanes:
            F = np.linspace(0, 5, L)
            f = lambda: jg.sweep(setup, {"magnetic_force": F}, ["energy_error"], T, dt=dt, save_every=T / 2,
                                 progress=False, energy_tol=None)
            r = interleaved({"x": f}, max(1, self.repeats - 2))["x"]
            ltimes.append(r["median_s"])
            self.row(f"scaling: {L} lanes", "jaxgran sweep", r["median_s"], first=r["first_s"],
                     bead_steps=setup.n_beads * steps * L)
        big = [i for i, L in enumerate(lanes) if L >= 16]
        kl = float(np.polyfit(np.log(np.asarray(lanes)[big]), np.log(np.asarray(ltimes)[big]), 1)[0])
        print(f"  fitted exponents: time ~ beads^{kb:.2f}, time ~ lanes^{kl:.2f} (lanes >= 16)")
        return {"beads_exponent": kb, "lanes_exponent": kl}

    # -- derivatives -------------------------------------------------------------------
    def sensitivities(self, t_end):
        print("sensitivities (fig2, windowed reflected fraction)")
        setup = jg.presets.fig2()
        o = obs.energy_fraction("near", window=(4e-4, 6e-4))
        dt = jg.sensitivity(setup, o, "magnetic_force", t_end).dt  # the default derivative step

        def solve():  # the primal of the sensitivity: same step, same saved fields
            sol = jg.simulate(setup, t_end, save_every=1e-6, dt=dt, fields=("segment_energy", "energy_error"))
            return float(o(sol))

        fns = {
            "forward solve": solve,
            "forward mode, 1 param": lambda: jg.sensitivity(setup, o, "magnetic_force", t_end, dt=dt),
            "forward mode, 2 params": lambda: jg.sensitivity(setup, o, ["magnetic_force", "velocity"], t_end, dt=dt),
            "reverse mode, 2 params": lambda: jg.sensitivity(setup, o, ["magnetic_force", "velocity"], t_end, dt=dt,
                                                             mode="reverse"),
        }
        res = interleaved(fns, 2 * self.repeats)
        base = res["forward solve"]["median_s"]
        for k, r in res.items():
            self.row("sensitivity", k, r["median_s"], first=r["first_s"],
                     note=f"x{r['median_s'] / base:.2f} solve, dt={dt:.3g}s")
        # the step each solver needs for 1e-3 in the derivative (forward and reverse
        # mode differentiate the same discrete map, so they need the same step)
        acc = {}
        for solver in ("pefrl", "verlet"):
            h = jg.choose_dt(setup, solver=solver)
            ref = jg.sensitivity(setup, o, "magnetic_force", t_end, dt=h / 16, solver=solver).gradient["magnetic_force"]
            acc[solver] = {}
            for f in (1.0, 0.5, 0.25, 0.125):
                g = jg.sensitivity(setup, o, "magnetic_force", t_end, dt=f * h, solver=solver)
                acc[solver][f] = abs(float(g.gradient["magnetic_force"]) / float(ref) - 1)
                print(f"  {solver}: derivative at dt = {f:g} x choose_dt ({g.dt:.3g} s): relative error "
                      f"{acc[solver][f]:.1e} (reference dt/16)")
        return {"ratio_forward_1": res["forward mode, 1 param"]["median_s"] / base,
                "ratio_forward_2": res["forward mode, 2 params"]["median_s"] / base,
                "ratio_reverse_2": res["reverse mode, 2 params"]["median_s"] / base, "derivative_error": acc,
                "dt": dt}

    def threshold(self, t_end):
        print("threshold search vs a dense sweep of equal accuracy")
        setup = jg.presets.fig2()
        jg.find_threshold(setup, t_end=t_end, tol=1e-4)  # compile
        t = time.perf_counter()
        th = jg.find_threshold(setup, t_end=t_end, tol=1e-4)
        t_search = time.perf_counter() - t
        self.row("threshold (fig2)", "find_threshold", t_search, note=f"{th.n_solves} solves, F*={th.value:.5f} N")
        o = obs.energy_fraction("near", window=(4e-4, 6e-4))
        dt = jg.sensitivity(setup, o, "magnetic_force", t_end).dt  # the step of the search's Newton solves
        for n in (64, 256) if self.quick else (64, 256, 1024):
            F = np.linspace(0, 5, n)
            jg.sweep(setup, {"magnetic_force": F}, [o], t_end, dt=dt, progress=False)  # compile
            t = time.perf_counter()
            r = jg.sweep(setup, {"magnetic_force": F}, [o], t_end, dt=dt, progress=False).observables[o.name]
            el = time.perf_counter() - t
            d = r - th.level
            k = int(np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:]))[0])
            Fx = F[k] - d[k] * (F[k + 1] - F[k]) / (d[k + 1] - d[k])
            err = abs(Fx - th.value)
            self.row("threshold (fig2)", f"dense sweep {n} lanes", el, note=f"abs(F - F*) = {err:.1e} N")
            if err < 1e-4:
                return {"search_s": t_search, "dense_s": el, "dense_lanes": n, "dense_error": err}
        return {"search_s": t_search, "dense_s": el, "dense_lanes": n, "dense_error": err}


def _steel_chain(n):
    mat = jg.materials.ss316()
    d = 4.76e-3
    st = jg.Striker(jg.chain.sphere_mass(d, mat.density), 0.44, mat, shape="sphere", diameter=d)
    return jg.Setup(st, [jg.Segment(mat, n, d)], jg.Wall(mat), magnetic_force=1.0)


def _markdown(res) -> str:
    lines = [f"Benchmarks on {res['host']} ({res['cpu_count']} CPUs), {res['date']}, "
             f"{'quick' if res['quick'] else 'full'} run; error = relative error of the steel-side energy "
             f"fraction at t_end against a converged reference (target {TARGET_ERROR:g}); each solver runs at "
             f"its largest step meeting the target, and a PEFRL step costs 4 force evaluations, so "
             f"'Verlet-equivalent bead-steps/s' counts the Verlet steps of equal accuracy per second.", "",
             "| case | method | time per run | vs jaxgran | compile | bead-steps/s | rel. error | note |",
             "|---|---|---|---|---|---|---|---|"]
    base = {}
    for r in res["rows"]:
        if r["method"].startswith("jaxgran") and r["case"] not in base:
            base[r["case"]] = r["time_s"]
    for r in res["rows"]:
        comp = "" if r["compile_s"] is None else f"{r['compile_s']:.2f} s"
        bsps = "" if r["bead_steps_per_s"] is None else f"{r['bead_steps_per_s']:.2e}"
        err = "" if r["rel_error"] is None else f"{r['rel_error']:.1e}"
        ratio = f"{r['time_s'] / base[r['case']]:.2f}x" if r["case"] in base else ""
        lines.append(f"| {r['case']} | {r['method']} | {r['time_s'] * 1e3:.1f} ms | {ratio} | {comp} | {bsps} | "
                     f"{err} | {r['note']} |")
    lines += ["", "| target | measured | met |", "|---|---|---|"]
    for t in res["targets"]:
        lines.append(f"| {t['target']} | {t['measured']} | {'yes' if t['met'] else 'no'} |")
    return "\n".join(lines) + "\n"


def refresh_readme(md: str) -> None:
    readme = os.path.join(HERE, "..", "README.md")
    text = open(readme, encoding="utf-8").read()
    a, z = "<!-- benchmarks:start -->", "<!-- benchmarks:end -->"
    if a in text and z in text:
        write_text(readme, text[: text.index(a) + len(a)] + "\n" + md + text[text.index(z):])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks")
    ap.add_argument("--quick", action="store_true", help="reduced sizes, under 2 minutes")
    ap.add_argument("--no-readme", action="store_true", help="do not refresh the README table")
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    args = ap.parse_args(argv)
    t0 = time.time()
    b = Bench(args.quick)
    fig2 = jg.presets.fig2()
    T2 = 1e-3
    # converged references: PEFRL at Verlet's default step (at 1/8 of it the
    # fraction moves by 8e-10 relative)
    ref2 = jg_fraction(fig2, T2, jg.choose_dt(fig2, solver="verlet") / 2, "pefrl")
    single2, dt2 = b.single("fig2, 1 ms", fig2, T2, ref2)
    b.adaptive_rows("fig2, 1 ms", fig2, T2, ref2)
    b.scipy_row("fig2, 1 ms", fig2, T2, ref2)
    fig3 = jg.presets.fig3()
    T3 = 2e-3 if args.quick else 20e-3
    ref3 = jg_fraction(fig3, T3, jg.choose_dt(fig3, solver="verlet"), "pefrl")
    single3, _ = b.single(f"fig3, {T3 * 1e3:g} ms", fig3, T3, ref3)
    sw = {n: b.sweep_rows(n, 1, T2, dt2) for n in ((256,) if args.quick else (256, 1024))}
    if not args.quick:
        sw["4096"] = b.sweep_rows(64, 64, T2, dt2)
    shard = b.sharded(256 if args.quick else 1024, T2, dt2[0])
    scal = b.scaling((43, 200, 1000) if args.quick else (43, 200, 1000, 2000, 10000),
                     (1, 16, 64) if args.quick else (1, 4, 16, 64, 256, 1024, 4096), 2000 if args.quick else 10000)
    sens = b.sensitivities(6.2e-4)
    thr = b.threshold(6.2e-4)
    des = design_bench.design_rows(b)
    print("identification (jaxgran.fit against scipy least_squares)")
    fits = fit_bench.fit_rows(args.quick)
    for r in fits:
        b.row(r["case"], r["method"], r["seconds"], note=f"{r['n_solves']} solves, converged {r['converged']}; "
                                                        f"{r['note']}")

    key = 1024 if 1024 in sw else 256
    s = sw[key]
    targets = []

    def target(text, measured, met):
        targets.append({"target": text, "measured": measured, "met": bool(met)})

    jx, nfm, nno = (s[k].get("time_s") for k in ("jaxgran sweep (pefrl)", "numba prange fastmath", "numba prange"))
    target(f"{key}-lane fig2 sweep <= numba prange fastmath", f"{jx / nfm:.2f}x its time", jx <= nfm)
    target(f"{key}-lane fig2 sweep <= 0.5 x numba prange (no fastmath)", f"{jx / nno:.2f}x its time", jx <= 0.5 * nno)
    if shard and not args.quick:
        allc = shard["2 devices"]
        target("1024-lane fig2 sweep on both cores (2 XLA host devices) <= numba prange fastmath",
               f"{allc / nfm:.2f}x its time", allc <= nfm)
        target("1024-lane fig2 sweep on both cores <= 0.5 x numba prange (no fastmath)",
               f"{allc / nno:.2f}x its time", allc <= 0.5 * nno)
    r1 = single2["jaxgran pefrl (default)"]["time_s"] / single2["numba serial"]["time_s"]
    target("one fig2 simulation within 1.2x of numba serial", f"{r1:.2f}x", r1 <= 1.2)
    bs3 = single3["jaxgran pefrl (default)"]["verlet_equivalent_bead_steps_per_s"]
    own3 = single3["jaxgran pefrl (default)"]["bead_steps_per_s"]
    target("Fig. 3 chain >= 5e8 bead-steps/s (Verlet steps of equal accuracy per second)",
           f"{bs3:.2e} ({own3:.2e} PEFRL steps/s, 4 forces each)", bs3 >= 5e8)
    target("forward sensitivity (1 param) <= 2x a solve", f"{sens['ratio_forward_1']:.2f}x", sens["ratio_forward_1"] <= 2)
    ratio_t = thr["search_s"] / thr["dense_s"]
    target(f"threshold search <= 1/5 of the dense sweep ({thr['dense_lanes']} lanes, dF {thr['dense_error']:.1e} N)",
           f"{ratio_t:.2f}x", ratio_t <= 0.2)
    target("time ~ beads^1 and lanes^1", f"beads^{scal['beads_exponent']:.2f}, lanes^{scal['lanes_exponent']:.2f}",
           abs(scal["beads_exponent"] - 1) < 0.2 and abs(scal["lanes_exponent"] - 1) < 0.2)
    design_bench.design_targets(des, target)
    ours = fits[0]
    target("two-parameter fig2 fit from 30 % away converges in <= 15 solves (forward-mode Jacobians)",
           f"{ours['n_solves']} solves, converged {ours['converged']}", ours["converged"] and ours["n_solves"] <= 15)
    print("\nratios (time / jaxgran's time in the same case):")
    base = {}
    for r in b.rows:
        if r["method"].startswith("jaxgran") and r["case"] not in base:
            base[r["case"]] = r["time_s"]
    for r in b.rows:
        if r["case"] in base and not r["method"].startswith("jaxgran"):
            print(f"  {r['case']:<34} {r['method']:<34} {r['time_s'] / base[r['case']]:6.2f}x")
    print("\ntargets (goals, not assertions):")
    for t in targets:
        print(f"  [{'met' if t['met'] else 'NOT met'}] {t['target']}: {t['measured']}")
    if shard:
        print(f"  2 simulated devices vs 1: {shard['1 device'] / shard['2 devices']:.2f}x faster")

    host = socket.gethostname()
    res = {"host": host, "date": datetime.date.today().isoformat(), "quick": args.quick,
           "cpu_count": os.cpu_count(), "python": platform.python_version(), "jaxgran": jg.__version__,
           "elapsed_s": time.time() - t0, "rows": b.rows, "targets": targets, "scaling": scal,
           "sensitivity": {k: v for k, v in sens.items()}, "threshold": thr, "sharded": shard,
           "sweep_agreement": {str(k): v["agreement"] for k, v in sw.items()}, "design": des, "fit": fits}
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, f"{res['date']}-{host}.json")
    write_json(path, json.loads(json.dumps(res, default=float)))
    md = _markdown(res)
    write_text(os.path.join(args.out, "latest.md"), md)
    if not args.no_readme:
        refresh_readme(md)
    print(f"\nwrote {path} and results/latest.md in {time.time() - t0:.0f} s")
    return 0
