"""The `jaxgran` command line."""

from __future__ import annotations

import argparse
import sys

from .._version import __version__


def _load_setup(args):
    from ..model import presets
    from ..io import scenario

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


def _check_out(path, flag: str = "--out") -> None:
    from ..io.files import check_writable

    try:
        check_writable(path)
    except ValueError as e:
        raise SystemExit(f"error: {flag}: {e}") from None


def _given_once(flag: str, names, what: str) -> None:
    """Refuse a repeatable flag that names the same thing twice (the first would be dropped)."""
    twice = sorted({n for n in names if list(names).count(n) > 1})
    if twice:
        raise SystemExit(f"error: {flag} {', '.join(twice)} given more than once; give each {what} once")


def _parse_param_range(text: str, usage: str, *, allow_start: bool = False):
    """NAME=LO:HI (or, with allow_start, NAME=LO:HI:START), SI units -> (name, lo,
    hi, start or None); SystemExit(usage) for anything else."""
    if "=" not in text:
        raise SystemExit(usage)
    name, spec = (x.strip() for x in text.split("=", 1))
    parts = spec.split(":")
    if not name or len(parts) not in ((2, 3) if allow_start else (2,)):
        raise SystemExit(usage)
    try:
        lo, hi, *start = (float(x) for x in parts)
    except ValueError:
        raise SystemExit(usage) from None
    return name, lo, hi, (start[0] if start else None)


def _run_options(args, run: dict, t_end: float | None = 1e-3) -> dict:
    """The scenario's (or preset's) [run] table, overridden by the flags given;
    `t_end` when neither gives one (None: leave it out)."""
    run = dict(run)
    for key in ("t_end", "save_every", "dt", "solver"):
        value = getattr(args, key, None)
        if value is not None:
            run[key] = value
    if t_end is not None:
        run.setdefault("t_end", t_end)
    return run


def _accuracy(args, run: dict):
    """--accuracy, checked (None when not given). It chooses the step, so the
    [run] table's dt yields to it; --dt with it is refused."""
    value = getattr(args, "accuracy", None)
    if value is None:
        return None
    from ..integrate.accuracy import as_accuracy

    if getattr(args, "dt", None) is not None:
        raise SystemExit("error: --dt and --accuracy: give one (--accuracy chooses the step)")
    try:
        acc = as_accuracy(value)
    except ValueError as e:
        raise SystemExit(f"error: --accuracy: {e}") from None
    run.pop("dt", None)
    return acc


def _meter(args):
    """--quiet: no meter; else the default (a bar where stderr is a terminal)."""
    from ..integrate.progress import AutoProgressMeter, NoProgressMeter

    return NoProgressMeter() if getattr(args, "quiet", False) else AutoProgressMeter()


def _note(est) -> None:
    """The estimate on stderr, one line, before a large run."""
    if est.large:
        print(f"jaxgran: large run: {est}", file=sys.stderr)


def _write_or_recover(write, out, kept: str = "") -> None:
    """`write(out)`; if it fails, write the results to a recovery file with the
    same writer and exit 1 with a message that names it."""
    from ..io.files import write_recovered

    try:
        write(out)
    except (OSError, RuntimeError) as e:
        where = write_recovered(write, out)
        saved = (f"the results are in {where}" if where is not None
                 else "no recovery file could be written either; the results are lost")
        raise SystemExit(f"error: cannot write {out} ({getattr(e, 'strerror', None) or e}); {saved}{kept}") from None


def cmd_simulate(args) -> int:
    from ..integrate.estimate import estimate
    from ..model.params import validate
    from ..io.results import save_solution, summary
    from ..integrate.solve import make_config, simulate

    setup, run = _load_setup(args)
    run = _run_options(args, run)
    acc = _accuracy(args, run)
    if not str(args.out).endswith((".npz", ".nc")):
        raise SystemExit(f"error: --out {args.out!r}: a run is written as .nc (netCDF4) or .npz")
    _check_out(args.out)
    try:
        validate(setup)
        # refusals (jaxgran.integrate.estimate) come here; with --accuracy, at the default step
        # first, and again at the pilot's (simulate checks its own configuration)
        _note(estimate(setup, make_config(setup, **run)))
        sol = simulate(setup, **run, throw=False, accuracy=acc, progress_meter=_meter(args))
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    if sol.pilot is not None:
        run = run | {"dt": sol.dt}
        print(sol.pilot)
    _write_or_recover(lambda path: save_solution(path, sol, run), args.out)
    print(summary(sol))
    print(f"wrote {args.out}")
    if not bool(sol.ok):
        print(f"error: {sol.message()}", file=sys.stderr)
        return 1
    return 0


def cmd_preset(args) -> int:
    from ..model import presets
    from ..io import scenario

    try:
        setup = presets.get(args.name)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    sys.stdout.write(scenario.dumps(setup, presets.run_defaults(args.name)))
    return 0


def cmd_reproduce(args) -> int:
    from ..paper.reproduce import reproduce

    import os

    only = None if args.only is None else [x.strip() for x in args.only.split(",") if x.strip()]
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise SystemExit(f"error: --out {args.out!r} is a file; reproduce writes a directory of figures and reports")
    _check_out(os.path.join(args.out, "report.json"))  # refused before any work, as the other commands do
    try:
        reproduce(out=args.out, only=only, fast=args.fast, pdf=args.pdf, progress_meter=_meter(args))
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    return 0


