"""`jaxgran plot`: a sweep's map or curve, or a run's gauge traces."""

from __future__ import annotations

from .common import check_out

WHAT = "a jaxgran sweep or run (.nc or .npz, written by jaxgran sweep or jaxgran simulate)"


def _run(path, t, gauge, setup_doc):
    """(t, gauge, setup) of a saved run, its arrays and set-up checked, so that a
    damaged file is refused by name rather than failing inside the plot."""
    import numpy as np

    from ..io import scenario

    if not isinstance(setup_doc, dict):
        raise ValueError(f"a jaxgran run whose metadata 'setup' is not a table (got {type(setup_doc).__name__})")
    try:
        setup = scenario.from_dict(setup_doc)[0]
    except ValueError as e:
        raise ValueError(f"a jaxgran run whose saved set-up is damaged ({e})") from None
    except (TypeError, AttributeError, KeyError, IndexError) as e:
        raise ValueError(f"a jaxgran run whose saved set-up is damaged ({type(e).__name__}: {e})") from None
    t, gauge = np.asarray(t), np.asarray(gauge)
    if t.dtype.kind not in "fiu" or t.ndim != 1 or t.size == 0:
        raise ValueError(f"a jaxgran run whose times 't' are damaged (expected a non-empty 1-D array of numbers, got "
                         f"{t.dtype} of shape {t.shape})")
    want = (t.size, setup.n_beads)
    if gauge.dtype.kind not in "fiu" or gauge.shape != want:
        raise ValueError(f"a jaxgran run whose gauge readings are damaged (expected numbers of shape {want}: one "
                         f"column per bead of its set-up, one row per time; got {gauge.dtype} of shape {gauge.shape})")
    return t, gauge, setup


def _read_result(path):
    """('sweep', SweepResult) or ('run', (t, gauge, setup)) from a file
    jaxgran wrote; SystemExit naming the file, saying what it is and what was
    expected otherwise (an empty, truncated, renamed or damaged file too)."""
    import json
    import os

    from ..io import datasets
    from ..workflows.sweep import sweep_from_dataset, sweep_from_npz

    path = str(path)
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".nc":
            ds = datasets.read_netcdf(path, WHAT)
            fmt = ds.attrs.get("format")
            if fmt == datasets.FORMAT_RUN:
                try:
                    meta = json.loads(ds.attrs["metadata"])
                except KeyError:
                    raise ValueError("a jaxgran run without its 'metadata' attribute") from None
                except (TypeError, json.JSONDecodeError) as e:
                    raise ValueError(f"a jaxgran run whose 'metadata' attribute is not valid JSON ({e})") from None
                missing = [k for k in ("time", "gauge") if k not in ds.variables]
                if missing or not isinstance(meta, dict) or "setup" not in meta:
                    raise ValueError(f"a jaxgran run without {', '.join(missing) or 'its saved set-up'}: nothing to "
                                     "plot (a run's plot shows its gauge traces: simulate with the gauge field saved)")
                return "run", _run(path, ds["time"].values, ds["gauge"].values, meta["setup"])
            if fmt != datasets.FORMAT_SWEEP:
                raise ValueError(f"a netCDF file, but not one written by jaxgran (format {fmt!r})")
            return "sweep", sweep_from_dataset(ds, path)
        if ext == ".npz":
            arrays, meta = datasets.read_npz(path, WHAT)
            if meta.get("format") == datasets.FORMAT_SWEEP:
                res = sweep_from_npz(arrays, meta, path)
                datasets.check_sweep_arrays(vars(res), path)
                return "sweep", res
            if "setup" in meta and "gauge" in arrays and "t" in arrays:
                return "run", _run(path, arrays["t"], arrays["gauge"], meta["setup"])
            raise ValueError("an .npz file, but neither a jaxgran sweep nor a run with gauges saved")
        raise ValueError(f"unknown extension {ext or '(none)'!r}")
    except (OSError, ValueError) as e:
        msg = str(e).removeprefix(f"{path}: ")
        if "; expected " not in msg:
            msg += f"; expected {WHAT}"
        raise SystemExit(f"error: {path}: {msg}") from None


def cmd_plot(args) -> int:
    from ..plots.figures import format_of, run_traces, sweep_map

    out = args.out or str(args.file).rsplit(".", 1)[0] + ".png"
    try:
        format_of(out)  # by its extension, as sweep and simulate refuse theirs: before reading anything
    except ValueError as e:
        raise SystemExit(f"error: --out: {e}") from None
    check_out(out)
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


def add_parser(sub) -> None:
    s = sub.add_parser("plot", help="draw a sweep (a map over two axes, a curve over one) or a run's gauge traces")
    s.add_argument("file", help="a sweep or run file (.nc or .npz) written by jaxgran")
    s.add_argument("--observable", help="which observable (default: the first)")
    s.add_argument("--out", help="output .png, .pdf or .svg (default: a .png beside the input)")
    s.set_defaults(func=cmd_plot)
