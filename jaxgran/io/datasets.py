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
import math
import os
import stat
import zipfile

import numpy as np

from ..integrate.solution import FIELD_UNITS, OUTCOMES, result_message
from .files import atomic_path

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
        fields = {
            "axes": axes,
            "coords": {a: np.asarray(ds[a].values) for a in axes},
            "grid": str(entries["grid"]),
            "observables": {k: np.asarray(ds[k].values) for k in entries["observables"]},
            "result": np.asarray(ds["result"].values),
            "units": entries["units"],
            "timings": entries["timings"],
            "metadata": entries["metadata"],
        }
    except KeyError as e:
        raise ValueError(f"{damaged} ({e})") from None
    fields = check_sweep_arrays(fields, where)
    fields["result"] = fields["result"].astype(np.int64, copy=False)
    return fields


def check_sweep_arrays(fields: dict, where: str) -> dict:
    """The arrays of a saved sweep (`SweepResult` fields), or a ValueError
    naming `where` and the array of the wrong shape or kind: every axis a
    non-empty array of numbers (1-D, or 2-D for a whole per-bead axis), the
    result codes integers and every observable numbers, each of the grid's
    shape (the axes' lengths for a product sweep, one lane per value for zip)."""
    damaged = f"{where}: a jaxgran sweep file with missing or damaged entries"
    axes, coords = fields["axes"], fields["coords"]
    if not axes:
        raise ValueError(f"{damaged} (it names no axes)")
    for a in axes:
        c = np.asarray(coords[a])
        if c.dtype.kind not in "fiu" or c.ndim not in (1, 2) or c.shape[0] == 0:
            raise ValueError(f"{damaged} (axis {a!r} should be a non-empty 1-D array of numbers, got "
                             f"{c.dtype} of shape {c.shape})")
    lengths = tuple(len(coords[a]) for a in axes)
    if fields["grid"] == "zip" and len(set(lengths)) > 1:
        raise ValueError(f"{damaged} (a zip sweep's axes should have one length, got {dict(zip(axes, lengths))})")
    shape = lengths if fields["grid"] == "product" else lengths[:1]
    arrays = {"result": (fields["result"], "iu", "integer result codes")}
    arrays |= {f"observable {k!r}": (v, "fiub", "numbers") for k, v in fields["observables"].items()}
    for name, (v, kinds, what) in arrays.items():
        v = np.asarray(v)
        if v.dtype.kind not in kinds or v.shape != shape:
            raise ValueError(f"{damaged} ({name} should be {what} of the grid's shape {shape}, got {v.dtype} of "
                             f"shape {v.shape})")
    return fields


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
            "dissipated": ("time",), "drive_work": ("time",), "elastic_force": ("time", "contact"),
            "peak_force": ("time", "contact"), "peak_contact_energy": ("time", "contact")}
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


def read_netcdf(path, expected: str = "a netCDF4 file written by jaxgran (a sweep or a run)"):
    """Open a netCDF file fully into memory (the file is closed afterwards).
    A file that is empty, of another kind (told by its first bytes: an .npz,
    text, netCDF3) or damaged is refused with a ValueError that names it, says
    what it is and what was `expected`."""
    xr = _xr()
    path = os.fspath(path)
    size, head = sniff(path, expected)
    if not _has_hdf5_signature(path, head, size):
        raise ValueError(f"{path}: not a readable netCDF file: {file_kind(head)}, not netCDF4 (HDF5); "
                         f"expected {expected}")
    try:
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            return ds.load()
    except MemoryError:
        raise
    except Exception as e:  # h5py, h5netcdf and xarray raise many kinds on a damaged file; all mean the same
        raise ValueError(f"{path}: not a readable netCDF file: HDF5, but damaged or truncated "
                         f"({type(e).__name__}: {e}); expected {expected}") from None


# ---- reading files a user hands over ---------------------------------------------------
#
# Every reader of a file a user can give (traces, sweeps, runs, scenarios, checkpoints)
# looks at its size and its first bytes before it reads the rest, so that an empty file,
# a file of another kind renamed, binary junk or a sparse file of gigabytes is refused at
# once, by name, saying what it is and what was expected (never a traceback from deep
# inside a parser, nor minutes spent reading gigabytes).

#: bytes read from the start of a file to tell what it is
SNIFF_BYTES = 64 * 1024