def _parse_axis(text: str, setup):
    """NAME=START:STOP:NUM (inclusive linspace) or NAME=V1,V2,..."""
    import numpy as np

    if "=" not in text:
        raise SystemExit(f"error: --axis {text!r}: expected NAME=START:STOP:NUM or NAME=V1,V2,...")
    name, spec = text.split("=", 1)
    try:
        if ":" in spec:
            a, b, n = spec.split(":")
            a, b, n = float(a), float(b), int(n)  # a bad one is the usage error below
            from ..integrate.estimate import check_lanes

            try:  # before linspace builds it: 1e9 values are 8 GB
                check_lanes(f"--axis {name.strip()}: NUM", n, setup, 8)  # each lane's set-up and value
            except ValueError as e:
                raise SystemExit(f"error: {e}") from None
            values = np.linspace(a, b, n)
        else:
            values = np.array([float(x) for x in spec.split(",")])
    except ValueError:
        raise SystemExit(f"error: --axis {text!r}: expected NAME=START:STOP:NUM or NAME=V1,V2,...") from None
    return name.strip(), values


def _chunk_memory(args, default: float) -> float:
    """--chunk-memory (or its former name --memory-budget), checked here so that the
    message names the flag given (sweep's own names its argument, chunk_memory)."""
    import math

    given = [(flag, v) for flag, v in (("--chunk-memory", args.chunk_memory),
                                       ("--memory-budget", args.memory_budget)) if v is not None]
    if len(given) > 1:
        raise SystemExit("error: --chunk-memory and --memory-budget: give one (--memory-budget is the former name "
                         "of --chunk-memory)")
    if not given:
        return default
    flag, value = given[0]
    if not (math.isfinite(value) and value > 0):
        raise SystemExit(f"error: {flag}: must be a positive number of bytes, got {value!r}")
    return value


def cmd_sweep(args) -> int:
    from ..workflows.sweep import CHUNK_MEMORY, checkpoint_chunks, default_checkpoint, remove_checkpoint, sweep

    setup, run = _load_setup(args)
    if not args.axis:
        raise SystemExit("error: give at least one --axis NAME=START:STOP:NUM")
    parsed = [_parse_axis(a, setup) for a in args.axis]
    _given_once("--axis", [n for n, _ in parsed], "axis")
    axes = dict(parsed)
    chunk_memory = _chunk_memory(args, CHUNK_MEMORY)
    run = _run_options(args, run)
    run.setdefault("save_every", 1e-6)
    acc = _accuracy(args, run)
    if not str(args.out).endswith((".npz", ".nc")):
        raise SystemExit(f"error: --out {args.out!r}: sweep results are written as .nc (netCDF4) or .npz")
    _check_out(args.out)
    ckpt = args.checkpoint or default_checkpoint(args.out)
    try:
        res = sweep(setup, axes, args.observable or ["reflected_fraction"], run.pop("t_end"), mode=args.mode,
                    chunk_size=args.chunk_size, chunk_memory=chunk_memory, checkpoint=ckpt,
                    resume=args.resume, progress_meter=_meter(args), accuracy=acc, **run)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    except KeyboardInterrupt:
        # the finished chunks are on disk: say how to use them, then end as main() does for
        # other commands (status 130), without its leading newline (the bar ends its own line)
        n = checkpoint_chunks(ckpt)
        kept = (f"; {n} finished chunk{'s' * (n != 1)} kept in {ckpt}: rerun the same command with --resume "
                "to skip them") if n else ""
        print(f"jaxgran: interrupted{kept}", file=sys.stderr)  # one line
        return 130
    n_chunks = len(res.timings["chunks_s"])
    if res.timings["chunks_resumed"]:
        print(f"resumed {res.timings['chunks_resumed']} of {n_chunks} chunks from {ckpt}, "
              f"ran {n_chunks - res.timings['chunks_resumed']}")
    elif args.resume:
        print(f"--resume: no finished chunks in {ckpt}; ran all {n_chunks} chunks")
    kept = (f"; the finished chunks are kept in {ckpt}: rerun the same command with --resume to rebuild "
            "the result from them" if checkpoint_chunks(ckpt) else "")
    _write_or_recover(res._write, args.out, kept)  # as res.save(args.out) does, then as it does:
    if res.checkpoint is not None:
        remove_checkpoint(res.checkpoint)  # the file now holds all the checkpoint held
        res.checkpoint = None
    if "accuracy" in res.metadata:
        from ..integrate.accuracy import describe

        print(describe(res.metadata["accuracy"]))
    print(res.summary())
    print(f"wrote {args.out}")
    return 1 if res.failed.all() else 0


