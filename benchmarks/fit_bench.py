"""The fit benchmark: a two-parameter fit (PTFE modulus, striker speed) on
noisy fig2 gauge traces from a start 30 % away, jaxgran.fit (optimistix
Levenberg-Marquardt, forward-mode Jacobians) against
scipy.optimize.least_squares with 2-point finite differences on the same
problem: the same residuals (the same compiled simulation at the same step and
saves, the same interpolation, the same data), the same start, no bounds.

A solve is one simulation: for jaxgran one forward-mode solve (primal plus
one tangent per parameter) per LM step; for scipy one primal solve per
residual call, finite-difference Jacobians included (counted by wrapping the
residual function). The two run interleaved (A B A B) after a first call that
compiles (reported apart); every repeat is kept (median, min-max) and the
ratio is taken round by round.

    python -m benchmarks.fit_bench [--quick]
"""

from __future__ import annotations

import argparse
import time
import warnings

import jax
import numpy as np

import jaxgran as jg

from .timing import fmt_ratio, interleaved, round_ratios

GAUGES = ("steel:8", "steel:4", "ptfe:4", "ptfe:8")
TRUTH = {"ptfe.E": 1.46e9, "velocity": 0.44}
NOISE = 0.05  # N
T_END = 6e-4  # s
SPACING = 1e-6  # s, the data's sampling
CASE = "fig2 fit: ptfe.E, velocity"


def fig2_traces(seed: int = 0) -> dict:
    """Noisy fig2 readings of the paper's four gauges over 600 us, every 1 us,
    from a simulation at a tenth of the default step (finer than the fit's)."""
    setup = jg.presets.fig2()
    sol = jg.simulate(setup, T_END, save_every=0.25e-6, fields=("gauge",), dt=0.1 * jg.choose_dt(setup))
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, T_END, SPACING)
    cols = {"t": t}
    for g in GAUGES:
        clean = np.interp(t, np.asarray(sol.ts), np.asarray(sol.gauge_at(jg.io.traces.gauge_body(setup, g))))
        cols[g] = clean + NOISE * rng.standard_normal(t.size)
    return cols


def _scipy_problem(setup, data, start):
    """The residual function of jaxgran.fit's problem, primal only, in the
    parameters scaled by the start (x = theta / start), with a call counter."""
    import importlib

    F = importlib.import_module("jaxgran.workflows.fit")
    prob = F._problem(setup, data, start, None, gauges=None, weights=None, noise=None, max_solves=50, t_end=None,
                      t0=None, save_every=F.SAVE_EVERY, solver=jg.integrate.solvers.DEFAULT_SOLVER, mode="auto")
    prep = jg.integrate.prepare.prepare(
        prob.setup, params=prob.resolved, fields=("gauge",), lanes=F._step_lanes(prob), derivatives=True,
        options=jg.RunOptions(t_end=prob.t_end, save_every=prob.save_every, energy_tol=None), mode=prob.mode)
    spec = F._spec(prob, prep.cfg)
    args = F._args(prob, 0, -1)
    ts = jax.numpy.asarray(spec.cfg.save_times())

    @jax.jit
    def residuals(theta, args):
        G, code = F._gauges(args.setup, spec.table, theta, spec.cfg, args.bodies)
        k, u, _, _ = F._locate(ts, args.t - args.t0)
        return args.w * (F._interp(G, k, u, args.col) - args.d), code

    scale = np.array([start[n] for n in prob.names])
    calls = [0]

    def fun(x):
        calls[0] += 1
        r, code = residuals(x * scale, args)
        if int(code) != 0:
            raise RuntimeError("a scipy trial solve failed")
        return np.asarray(r)

    return fun, scale, calls, spec.cfg.dt


def _scipy_fit(fun, scale, calls):
    from scipy.optimize import least_squares

    calls[0] = 0
    res = least_squares(fun, np.ones(scale.size), jac="2-point")
    return res, calls[0]


