"""Output files, as issue 13 asks for them: a path that cannot be written is
refused before any work, files get the mode a plain open() would give (or keep
the one they replace), sweeps are labelled Datasets, large runs are compressed,
a sweep file opens without jaxgran, and a damaged or foreign file is refused
with a message that names it.

We run as root, which ignores file modes: a read-only directory is made to bind
either by answering `os.access` as a non-root user would (jaxgran's check,
`jaxgran.io.files.check_writable`, asks `os.access`) or, where `setpriv` can drop the
capabilities that let root write anywhere, for real in a subprocess."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig

import diffrax
import jax
import numpy as np
import pytest

import jaxgran as jg
from jaxgran.cli import main
from jaxgran.io.results import save_solution

T = 2e-4
REPO = os.path.dirname(os.path.dirname(os.path.abspath(jg.__file__)))  # the checkout under test
SWEEP_ARGS = ["sweep", "--preset", "fig2", "--t-end", str(T), "--axis", "magnetic_force=1,2",
              "--observable", "energy_error"]
SIM_ARGS = ["simulate", "--preset", "fig2", "--t-end", str(T)]


@pytest.fixture(scope="module")
def grid():
    """A 2 x 2 fig2 sweep in which the two lanes at 0.44 m/s fail: their
    |energy_error| (1.37e-6, 1.55e-6) exceeds energy_tol, those at 0.1 m/s
    (6.5e-7, 6.6e-7) do not."""
    return jg.sweep(jg.presets.fig2(), {"magnetic_force": [0.0, 2.38], "velocity": [0.1, 0.44]},
                    ["peak_gauge_ptfe4", "energy_error"], T, energy_tol=1e-6, progress_meter=jg.NoProgressMeter())


@pytest.fixture(scope="module")
def grid_nc(grid, tmp_path_factory):
    """The sweep written once as .nc (to be damaged in copies)."""
    path = tmp_path_factory.mktemp("grid") / "s.nc"
    grid.save(path)
    return path


@pytest.fixture(scope="module")
def run():
    """A fig2 run with 2001 saves (every 0.1 us to 200 us)."""
    return jg.simulate(jg.presets.fig2(), T, save_every=1e-7)


def _no_work(monkeypatch):
    """Make the simulation and the sweep raise if they are ever called."""
    import jaxgran.integrate.simulate
    import jaxgran.workflows.sweep

    def ran(*args, **kwargs):
        raise AssertionError("the work started before --out was checked")

    monkeypatch.setattr(jaxgran.integrate.simulate, "simulate", ran)
    monkeypatch.setattr(jaxgran.workflows.sweep, "sweep", ran)


def _refusal(argv) -> str:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert isinstance(e.value.code, str), e.value.code  # a message, not a bare status
    return e.value.code


# ---- 16: a read-only directory ---------------------------------------------------------


def test_read_only_out_directory_is_refused_before_any_work(tmp_path, monkeypatch):
    """--out in a read-only directory (given, or the nearest existing ancestor
    of a missing one): `error: --out: ...` naming the path and the directory,
    before any simulation (the solve and the sweep raise if called), and
    nothing created there (no file, no temporary, no directory, no sidecar)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    real_access = os.access

    def access(path, mode, *args, **kwargs):  # as for a user other than root: ro is not writable
        if os.path.abspath(path) == str(ro) and mode & os.W_OK:
            return False
        return real_access(path, mode, *args, **kwargs)

    monkeypatch.setattr(os, "access", access)
    _no_work(monkeypatch)
    for argv in (SIM_ARGS, SWEEP_ARGS):
        for out in (ro / "out.nc", ro / "out.npz", ro / "new" / "deeper" / "out.nc"):
            msg = _refusal([*argv, "--out", str(out)])
            assert msg.startswith("error: --out: "), msg
            assert repr(str(out)) in msg and repr(str(ro)) in msg and "not a writable directory" in msg, msg
    assert os.listdir(ro) == [] and os.listdir(tmp_path) == ["ro"]