def cmd_optimise(args) -> int:
    import json
    import math

    from ..io import scenario
    from ..io.files import write_json, write_text
    from ..observe.objectives import Target, resolve
    from ..workflows.optimise import TotalMass, optimise

    setup, run = _load_setup(args)
    if not args.param:
        raise SystemExit("error: give at least one --param NAME=LO:HI")
    bounds = {}
    for text in args.param:
        usage = f"error: --param {text!r}: expected NAME=LO:HI with finite LO < HI (SI units)"
        name, lo, hi, _ = _parse_param_range(text, usage)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise SystemExit(usage)
        _given_once("--param", [*bounds, name], "parameter")
        bounds[name] = (lo, hi)
    if not str(args.out).endswith(".json"):
        raise SystemExit(f"error: --out {args.out!r}: the result is written as .json")
    if args.scenario_out is not None and not str(args.scenario_out).endswith(".toml"):
        raise SystemExit(f"error: --scenario-out {args.scenario_out!r}: the set-up is written as .toml")
    _check_out(args.out)
    if args.scenario_out is not None:
        _check_out(args.scenario_out, "--scenario-out")
    constraints = []
    for text in args.fix_total or ():
        seg, _, value = text.partition("=")
        if not seg.endswith(".mass"):
            raise SystemExit(f"error: --fix-total {text!r}: expected SEGMENT.mass or SEGMENT.mass=KG")
        try:
            constraints.append(TotalMass(seg[: -len(".mass")], float(value) if value else None))
        except ValueError:
            raise SystemExit(f"error: --fix-total {text!r}: {value!r} is not a mass in kg") from None
    # the scenario's [run] table (t_end, dt, solver, save_every), the flags overriding it
    t_end = args.t_end if args.t_end is not None else run.get("t_end")
    options = {k: run[k] for k in ("dt", "solver", "save_every") if k in run}
    acc = _accuracy(args, options)
    try:
        objective = resolve(args.objective)
        if args.target is not None:
            objective = Target(objective, args.target)
        res = optimise(setup, objective, list(bounds), bounds, steps=args.steps, starts=args.starts,
                       constraints=constraints, t_end=t_end, max_solves=args.max_solves, seed=args.seed,
                       progress_meter=_meter(args), maximise=args.maximise, accuracy=acc, **options)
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

    from ..io import scenario
    from ..io.datasets import FORMAT_RUN, FORMAT_SWEEP, read_netcdf
    from ..io.files import read_npz
    from ..workflows.sweep import sweep_from_dataset, sweep_from_npz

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
    from ..plots.figures import format_of, run_traces, sweep_map

    out = args.out or str(args.file).rsplit(".", 1)[0] + ".png"
    try:
        format_of(out)  # by its extension, as sweep and simulate refuse theirs: before reading anything
    except ValueError as e:
        raise SystemExit(f"error: --out: {e}") from None
    _check_out(out)
    kind, data = _read_result(args.file)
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


# ---- jaxgran threshold ----------------------------------------------------------

THRESHOLD_EPILOG = """\
one velocity (no --velocity: the set-up's own; or one --velocity V) prints one line,
  threshold PARAM = VALUE UNIT  d(OBS)/d(PARAM) = DERIV UNIT  solves N  level L  velocity V m/s
or, where no crossing is bracketed or the refinement fails,
  threshold PARAM not found in [LO, HI] UNIT  solves N  level L  velocity V m/s
with the reason on stderr as 'error: ...'. --out FILE.json (optional) records the search.

several velocities (--velocity repeated, each a number or a comma list) need --level
(one level for all velocities). One threshold line per velocity, then a power-law line;
the curve is written to --out (default switching_curve.json) and its plot F*(v) to
--plot (default: the --out path with .png).

The scenario's (or preset's) [run] table gives dt and save_every, the flags override
them; its t_end is not used: each run of the search ends at --t-end (default 6.5e-4 s,
past the default observable's 400-600 us window). The search always runs the default
solver (pefrl). Use --bracket=LO:HI when LO is negative.

exit status: 0 every threshold found; 1 a threshold not found (files still written);
2 bad input, refused before any simulation.
"""


def _unit_suffix(unit: str) -> str:
    """' N' for a unit, '' for a dimensionless quantity."""
    return "" if unit in ("", "1") else f" {unit}"


def _per_unit(num: str, den: str) -> str:
    """The unit of d(num quantity)/d(den quantity): '1/N', 'N/(m/s)', '1'."""
    num = "1" if num in ("", None) else num
    if den in ("", "1", None):
        return num
    if num == den:
        return "1"
    den = f"({den})" if any(c in den for c in "/ *") else den
    return f"1/{den}" if num == "1" else f"{num}/{den}"


def _digits(x: float, tol: float) -> str:
    """`x` with enough significant digits to resolve the tolerance `tol` (at least 6)."""
    import math

    if not (math.isfinite(x) and x != 0 and tol > 0):
        return f"{x:.6g}"
    d = math.ceil(math.log10(abs(x) / tol)) + 1
    return f"{x:.{min(max(d, 6), 17)}g}"


def _json_number(x):
    """A float for JSON, None for NaN/inf (JSON has no NaN)."""
    import math

    x = float(x)
    return x if math.isfinite(x) else None


