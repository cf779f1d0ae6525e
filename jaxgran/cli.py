"""The `jaxgran` command line."""

from __future__ import annotations

import argparse
import sys

from ._version import __version__


def _load_setup(args):
    from . import presets, scenario

    if bool(args.preset) == bool(args.file):
        raise SystemExit("error: give exactly one of --preset NAME or FILE.toml")
    if args.preset:
        try:
            return presets.get(args.preset), presets.run_defaults(args.preset)
        except ValueError as e:
            raise SystemExit(f"error: {e}") from None
    try:
        return scenario.load(args.file)
    except (OSError, ValueError) as e:
        raise SystemExit(f"error: {args.file}: {e}") from None


def _check_out(path) -> None:
    from .io import check_writable

    try:
        check_writable(path)
    except ValueError as e:
        raise SystemExit(f"error: --out: {e}") from None


def _run_options(args, run: dict) -> dict:
    """The scenario's (or preset's) [run] table, overridden by the flags given."""
    run = dict(run)
    for key in ("t_end", "save_every", "dt", "solver"):
        value = getattr(args, key, None)
        if value is not None:
            run[key] = value
    run.setdefault("t_end", 1e-3)
    return run


def cmd_simulate(args) -> int:
    from .results import save_solution, summary
    from .solve import simulate

    setup, run = _load_setup(args)
    run = _run_options(args, run)
    if not str(args.out).endswith((".npz", ".nc")):
        raise SystemExit(f"error: --out {args.out!r}: a run is written as .nc (netCDF4) or .npz")
    _check_out(args.out)
    try:
        sol = simulate(setup, **run, throw=False)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    save_solution(args.out, sol, run)
    print(summary(sol))
    print(f"wrote {args.out}")
    if not bool(sol.ok):
        print(f"error: {sol.message()}", file=sys.stderr)
        return 1
    return 0


def cmd_preset(args) -> int:
    from . import presets, scenario

    try:
        setup = presets.get(args.name)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    sys.stdout.write(scenario.dumps(setup, presets.run_defaults(args.name)))
    return 0


def cmd_reproduce(args) -> int:
    from .reproduce import reproduce

    only = None if args.only is None else [x.strip() for x in args.only.split(",") if x.strip()]
    try:
        reproduce(out=args.out, only=only, fast=args.fast, pdf=args.pdf)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    return 0


def _parse_axis(text: str):
    """NAME=START:STOP:NUM (inclusive linspace) or NAME=V1,V2,..."""
    import numpy as np

    if "=" not in text:
        raise SystemExit(f"error: --axis {text!r}: expected NAME=START:STOP:NUM or NAME=V1,V2,...")
    name, spec = text.split("=", 1)
    try:
        if ":" in spec:
            a, b, n = spec.split(":")
            values = np.linspace(float(a), float(b), int(n))
        else:
            values = np.array([float(x) for x in spec.split(",")])
    except ValueError:
        raise SystemExit(f"error: --axis {text!r}: expected NAME=START:STOP:NUM or NAME=V1,V2,...") from None
    return name.strip(), values


def cmd_sweep(args) -> int:
    from .sweeps import sweep

    setup, run = _load_setup(args)
    if not args.axis:
        raise SystemExit("error: give at least one --axis NAME=START:STOP:NUM")
    parsed = [_parse_axis(a) for a in args.axis]
    names = [n for n, _ in parsed]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise SystemExit(f"error: --axis {', '.join(twice)} given more than once; give each axis once")
    axes = dict(parsed)
    run = _run_options(args, run)
    run.setdefault("save_every", 1e-6)
    if not str(args.out).endswith((".npz", ".nc")):
        raise SystemExit(f"error: --out {args.out!r}: sweep results are written as .nc (netCDF4) or .npz")
    _check_out(args.out)
    try:
        res = sweep(setup, axes, args.observable or ["reflected_fraction"], run.pop("t_end"), mode=args.mode,
                    chunk_size=args.chunk_size, memory_budget=args.memory_budget, **run)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    res.save(args.out)
    print(res.summary())
    print(f"wrote {args.out}")
    return 1 if res.failed.all() else 0


