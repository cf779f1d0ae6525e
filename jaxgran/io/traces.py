"""Measured gauge traces: reading and checking them, and naming the gauges.

File format (docs/physics.md, "Identification from gauge traces"):

- CSV: a header row, then one row per sample. One column is `t`, the time in
  s; every other column is one gauge, in N, named `SEGMENT:K` or `bead:I`
  (below). Lines starting with `#` are comments. An empty cell, `nan` or
  `NaN` is a missing sample (a gap); a column shorter than `t` has empty
  cells at the end.
- `.npz`: an array `t` (s) and one 1-D array per gauge (N), named as above.
  A gauge array may be shorter than `t` (it then covers the first samples)
  and may hold NaN gaps.

Times must be finite and strictly increasing; they need not coincide with a
simulation's save times (the model is interpolated, never the data).

Gauge names:

- `SEGMENT:K`: the K-th bead of segment SEGMENT (K = 1, 2, ...), counted from
  the interface, as the paper counts its gauges: on the near (impacted) side
  from the segment's end that faces the interface (`steel:1` is the
  interfacial steel bead), on the transmitted side from its impacted end
  (`ptfe:1` is the first PTFE bead). Needs a set-up with an interface.
- `bead:I`: the I-th bead from the impacted end (I = 1..N), i.e. body I.

A gauge reads the mean of the bead's two contact forces, static load
included (`Solution.gauge_at`; docs/physics.md, "Gauges").
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import math
import os
import re
from collections.abc import Mapping

import numpy as np

from ..model.chain import Setup
from . import datasets

TIME = "t"
BEAD = "bead"

_GAUGE = re.compile(r"^(?P<seg>[^:\s]+)\s*:\s*(?P<k>[+-]?\d+)$")


@dataclasses.dataclass(frozen=True)
class Traces:
    """Measured gauge readings.

    Attributes:
        t: sample times, s, strictly increasing, shape (n,).
        columns: {gauge name: readings in N, shape (n,), NaN where missing}.
        source: where they came from (a path), or None.

    Example:
        ```python
        setup = jg.presets.fig2()
        sol = jg.simulate(setup, 3e-4, fields=("gauge",))
        reading = sol.gauge_at(setup.bead("steel", 4, from_end=True))   # N, static load included
        tr = jg.read_traces({"t": np.asarray(sol.ts), "steel:4": np.asarray(reading)})   # checked Traces
        t, y = tr.samples("steel:4")               # its finite samples: s, N
        print(tr.gauges, f"peak {y.max():.2f} N at {t[y.argmax()] * 1e6:.1f} us")
        ```
    """

    t: np.ndarray
    columns: dict
    source: str | None = None

    @property
    def gauges(self) -> tuple[str, ...]:
        return tuple(self.columns)

    def samples(self, gauge: str) -> tuple[np.ndarray, np.ndarray]:
        """(t, reading) of the finite samples of `gauge`."""
        y = self.columns[gauge]
        ok = np.isfinite(y)
        return self.t[ok], y[ok]

    def n_samples(self, gauge: str) -> int:
        return int(np.count_nonzero(np.isfinite(self.columns[gauge])))

    def __repr__(self) -> str:
        counts = ", ".join(f"{g}: {self.n_samples(g)}" for g in self.columns)
        where = f" from {self.source}" if self.source else ""
        return f"Traces({self.t.size} times in [{self.t[0]:.6g}, {self.t[-1]:.6g}] s{where}; samples {counts})"


def _what(source) -> str:
    return f"{source}: " if source else ""


def _column(name) -> str:
    if not isinstance(name, str):
        raise ValueError(f"column names are strings (t, or gauges such as steel:8), got {name!r}")
    return name.strip()


def from_columns(columns: Mapping, source: str | None = None) -> Traces:
    """Check and build `Traces` from {name: 1-D array}: a `t` column (s) and
    gauge columns (N) no longer than it (padded with NaN at the end)."""
    where = _what(source)
    cols = {}
    for name, values in columns.items():
        key = _column(name)
        if key in cols:
            raise ValueError(f"{where}column {key!r} appears twice")
        cols[key] = values
    if TIME not in cols:
        raise ValueError(f"{where}no time column {TIME!r} (s); columns: {list(cols) or 'none'}")
    t = _as_1d(where, TIME, cols.pop(TIME))
    if t.size == 0:
        raise ValueError(f"{where}the time column {TIME!r} is empty: no samples (expected one time per sample, in s)")
    bad = ~np.isfinite(t)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ValueError(f"{where}time t must be finite at every sample, got {float(t[i])!r} at sample {i}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise ValueError(f"{where}times must increase strictly: t[{i}] = {float(t[i])!r} s is followed by "
                         f"t[{i + 1}] = {float(t[i + 1])!r} s")
    if not cols:
        raise ValueError(f"{where}no gauge columns besides {TIME!r}; name them SEGMENT:K or bead:I (in N)")
    out = {}
    for name, values in cols.items():
        parse_gauge_name(name, where)
        y = _as_1d(where, name, values)
        if y.size > t.size:
            raise ValueError(f"{where}gauge column {name!r} has {y.size} values but {TIME!r} has {t.size}: every "
                             "sample needs a time")
        if np.any(np.isinf(y)):
            i = int(np.argmax(np.isinf(y)))
            raise ValueError(f"{where}gauge column {name!r} holds {float(y[i])!r} at sample {i}: readings must be "
                             "finite (NaN marks a missing sample)")
        y = np.concatenate([y, np.full(t.size - y.size, np.nan)])
        if not np.any(np.isfinite(y)):
            raise ValueError(f"{where}gauge column {name!r} holds no values")
        out[name] = y
    return Traces(t, out, source)


def _as_1d(where, name, values) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}column {name!r} must hold numbers") from None
    if a.ndim != 1:
        raise ValueError(f"{where}column {name!r} must be 1-D, got shape {a.shape}")
    return a


#: what a CSV of traces is, for the messages that refuse one
CSV_EXPECTED = ("CSV text: a header row naming t (s) and the gauges (SEGMENT:K or bead:I, N), then one row of "
                "numbers per sample")
#: what an .npz of traces is
NPZ_EXPECTED = "an .npz of 1-D arrays: t (s) and one per gauge (SEGMENT:K or bead:I, N)"
#: the largest CSV read (parsing takes about 3 s per 100 MB on one core); larger traces belong in an .npz
MAX_CSV_BYTES = 1 << 30
#: the longest line of a CSV (a header of thousands of gauges fits)
MAX_CSV_LINE = 1 << 20
_BLOCK = 4096  # rows parsed into one array at a time


def _csv_lines(path: str, f):
    """The lines of the binary file `f` as text (UTF-8, a byte-order mark
    dropped, any line ending), each checked before it is parsed: at most
    `MAX_CSV_LINE` characters and no NUL. So a file is never read further than
    its first bad line."""
    text = io.TextIOWrapper(f, encoding="utf-8-sig", newline="")
    for n in itertools.count(1):
        try:
            line = text.readline(MAX_CSV_LINE + 1)
        except UnicodeDecodeError as e:
            raise ValueError(f"{path}, line {n}: not UTF-8 text (byte 0x{e.object[e.start]:02X} is not UTF-8: binary "
                             f"data, or text in another encoding); expected {CSV_EXPECTED}") from None
        if not line:
            return
        if "\0" in line:
            raise ValueError(f"{path}, line {n}: binary data (a NUL byte at column {line.index(chr(0)) + 1}), not CSV "
                             f"text; expected {CSV_EXPECTED}")
        if len(line) > MAX_CSV_LINE:
            raise ValueError(f"{path}, line {n}: longer than {MAX_CSV_LINE} characters; expected {CSV_EXPECTED}")
        yield line


def read_csv(path) -> Traces:
    """Traces from a CSV file (format in the module doc). The file is looked
    at before it is parsed: an empty one, another kind of file (by its first
    bytes), one that holds NUL bytes or is not UTF-8, or one over
    `MAX_CSV_BYTES` is refused at once with a ValueError that names it, says
    what it is and what was expected; it is then parsed line by line, each
    line bounded."""
    path = os.fspath(path)
    return from_columns(_csv_columns(path), path)


def _csv_columns(path: str) -> dict:
    """{column name: values (NaN where empty)} of a CSV file, checked as
    `read_csv` says; the `t` column's gaps refused, its ragged tail dropped."""
    size, head = datasets.sniff(path, CSV_EXPECTED)
    why = datasets.text_problem(head, final=size <= len(head))
    if why is not None:
        raise ValueError(f"{path}: {why}, not CSV text; expected {CSV_EXPECTED}")
    if size > MAX_CSV_BYTES:
        lines = head.split(b"\n")[1:-1]  # whole lines after the header
        rows = f", about {size // (sum(map(len, lines)) // len(lines) + 1):.2g} rows at its first rows' length" \
            if lines else ""
        raise ValueError(f"{path}: {datasets.human_bytes(size)}{rows}: larger than the "
                         f"{datasets.human_bytes(MAX_CSV_BYTES)} a CSV of traces is read up to; write the traces as "
                         f".npz (jaxgran.io.traces.write_traces) and give that")
    names = None
    blocks, lines_of = [], []
    try:
        with open(path, "rb") as f:
            reader = csv.reader(_csv_lines(path, f))
            for row in reader:
                if not row or not any(c.strip() for c in row) or row[0].lstrip().startswith("#"):
                    continue
                if names is None:
                    names = [_column(h) for h in row]
                    twice = sorted({n for n in names if names.count(n) > 1})
                    if twice:
                        raise ValueError(f"{path}: column(s) {', '.join(map(repr, twice))} appear more than once "
                                         "in the header")
                    width = len(names)
                    continue
                line = reader.line_num
                if len(row) > width:
                    raise ValueError(f"{path}, line {line}: {len(row)} cells but the header names {width} columns")
                if not blocks or len(lines_of[-1]) == _BLOCK:
                    blocks.append(np.full((_BLOCK, width), np.nan))
                    lines_of.append([])
                values, k = blocks[-1], len(lines_of[-1])
                for j, cell in enumerate(row):
                    cell = cell.strip()
                    if not cell:
                        continue
                    try:
                        values[k, j] = float(cell)
                    except ValueError:
                        raise ValueError(f"{path}, line {line}, column {names[j]!r}: {cell[:40]!r}"
                                         f"{'...' if len(cell) > 40 else ''} is not a number; expected a number, or "
                                         "an empty cell or nan for a missing sample") from None
                lines_of[-1].append(line)
    except csv.Error as e:  # a field over the csv module's limit, an unterminated quote
        raise ValueError(f"{path}, line {reader.line_num}: {e}; expected {CSV_EXPECTED}") from None
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror or e})") from None
    if names is None:
        raise ValueError(f"{path}: no header row (expected t and gauge columns such as steel:8)")
    body = [line for block in lines_of for line in block]
    values = np.concatenate([b[:len(n)] for b, n in zip(blocks, lines_of)]) if blocks else np.zeros((0, width))
    if TIME in names:
        k = names.index(TIME)
        missing = np.isnan(values[:, k])
        # a ragged tail where t itself ends is no sample; a gap in t inside the data is an error
        last = len(body) if not np.any(~missing) else int(np.flatnonzero(~missing)[-1]) + 1
        if np.any(missing[:last]):
            j = int(np.argmax(missing[:last]))
            raise ValueError(f"{path}, line {body[j]}: no time in column {TIME!r}")
        if last < len(body) and np.any(np.isfinite(values[last:])):
            j = last + int(np.argmax(np.any(np.isfinite(values[last:]), axis=1)))
            raise ValueError(f"{path}, line {body[j]}: readings without a time in column {TIME!r}")
        values = values[:last]
    return {n: values[:, k] for k, n in enumerate(names)}


