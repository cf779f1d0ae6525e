"""Results as labelled data: xarray Datasets, written as netCDF4.

A sweep becomes a Dataset with the axes as coordinates (their units in
`attrs`), every observable and the failure flags as data variables, and the
set-up, the versions and the timings as attributes; a single run becomes one
with dimensions `time`, `body` and `contact`. Files are netCDF4 (HDF5) written
with the `h5netcdf` engine, compressed, atomically, and open with plain
`xarray.open_dataset` where jaxgran is not installed. xarray is imported only
here, and only when asked for.
"""

from __future__ import annotations

import json
import os

import numpy as np

from .files import atomic_path
from ..integrate.solution import FIELD_UNITS, OUTCOMES, result_message

FORMAT_SWEEP = "jaxgran-sweep-1"
FORMAT_RUN = "jaxgran-run-1"
_COMPRESSION = {"zlib": True, "complevel": 4, "shuffle": True}  # shuffle: 8 % smaller on a 1 ms fig2 run
_RESULT_MEANINGS = " ".join(name for name, _ in OUTCOMES)  # flag_meanings, in code order (0 = success)


def _xr():
    try:
        import xarray
    except ImportError as e:  # declared as a dependency; say what is missing if it was removed
        raise ImportError("labelled results need xarray and h5netcdf: pip install xarray h5netcdf") from e
    return xarray


def _result_attrs() -> dict:
    codes = np.arange(len(OUTCOMES), dtype=np.int64)
    return {"flag_values": codes, "flag_meanings": _RESULT_MEANINGS,
            "long_name": "jaxgran result code (0 = success)"}


# ---- sweeps ------------------------------------------------------------------------------