def _threshold_inputs(args):
    """Every input of `jaxgran threshold`, checked before any simulation; a
    SystemExit('error: FLAG: ...') names the offending flag."""
    import inspect
    import math
    import os
    import types

    import numpy as np

    from ..observe import observables
    from ..model import params
    from .._checks import check_time
    from ..io.files import check_writable
    from ..plots.figures import format_of
    from ..integrate.solvers import DEFAULT_SOLVER
    from ..workflows.threshold import find_threshold

    # the library's defaults, read from its signature so that they cannot drift apart
    default = {k: v.default for k, v in inspect.signature(find_threshold).parameters.items()}

    def refuse(flag, message):
        raise SystemExit(f"error: {flag}: {message}")

    setup, run = _load_setup(args)
    try:
        param = params.resolve(setup, args.param)
    except ValueError as e:
        refuse("--param", e)
    unit = param.unit

    lo, hi = default["bracket"]
    if args.bracket is not None:
        parts = args.bracket.split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            refuse("--bracket", f"{args.bracket!r}: expected LO:HI, two numbers in {unit}")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            refuse("--bracket", f"{args.bracket!r}: need finite LO < HI ({unit})")
    if args.velocity and param.base == "striker.velocity":
        refuse("--velocity", f"the searched parameter --param {args.param} is the velocity; give no --velocity")
    for end in (lo, hi):  # the bracket ends must be values the parameter may take, in this set-up
        try:
            params.validate(params.set_params(setup, {param.name: float(end)}))
        except ValueError as e:
            if args.bracket is None:
                refuse("--bracket", f"the default bracket {lo:g}:{hi:g} does not suit --param {args.param} ({e}); "
                                    f"give --bracket LO:HI in {unit}")
            refuse("--bracket", e)

    if args.level is not None and not math.isfinite(args.level):
        refuse("--level", f"must be finite, got {args.level!r}")

    velocities = None
    if args.velocity:
        try:
            velocities = [float(x) for text in args.velocity for x in text.split(",") if x.strip()]
        except ValueError:
            refuse("--velocity", f"{', '.join(args.velocity)!r}: expected numbers in m/s (V or V1,V2,...)")
        bad = [v for v in velocities if not (math.isfinite(v) and v > 0)]
        if bad or not velocities:
            refuse("--velocity", f"impact velocities must be finite and > 0 m/s, got {bad or args.velocity}")
        twice = sorted({v for v in velocities if velocities.count(v) > 1})
        if twice:
            refuse("--velocity", f"{', '.join(f'{v:g}' for v in twice)} m/s given more than once; give each once")
    several = velocities is not None and len(velocities) > 1
    if velocities is not None and not several:
        setup = params.set_params(setup, {"velocity": velocities[0]})
    if several and args.level is None:
        refuse("--level", "a switching curve needs one level for all velocities (the default, midway between "
               "the observable at the bracket ends, differs from one velocity to the next); give --level L")

    obs_name = args.observable or "reflected_fraction"  # = threshold.default_observable()
    try:
        _, obs = observables.resolve(obs_name)
    except ValueError as e:
        refuse("--observable", e)

    def seconds(flag, flag_value, key, fallback):
        """The time from the flag, else the [run] table's `key`, else `fallback`, checked."""
        where, value = (flag, flag_value) if flag_value is not None else (f"[run] {key}", run.get(key))
        if value is None:
            return fallback
        try:
            return check_time(where, value)
        except ValueError as e:
            refuse(where, str(e).removeprefix(f"{where} "))

    t_end = seconds("--t-end", args.t_end, None, default["t_end"])  # [run] t_end: a simulation's, not the search's
    accuracy = _accuracy(args, run)  # the [run] table's dt yields to it
    dt = seconds("--dt", args.dt, "dt", None)
    save_every = seconds("--save-every", args.save_every, "save_every", default["save_every"])
    if save_every > t_end:
        refuse("--save-every", f"the save interval {save_every:g} s exceeds the run's --t-end {t_end:g} s")
    try:  # a window past t_end would be read from the last save: a wrong number without a word
        observables.check_covered([(obs_name, obs)], setup, t_end)
    except ValueError as e:
        refuse("--t-end", e)

    tol = default["tol"] if args.tol is None else args.tol
    if not (math.isfinite(tol) and tol > 0):
        refuse("--tol", f"must be finite and > 0 ({unit}), got {tol!r}")
    n_coarse = default["n_coarse"] if args.n_coarse is None else args.n_coarse
    if n_coarse < 2:
        refuse("--n-coarse", f"must be >= 2, got {n_coarse}")
    max_iter = default["max_iter"] if args.max_iter is None else args.max_iter
    if max_iter < 1:
        refuse("--max-iter", f"must be >= 1, got {max_iter}")

    out = args.out or ("switching_curve.json" if several else None)
    if out is not None:
        if not str(out).lower().endswith(".json"):
            refuse("--out", f"{out!r}: a threshold or switching curve is written as .json")
        _check_out(out)
    plot = None
    if args.plot is not None and not several:
        refuse("--plot", "draws a switching curve; give two or more velocities (--velocity V1,V2)")
    if several:
        plot = args.plot or str(out)[: -len(".json")] + ".png"
        try:
            format_of(plot)
            check_writable(plot)
        except ValueError as e:
            refuse("--plot", e)
        if os.path.abspath(plot) == os.path.abspath(out):
            refuse("--plot", f"{plot!r} is the --out file too; give another name")

    notes = []
    if run.get("solver") not in (None, DEFAULT_SOLVER):
        notes.append(f"note: the [run] table's solver = {run['solver']!r} is not used: the threshold search "
                     f"runs {DEFAULT_SOLVER}")
    return types.SimpleNamespace(
        setup=setup, param=param.name, unit=unit, obs_name=obs_name, obs=obs, level=args.level, bracket=(lo, hi),
        velocities=velocities, several=several, t_end=t_end, dt=dt, accuracy=accuracy, save_every=save_every, tol=tol,
        n_coarse=n_coarse, max_iter=max_iter, out=out, plot=plot, notes=notes)


