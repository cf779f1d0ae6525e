"""`jaxgran plot`: a sweep's map or curve, or a run's gauge traces."""

from __future__ import annotations

from .common import check_out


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