def _parse_range(flag: str, text: str):
    """NAME=LO:HI -> (name, lo, hi), finite with lo < hi."""
    import math

    name, sep, spec = text.partition("=")
    lo, sep2, hi = spec.partition(":")
    try:
        lo, hi = float(lo), float(hi)
    except ValueError:
        lo = hi = float("nan")
    if not (sep and sep2 and name.strip() and math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise SystemExit(f"error: {flag} {text!r}: expected NAME=LO:HI with finite LO < HI (SI units)")
    return name.strip(), lo, hi


def cmd_optimise(args) -> int:
    import json

    from . import scenario
    from .io import write_json, write_text
    from .objectives import Target, resolve
    from .optimise import TotalMass, optimise

    setup, run = _load_setup(args)
    if not args.param:
        raise SystemExit("error: give at least one --param NAME=LO:HI")
    bounds = {}
    for text in args.param:
        name, lo, hi = _parse_range("--param", text)
        if name in bounds:
            raise SystemExit(f"error: --param {name} given more than once; give each parameter once")
        bounds[name] = (lo, hi)
    if not str(args.out).endswith(".json"):
        raise SystemExit(f"error: --out {args.out!r}: the result is written as .json")
    if args.scenario_out is not None and not str(args.scenario_out).endswith(".toml"):
        raise SystemExit(f"error: --scenario-out {args.scenario_out!r}: the set-up is written as .toml")
    _check_out(args.out)
    if args.scenario_out is not None:
        from .io import check_writable

        try:
            check_writable(args.scenario_out)
        except ValueError as e:
            raise SystemExit(f"error: --scenario-out: {e}") from None
    constraints = []
    for text in args.fix_total or ():
        seg, _, value = text.partition("=")
        if not seg.endswith(".mass"):
            raise SystemExit(f"error: --fix-total {text!r}: expected SEGMENT.mass or SEGMENT.mass=KG")
        try:
            constraints.append(TotalMass(seg[: -len(".mass")], float(value) if value else None))
        except ValueError:
            raise SystemExit(f"error: --fix-total {text!r}: {value!r} is not a mass in kg") from None
    run = _run_options(args, run) if args.t_end is not None else dict(run)
    options = {k: run[k] for k in ("dt", "solver", "save_every") if k in run}
    try:
        objective = resolve(args.objective)
        if args.target is not None:
            objective = Target(objective, args.target)
        res = optimise(setup, objective, list(bounds), bounds, steps=args.steps, starts=args.starts,
                       constraints=constraints, t_end=args.t_end, max_solves=args.max_solves, seed=args.seed,
                       progress=not args.quiet, maximise=args.maximise, **options)
    except (ValueError, TypeError) as e:
        raise SystemExit(f"error: {e}") from None
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    write_json(args.out, res.to_dict())
    if args.scenario_out is not None:
        write_text(args.scenario_out, scenario.dumps(res.setup, res.run_options()))
    sense = "max" if res.maximise else "min"
    print(f"optimise {res.objective_name} ({sense}): {res.initial:.6g} -> {res.objective:.6g} {res.unit}  "
          f"solves {res.n_solves}  {res.mode} mode  {res.wall_time:.1f} s  stopped: {res.stopped}")
    for name, value in res.params.items():
        print(f"  {name} = {json.dumps(res.to_dict()['params'][name])}")
    print(f"wrote {args.out}" + (f" and {args.scenario_out}" if args.scenario_out else ""))
    return 0


def _read_result(path):
    """('sweep', SweepResult) or ('run', (t, gauge, setup, title)) from a file
    jaxgran wrote; SystemExit saying what the file is otherwise."""
    import os

    from . import scenario
    from .datasets import FORMAT_RUN, FORMAT_SWEEP, read_netcdf
    from .io import read_npz
    from .sweeps import sweep_from_dataset, sweep_from_npz

    what = "a jaxgran sweep or run (.nc or .npz, written by jaxgran sweep or jaxgran simulate)"
    ext = os.path.splitext(str(path))[1].lower()
    try:
        if ext == ".nc":
            ds = read_netcdf(path)
            fmt = ds.attrs.get("format")
            if fmt == FORMAT_RUN:
                import json

                meta = json.loads(ds.attrs["metadata"])
                return "run", (ds["time"].values, ds["gauge"].values, scenario.from_dict(meta["setup"])[0])
            if fmt != FORMAT_SWEEP:
                raise ValueError(f"a netCDF file, but not one written by jaxgran (format {fmt!r})")
            return "sweep", sweep_from_dataset(ds, path)
        if ext == ".npz":
            arrays, meta = read_npz(path)
            if meta.get("format") == "jaxgran-sweep-1":
                return "sweep", sweep_from_npz(arrays, meta, path)
            if "setup" in meta and "gauge" in arrays and "t" in arrays:
                return "run", (arrays["t"], arrays["gauge"], scenario.from_dict(meta["setup"])[0])
            raise ValueError("an .npz file, but neither a jaxgran sweep nor a run with gauges saved")
        raise ValueError(f"unknown extension {ext or '(none)'!r}")
    except (OSError, ValueError, KeyError) as e:
        msg = str(e).replace(f"{path}: ", "")
        raise SystemExit(f"error: {path}: {msg}; expected {what}") from None


def cmd_plot(args) -> int:
    from .plots import run_traces, sweep_map

    kind, data = _read_result(args.file)
    out = args.out or str(args.file).rsplit(".", 1)[0] + ".png"
    _check_out(out)
    try:
        if kind == "sweep":
            sweep_map(data, out, observable=args.observable)
        else:
            if args.observable:
                raise ValueError("--observable is for sweeps; a run's plot shows its gauge traces")
            run_traces(*data, out)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    print(f"wrote {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxgran", description="Differentiable granular-chain simulator (SI units).")
    p.add_argument("--version", action="version", version=f"jaxgran {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="run one set-up and write an .npz")
    s.add_argument("file", nargs="?", help="scenario TOML file")
    s.add_argument("--preset", help="a preset name (fig1, fig2, fig3, fig1_reversed, fig2_reversed, protector)")
    s.add_argument("--t-end", dest="t_end", type=float, help="end time, s")
    s.add_argument("--save-every", dest="save_every", type=float, help="save interval, s")
    s.add_argument("--dt", type=float, help="fixed step, s (default: automatic)")
    s.add_argument("--solver", help="pefrl (default, 4th order), verlet, tsit5, dopri5, dopri8")
    s.add_argument("--out", default="run.npz", help="output .nc (netCDF4) or .npz (default run.npz)")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("preset", help="print a preset as a scenario TOML file")
    s.add_argument("name")
    s.set_defaults(func=cmd_preset)

    s = sub.add_parser("sweep", help="sweep parameters and save reduced observables (.npz)")
    s.add_argument("file", nargs="?", help="scenario TOML file")
    s.add_argument("--preset", help="a preset name")
    s.add_argument("--axis", action="append", help="NAME=START:STOP:NUM or NAME=V1,V2 (SI units; repeatable)")
    s.add_argument("--observable", action="append",
                   help="registry observable (repeatable; default reflected_fraction)")
    s.add_argument("--mode", default="product", choices=("product", "zip"))
    s.add_argument("--t-end", dest="t_end", type=float, help="end time, s")
    s.add_argument("--save-every", dest="save_every", type=float, help="save interval inside lanes, s")
    s.add_argument("--dt", type=float, help="fixed step, s (default: automatic)")
    s.add_argument("--solver", help="pefrl (default, 4th order) or verlet")
    s.add_argument("--chunk-size", dest="chunk_size", type=int, help="lanes per compiled call")
    s.add_argument("--memory-budget", dest="memory_budget", type=float, default=2e9, help="bytes per chunk")
    s.add_argument("--out", default="sweep.npz", help="output .nc (netCDF4) or .npz (default sweep.npz)")
    s.set_defaults(func=cmd_sweep)

    s = sub.add_parser("plot", help="draw a sweep (a map over two axes, a curve over one) or a run's gauge traces")
    s.add_argument("file", help="a sweep or run file (.nc or .npz) written by jaxgran")
    s.add_argument("--observable", help="which observable (default: the first)")
    s.add_argument("--out", help="output .png, .pdf or .svg (default: a .png beside the input)")
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("optimise", help="design by gradient: optimise parameters for an objective (writes .json)")
    s.add_argument("file", nargs="?", help="scenario TOML file")
    s.add_argument("--preset", help="a preset name (fig2, protector, ...)")
    s.add_argument("--objective", required=True,
                   help="peak_wall_force, transmitted_impulse, transmitted_energy, reflected_fraction, "
                        "diode_asymmetry, or any observable of the registry")
    s.add_argument("--target", type=float, help="minimise (objective - TARGET)^2 instead")
    s.add_argument("--maximise", action="store_true", help="maximise instead of minimise")
    s.add_argument("--param", action="append", help="NAME=LO:HI, SI units (repeatable; per-bead arrays: "
                   "LO and HI apply to every bead)")
    s.add_argument("--fix-total", dest="fix_total", action="append",
                   help="SEGMENT.mass[=KG]: keep the segment's total mass (default: as in the set-up)")
    s.add_argument("--starts", type=int, default=1, help="starting points, run as one vmapped batch")
    s.add_argument("--steps", type=int, default=100, help="gradient steps per start (default 100)")
    s.add_argument("--max-solves", dest="max_solves", type=int, help="stop before exceeding this many solves")
    s.add_argument("--t-end", dest="t_end", type=float, help="end time of each simulation, s")
    s.add_argument("--seed", type=int, default=0, help="seed of the starting points after the first")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--out", required=True, help="result .json (objective, initial, params, n_solves, history)")
    s.add_argument("--scenario-out", dest="scenario_out", help="the optimised set-up as a scenario .toml")
    s.set_defaults(func=cmd_optimise)

    s = sub.add_parser("reproduce", help="reproduce the paper's figures and numbers")
    s.add_argument("--out", default="jaxgran-out", help="output directory (default ./jaxgran-out)")
    s.add_argument("--only", help="comma list of fig1,fig2,fig3,reverse,threshold")
    s.add_argument("--fast", action="store_true", help="reduced sizes (for tests, < 2 min)")
    s.add_argument("--pdf", action="store_true", help="also write PDF figures")
    s.set_defaults(func=cmd_reproduce)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)  # the CLI owns its process: float64, as jaxgran needs
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("\njaxgran: interrupted", file=sys.stderr)  # on its own line after a progress bar
        return 130


if __name__ == "__main__":
    sys.exit(main())