def cmd_threshold(args) -> int:
    """`jaxgran threshold`: `find_threshold` for one velocity, `switching_curve`
    for several (see THRESHOLD_EPILOG for what it prints and writes)."""
    import numpy as np

    from ..io import scenario
    from ..io.files import write_json
    from ..workflows.threshold import find_threshold, switching_curve

    try:
        a = _threshold_inputs(args)
    except SystemExit as e:  # bad input: exit 2 (as argparse does), so that 1 means "not found"
        if isinstance(e.code, str):
            print(e.code, file=sys.stderr)
            raise SystemExit(2) from None
        raise
    for note in a.notes:
        print(note, file=sys.stderr)
    p, u, lo, hi = a.param, a.unit, *a.bracket
    d_name, d_unit = f"d({a.obs_name})/d({p})", _per_unit(a.obs.unit, u)
    options = {"t_end": a.t_end, "n_coarse": a.n_coarse, "tol": a.tol, "max_iter": a.max_iter, "dt": a.dt,
               "save_every": a.save_every, "accuracy": a.accuracy}
    # the set-up's own value of the searched parameter plays no part: say so beside the set-up recorded
    record = {"jaxgran_version": __version__, "param": p, "unit": u, "observable": a.obs_name,
              "setup_note": f"the set-up searched; its own {p} is not used by the search",
              "observable_unit": a.obs.unit, "bracket": [lo, hi], "tolerance": a.tol, "t_end": a.t_end,
              "save_every": a.save_every, "n_coarse": a.n_coarse, "max_iter": a.max_iter}
    not_found = f"not found in [{lo:g}, {hi:g}]{_unit_suffix(u)}"
    try:
        if not a.several:
            th = find_threshold(a.setup, a.obs_name, a.level, p, a.bracket, **options)
        else:
            curve = switching_curve(a.setup, a.velocities, a.level, p, a.bracket, observable=a.obs_name, **options)
    except ValueError as e:  # what the library refuses is bad input too
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None

    if not a.several:
        level = f"level {th.level:.6g}{_unit_suffix(a.obs.unit)}"
        at_v = "" if p == "striker.velocity" else f"  velocity {float(a.setup.striker.velocity):g} m/s"
        if th.found:
            print(f"threshold {p} = {_digits(th.value, a.tol)}{_unit_suffix(u)}  {d_name} = {th.derivative:.6g}"
                  f"{_unit_suffix(d_unit)}  solves {th.n_solves}  {level}{at_v}")
        else:
            print(f"threshold {p} {not_found}  solves {th.n_solves}  {level}{at_v}")
            print(f"error: {th.message}", file=sys.stderr)
        if a.out is not None:
            record.update(
                format="jaxgran-threshold-1", found=th.found, value=_json_number(th.value),
                derivative=_json_number(th.derivative), derivative_unit=d_unit, level=_json_number(th.level),
                observable_at_value=_json_number(th.observable), final_bracket=[_json_number(x) for x in th.bracket],
                bracket_values=[_json_number(x) for x in th.bracket_values], n_solves=th.n_solves,
                iterations=th.iterations, message=th.message, dt=_json_number(th.dt), pilot=th.pilot,
                velocity=float(a.setup.striker.velocity), setup=scenario.to_dict(a.setup),
                units={"value": u, "derivative": d_unit, "level": a.obs.unit, "bracket": u, "tolerance": u,
                       "velocity": "m/s", "t_end": "s", "save_every": "s", "dt": "s"})
            write_json(a.out, record)
            print(f"wrote {a.out}")
        return 0 if th.found else 1

    from ..plots.figures import switching_curve_figure

    for j, v in enumerate(curve.velocities):
        if curve.found[j]:
            print(f"threshold {p} = {_digits(curve.thresholds[j], a.tol)}{_unit_suffix(u)}  {d_name} = "
                  f"{curve.derivative[j]:.6g}{_unit_suffix(d_unit)}  velocity {v:g} m/s")
        else:
            print(f"threshold {p} {not_found}  velocity {v:g} m/s")
            print(f"error: velocity {v:g} m/s: {curve.messages[j]}", file=sys.stderr)
    C, expo = curve.power_law
    fit = (f"{p} = {C:.6g}{_unit_suffix(u)} * (v / 1 m/s)^{expo:.6g}" if np.isfinite(C) and np.isfinite(expo)
           else "no power-law fit (needs two thresholds > 0)")
    print(f"switching curve: {int(curve.found.sum())} of {curve.velocities.size} found  {fit}  "
          f"solves {curve.n_solves}  level {curve.level:.6g}{_unit_suffix(a.obs.unit)}")
    record.update(
        format="jaxgran-switching-curve-1", level=curve.level, velocities=curve.velocities.tolist(),
        thresholds=[_json_number(x) for x in curve.thresholds], found=curve.found.tolist(),
        derivative=[_json_number(x) for x in curve.derivative], derivative_unit=d_unit,
        power_law={"C": _json_number(C), "exponent": _json_number(expo),
                   "formula": f"{p} = C * (velocity / (1 m/s))^exponent, over the found thresholds"},
        final_bracket=[[_json_number(x) for x in b] for b in curve.bracket], messages=list(curve.messages),
        n_solves=curve.n_solves, iterations=curve.iterations, dt=_json_number(curve.dt), pilot=curve.pilot,
        plot=a.plot,
        setup=scenario.to_dict(a.setup), setup_note=f"the set-up searched; its own {p} and velocity are not used",
        units={"velocities": "m/s", "thresholds": u, "derivative": d_unit, "level": a.obs.unit,
               "power_law.C": u, "bracket": u, "tolerance": u, "t_end": "s", "save_every": "s", "dt": "s"})
    write_json(a.out, record)
    print(f"wrote {a.out}")
    try:
        switching_curve_figure(curve, a.plot, param=p, unit=u, observable=a.obs_name)
    except ValueError as e:
        raise SystemExit(f"error: --plot: {e}") from None
    print(f"wrote {a.plot}")
    return 0 if curve.found.all() else 1


