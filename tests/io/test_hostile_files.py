"""Hostile files (issue 25, section 4): every file a user can hand over (measured
traces .csv/.npz, sweeps and runs .nc/.npz, scenarios .toml, a sweep's
checkpoint) that is empty, truncated, random bytes, another kind renamed, binary,
a sparse file of gigabytes or of the wrong types is refused with a message that
names the file, says what it is and what was expected: a ValueError from the
library, `error: ...` and a nonzero status from the command line, never a
traceback. Large files are refused before they are read: the bytes read are
counted (`bytes_read`), no clock is asserted."""

import io
import json
import os
import zipfile

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.cli import main
from jaxgran.io import datasets, scenario, traces
from jaxgran.io.results import save_solution
from jaxgran.workflows import sweep as sweeps
from jaxgran.workflows.sweep import SweepResult

GIB = 1 << 30
RANDOM = np.random.default_rng(25).bytes(4096)
PNG = b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4


@pytest.fixture(scope="module")
def good(tmp_path_factory, fig2_run):
    """{name: bytes} of a sound file of every kind jaxgran reads."""
    d = tmp_path_factory.mktemp("good")
    setup = jg.presets.fig2()
    F, v = np.array([0.0, 1.0, 2.38]), np.array([0.3, 0.44])
    res = SweepResult(axes=("magnetic_force", "velocity"), coords={"magnetic_force": F, "velocity": v},
                      grid="product", observables={"reflected_fraction": 0.1 + 0.2 * F[:, None] - 0.2 * v[None, :]},
                      result=np.zeros((3, 2), dtype=int), units={"magnetic_force": "N", "velocity": "m/s"},
                      timings={}, metadata={})
    res.save(d / "sweep.npz")
    res.save(d / "sweep.nc")
    save_solution(d / "run.npz", fig2_run)
    save_solution(d / "run.nc", fig2_run)
    t = np.arange(0.0, 1e-4, 1e-6)
    cols = {"t": t, "steel:8": 2.0 + np.sin(t * 1e5)}
    traces.write_traces(d / "traces.csv", cols)
    traces.write_traces(d / "traces.npz", cols)
    (d / "fig2.toml").write_text(scenario.dumps(setup, {"t_end": 1e-4}))
    np.save(d / "array.npy", np.arange(10.0))
    return {p.name: p.read_bytes() for p in d.iterdir()}


def write(path, content=b"", sparse=None):
    """Write `content`, then extend the file to `sparse` bytes of zeros without writing them."""
    with open(path, "wb") as f:
        f.write(content)
        if sparse:
            f.truncate(sparse)
    return path


class _CountingRaw(io.RawIOBase):
    def __init__(self, path, counter):
        self.f, self.counter = io.FileIO(path, "rb"), counter

    def readable(self):
        return True

    def seekable(self):
        return True

    def seek(self, *a):
        return self.f.seek(*a)

    def tell(self):
        return self.f.tell()

    def readinto(self, b):
        n = self.f.readinto(b)
        self.counter[0] += n or 0
        return n

    def close(self):
        self.f.close()
        super().close()


@pytest.fixture
def bytes_read(monkeypatch):
    """[bytes] the text and CSV readers read (their `open`, counted)."""
    counter = [0]

    def counting_open(path, mode="r", *args, **kwargs):
        assert mode == "rb", mode
        return io.BufferedReader(_CountingRaw(path, counter))

    for module in (datasets, traces):
        monkeypatch.setattr(module, "open", counting_open, raising=False)
    return counter


def refused(fn, path, *phrases, kind=ValueError) -> str:
    """fn(path) raises `kind` naming the file and saying each of `phrases`."""
    with pytest.raises(Exception) as e:
        fn(path)
    assert isinstance(e.value, kind), f"{type(e.value).__name__}: {e.value}"
    msg = str(e.value)
    assert str(path) in msg, msg
    for phrase in phrases:
        assert phrase in msg, msg
    return msg