def _setpriv_runs() -> bool:
    """Whether setpriv is here and may drop capabilities from the bounding set
    (whether that binds is checked in the child itself)."""
    if shutil.which("setpriv") is None:
        return False
    probe = subprocess.run(["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--", "true"],
                           capture_output=True, check=False)
    return probe.returncode == 0


_READ_ONLY_CHILD = r"""
import json, os, sys
ro = sys.argv[1]
try:  # the directory really is read-only for this process
    open(os.path.join(ro, "probe"), "w").close()
    print(json.dumps({"binding": False}))
    sys.exit(0)
except PermissionError:
    pass
import jaxgran, jaxgran.integrate.simulate, jaxgran.workflows.sweep
def ran(*args, **kwargs):
    raise AssertionError("the work started before --out was checked")
jaxgran.integrate.simulate.simulate = jaxgran.workflows.sweep.sweep = ran
from jaxgran.cli import main
out = {"binding": True, "file": jaxgran.__file__, "access": os.access(ro, os.W_OK)}
for argv in json.loads(sys.argv[2]):
    try:
        out[argv[0]] = ["returned", main(argv)]
    except SystemExit as e:
        out[argv[0]] = ["exit", str(e.code)]
print(json.dumps(out))
"""


@pytest.mark.slow  # ~4 s: a fresh process imports JAX; the in-process test above is the default one
def test_read_only_out_directory_is_refused_under_real_permissions(tmp_path):
    """The same refusal where the read-only mode really binds: the CLI in a
    subprocess that has lost CAP_DAC_OVERRIDE (setpriv), with the solve and the
    sweep made to raise if called."""
    if not _setpriv_runs():
        pytest.skip("setpriv cannot drop CAP_DAC_OVERRIDE here")
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    argvs = [[*SIM_ARGS, "--out", str(ro / "run.nc")], [*SWEEP_ARGS, "--out", str(ro / "new" / "s.nc")]]
    env = dict(os.environ, PYTHONPATH=REPO, JAX_PLATFORMS="cpu")
    p = subprocess.run(["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--", sys.executable, "-c",
                        _READ_ONLY_CHILD, str(ro), json.dumps(argvs)], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=120, check=False)
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout.strip().splitlines()[-1])
    if not got["binding"]:
        pytest.skip("setpriv ran, but the read-only directory was still writable")
    assert got["file"] == jg.__file__ and got["access"] is False
    for argv in argvs:
        kind, msg = got[argv[0]]
        assert kind == "exit" and msg.startswith("error: --out: "), got
        assert repr(argv[-1]) in msg and repr(str(ro)) in msg and "not a writable directory" in msg, msg
    assert os.listdir(ro) == []


# ---- 17: an existing directory as --out of a sweep -------------------------------------


def test_existing_directory_as_sweep_out_is_refused_before_the_sweep(tmp_path, monkeypatch):
    """`jaxgran sweep --out DIR` where DIR exists: `error: --out: 'DIR' is a
    directory` before the sweep runs (it raises if called); the directory is
    left as it was and no checkpoint sidecar is made beside it."""
    _no_work(monkeypatch)
    for name in ("d.nc", "d.npz"):
        d = tmp_path / name
        d.mkdir()
        (d / "keep.txt").write_text("mine")
        msg = _refusal([*SWEEP_ARGS, "--out", str(d)])
        assert msg.startswith("error: --out: ") and repr(str(d)) in msg and "is a directory" in msg, msg
        assert os.listdir(d) == ["keep.txt"] and (d / "keep.txt").read_text() == "mine"
    assert sorted(os.listdir(tmp_path)) == ["d.nc", "d.npz"]  # no d.nc.jaxgran-chunks


# ---- 26: modes of written files ----------------------------------------------------------


def _mode(path) -> int:
    return os.stat(path).st_mode & 0o7777