def _parse_fit_param(text: str):
    """NAME=LO:HI or NAME=LO:HI:START (SI units) -> (name, lo, hi, start or None)."""
    usage = f"error: --param {text!r}: expected NAME=LO:HI or NAME=LO:HI:START (SI units)"
    return _parse_param_range(text, usage, allow_start=True)


def cmd_fit(args) -> int:
    import math
    import os

    from ..model import params as params_mod
    from ..workflows.fit import T0, fit
    from ..io.files import write_json
    from ..plots.figures import format_of
    from ..integrate.solution import SolverError
    from ..integrate.solvers import DEFAULT_SOLVER
    from ..io.traces import read_traces

    setup, run = _load_setup(args)
    if not args.param:
        raise SystemExit("error: give at least one --param NAME=LO:HI (e.g. --param ptfe.E=0.5e9:3e9)")
    if not str(args.out).endswith(".json"):
        raise SystemExit(f"error: --out {args.out!r}: the fit is written as .json")
    _check_out(args.out)
    if args.plot is not None:
        try:
            format_of(args.plot)
        except ValueError as e:
            raise SystemExit(f"error: --plot: {e}") from None
        _check_out(args.plot, "--plot")
    parsed = [_parse_fit_param(p) for p in args.param]
    _given_once("--param", [n for n, *_ in parsed], "parameter")
    try:
        data = read_traces(args.data)
    except ValueError as e:
        raise SystemExit(f"error: --data: {e}") from None
    starts, bounds = {}, {}
    for name, lo, hi, start in parsed:
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise SystemExit(f"error: --param {name}: LO must be < HI, both finite, got {lo!r}:{hi!r}")
        if start is None:
            if name == T0:
                start = args.t0 if args.t0 is not None and lo < args.t0 < hi else 0.5 * (lo + hi)
            else:
                try:
                    start = float(params_mod.get(setup, name))
                except (ValueError, TypeError) as e:
                    raise SystemExit(f"error: --param {name}: {e}") from None
                if not lo < start < hi:
                    raise SystemExit(f"error: --param {name}: the set-up's value {start!r} lies outside {lo!r}:{hi!r}; "
                                     f"widen the bounds or give a start, {name}={lo!r}:{hi!r}:START")
        starts[name], bounds[name] = start, (lo, hi)
    t0 = None if T0 in starts else args.t0
    # a scenario file's [run] table (t_end, dt, save_every, solver), the flags overriding it; a
    # preset's run defaults are its figure's, and a fit's times come from its data instead
    if args.preset:
        run = {k: v for k, v in run.items() if k == "solver"}
    run = _run_options(args, run, t_end=None)
    acc = _accuracy(args, run)
    try:
        res = fit(setup, data, starts, bounds, gauges=args.gauges, noise=args.noise, max_solves=args.max_solves,
                  t_end=run.pop("t_end", None), t0=t0, integrator=run.pop("solver", DEFAULT_SOLVER), accuracy=acc,
                  **run)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    except SolverError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    label = args.preset or os.path.basename(str(args.file))
    print(f"fit of {label} to {args.data}: {res.total_points} points in {len(res.traces)} gauges, "
          f"dt = {res.dt:.4g} s, saves every {res.save_every:.4g} s to {res.t_end:.4g} s")
    print(res.summary())
    out = res.to_dict() | {"data": str(args.data), "gauges": list(res.traces),
                           "setup": args.preset or os.fspath(args.file)}
    write_json(args.out, out)
    print(f"wrote {args.out}")
    if args.plot is not None:
        from ..plots.fits import fit_traces

        fit_traces(res, args.plot)
        print(f"wrote {args.plot}")
    if not res.converged:
        print(f"error: the fit did not converge: {res.message}", file=sys.stderr)
        return 1
    return 0


