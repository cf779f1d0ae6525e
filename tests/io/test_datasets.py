"""`jaxgran.io.datasets`, results as labelled data: sweeps and runs as xarray
Datasets and netCDF4 files that round-trip exactly (bit for bit against the
result in memory), carry their axes, units, flags and provenance, are written
compressed, open with plain xarray in a process where jaxgran cannot be
imported, and a damaged or foreign file is refused with a message that names it."""

import json
import os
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


@pytest.fixture(scope="module")
def grid_3x2():
    return jg.sweep(jg.presets.fig2(), {"magnetic_force": [0.0, 1.0, 2.38], "velocity": [0.3, 0.44]},
                    ["peak_gauge_ptfe4", "energy_error"], T, progress_meter=jg.NoProgressMeter())


def test_sweep_as_dataset(grid_3x2):
    ds = grid_3x2.to_xarray()
    assert ds["peak_gauge_ptfe4"].dims == ("magnetic_force", "velocity")
    assert ds["magnetic_force"].attrs["units"] == "N" and ds["velocity"].attrs["units"] == "m/s"
    assert ds["peak_gauge_ptfe4"].attrs["units"] == "N"
    np.testing.assert_array_equal(ds["peak_gauge_ptfe4"].sel(magnetic_force=2.38, velocity=0.44).values,
                                  grid_3x2.observables["peak_gauge_ptfe4"][2, 1])
    assert int(ds["failed"].sum()) == 0 and ds.attrs["jaxgran_version"] == jg.__version__
    again, _ = jg.io.scenario.from_dict(__import__("json").loads(ds.attrs["metadata"])["setup"])
    assert again.n_beads == 42


@pytest.mark.parametrize("axes, mode", [
    ({"magnetic_force": [0.0, 1.0, 2.38], "velocity": [0.3, 0.44]}, "product"),
    ({"magnetic_force": [0.0, 2.38], "velocity": [0.3, 0.44]}, "zip"),
    ({"steel.mass": np.stack([np.full(20, 4.5e-4), np.full(20, 4.0e-4)])}, "product"),
])
def test_netcdf_round_trip_is_exact(tmp_path, grid_3x2, axes, mode):
    res = grid_3x2 if mode == "product" and "velocity" in axes else jg.sweep(
        jg.presets.fig2(), axes, ["peak_gauge_ptfe4", "energy_error"], T, grid=mode, progress_meter=jg.NoProgressMeter())
    path = tmp_path / "s.nc"
    res.save(path)
    back = jg.load_sweep(path)
    assert back.axes == res.axes and back.grid == res.grid and back.units == res.units
    assert back.metadata == res.metadata and back.timings == res.timings
    for a in res.axes:
        assert np.asarray(back.coords[a]).tobytes() == np.asarray(res.coords[a]).tobytes()
    for k in res.observables:
        assert back.observables[k].tobytes() == res.observables[k].tobytes()
    assert np.array_equal(back.result, res.result)


def test_run_as_dataset_and_file(tmp_path):
    sol = jg.simulate(jg.presets.fig2(), T, save_every=1e-6)
    ds = jg.io.to_xarray(sol)
    assert ds["u"].dims == ("time", "body") and ds["gauge"].dims == ("time", "bead")
    assert ds["contact_force"].dims == ("time", "contact") and ds["u"].attrs["units"] == "m"
    assert str(ds["body_label"].values[1]) == "magnet:1" and str(ds["contact_label"].values[-1]).endswith("|wall")
    bead = jg.presets.fig2().bead("ptfe", 4)
    np.testing.assert_array_equal(ds["gauge"].sel(bead=bead).values, np.asarray(sol.gauge_at(bead)))
    nc, npz = tmp_path / "run.nc", tmp_path / "run.npz"
    from jaxgran.io.results import save_solution

    save_solution(nc, sol)
    save_solution(npz, sol)
    assert nc.stat().st_size < npz.stat().st_size  # compressed
    # plain xarray, with jaxgran made unimportable in that process
    code = ("import sys; sys.modules['jaxgran'] = None; import xarray as xr; "
            f"ds = xr.open_dataset({str(nc)!r}); "
            "assert ds['u'].dims == ('time', 'body') and ds['u'].attrs['units'] == 'm'; "
            "assert ds.attrs['format'] == 'jaxgran-run-1'; print(float(ds['energy_error'].max()))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert float(p.stdout) == pytest.approx(float(np.max(np.asarray(sol.energy_error))), rel=1e-15)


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


def _refusal(argv) -> str:
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert isinstance(e.value.code, str), e.value.code  # a message, not a bare status
    return e.value.code


def test_every_field_of_a_damped_driven_run_is_written(tmp_path):
    """Each field of `FIELDS` has its dimensions in the netCDF file: a damped
    run saves elastic_force, a driven one drive_work, and the running maxima
    their per-contact columns (a field without them was a KeyError at the
    write, after the run)."""
    from helpers import damped_fig2

    from jaxgran.integrate.solution import FIELDS

    setup = damped_fig2("viscoelastic", 5e7)
    push = jg.Piston(0.3, ramp=2e-6)
    striker = jg.Striker(setup.striker.mass, 0.0, setup.striker.material)  # the piston moves it from rest
    setup = jg.Setup(striker, setup.segments, setup.wall, gravity=setup.gravity,
                     magnetic_force=setup.magnetic_force, interface=setup.interface, dissipation=setup.dissipation,
                     drives=(push,))
    sol = jg.simulate(setup, 2e-5, fields=FIELDS, energy_tol=None)
    save_solution(tmp_path / "run.nc", sol)
    import xarray as xr

    with xr.open_dataset(tmp_path / "run.nc", engine="h5netcdf") as ds:
        assert set(FIELDS) <= set(ds.data_vars)
        for name in FIELDS:
            assert ds[name].dims[0] == "time" and ds[name].attrs["units"]
            np.testing.assert_array_equal(ds[name].values, np.asarray(sol.fields[name]))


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