def read_signal(path, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, values) of one column of a CSV file with a `t` column (s), read as
    traces are (`read_csv`: the same checks of the file), for a sampled drive
    (`jaxgran.Signal`: displacements in m; `jaxgran.ForceSignal`: forces in N).
    Every sample needs a value: an empty cell or NaN is refused, naming the line.

    Example:
        ```python
        path = "drive.csv"  # (the examples run in a scratch folder)
        t = np.linspace(0.0, 3e-4, 301)  # s
        np.savetxt(path, np.c_[t, 1e-8 * np.sin(2 * np.pi * 5e3 * t)], delimiter=",", header="t,u", comments="")
        t, u = jg.io.read_signal(path, "u")  # for jg.Signal(t, u): the striker's displacement, m
        print(f"{t.size} samples to {t[-1] * 1e6:.0f} us, peak {np.abs(u).max() * 1e9:.2f} nm")
        ```
    """
    path = os.fspath(path)
    cols = _csv_columns(path)
    if TIME not in cols:
        raise ValueError(f"{path}: no time column {TIME!r} (s); columns: {list(cols) or 'none'}")
    if column not in cols or column == TIME:
        raise ValueError(f"{path}: no column {column!r} besides {TIME!r}; columns: {list(cols)}")
    t, y = cols[TIME], cols[column]
    if t.size < 2:
        raise ValueError(f"{path}: {t.size} sample(s); a drive signal needs at least 2")
    bad = ~np.isfinite(y)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ValueError(f"{path}: column {column!r} has no finite value at sample {i} (t = {float(t[i])!r} s): a "
                         "drive signal needs a value at every sample")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise ValueError(f"{path}: times must increase strictly: t[{i}] = {float(t[i])!r} s is followed by "
                         f"t[{i + 1}] = {float(t[i + 1])!r} s")
    return t, y


def read_npz(path) -> Traces:
    """Traces from an .npz file of 1-D arrays (format in the module doc).
    An empty file, another kind of file renamed (a .npy, a CSV, netCDF) or a
    damaged archive is refused with a ValueError that names it and says what
    was expected (`jaxgran.io.datasets.read_npz_arrays`)."""
    path = os.fspath(path)
    return from_columns(datasets.read_npz_arrays(path, NPZ_EXPECTED), path)


def read_traces(source) -> Traces:
    """Measured traces from a CSV or .npz path, a {name: array} mapping, or
    `Traces` (returned as they are). ValueError saying what is wrong: no `t`
    column, times that do not increase, a gauge column longer than `t`, a
    malformed gauge name, a cell that is not a number.

    Example:
        ```python
        rows = ["# two gauges, one sample missing",
                "t,steel:4,ptfe:1",                # t in s, one column per gauge in N
                "0.0,2.39,2.47",
                "1e-5,2.41,",
                "2e-5,9.80,2.48"]
        with open("gauges.csv", "w") as f:
            for row in rows:
                print(row, file=f)
        tr = jg.read_traces("gauges.csv")
        print(tr)                                  # the times, and the samples of each gauge
        t, y = tr.samples("ptfe:1")                # the gap left out
        print(t, "s", y, "N")
        ```
    """
    if isinstance(source, Traces):
        return source
    if isinstance(source, Mapping):
        return from_columns(source)
    if isinstance(source, (str, os.PathLike)):
        ext = os.path.splitext(os.fspath(source))[1].lower()
        if not os.path.isfile(source):
            raise ValueError(f"{os.fspath(source)}: no such file")
        if ext == ".csv":
            return read_csv(source)
        if ext == ".npz":
            return read_npz(source)
        raise ValueError(f"{os.fspath(source)}: measured traces are read from .csv or .npz files, not "
                         f"{ext or 'a file without extension'}")
    raise ValueError(f"data must be a .csv or .npz path, a {{name: array}} mapping or Traces, got "
                     f"{type(source).__name__}")


def write_traces(path, traces) -> None:
    """Write traces (`Traces` or a {name: array} mapping with `t`) as CSV or
    .npz, by the extension, atomically; missing samples as empty cells (CSV)
    or NaN (.npz). Checked as `read_traces` checks them."""
    tr = read_traces(traces) if not isinstance(traces, Traces) else traces
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".npz":
        from .files import atomic_path

        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as f:
                np.savez(f, t=tr.t, **tr.columns)
        return
    if ext != ".csv":
        raise ValueError(f"{path}: traces are written as .csv or .npz")
    from .files import write_text

    names = [TIME, *tr.columns]
    cols = [tr.t, *tr.columns.values()]
    lines = [",".join(names)]
    for i in range(tr.t.size):
        lines.append(",".join("" if not np.isfinite(c[i]) else repr(float(c[i])) for c in cols))
    write_text(path, "\n".join(lines) + "\n")


# ---- gauge names -------------------------------------------------------------------


def parse_gauge_name(name: str, where: str = "") -> tuple[str, int]:
    """(SEGMENT or 'bead', K) of a gauge name; ValueError if malformed."""
    m = _GAUGE.match(name.strip()) if isinstance(name, str) else None
    if m is None:
        raise ValueError(f"{where}gauge name {name!r}: expected SEGMENT:K (the K-th bead of SEGMENT counted from the "
                         "interface, e.g. steel:8) or bead:I (the I-th bead from the impacted end)")
    return m["seg"], int(m["k"])


def gauge_body(setup: Setup, name: str) -> int:
    """Body index (1..N) of the bead that gauge `name` sits in (module doc)."""
    seg, k = parse_gauge_name(name)
    segments = [s.name for s in setup.segments]
    if seg == BEAD:
        if BEAD in segments:
            raise ValueError(f"gauge {name!r}: a segment is named {BEAD!r}, so bead:I is ambiguous; rename it")
        if not 1 <= k <= setup.n_beads:
            raise ValueError(f"gauge {name!r}: I must be in [1, {setup.n_beads}] (beads from the impacted end)")
        return k
    if seg not in segments:
        raise ValueError(f"gauge {name!r}: unknown segment {seg!r}; segments: {', '.join(segments)} "
                         f"(or bead:I, the I-th bead from the impacted end)")
    if setup.interface_contact() is None:
        raise ValueError(f"gauge {name!r}: SEGMENT:K counts from the interface, and this set-up has none; "
                         "name it bead:I (the I-th bead from the impacted end)")
    i = segments.index(seg)
    count = setup.segments[i].count
    if not 1 <= k <= count:
        raise ValueError(f"gauge {name!r}: K must be in [1, {count}] for segment {seg!r} (counted from the interface)")
    # near side: count from the end facing the interface; transmitted side: from the impacted end
    return setup.bead(seg, k, from_end=i < setup.interface)


def gauge_bodies(setup: Setup, names) -> tuple[int, ...]:
    """Body indices of gauges `names`; refuses two names for one bead."""
    bodies = {}
    for name in names:
        b = gauge_body(setup, name)
        if b in bodies:
            raise ValueError(f"gauges {bodies[b]!r} and {name!r} are the same bead (body {b}); give each gauge once")
        bodies[b] = name
    return tuple(bodies)


def robust_noise(y: np.ndarray) -> float:
    """A robust estimate of the noise level of a finely sampled reading, N:
    1.4826 MAD(y_{i+1} - y_i) / sqrt(2). The differences of a smooth signal
    sampled finely are small, so the median absolute deviation of the
    differences measures the noise; pulses, a minority of samples, barely move
    it. Used only to put the fit's tolerances in units of the noise."""
    if y.size < 3:
        return math.nan
    d = np.diff(y)
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(2.0))