LIMITS_HELP = """limits:
  Before any compiling, jaxgran estimates the steps, the saved bytes and the
  output size; a large run (over ~10 s or 100 MB) prints that estimate on stderr
  first. A run of more than 1e9 fixed steps (e.g. a dt far too small), one whose
  saved fields would pass 4 GB, or a chain of more than 1e6 beads is refused with
  'error: ...' saying what to change (dt, t_end, save_every, the counts).
  If the output file cannot be written at the end, the results go to a recovery
  file (OUT.recovered-PID.EXT beside it, else in the temp directory), the error
  names it, and the exit status is 1."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxgran", description="Differentiable granular-chain simulator (SI units).")
    p.add_argument("--version", action="version", version=f"jaxgran {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="run one set-up and write an .npz",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=LIMITS_HELP)
    s.add_argument("file", nargs="?", help="scenario TOML file")
    s.add_argument("--preset", help="a preset name (fig1, fig2, fig3, fig1_reversed, fig2_reversed, protector)")
    s.add_argument("--t-end", dest="t_end", type=float, help="end time, s")
    s.add_argument("--save-every", dest="save_every", type=float, help="save interval, s")
    s.add_argument("--dt", type=float, help="fixed step, s (default: automatic)")
    s.add_argument("--solver", help="pefrl (default, 4th order), verlet, tsit5, dopri5, dopri8")
    s.add_argument("--accuracy", type=float, metavar="A",
                   help="absolute tolerance on the final reflected and transmitted energy fractions: the step from a pilot (not with --dt)")
    s.add_argument("--out", default="run.npz", help="output .nc (netCDF4) or .npz (default run.npz)")
    s.add_argument("--quiet", action="store_true",
                   help="no progress bar (by default one appears, on a terminal, for a run estimated over 10 s)")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("preset", help="print a preset as a scenario TOML file")
    s.add_argument("name")
    s.set_defaults(func=cmd_preset)

    s = sub.add_parser(
        "sweep", help="sweep parameters and save reduced observables (.nc or .npz)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Sweep parameters of a scenario or preset and save reduced observables.",
        epilog="""resuming:
  Every finished chunk of lanes is written, atomically, to a checkpoint directory
  (default: OUT.jaxgran-chunks beside --out). If the sweep is stopped (Ctrl-C, kill,
  a crash, a lost job), rerun the same command with --resume: the finished chunks
  are read back instead of run, and the result is bit-identical to an uninterrupted
  run (only its timings differ). A checkpoint of different inputs (set-up, axes,
  observables, run options, chunking, devices, versions) is refused, naming what
  differs; one of the same inputs without --resume is refused too (either holds
  finished work: pass --resume, or remove the directory). --resume with no
  checkpoint runs the whole sweep. The directory is removed once --out is written.
  The default chunk holds about 2 s of work on a CPU (the progress bar moves once
  per chunk); it depends on the inputs only, so a resume cuts the same chunks.

progress:
  A bar on stderr when stderr is a terminal; --quiet turns it off.