def cli_refused(argv, path, *phrases, capsys) -> str:
    """`jaxgran ARGV` ends with `error: ...` naming the file and saying each of
    `phrases`, a nonzero status and no traceback."""
    try:
        status = main(argv)
        msg = capsys.readouterr().err
    except SystemExit as e:  # a refusal: SystemExit("error: ..."), which Python prints, exiting 1
        status, msg = (1 if isinstance(e.code, str) else e.code), str(e.code)
    assert status != 0, msg
    assert msg.startswith("error: ") and "Traceback" not in msg and "\n" not in msg.strip(), msg
    assert str(path) in msg, msg
    for phrase in phrases:
        assert phrase in msg, msg
    return msg


# ---- measured traces: CSV ------------------------------------------------------------------

CSV = "expected CSV text: a header row naming t"


def fit_argv(path, tmp_path):
    return ["fit", "--preset", "fig2", "--param", "ptfe.E=0.5e9:3e9", "--out", str(tmp_path / "fit.json"),
            "--data", str(path)]


def csv_cases(good):
    csv = good["traces.csv"]
    return {
        "empty": (b"", ["an empty file (0 bytes)", CSV]),
        "cut in the header": (csv[:5], ["the time column 't' is empty: no samples"]),
        "random bytes": (RANDOM, ["not UTF-8 text", CSV]),
        "an .npz renamed": (good["traces.npz"], ["a zip archive", "not CSV text", CSV]),
        "a .npy renamed": (good["array.npy"], ["a NumPy .npy file", CSV]),
        "a PNG renamed": (PNG, ["a PNG image", CSV]),
        "NUL bytes": (b"t,steel:8\n0,1\n1e-6,\x002\n", ["a NUL byte at byte 19 (line 3)", CSV]),
        "latin-1 text": (b"t,steel:8\n0,1\n1e-6,2\xe9\n", ["byte 0xE9 at byte 20 (line 3) is not UTF-8", CSV]),
        "a field over the csv limit": (b"t,steel:8\n0,1\n1e-6," + b"1" * 200_000 + b"\n",
                                       ["line 3: field larger than field limit", CSV]),
        "no t column": (b"time,steel:8\n0,1\n1e-6,2\n", ["no time column 't'"]),
        "a cell that is no number": (b"t,steel:8\n0,1\n1e-6,abc\n",
                                     ["line 3, column 'steel:8': 'abc' is not a number; expected a number"]),
    }


@pytest.mark.parametrize("case", ["empty", "cut in the header", "random bytes", "an .npz renamed", "a .npy renamed",
                                  "a PNG renamed", "NUL bytes", "latin-1 text", "a field over the csv limit",
                                  "no t column", "a cell that is no number"])
def test_a_hostile_csv_is_refused_by_name(good, tmp_path, capsys, case):
    content, phrases = csv_cases(good)[case]
    path = write(tmp_path / "data.csv", content)
    refused(jg.read_traces, path, *phrases)
    cli_refused(fit_argv(path, tmp_path), path, "--data", *phrases, capsys=capsys)


def test_a_sparse_2_gib_csv_is_refused_from_its_first_bytes(tmp_path, capsys, bytes_read):
    """Two rows, then 2 GiB of zeros (a sparse file): it ran 26 s into the csv
    module's 'field larger than field limit'; now its first bytes refuse it."""
    path = write(tmp_path / "sparse.csv", b"t,steel:8\n0,1\n", sparse=2 * GIB)
    refused(jg.read_traces, path, "binary data: a NUL byte at byte 14 (line 3)", "not CSV text", CSV)
    cli_refused(fit_argv(path, tmp_path), path, "--data", "a NUL byte", CSV, capsys=capsys)
    assert bytes_read[0] <= 2 * datasets.SNIFF_BYTES


def test_a_csv_over_the_limit_is_refused_before_it_is_read(tmp_path, bytes_read):
    """Clean rows for more than the sniffed bytes, then zeros to 2 GiB: refused
    by its size after the first bytes, naming the size, the limit and .npz."""
    rows = b"t,steel:8\n" + b"".join(b"%d,1.5\n" % i for i in range(20_000))
    assert len(rows) > datasets.SNIFF_BYTES
    path = write(tmp_path / "huge.csv", rows, sparse=2 * GIB)
    refused(jg.read_traces, path, "2 GiB", "larger than the 1 GiB a CSV of traces is read up to", ".npz")
    assert bytes_read[0] <= 2 * datasets.SNIFF_BYTES


