"""`jaxgran sweep`: reduced observables over parameter axes, resumable."""

from __future__ import annotations

import argparse
import sys

from . import interrupt
from .common import LIMITS_HELP, check_out, given_once, keep_failed, load_setup, meter, quiet_parent, refusals, \
    run_options, run_parent, scenario_parent, step_hint, write_or_recover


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


def _distinct_lanes(texts, axes: dict, grid: str) -> None:
    """Refuse lanes that repeat one another (the same run twice): on a product
    grid a value an --axis gives twice (START == STOP with NUM > 1, or a comma
    list that repeats a value); on a zip grid two lanes with the same value on
    every axis."""
    import numpy as np

    if grid == "zip":
        if len({v.size for v in axes.values()}) > 1:  # the sweep refuses it, naming the lengths
            return
        seen = {}
        for i, lane in enumerate(zip(*(v.tolist() for v in axes.values()))):
            if lane in seen:
                where = ", ".join(f"{n}={x:g}" for n, x in zip(axes, lane))
                raise SystemExit(f"error: --axis: zip lanes {seen[lane]} and {i} are the same run ({where}); "
                                 "give each lane once")
            seen[lane] = i
        return
    for text, (name, values) in zip(texts, axes.items()):
        uniq, counts = np.unique(values, return_counts=True)
        if (counts > 1).any():
            if ":" in text.split("=", 1)[1]:
                raise SystemExit(f"error: --axis {text}: START == STOP gives {values.size} identical lanes; "
                                 "give START != STOP, or NUM 1")
            twice = ", ".join(f"{x:g}" for x in uniq[counts > 1])
            raise SystemExit(f"error: --axis {text}: {name} = {twice} given more than once; give each value once")


def _checkpoint(args) -> str:
    """The checkpoint directory: --checkpoint, or the default beside --out;
    refused where it is the --out path or inside it (the chunks' directory
    would stand where the result is written)."""
    import os

    from ..workflows.checkpoint import default_checkpoint

    if args.checkpoint is None:
        return default_checkpoint(args.out)
    ckpt, out = (os.path.abspath(os.path.realpath(p)) for p in (args.checkpoint, args.out))
    if ckpt == out:
        raise SystemExit(f"error: --checkpoint {args.checkpoint!r} is the --out path; give another directory")
    if ckpt.startswith(out + os.sep):
        raise SystemExit(f"error: --checkpoint {args.checkpoint!r} is inside the --out path {args.out!r}; "
                         "give another directory")
    return args.checkpoint


def _chunk_memory(args, default: float) -> float:
    """--chunk-memory, checked here so that the message names the flag (sweep's
    own names its argument, chunk_memory)."""
    import math

    value = args.chunk_memory
    if value is None:
        return default
    if args.chunk_size is not None:
        raise SystemExit("error: --chunk-memory sets the default --chunk-size; give one of them")
    if not (math.isfinite(value) and value > 0):
        raise SystemExit(f"error: --chunk-memory: must be a positive number of bytes, got {value!r}")
    return value


def _resume_note(ckpt) -> str:
    """What an interrupted sweep leaves: its finished chunks, and how to use them."""
    from ..workflows.checkpoint import checkpoint_chunks

    n = checkpoint_chunks(ckpt)
    return (f"{n} finished chunk{'s' * (n != 1)} kept in {ckpt}: rerun the same command with --resume "
            "to skip them") if n else ""


def cmd_sweep(args) -> int:
    from ..workflows.sweep import CHUNK_MEMORY

    setup, table = load_setup(args)
    if not args.axis:
        raise SystemExit("error: give at least one --axis NAME=START:STOP:NUM")
    parsed = [_parse_axis(a, setup) for a in args.axis]
    given_once("--axis", [n for n, _ in parsed], "axis")
    axes = dict(parsed)
    _distinct_lanes(args.axis, axes, args.grid)
    chunk_memory = _chunk_memory(args, CHUNK_MEMORY)
    opts, source = run_options(args, table, t_end=1e-3, save_every=1e-6)
    if not str(args.out).endswith((".npz", ".nc")):
        raise SystemExit(f"error: --out {args.out!r}: sweep results are written as .nc (netCDF4) or .npz")
    check_out(args.out)
    ckpt = _checkpoint(args)
    # an interrupt from here to the end says how to resume from the finished chunks
    with interrupt.noting(lambda: _resume_note(ckpt)):
        return _run(args, setup, axes, chunk_memory, opts, source, ckpt)