""" + LIMITS_HELP)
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
    s.add_argument("--accuracy", type=float, metavar="A",
                   help="absolute tolerance on every observable, in its unit: the largest step a pilot on a few lanes spanning the sweep says meets it (not with --dt)")
    s.add_argument("--chunk-size", dest="chunk_size", type=int, help="lanes per compiled call")
    s.add_argument("--chunk-memory", dest="chunk_memory", type=float, metavar="BYTES",
                   help="bytes of one chunk's working memory (default 2e9; sets the default chunk size; not the "
                        "whole process, which also holds the stacked set-up of all lanes, ~0.5 KB a lane for fig2)")
    # the former name: its own dest, so that a refusal names the flag that was typed
    s.add_argument("--memory-budget", dest="memory_budget", type=float, metavar="BYTES",
                   help="the former name of --chunk-memory")
    s.add_argument("--out", default="sweep.npz", help="output .nc (netCDF4) or .npz (default sweep.npz)")
    s.add_argument("--checkpoint", metavar="DIR",
                   help="directory for the finished chunks (default: OUT.jaxgran-chunks beside --out)")
    s.add_argument("--resume", action="store_true",
                   help="skip the chunks the checkpoint holds (refused if its inputs differ)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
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
    s.add_argument("--t-end", dest="t_end", type=float,
                   help="end time of each simulation, s (default: the scenario's [run] t_end)")
    s.add_argument("--seed", type=int, default=0, help="seed of the starting points after the first")
    s.add_argument("--accuracy", type=float, metavar="A",
                   help="absolute tolerance on the objective and its derivatives: the step from a pilot")

    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--out", required=True, help="result .json (objective, initial, params, n_solves, history)")
    s.add_argument("--scenario-out", dest="scenario_out", help="the optimised set-up as a scenario .toml")
    s.set_defaults(func=cmd_optimise)
    s = sub.add_parser("threshold", help="the parameter value at which an observable crosses a level (the switch)",
                       description="The smallest value of --param in --bracket at which --observable crosses\n"
                                   "--level (find_threshold), or the switching curve over several impact\n"
                                   "velocities (switching_curve). SI units.",
                       epilog=THRESHOLD_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("file", nargs="?", help="scenario TOML file")
    s.add_argument("--preset", help="a preset name")
    s.add_argument("--param", default="magnetic_force", help="parameter searched (default magnetic_force)")
    s.add_argument("--level", type=float,
                   help="level crossed (default, one velocity only: midway between the observable at the "
                        "bracket ends)")
    s.add_argument("--bracket", metavar="LO:HI", help="range searched, in --param units (default 0:5)")
    s.add_argument("--velocity", action="append", metavar="V",
                   help="striker impact velocity, m/s (repeatable, or a comma list; two or more: a switching "
                        "curve; default: the set-up's own)")
    s.add_argument("--observable", help="registry observable (default reflected_fraction)")
    s.add_argument("--t-end", dest="t_end", type=float, help="end time of each run, s (default 6.5e-4)")
    s.add_argument("--save-every", dest="save_every", type=float, help="save interval, s (default: [run] or 1e-6)")
    s.add_argument("--dt", type=float, help="fixed step, s (default: [run] or automatic)")
    s.add_argument("--accuracy", type=float, metavar="A",
                   help="absolute tolerance on the observable: the step from a pilot over the coarse pass (not with --dt)")
    s.add_argument("--tol", type=float, help="stop when the step or bracket is below this, --param units "
                                             "(default 1e-4)")
    s.add_argument("--n-coarse", dest="n_coarse", type=int, help="coarse pass values per velocity (default 16)")
    s.add_argument("--max-iter", dest="max_iter", type=int, help="Newton iterations at most (default 20)")
    s.add_argument("--out", help="output .json (one velocity: optional; several: default switching_curve.json)")
    s.add_argument("--plot", help="switching-curve plot .png/.pdf/.svg (default: beside --out, .png)")
    s.set_defaults(func=cmd_threshold)
    s = sub.add_parser("fit", help="fit parameters to measured gauge traces (least squares)",
                       description="Fit set-up parameters to measured gauge traces by least squares "
                                   "(docs/physics.md, 'Identification from gauge traces'). The data: a CSV or .npz "
                                   "with a time column t (s) and gauge columns (N) named SEGMENT:K (K-th bead of "
                                   "SEGMENT counted from the interface, e.g. steel:8) or bead:I.")
    s.add_argument("file", nargs="?", help="scenario TOML file")
    s.add_argument("--preset", help="a preset name")
    s.add_argument("--data", required=True, help="measured traces, .csv or .npz")
    s.add_argument("--param", action="append",
                   help="NAME=LO:HI or NAME=LO:HI:START, SI units (repeatable); the start defaults to the "
                        "set-up's value; t0=LO:HI fits the impact time on the data's clock")
    s.add_argument("--gauges", help="comma list of the gauges to fit (default: every column)")
    s.add_argument("--noise", type=float, help="noise standard deviation, N (default: estimated from the residuals)")
    s.add_argument("--t0", type=float, help="impact time on the data's clock, s, when not fitted (default 0)")
    s.add_argument("--t-end", dest="t_end", type=float, help="simulate to this time, s (default: the data's end)")
    s.add_argument("--save-every", dest="save_every", type=float,
                   help="save interval the model is interpolated on, s (default: [run] or 1e-6)")
    s.add_argument("--max-solves", dest="max_solves", type=int, default=50, help="simulations at most (default 50)")
    s.add_argument("--accuracy", type=float, metavar="A",
                   help="absolute tolerance, N, on the modelled readings and their derivatives: the step from a pilot")

    s.add_argument("--out", default="fit.json", help="output .json (default fit.json)")
    s.add_argument("--plot", help="figure of the data against the fitted traces (.png, .pdf or .svg)")
    s.set_defaults(func=cmd_fit)

    s = sub.add_parser("reproduce", help="reproduce the paper's figures and numbers")
    s.add_argument("--out", default="jaxgran-out", help="output directory (default ./jaxgran-out)")
    s.add_argument("--only", help="comma list of fig1,fig2,fig3,reverse,threshold,dissipation")
    s.add_argument("--fast", action="store_true", help="reduced sizes (for tests, < 2 min)")
    s.add_argument("--pdf", action="store_true", help="also write PDF figures")
    s.add_argument("--quiet", action="store_true", help="no progress bar (by default one on a terminal's stderr)")
    s.set_defaults(func=cmd_reproduce)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if argv is None:  # run as the program (not called in-process): one CPU device per core, before JAX starts
        from ..integrate.devices import default_cpu_devices

        try:
            default_cpu_devices()
        except ValueError as e:
            raise SystemExit(f"error: {e}") from None
    import jax

    jax.config.update("jax_enable_x64", True)  # the CLI owns its process: float64, as jaxgran needs
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("\njaxgran: interrupted", file=sys.stderr)  # on its own line after a progress bar
        return 130


if __name__ == "__main__":
    sys.exit(main())