def test_nul_bytes_after_the_sniffed_start_stop_the_reading_at_their_line(tmp_path, bytes_read):
    rows = b"t,steel:8\n" + b"".join(b"%d,1.5\n" % i for i in range(20_000))
    path = write(tmp_path / "tail.csv", rows, sparse=64 << 20)
    refused(jg.read_traces, path, "line 20002: binary data (a NUL byte at column 1)", CSV)
    assert bytes_read[0] <= len(rows) + 3 * traces.MAX_CSV_LINE


def test_valid_csv_variants_still_read(tmp_path):
    """What was read stays read, and a byte-order mark or old Mac line ends are read too."""
    for name, text in (("bom.csv", "\ufefft,steel:8\n0,1\n1e-6,2\n"), ("cr.csv", "t,steel:8\r0,1\r1e-6,2\r"),
                       ("crlf.csv", "# c\r\nt,steel:8\r\n0,1\r\n1e-6,\r\n2e-6,3\r\n")):
        (tmp_path / name).write_bytes(text.encode("utf-8"))
        tr = jg.read_traces(tmp_path / name)
        assert tr.gauges == ("steel:8",) and tr.t.size >= 2


# ---- measured traces: .npz ---------------------------------------------------------------

NPZ = "expected an .npz of 1-D arrays"


def _zip(path, entries):
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    return path


def _npy_header(shape):
    f = io.BytesIO()
    np.lib.format.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return f.getvalue()