def test_output_files_respect_the_umask_and_keep_their_mode(tmp_path, grid, run):
    """Under umask 022 a sweep .nc and .npz, a run .nc and .npz and a figure
    .png come out 0644 (mkstemp alone would give 0600). Overwriting keeps the
    mode of the file replaced: a 0644 file stays 0644 even under umask 077, a
    0640 file stays 0640 under umask 022. Each overwrite is a new file (a new
    inode, by the atomic rename), so the mode is kept, not left alone."""
    from jaxgran.plots.figures import sweep_map

    writers = {
        "sweep.nc": grid.save,
        "sweep.npz": grid.save,
        "run.nc": lambda p: save_solution(p, run),
        "run.npz": lambda p: save_solution(p, run),
        "map.png": lambda p: sweep_map(grid, p),
    }
    old = os.umask(0o022)
    try:
        for name, write in writers.items():
            path = tmp_path / name
            os.umask(0o022)
            write(path)
            assert _mode(path) == 0o644, (name, oct(_mode(path)))
            inode = os.stat(path).st_ino
            os.umask(0o077)
            write(path)
            assert os.stat(path).st_ino != inode, name
            assert _mode(path) == 0o644, (name, oct(_mode(path)))
            os.chmod(path, 0o640)
            os.umask(0o022)
            write(path)
            assert _mode(path) == 0o640, (name, oct(_mode(path)))
        assert sorted(os.listdir(tmp_path)) == sorted(writers)  # no temporaries left
        assert jg.load_sweep(tmp_path / "sweep.nc").result.tobytes() == grid.result.tobytes()
    finally:
        os.umask(old)


# ---- 28: a sweep as a labelled Dataset ---------------------------------------------------


def test_sweep_dataset_carries_axes_observables_flags_and_provenance(grid):
    """`SweepResult.to_xarray()`: the axes are coordinates (dimension
    coordinates of a product sweep) with their units in attrs; every observable
    and the failure flags (`result`, `failed`) are data variables, equal to
    the result's; the timings, the jaxgran version and the set-up are
    attributes that read back to the result's."""
    ds = grid.to_xarray()
    assert grid.failed.any() and not grid.failed.all()  # the flags below are not all one value
    for a in grid.axes:
        assert a in ds.coords and ds[a].dims == (a,) and ds[a].attrs["units"] == grid.units[a]
        assert ds[a].values.tobytes() == np.asarray(grid.coords[a]).tobytes()
    assert set(ds.data_vars) == {*grid.observables, "result", "failed"}
    for name, v in grid.observables.items():
        assert ds[name].dims == grid.axes and ds[name].attrs["units"] == grid.units[name]
        assert ds[name].values.tobytes() == np.asarray(v).tobytes()
    np.testing.assert_array_equal(ds["result"].values, grid.result)
    np.testing.assert_array_equal(ds["failed"].values.astype(bool), grid.failed)
    assert ds["result"].attrs["flag_meanings"].split()[int(grid.result.max())] == "energy_drift"
    timings = json.loads(ds.attrs["timings"])
    assert timings == grid.timings and timings["total_s"] > 0 and len(timings["chunks_s"]) >= 1
    meta = json.loads(ds.attrs["metadata"])
    assert ds.attrs["jaxgran_version"] == jg.__version__ == meta["jaxgran_version"]
    # the versions the numbers depend on, not only jaxgran's
    versions = json.loads(ds.attrs["versions"])
    assert versions == meta["versions"] and versions["jax"] == jax.__version__
    assert versions["diffrax"] == diffrax.__version__ and versions["numpy"] == np.__version__
    assert meta == grid.metadata and meta["setup"] == jg.io.scenario.describe(jg.presets.fig2())
    assert meta["t_end"] == T and meta["energy_tol"] == 1e-6


# ---- 32: large outputs are compressed ---------------------------------------------------