def fit_rows(quick: bool, repeats: int | None = None) -> list[dict]:
    """Rows {case, method, timing, seconds, n_solves, converged, note}:
    jaxgran.fit and scipy least_squares (2-point) on the same problem from the
    same start (+30 % in both parameters), interleaved repeats (`timing`:
    benchmarks.timing's spread, `seconds` its median); in the full run also
    jaxgran from the other three corners 30 % away (one run each)."""
    setup = jg.presets.fig2()
    data = fig2_traces()
    start = {k: 1.3 * v for k, v in TRUTH.items()}
    repeats = (3 if quick else 5) if repeats is None else repeats
    fun, scale, calls, _ = _scipy_problem(setup, data, start)
    res = interleaved({"jg": lambda: jg.fit(setup, data, start), "scipy": lambda: _scipy_fit(fun, scale, calls)},
                      repeats)
    ours, (theirs, n_scipy) = res["jg"]["value"], res["scipy"]["value"]
    timing = {k: {kk: vv for kk, vv in r.items() if kk != "value"} for k, r in res.items()}
    q = round_ratios(res["scipy"], res["jg"])
    est_scipy = dict(zip(ours.names, theirs.x * scale))
    apart = max(abs(est_scipy[n] - ours.estimates[n]) / ours.stderr[n] for n in ours.names)
    truth_z = max(abs(ours.estimates[n] - TRUTH[n]) / ours.stderr[n] for n in ours.names)
    rows = [
        {"case": CASE, "method": "jaxgran fit (LM, forward mode)", "timing": timing["jg"],
         "seconds": timing["jg"]["median_s"], "n_solves": ours.n_solves, "converged": bool(ours.converged),
         "note": f"first call {timing['jg']['first_s']:.1f} s (compiles); dt={ours.dt:.3g}s; truth within "
                 f"{truth_z:.2f} stderr; each solve carries {len(ours.names)} tangents"},
        {"case": CASE, "method": "scipy least_squares 2-point", "timing": timing["scipy"],
         "seconds": timing["scipy"]["median_s"], "n_solves": n_scipy, "converged": bool(theirs.success),
         "note": f"first call {timing['scipy']['first_s']:.1f} s; {theirs.nfev} steps + {theirs.njev} FD Jacobians "
                 f"({theirs.message.rstrip('.')}); estimates {apart:.2f} jaxgran stderr from jaxgran's; "
                 f"{fmt_ratio(q)} jaxgran's time, {n_scipy / ours.n_solves:.2f}x its solves"},
    ]
    if not quick:
        for signs in ((-1, -1), (1, -1), (-1, 1)):
            s = {k: (1 + 0.3 * sg) * v for (k, v), sg in zip(TRUTH.items(), signs)}
            t = time.perf_counter()
            r = jg.fit(setup, data, s)
            el = time.perf_counter() - t
            z = max(abs(r.estimates[n] - TRUTH[n]) / r.stderr[n] for n in r.names)
            label = ", ".join(f"{n} {sg * 30:+d} %" for n, sg in zip(TRUTH, signs))
            found = ", ".join(f"{n}={r.estimates[n]:.4g}" for n in r.names)
            rows.append({"case": f"{CASE}, start {label}", "method": "jaxgran fit (LM, forward mode)",
                         "timing": el, "seconds": el,
                         "n_solves": r.n_solves, "converged": bool(r.converged),
                         "note": f"one run; truth within {z:.2f} stderr" if z < 3 else
                                 f"one run; a different minimum ({found})"})
    return rows


#: The continuation case: the truth 30 % and -15 % off the set-up's PTFE modulus and striker speed
FAR = {"ptfe.E": 1.3, "velocity": 0.85}
FAR_BOUNDS = {"ptfe.E": (0.3e9, 5e9), "velocity": (0.1, 1.0)}
FAR_CASE = "fig2 fit from the set-up's values, truth E +30 %, v -15 %, 1 ms"