def _run(args, setup, axes, chunk_memory, opts, source, ckpt) -> int:
    from ..workflows.checkpoint import checkpoint_chunks, remove_checkpoint
    from ..workflows.sweep import sweep

    try:
        with refusals(source):
            res = sweep(setup, axes, args.observable or ["reflected_fraction"], grid=args.grid,
                        chunk_size=args.chunk_size, chunk_memory=chunk_memory, checkpoint=ckpt,
                        resume=args.resume, progress_meter=meter(args), options=opts)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    except KeyboardInterrupt:
        # in-process (main([...])); run as the program, Ctrl-C ends it through cli.interrupt with the
        # same line. Without main's leading newline: the bar ends its own line
        print(interrupt.line(), file=sys.stderr)
        return interrupt.EXIT_INTERRUPTED
    n_chunks = len(res.timings["chunks_s"])
    if res.timings["chunks_resumed"]:
        print(f"resumed {res.timings['chunks_resumed']} of {n_chunks} chunks from {ckpt}, "
              f"ran {n_chunks - res.timings['chunks_resumed']}")
    elif args.resume:
        print(f"--resume: no finished chunks in {ckpt}; ran all {n_chunks} chunks")
    if res.failed.all():  # nothing to read: keep it for diagnosis under a name that says so
        where = keep_failed(res._write, args.out)
        if res.checkpoint is not None:
            remove_checkpoint(res.checkpoint)
        print(res.summary())
        print(f"error: every lane failed{step_hint(setup, opts, source)}; {where}", file=sys.stderr)
        return 1
    kept = (f"; the finished chunks are kept in {ckpt}: rerun the same command with --resume to rebuild "
            "the result from them" if checkpoint_chunks(ckpt) else "")
    write_or_recover(res._write, args.out, kept)  # as res.save(args.out) does, then as it does:
    if res.checkpoint is not None:
        remove_checkpoint(res.checkpoint)  # the file now holds all the checkpoint held
        res.checkpoint = None
    if "accuracy" in res.metadata:
        from ..integrate.accuracy import describe

        print(describe(res.metadata["accuracy"]))
    print(res.summary())
    print(f"wrote {args.out}")
    return 0


def add_parser(sub) -> None:
    s = sub.add_parser(
        "sweep", help="sweep parameters and save reduced observables (.nc or .npz)",
        parents=[scenario_parent(), run_parent(
            t_end="end time, s (default: the [run] table's, else 1e-3)",
            accuracy="absolute tolerance on every observable, in its unit: the largest step a pilot on a few "
                     "lanes spanning the sweep says meets it (not with --dt)",
            solvers="pefrl (default, 4th order), verlet, tsit5, dopri5, dopri8 (adaptive: not with --accuracy)"),
            quiet_parent()],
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
    s.add_argument("--axis", action="append", help="NAME=START:STOP:NUM or NAME=V1,V2 (SI units; repeatable)")
    s.add_argument("--observable", action="append",
                   help="registry observable (repeatable; default reflected_fraction)")
    s.add_argument("--grid", default="product", choices=("product", "zip"),
                   help="product: every combination of the axes (default); zip: lane i takes value i of each")
    s.add_argument("--chunk-size", dest="chunk_size", type=int, help="lanes per compiled call")
    s.add_argument("--chunk-memory", dest="chunk_memory", type=float, metavar="BYTES",
                   help="bytes of one chunk's working memory (default 2e9; sets the default chunk size, so not with "
                        "--chunk-size; not the whole process, which also holds the stacked set-up of all lanes, "
                        "~0.5 KB a lane for fig2)")
    s.add_argument("--out", default="sweep.npz", help="output .nc (netCDF4) or .npz (default sweep.npz)")
    s.add_argument("--checkpoint", metavar="DIR",
                   help="directory for the finished chunks (default: OUT.jaxgran-chunks beside --out)")
    s.add_argument("--resume", action="store_true",
                   help="skip the chunks the checkpoint holds (refused if its inputs differ)")
    s.set_defaults(func=cmd_sweep)