def test_a_run_of_thousands_of_saves_is_written_compressed(tmp_path, run):
    """A fig2 run with 2001 saves (4.26 MB of arrays) written as .nc: every
    numeric variable is stored zlib-compressed, and the file is at most 70 %
    of the raw bytes (measured: 2.60 MB, 61 %; uncompressed netCDF would be
    over 100 %). The values read back exactly."""
    import xarray as xr

    assert len(run.ts) == 2001
    raw = np.asarray(run.ts).nbytes + sum(np.asarray(x).nbytes for x in run.fields.values())
    path = tmp_path / "run.nc"
    save_solution(path, run)
    ratio = path.stat().st_size / raw
    assert ratio < 0.7, f"{path.stat().st_size} B on disk for {raw} B of arrays ({ratio:.0%})"
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        for name in run.fields:
            assert ds[name].encoding.get("zlib") is True, (name, ds[name].encoding)
            assert ds[name].values.tobytes() == np.asarray(run.fields[name]).tobytes(), name


# ---- 33: a sweep file opens without jaxgran ----------------------------------------------

_PLAIN_XARRAY = r"""
import importlib.util, json, sys
nc, out = sys.argv[1], sys.argv[2]
sys.path.extend(sys.argv[3:])  # the environment's packages, without its .pth files (jaxgran's editable hook)
assert importlib.util.find_spec("jaxgran") is None, importlib.util.find_spec("jaxgran")
try:
    import jaxgran
except ImportError:
    pass
else:
    raise SystemExit(f"jaxgran is importable here: {jaxgran.__file__}")
import numpy as np, xarray as xr
assert "jaxgran" not in sys.modules
with xr.open_dataset(nc) as ds:
    np.savez(out, **{k: ds[k].values for k in ds.variables})
    print(json.dumps({"dims": {k: list(ds[k].dims) for k in ds.variables},
                      "units": {k: ds[k].attrs.get("units") for k in ds.variables},
                      "attrs": {k: str(v) for k, v in ds.attrs.items()}}))
"""