def sweep_dataset(res):
    """The `SweepResult` as an `xarray.Dataset` (see module doc). Product
    sweeps have one dimension per axis; zip sweeps one dimension `lane`, with
    the axes as coordinates along it. A whole per-bead axis (values, count)
    gets a second dimension `AXIS_bead`."""
    xr = _xr()
    dims = tuple(res.axes) if res.grid == "product" else ("lane",)
    coords = {}
    for a in res.axes:
        v = np.asarray(res.coords[a])
        first = a if res.grid == "product" else "lane"
        cdims = (first,) if v.ndim == 1 else (first, f"{a}_bead")
        coords[a] = xr.Variable(cdims, v, attrs={"units": res.units.get(a, "?")})
    data = {name: xr.Variable(dims, np.asarray(v), attrs={"units": res.units.get(name, "1")})
            for name, v in res.observables.items()}
    data["result"] = xr.Variable(dims, np.asarray(res.result, dtype=np.int64), attrs=_result_attrs())
    data["failed"] = xr.Variable(dims, np.asarray(res.failed, dtype=np.int8),
                                 attrs={"long_name": "lane failed (1) or succeeded (0)", "units": "1"})
    attrs = {
        "format": FORMAT_SWEEP, "grid": res.grid, "axes": json.dumps(list(res.axes)),
        "observables": json.dumps(list(res.observables)), "units": json.dumps(res.units),
        "timings": json.dumps(res.timings), "metadata": json.dumps(res.metadata, sort_keys=True),
        "jaxgran_version": str(res.metadata.get("jaxgran_version", "")),
        "versions": json.dumps(res.metadata.get("versions", {}), sort_keys=True),
        "title": f"jaxgran sweep over {', '.join(res.axes)} ({res.grid})",
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def check_sweep_entries(entries: dict, where: str) -> dict:
    """The parsed entries of a saved sweep (axes, observables, units, timings,
    metadata, grid), as the .nc attributes and the .npz metadata hold them,
    or a ValueError naming `where` and the entry that is missing or of the
    wrong kind. One check for both formats."""
    damaged = f"{where}: a jaxgran sweep file with missing or damaged entries"

    def names(x):
        return isinstance(x, list) and all(isinstance(n, str) for n in x)

    def is_dict(x):
        return isinstance(x, dict)

    expected = {"axes": (names, "a list of names"), "observables": (names, "a list of names"),
                "units": (is_dict, "an object"), "timings": (is_dict, "an object"), "metadata": (is_dict, "an object")}
    for key, (ok, what) in expected.items():
        if key not in entries:
            raise ValueError(f"{damaged} (entry {key!r} is missing)")
        if not ok(entries[key]):
            raise ValueError(f"{damaged} (entry {key!r} should be {what}, got {entries[key]!r})")
    grid = entries.get("grid")
    if not (isinstance(grid, str) and grid in ("product", "zip")):
        raise ValueError(f"{damaged} (entry 'grid' should be 'product' or 'zip', got {grid!r})")
    return entries


def sweep_fields(ds, where: str = "dataset") -> dict:
    """The `SweepResult` fields of a Dataset made by `sweep_dataset` (exact).
    A file with a missing, unreadable or ill-typed entry is refused with a
    ValueError naming `where` and the entry (`check_sweep_entries`)."""
    if ds.attrs.get("format") != FORMAT_SWEEP:
        raise ValueError(f"{where}: not a jaxgran sweep (format {ds.attrs.get('format')!r}, expected {FORMAT_SWEEP!r})")
    damaged = f"{where}: a jaxgran sweep file with missing or damaged entries"
    entries = {"grid": ds.attrs.get("grid")}
    for key in ("axes", "observables", "units", "timings", "metadata"):
        if key not in ds.attrs:
            raise ValueError(f"{damaged} (attribute {key!r} is missing)")
        try:
            entries[key] = json.loads(ds.attrs[key])
        except (TypeError, json.JSONDecodeError) as e:  # TypeError: an attribute that is not text
            raise ValueError(f"{damaged} (attribute {key!r} is not valid JSON: {e})") from None
    entries = check_sweep_entries(entries, where)
    axes = tuple(entries["axes"])
    try:
        return {
            "axes": axes,
            "coords": {a: np.asarray(ds[a].values) for a in axes},
            "grid": str(entries["grid"]),
            "observables": {k: np.asarray(ds[k].values) for k in entries["observables"]},
            "result": np.asarray(ds["result"].values, dtype=np.int64),
            "units": entries["units"],
            "timings": entries["timings"],
            "metadata": entries["metadata"],
        }
    except KeyError as e:
        raise ValueError(f"{damaged} ({e})") from None


# ---- single runs --------------------------------------------------------------------------


def solution_dataset(sol, metadata: dict):
    """A single-run `Solution` as an `xarray.Dataset`: dimensions `time`
    (s), `body` (0 = striker, 1..N beads from the impacted end), `bead`
    (1..N, for the gauges), `contact` (c joins bodies c and c + 1; the last
    is the wall) and `group` (the energy groups), with labels as coordinates
    and units in `attrs`. `metadata` (`jaxgran.io.results.solution_metadata`)
    goes into `attrs` as JSON."""
    xr = _xr()
    setup = sol.setup
    if np.ndim(sol.result_code) != 0:
        raise ValueError("solution_dataset takes one run; select a lane of a batch first")
    body_label = ["striker"] + [f"{name}:{k + 1}" for name, r in setup.segment_bodies().items()
                                for k in range(len(r))]
    contact_label = [f"{body_label[c]}|{body_label[c + 1]}" for c in range(setup.n_beads)]
    if setup.wall is not None:
        contact_label.append(f"{body_label[-1]}|wall")
    dims = {"u": ("time", "body"), "v": ("time", "body"), "ke": ("time", "body"),
            "contact_force": ("time", "contact"), "contact_energy": ("time", "contact"),
            "gauge": ("time", "bead"), "segment_energy": ("time", "group"), "energy_error": ("time",),
            "dissipated": ("time",)}
    data = {name: xr.Variable(dims[name], np.asarray(x), attrs={"units": FIELD_UNITS[name]})
            for name, x in sol.fields.items()}
    coords = {
        "time": xr.Variable(("time",), np.asarray(sol.ts), attrs={"units": "s"}),
        "body": xr.Variable(("body",), np.arange(setup.n_bodies)),
        "body_label": xr.Variable(("body",), np.asarray(body_label, dtype=object)),
        "bead": xr.Variable(("bead",), np.arange(1, setup.n_beads + 1)),
        "contact": xr.Variable(("contact",), np.arange(setup.n_contacts)),
        "contact_label": xr.Variable(("contact",), np.asarray(contact_label, dtype=object)),
        "group": xr.Variable(("group",), np.asarray(sol.groups, dtype=object)),
    }
    attrs = {"format": FORMAT_RUN, "metadata": json.dumps(metadata, sort_keys=True),
             "jaxgran_version": metadata["jaxgran_version"],
             "versions": json.dumps(metadata.get("versions", {}), sort_keys=True), "result": int(np.asarray(sol.result_code)),
             "result_message": result_message(sol.result_code), "input_energy_J": float(np.asarray(sol.input_energy)),
             "dt_s": float(sol.dt), "title": f"jaxgran run: {setup.n_beads} beads, {float(sol.ts[-1]):.6g} s"}
    return xr.Dataset(data, coords=coords, attrs=attrs)


# ---- files -----------------------------------------------------------------------------


def write_netcdf(path, ds) -> None:
    """Write `ds` as compressed netCDF4 (h5netcdf engine), atomically."""
    encoding = {name: dict(_COMPRESSION) for name, v in ds.data_vars.items() if v.dtype.kind in "fiu"}
    with atomic_path(path, suffix=".nc") as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf", encoding=encoding, invalid_netcdf=False)


def read_netcdf(path):
    """Open a netCDF file fully into memory (the file is closed afterwards)."""
    xr = _xr()
    if not os.path.exists(path):
        raise ValueError(f"{path}: no such file")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            return ds.load()
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: not a readable netCDF file ({e})") from None