_MAGIC = (
    (b"\x89HDF\r\n\x1a\n", "an HDF5 file (netCDF4, as a jaxgran .nc is)"),
    (b"CDF\x01", "a netCDF3 (classic) file"),
    (b"CDF\x02", "a netCDF3 (64-bit offset) file"),
    (b"CDF\x05", "a netCDF3 (64-bit data) file"),
    (b"PK\x03\x04", "a zip archive (an .npz, as jaxgran writes them?)"),
    (b"PK\x05\x06", "an empty zip archive"),
    (b"\x93NUMPY", "a NumPy .npy file (one array saved by np.save, not an .npz archive of named arrays)"),
    (b"\x89PNG\r\n\x1a\n", "a PNG image"),
    (b"%PDF", "a PDF document"),
    (b"GIF8", "a GIF image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"\x1f\x8b", "a gzip-compressed file"),
    (b"\xfd7zXZ\x00", "an xz-compressed file"),
    (b"\x28\xb5\x2f\xfd", "a zstd-compressed file"),
    (b"\x7fELF", "an executable (ELF)"),
)


def human_bytes(n: int) -> str:
    """`n` bytes in words: '2.0 GiB', '512 KiB', '37 bytes'."""
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n} byte{'s' * (n != 1)}"


def sniff(path, expected: str) -> tuple[int, bytes]:
    """(size in bytes, the first `SNIFF_BYTES` bytes) of the regular file at
    `path`; a ValueError naming it if it is missing, not a regular file (a
    directory, a device, a pipe) or empty."""
    path = os.fspath(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror or e})") from None
    if stat.S_ISDIR(st.st_mode):
        raise ValueError(f"{path}: a directory, not a file; expected {expected}")
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"{path}: not a regular file (a device, a pipe or a socket); expected {expected}")
    if st.st_size == 0:
        raise ValueError(f"{path}: an empty file (0 bytes); expected {expected}")
    try:
        with open(path, "rb") as f:
            head = f.read(SNIFF_BYTES)
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror or e})") from None
    return st.st_size, head


def _utf8_error(data: bytes, final: bool = True) -> UnicodeDecodeError | None:
    """The first UTF-8 decoding error in `data`, or None; with `final=False`
    a character cut at the end (the sniffed bytes end mid-character) is none."""
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as e:
        if not final and e.reason == "unexpected end of data":
            return None
        return e
    return None


def file_kind(head: bytes) -> str:
    """What a file whose first bytes are `head` is, in words: a known format
    by its magic bytes, 'binary data', or 'text'."""
    if not head:
        return "an empty file (0 bytes)"
    for magic, what in _MAGIC:
        if head.startswith(magic):
            return what
    if b"\0" in head or _utf8_error(head, final=len(head) < SNIFF_BYTES) is not None:
        return "binary data"
    return "text"


_NL = b"\n"


def text_problem(data: bytes, offset: int = 0, line: int = 1, final: bool = True) -> str | None:
    """Why `data` (bytes of a file from byte `offset`, which is on line
    `line`) is not UTF-8 text, or None: another kind of file (by its magic
    bytes, at the start), a NUL byte, or bytes that are not UTF-8; with the
    byte and the line where it is."""
    if offset == 0:
        kind = file_kind(data[:SNIFF_BYTES])
        if kind != "text" and kind != "binary data":
            return kind
    i = data.find(b"\0")
    e = _utf8_error(data if i < 0 else data[:i], final=final or i >= 0)
    if e is not None:
        j = e.start
        return (f"not UTF-8 text: byte 0x{data[j]:02X} at byte {offset + j} (line {line + data.count(_NL, 0, j)}) "
                "is not UTF-8 (binary data, or text in another encoding)")
    if i >= 0:
        return f"binary data: a NUL byte at byte {offset + i} (line {line + data.count(_NL, 0, i)})"
    return None


def read_text(path, expected: str, limit: int, what: str = "text") -> str:
    """The UTF-8 text of a small file (a scenario, a manifest), read in a
    bounded way: a ValueError naming `path`, saying what it is and what was
    `expected` if it is missing, empty, of another kind (its first bytes), larger
    than `limit` bytes (refused before it is read), holds a NUL byte or is not
    UTF-8. A leading byte-order mark is dropped."""
    path = os.fspath(path)
    size, head = sniff(path, expected)
    why = text_problem(head, final=size <= len(head))
    if why is not None:
        raise ValueError(f"{path}: {why}, not {what}; expected {expected}")
    if size > limit:
        raise ValueError(f"{path}: {human_bytes(size)}, more than the {human_bytes(limit)} {what} is read up to; "
                         f"expected {expected}")
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror or e})") from None
    if len(data) > limit:  # it grew since
        raise ValueError(f"{path}: more than the {human_bytes(limit)} {what} is read up to; expected {expected}")
    why = text_problem(data)
    if why is not None:
        raise ValueError(f"{path}: {why}, not {what}; expected {expected}")
    return data.decode("utf-8").removeprefix("\ufeff")