def npz_cases(good):
    npz = good["traces.npz"]
    return {
        "empty": (b"", ["an empty file (0 bytes)"]),
        "truncated": (npz[: len(npz) // 2], ["a damaged or truncated zip archive"]),
        "random bytes": (RANDOM, ["binary data, not an .npz (zip) archive"]),
        "a .npy renamed": (good["array.npy"], ["a NumPy .npy file", "not an .npz (zip) archive"]),
        "a CSV renamed": (good["traces.csv"], ["text, not an .npz (zip) archive"]),
        "a netCDF renamed": (good["run.nc"], ["an HDF5 file", "not an .npz (zip) archive"]),
        "a PNG renamed": (PNG, ["a PNG image", "not an .npz (zip) archive"]),
    }


@pytest.mark.parametrize("case", ["empty", "truncated", "random bytes", "a .npy renamed", "a CSV renamed",
                                  "a netCDF renamed", "a PNG renamed"])
def test_a_hostile_npz_of_traces_is_refused_by_name(good, tmp_path, capsys, case):
    content, phrases = npz_cases(good)[case]
    path = write(tmp_path / "data.npz", content)
    refused(jg.read_traces, path, *phrases, NPZ)
    cli_refused(fit_argv(path, tmp_path), path, "--data", *phrases, NPZ, capsys=capsys)


def test_npz_entries_are_checked_before_they_are_loaded(tmp_path):
    """A zip of other files, a pickled object array, and an entry whose header
    claims 8 TB (refused before numpy would allocate it)."""
    other = _zip(tmp_path / "other.npz", {"notes.txt": b"hello"})
    refused(jg.read_traces, other, "holding 'notes.txt', which is not a NumPy array", NPZ)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, t=np.arange(3.0), x=np.array([{}], dtype=object))
    refused(jg.read_traces, pickled, "entry 'x.npy' holds Python objects", NPZ)
    entry = _npy_header((10**12,)) + bytes(80)
    huge = _zip(tmp_path / "huge.npz", {"t.npy": entry})
    refused(jg.read_traces, huge, "entry 't.npy' declares an array of shape (1000000000000,) (7.45e+03 GiB) but holds "
            f"{len(entry)} bytes", NPZ)
    cut = tmp_path / "cut.npz"
    np.savez_compressed(cut, t=np.arange(1000.0), **{"steel:8": np.ones(1000)})
    data = bytearray(cut.read_bytes())
    data[200:260] = bytes(60)  # the deflated stream of the first entry damaged
    cut.write_bytes(bytes(data))
    refused(jg.read_traces, cut, "damaged", NPZ)


# ---- sweeps and runs: load_sweep and jaxgran plot -------------------------------------------

PLOT = "expected a jaxgran sweep or run"


def result_cases(good, ext):
    kind = good[f"sweep{ext}"]
    common = {"empty": (b"", ["an empty file (0 bytes)"]), "random bytes": (RANDOM, ["binary data"]),
              "a PNG renamed": (PNG, ["a PNG image"]), "a CSV renamed": (good["traces.csv"], ["text"])}
    if ext == ".nc":
        return common | {
            "truncated": (kind[: len(kind) // 2], ["HDF5, but damaged or truncated"]),
            "an .npz renamed": (good["sweep.npz"], ["a zip archive", "not netCDF4 (HDF5)"]),
            "netCDF3": (b"CDF\x01" + bytes(100), ["a netCDF3 (classic) file, not netCDF4"]),
        }
    return common | {
        "truncated": (kind[: len(kind) // 2], ["a damaged or truncated zip archive"]),
        "a .npy renamed": (good["array.npy"], ["a NumPy .npy file", "not an .npz (zip) archive"]),
        "a netCDF renamed": (good["sweep.nc"], ["an HDF5 file", "not an .npz (zip) archive"]),
    }


NC_CASES = ["empty", "random bytes", "a PNG renamed", "a CSV renamed", "truncated", "an .npz renamed", "netCDF3"]
NPZ_CASES = ["empty", "random bytes", "a PNG renamed", "a CSV renamed", "truncated", "a .npy renamed",
             "a netCDF renamed"]


@pytest.mark.parametrize("ext,case", [(".nc", c) for c in NC_CASES] + [(".npz", c) for c in NPZ_CASES])
def test_jaxgran_plot_refuses_a_hostile_file_by_name(good, tmp_path, capsys, ext, case):
    content, phrases = result_cases(good, ext)[case]
    path = write(tmp_path / f"result{ext}", content)
    out = tmp_path / "out.png"
    cli_refused(["plot", str(path), "--out", str(out)], path, *phrases, PLOT, capsys=capsys)
    assert not out.exists()


@pytest.mark.parametrize("case", NC_CASES)
def test_load_sweep_refuses_a_hostile_nc_by_name(good, tmp_path, case):
    content, phrases = result_cases(good, ".nc")[case]
    path = write(tmp_path / "sweep.nc", content)
    msg = refused(jg.load_sweep, path, *phrases, "expected a netCDF4 file written by jaxgran")
    assert msg.startswith(f"{path}: ")


@pytest.mark.parametrize("case", NPZ_CASES)
def test_load_sweep_refuses_a_hostile_npz_by_name(good, tmp_path, case):
    content, _ = result_cases(good, ".npz")[case]
    path = write(tmp_path / "sweep.npz", content)
    with pytest.raises(ValueError) as e:
        jg.load_sweep(path)
    assert str(e.value).startswith(f"{path}: "), e.value


def test_plot_refuses_a_run_whose_arrays_or_set_up_are_damaged(good, tmp_path, capsys):
    with np.load(io.BytesIO(good["run.npz"])) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays["metadata"]))
    cases = {
        "gauge.npz": ({"gauge": arrays["gauge"][:, :3].T.copy()}, "gauge readings are damaged (expected numbers of "
                                                                    "shape (1001, 42)"),
        "t.npz": ({"t": arrays["t"].reshape(1, -1)}, "times 't' are damaged"),
        "setup.npz": ({"metadata": np.asarray(json.dumps(meta | {"setup": meta["setup"] | {"materials": 5}}))},
                      "saved set-up is damaged ([materials] must be a table"),
        "list.npz": ({"metadata": np.asarray("[1, 2]")}, "its metadata entry is a JSON list, not an object"),
        "array.npz": ({"metadata": np.arange(3)}, "its metadata entry is an array of int64 and shape (3,)"),
    }
    for name, (change, phrase) in cases.items():
        path = tmp_path / name
        np.savez(path, **(arrays | change))
        cli_refused(["plot", str(path), "--out", str(tmp_path / "o.png")], path, phrase, PLOT, capsys=capsys)
    # a sweep whose observable does not lie on its grid
    res = SweepResult(axes=("velocity",), coords={"velocity": np.array([0.3, 0.4])}, grid="product",
                      observables={"x": np.zeros(3)}, result=np.zeros(2, dtype=int), units={}, timings={}, metadata={})
    res.save(tmp_path / "shape.npz")
    ds = datasets.read_netcdf(write(tmp_path / "good.nc", good["sweep.nc"]))
    ds = ds.drop_vars("reflected_fraction").assign(reflected_fraction=("other", np.zeros(3)))
    ds.to_netcdf(tmp_path / "shape.nc", engine="h5netcdf")
    for path, name, shape in ((tmp_path / "shape.npz", "x", (2,)), (tmp_path / "shape.nc", "reflected_fraction", (3, 2))):
        phrase = f"observable {name!r} should be numbers of the grid's shape {shape}, got float64 of shape (3,)"
        cli_refused(["plot", str(path), "--out", str(tmp_path / "o.png")], path, phrase, capsys=capsys)
    refused(jg.load_sweep, tmp_path / "shape.nc", "observable 'reflected_fraction' should be numbers of the grid's")


# ---- scenario files ----------------------------------------------------------------------

TOML = "expected a scenario: UTF-8 TOML text"


def toml_with(good, **tables):
    import tomllib

    import tomli_w

    doc = tomllib.loads(good["fig2.toml"].decode()) | tables
    return tomli_w.dumps(doc).encode()


def toml_cases(good):
    toml = good["fig2.toml"]
    cut = toml.index(b'= "') + 4  # inside the first string
    return {
        "empty": (b"", ["an empty file (0 bytes)", TOML]),
        "truncated": (toml[:cut], ["invalid TOML: Unterminated string"]),
        "random bytes": (RANDOM, ["not UTF-8 text", "not TOML text", TOML]),
        "a PNG renamed": (PNG, ["a PNG image, not TOML text", TOML]),
        "an .npz renamed": (good["sweep.npz"], ["a zip archive", TOML]),
        "NUL bytes": (toml + b"\x00\x00", ["binary data: a NUL byte at byte", TOML]),
        "[materials] = 5": (toml_with(good, materials=5), ["[materials] must be a table of [materials.NAME] tables"]),
        "drive kind = [1]": (toml_with(good, drive=[{"kind": [1]}]), ["drive[0].kind: unknown drive [1]"]),
        "segment = [1, 2]": (toml_with(good, segment=[1, 2]), ["segment[0] must be a table, got int"]),
        "a string for a number": (toml_with(good, chain={"damping": "x"}), ["chain.damping must be a number"]),
    }


@pytest.mark.parametrize("case", ["empty", "truncated", "random bytes", "a PNG renamed", "an .npz renamed",
                                  "NUL bytes", "[materials] = 5", "drive kind = [1]", "segment = [1, 2]",
                                  "a string for a number"])
def test_a_hostile_scenario_is_refused_by_name(good, tmp_path, capsys, case):
    content, phrases = toml_cases(good)[case]
    path = write(tmp_path / "s.toml", content)
    msg = refused(scenario.load, path, *phrases, kind=scenario.ScenarioError)
    assert msg.startswith(f"{path}: ")
    cli_refused(["simulate", str(path), "--out", str(tmp_path / "run.npz")], path, *phrases, capsys=capsys)
    assert not (tmp_path / "run.npz").exists()


def test_a_huge_scenario_is_refused_before_it_is_read(good, tmp_path, capsys, bytes_read):
    sparse = write(tmp_path / "sparse.toml", good["fig2.toml"], sparse=2 * GIB)
    refused(scenario.load, sparse, "binary data: a NUL byte", TOML, kind=scenario.ScenarioError)
    comments = b"# a comment\n" * (datasets.SNIFF_BYTES // 10)
    huge = write(tmp_path / "huge.toml", comments, sparse=2 * GIB)
    refused(scenario.load, huge, "2 GiB, more than the 128 MiB TOML text is read up to", TOML,
            kind=scenario.ScenarioError)
    cli_refused(["simulate", str(huge), "--out", str(tmp_path / "run.npz")], huge, "more than the 128 MiB",
                capsys=capsys)
    assert bytes_read[0] <= 4 * datasets.SNIFF_BYTES


# ---- a sweep's checkpoint ----------------------------------------------------------------

CLI = ["sweep", "--preset", "fig2", "--axis", "magnetic_force=0:5:10", "--chunk-size", "2",
       "--observable", "energy_error", "--t-end", "2e-4", "--quiet"]
CHUNK = "lanes-000000000-000000002.npz"


def interrupt_at(monkeypatch, call):
    """Raise KeyboardInterrupt at the `call`-th compiled chunk call (0-based)."""
    real = sweeps._compiled

    def compiled(plan, devices):
        fn, calls = real(plan, devices), []

        def run(part):
            if len(calls) == call:
                raise KeyboardInterrupt
            calls.append(1)
            return fn(part)

        return run

    monkeypatch.setattr(sweeps, "_compiled", compiled)


@pytest.mark.parametrize("content,phrase", [
    (b"", "an empty file (0 bytes)"),
    (RANDOM, "not UTF-8 text"),
    (b"[1, 2]", "JSON list, not an object"),
    (b'{"format": "x"', "not valid JSON"),
    (b'{"format": "other"}', "format 'other'"),
])
def test_a_damaged_manifest_is_refused_by_name(tmp_path, capsys, content, phrase):
    ck = tmp_path / "ck"
    ck.mkdir()
    manifest = write(ck / "manifest.json", content)
    out = tmp_path / "s.npz"
    cli_refused(CLI + ["--out", str(out), "--checkpoint", str(ck), "--resume"], manifest, phrase,
                "expected the JSON manifest of a jaxgran sweep checkpoint", "remove the directory", capsys=capsys)
    with pytest.raises(ValueError, match="remove the directory") as e:
        jg.sweep(jg.presets.fig2(), {"velocity": [0.3]}, ["energy_error"], 2e-4, checkpoint=ck, resume=True,
                 progress_meter=jg.NoProgressMeter())
    assert str(manifest) in str(e.value) and phrase in str(e.value)
    assert not out.exists() and os.listdir(ck) == ["manifest.json"]  # nothing removed


def test_a_sparse_manifest_is_refused_from_its_first_bytes(tmp_path, capsys, bytes_read):
    ck = tmp_path / "ck"
    ck.mkdir()
    manifest = write(ck / "manifest.json", b"{", sparse=2 * GIB)
    cli_refused(CLI + ["--out", str(tmp_path / "s.npz"), "--checkpoint", str(ck), "--resume"], manifest,
                "a NUL byte at byte 1", capsys=capsys)
    assert bytes_read[0] <= 2 * datasets.SNIFF_BYTES


def test_a_damaged_chunk_is_named_and_run_again(good, tmp_path, monkeypatch, capsys):
    """`jaxgran sweep --resume` over a checkpoint whose first chunk is empty,
    random, a .npy renamed, truncated or has metadata of the wrong kind: the
    chunk is named, said to be run again, and the sweep ends as a whole one."""
    out = tmp_path / "part.npz"
    ck = tmp_path / "part.npz.jaxgran-chunks"
    whole = None
    damages = {"empty": b"", "random": RANDOM, ".npy": good["array.npy"], "truncated": None, "metadata": "list"}
    for name, damage in damages.items():
        with monkeypatch.context() as m:
            interrupt_at(m, 3)
            assert main(CLI + ["--out", str(out)]) == 130
        chunk = ck / CHUNK
        if damage is None:
            chunk.write_bytes(chunk.read_bytes()[:300])
        elif damage == "list":
            np.savez(chunk, metadata=np.asarray("[1]"))
        else:
            chunk.write_bytes(damage)
        capsys.readouterr()
        assert main(CLI + ["--out", str(out), "--resume"]) == 0, name
        err = capsys.readouterr().err
        assert f"{chunk}: " in err and "running that chunk again" in err and "Traceback" not in err, (name, err)
        assert "expected a chunk of a jaxgran sweep checkpoint" in err, (name, err)
        back = jg.load_sweep(out)
        if whole is not None:
            assert back.observables["energy_error"].tobytes() == whole.observables["energy_error"].tobytes()
        whole = back