def far_traces(seed: int = 0) -> tuple[dict, dict]:
    """(data, truth): fig2 with the FAR parameters, four gauges over 1 ms every
    1 us, simulated at a tenth of the default step, with Gaussian noise of 1 %
    of each gauge's peak dynamic reading."""
    base = jg.presets.fig2()
    truth = {k: f * float(jg.model.params.get(base, k)) for k, f in FAR.items()}
    setup = jg.set_params(base, truth)
    sol = jg.simulate(setup, 1e-3, save_every=0.25e-6, fields=("gauge",), dt=0.1 * jg.choose_dt(setup))
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 1e-3, SPACING)
    cols = {"t": t}
    for g in GAUGES:
        clean = np.interp(t, np.asarray(sol.ts), np.asarray(sol.gauge_at(jg.io.traces.gauge_body(setup, g))))
        cols[g] = clean + 0.01 * (clean.max() - clean[0]) * rng.standard_normal(t.size)
    return cols, truth


def continuation_rows(quick: bool, repeats: int | None = None) -> list[dict]:
    """Rows as `fit_rows` for the continuation case (FAR_CASE), from the
    set-up's values: the default fit (time-window continuation), one LM run
    over the whole trace (windows=None), and scipy least_squares (2-point) on
    the same residuals, interleaved; each note says how far from the truth it
    ended (relative error per parameter) and the fit's verdict."""
    setup = jg.presets.fig2()
    data, truth = far_traces()
    start = {k: float(jg.model.params.get(setup, k)) for k in FAR}
    repeats = (1 if quick else 3) if repeats is None else repeats
    fun, scale, calls, _ = _scipy_problem(setup, data, start)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", jg.workflows.fit.FitWarning)  # the one-run fit's verdict is reported in its row
        res = interleaved({"default": lambda: jg.fit(setup, data, start, FAR_BOUNDS),
                           "one LM run": lambda: jg.fit(setup, data, start, FAR_BOUNDS, windows=None, max_solves=50),
                           "scipy": lambda: _scipy_fit(fun, scale, calls)}, repeats)
    timing = {k: {kk: vv for kk, vv in r.items() if kk != "value"} for k, r in res.items()}

    def off(est):
        return ", ".join(f"{n} {est[n] / truth[n] - 1:+.1e}" for n in truth)

    rows = []
    for key, method in (("default", "jaxgran fit, default (window continuation)"),
                        ("one LM run", "jaxgran fit, windows=None (one LM run)")):
        r = res[key]["value"]
        q = round_ratios(res[key], res["default"])
        rows.append({"case": FAR_CASE, "method": method, "timing": timing[key], "seconds": timing[key]["median_s"],
                     "n_solves": r.n_solves, "converged": bool(r.converged),
                     "note": f"relative error {off(r.estimates)}; verdict {'passed' if r.verdict.passed else 'failed'}"
                             f"; {fmt_ratio(q)} the default's time"})
    theirs, n_scipy = res["scipy"]["value"]
    q = round_ratios(res["scipy"], res["default"])
    rows.append({"case": FAR_CASE, "method": "scipy least_squares 2-point", "timing": timing["scipy"],
                 "seconds": timing["scipy"]["median_s"], "n_solves": n_scipy, "converged": bool(theirs.success),
                 "note": f"relative error {off(dict(zip(FAR, theirs.x * scale)))}; no bounds; "
                         f"{fmt_ratio(q)} the default's time"})
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.fit_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="3 repeats, the +30 %% start only")
    args = p.parse_args(argv)
    rows = fit_rows(args.quick) + continuation_rows(args.quick)
    base = rows[0]["seconds"]
    print(f"{'case':<58} {'method':<32} {'time, median (min-max)':>24} {'vs jaxgran':>10} {'solves':>6} "
          f"{'conv.':>5}  note")
    for r in rows:
        t = r["timing"]
        spr = f"({t['min_s']:.2f}-{t['max_s']:.2f})" if isinstance(t, dict) else "(1 run)"
        print(f"{r['case']:<58} {r['method']:<32} {r['seconds']:>8.2f} s {spr:>13} {r['seconds'] / base:>9.2f}x "
              f"{r['n_solves']:>6} {'yes' if r['converged'] else 'no':>5}  {r['note']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