def _has_hdf5_signature(path: str, head: bytes, size: int) -> bool:
    """HDF5's signature at byte 0, 512, 1024, 2048, ... (after a user block)."""
    sig = _MAGIC[0][0]
    offset = 0
    with open(path, "rb") as f:
        while offset + len(sig) <= size:
            if offset + len(sig) <= len(head):
                found = head[offset:offset + len(sig)] == sig
            else:
                f.seek(offset)
                found = f.read(len(sig)) == sig
            if found:
                return True
            offset = 512 if offset == 0 else 2 * offset
    return False


def _npy_header(f, version):
    """(shape, fortran_order, dtype) of an .npy stream after its magic."""
    fmt = np.lib.format
    if version == (1, 0):
        return fmt.read_array_header_1_0(f)
    if version == (2, 0):
        return fmt.read_array_header_2_0(f)
    import numpy.lib._format_impl as impl  # version 3.0 (utf-8 field names) has no public reader

    return impl._read_array_header(f, version)


def read_npz_arrays(path, expected: str) -> dict:
    """The arrays of an .npz file, {name: array}, checked before they are
    loaded: a ValueError naming `path`, saying what it is and what was
    `expected`, for an empty file, one of another kind (a .npy renamed, text,
    netCDF: told by its first bytes), a damaged or truncated zip archive, an
    entry that is not a NumPy array, holds Python objects (pickles, never
    loaded) or declares more data than it holds."""
    path = os.fspath(path)
    size, head = sniff(path, expected)
    if not head.startswith((b"PK\x03\x04", b"PK\x05\x06")):
        raise ValueError(f"{path}: {file_kind(head)}, not an .npz (zip) archive; expected {expected}")
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                _check_npz_entry(path, zf, info, size, expected)
    except ValueError:
        raise
    except Exception as e:  # zipfile raises BadZipFile, EOFError, OSError, zlib.error, ... on damage
        raise ValueError(f"{path}: a damaged or truncated zip archive ({type(e).__name__}: {e}); "
                         f"expected {expected}") from None
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except MemoryError:
        raise
    except Exception as e:  # data damaged past the headers (a bad CRC, a short entry)
        raise ValueError(f"{path}: a damaged .npz archive ({type(e).__name__}: {e}); expected {expected}") from None


def _check_npz_entry(path, zf, info, size, expected) -> None:
    name = info.filename
    if not name.endswith(".npy"):
        raise ValueError(f"{path}: a zip archive holding {name!r}, which is not a NumPy array (.npy): not an .npz "
                         f"file; expected {expected}")
    if info.compress_size > size or (info.compress_type == zipfile.ZIP_DEFLATED
                                     and info.file_size > 1100 * info.compress_size + 4096):
        raise ValueError(f"{path}: a damaged zip archive: entry {name!r} claims {human_bytes(info.file_size)} from "
                         f"{human_bytes(info.compress_size)} in a file of {human_bytes(size)}; expected {expected}")
    with zf.open(info) as f:
        try:
            version = np.lib.format.read_magic(f)
            shape, _, dtype = _npy_header(f, version)
        except (ValueError, EOFError, OSError, SyntaxError) as e:
            raise ValueError(f"{path}: a damaged .npz archive: entry {name!r} is not a readable NumPy array ({e}); "
                             f"expected {expected}") from None
    if dtype.hasobject:
        raise ValueError(f"{path}: entry {name!r} holds Python objects (pickled data), which jaxgran neither writes "
                         f"nor loads; expected {expected}")
    nbytes = math.prod(shape) * dtype.itemsize
    if nbytes > info.file_size:
        raise ValueError(f"{path}: a damaged .npz archive: entry {name!r} declares an array of shape {shape} "
                         f"({human_bytes(nbytes)}) but holds {human_bytes(info.file_size)}; expected {expected}")


def read_npz(path, expected: str = "an .npz file written by jaxgran") -> tuple[dict, dict]:
    """(arrays, metadata) from an .npz file with a JSON `metadata` entry (as
    `jaxgran.io.files.write_npz` writes them), checked as `read_npz_arrays`
    checks them; metadata that is not a JSON object is refused too, naming
    the file. Metadata is {} where the file has none."""
    path = os.fspath(path)
    arrays = read_npz_arrays(path, expected)
    if "metadata" not in arrays:
        return arrays, {}
    meta = arrays.pop("metadata")
    if meta.ndim != 0 or meta.dtype.kind != "U":
        raise ValueError(f"{path}: its metadata entry is an array of {meta.dtype} and shape {meta.shape}, not a JSON "
                         f"string; expected {expected}")
    try:
        metadata = json.loads(str(meta))
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: its metadata entry is not valid JSON ({e}); the file is damaged or not written by "
                         f"jaxgran; expected {expected}") from None
    if not isinstance(metadata, dict):
        raise ValueError(f"{path}: its metadata entry is a JSON {type(metadata).__name__}, not an object; "
                         f"expected {expected}")
    return arrays, metadata