def test_sweep_netcdf_opens_with_plain_xarray_without_jaxgran(tmp_path, grid, grid_nc):
    """A sweep .nc written by jaxgran opens with plain `xarray.open_dataset`
    (no engine named) in a process where `import jaxgran` fails (isolated
    mode, no site hooks, the checkout not on the path), and its variables
    there are bit for bit the sweep's, with their dimensions and units."""
    nc = grid_nc
    site = sorted({sysconfig.get_paths()[k] for k in ("purelib", "platlib")})
    p = subprocess.run([sys.executable, "-I", "-S", "-c", _PLAIN_XARRAY, str(nc), str(tmp_path / "read.npz"), *site],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120, check=False,
                       env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    with np.load(tmp_path / "read.npz") as read:
        for a in grid.axes:
            assert read[a].tobytes() == np.asarray(grid.coords[a]).tobytes(), a
            assert info["dims"][a] == [a] and info["units"][a] == grid.units[a]
        for k, v in grid.observables.items():
            assert read[k].dtype == np.asarray(v).dtype and read[k].tobytes() == np.asarray(v).tobytes(), k
            assert info["dims"][k] == list(grid.axes) and info["units"][k] == grid.units[k]
        np.testing.assert_array_equal(read["result"], grid.result)
        np.testing.assert_array_equal(read["failed"].astype(bool), grid.failed)
    assert info["attrs"]["format"] == "jaxgran-sweep-1" and json.loads(info["attrs"]["timings"]) == grid.timings


# ---- 44: damaged and foreign files -------------------------------------------------------


def _assert_clear(path, match):
    """load_sweep(path) raises a plain ValueError that names the file (not a
    JSONDecodeError, a KeyError or a TypeError), and `jaxgran plot` says so
    in one line."""
    with pytest.raises(Exception) as e:
        jg.load_sweep(path)
    assert type(e.value) is ValueError, f"{type(e.value).__name__}: {e.value}"
    assert str(e.value).startswith(f"{path}: ") and match in str(e.value), str(e.value)
    msg = _refusal(["plot", str(path), "--out", str(path) + ".png"])
    assert msg.startswith(f"error: {path}: ") and "\n" not in msg, msg
    assert not os.path.exists(str(path) + ".png")


@pytest.mark.parametrize("attr, value, match", [
    ("metadata", "{not json", "attribute 'metadata' is not valid JSON"),
    ("timings", '{"total_s": 1.0', "attribute 'timings' is not valid JSON"),
    ("metadata", "[1, 2]", "entry 'metadata' should be an object"),
    ("axes", "5", "entry 'axes' should be a list of names"),
    ("axes", "null", "entry 'axes' should be a list of names"),
    ("axes", None, "attribute 'axes' is missing"),
    ("observables", '["nope"]', "nope"),
    ("units", "[1]", "entry 'units' should be an object"),
    ("grid", "sideways", "entry 'grid' should be 'product' or 'zip'"),
    ("metadata", 5, "attribute 'metadata' is not valid JSON"),
])
def test_load_sweep_on_damaged_metadata_is_a_clear_error(tmp_path, grid_nc, attr, value, match):
    """A sweep .nc whose metadata attribute is damaged (not JSON, JSON of the
    wrong kind, missing, not text) or names a variable it lacks."""
    import xarray as xr

    with xr.open_dataset(grid_nc, engine="h5netcdf") as ds:
        ds = ds.load()
    if value is None:
        del ds.attrs[attr]
    else:
        ds.attrs[attr] = value
    path = tmp_path / "damaged.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    _assert_clear(path, match)


def test_load_sweep_on_a_foreign_or_broken_netcdf_is_a_clear_error(tmp_path, grid, grid_nc, run):
    """A netCDF file that jaxgran did not write, a jaxgran run (not a sweep)
    and a file that is not netCDF at all, each named .nc; the checks refuse
    none of a sound sweep file, which loads back exactly."""
    import xarray as xr

    back = jg.load_sweep(grid_nc)
    assert (back.axes, back.grid, back.units, back.timings, back.metadata) == (
        grid.axes, grid.grid, grid.units, grid.timings, grid.metadata)
    assert all(back.observables[k].tobytes() == v.tobytes() for k, v in grid.observables.items())
    assert back.result.tobytes() == grid.result.tobytes()

    foreign = tmp_path / "foreign.nc"
    xr.Dataset({"x": ("t", np.arange(3.0))}, attrs={"title": "someone else's"}).to_netcdf(foreign, engine="h5netcdf")
    with pytest.raises(Exception) as e:
        jg.load_sweep(foreign)
    assert type(e.value) is ValueError and str(e.value).startswith(f"{foreign}: not a jaxgran sweep"), e.value
    msg = _refusal(["plot", str(foreign), "--out", str(tmp_path / "f.png")])
    assert msg.startswith(f"error: {foreign}: ") and "not one written by jaxgran" in msg, msg
    run_nc = tmp_path / "run.nc"
    save_solution(run_nc, run)
    with pytest.raises(Exception) as e:
        jg.load_sweep(run_nc)
    assert type(e.value) is ValueError and "'jaxgran-run-1'" in str(e.value) and str(run_nc) in str(e.value)
    text = tmp_path / "text.nc"
    text.write_text("not netCDF")
    _assert_clear(text, "not a readable netCDF file")


def test_load_sweep_on_an_npz_with_incomplete_metadata_is_a_clear_error(tmp_path, grid):
    """The .npz counterpart: metadata that is valid JSON but lacks 'axes'
    gives a ValueError naming the file and the entry (it was a raw KeyError)."""
    grid.save(tmp_path / "s.npz")
    with np.load(tmp_path / "s.npz") as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays["metadata"]))
    del meta["axes"]
    arrays["metadata"] = np.asarray(json.dumps(meta))
    path = tmp_path / "damaged.npz"
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=f"^{path}: .*entry .axes. is missing"):
        jg.load_sweep(path)
