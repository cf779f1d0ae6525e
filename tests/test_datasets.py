"""Results as labelled data: sweeps and runs as xarray Datasets and netCDF4
files that round-trip exactly and open without jaxgran."""

import subprocess
import sys

import numpy as np
import pytest

import jaxgran as jg

T = 2e-4


@pytest.fixture(scope="module")
def grid():
    return jg.sweep(jg.presets.fig2(), {"magnetic_force": [0.0, 1.0, 2.38], "velocity": [0.3, 0.44]},
                    ["peak_gauge_ptfe4", "energy_error"], T, progress_meter=jg.NoProgressMeter())


def test_sweep_as_dataset(grid):
    ds = grid.to_xarray()
    assert ds["peak_gauge_ptfe4"].dims == ("magnetic_force", "velocity")
    assert ds["magnetic_force"].attrs["units"] == "N" and ds["velocity"].attrs["units"] == "m/s"
    assert ds["peak_gauge_ptfe4"].attrs["units"] == "N"
    np.testing.assert_array_equal(ds["peak_gauge_ptfe4"].sel(magnetic_force=2.38, velocity=0.44).values,
                                  grid.observables["peak_gauge_ptfe4"][2, 1])
    assert int(ds["failed"].sum()) == 0 and ds.attrs["jaxgran_version"] == jg.__version__
    again, _ = jg.io.scenario.from_dict(__import__("json").loads(ds.attrs["metadata"])["setup"])
    assert again.n_beads == 42


@pytest.mark.parametrize("axes, mode", [
    ({"magnetic_force": [0.0, 1.0, 2.38], "velocity": [0.3, 0.44]}, "product"),
    ({"magnetic_force": [0.0, 2.38], "velocity": [0.3, 0.44]}, "zip"),
    ({"steel.mass": np.stack([np.full(20, 4.5e-4), np.full(20, 4.0e-4)])}, "product"),
])
def test_netcdf_round_trip_is_exact(tmp_path, grid, axes, mode):
    res = grid if mode == "product" and "velocity" in axes else jg.sweep(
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


def test_cli_writes_netcdf(tmp_path):
    from jaxgran.cli import main

    out = tmp_path / "s.nc"
    assert main(["sweep", "--preset", "fig2", "--axis", "magnetic_force=1,2", "--observable", "energy_error",
                 "--t-end", str(T), "--out", str(out)]) == 0
    assert jg.load_sweep(out).shape == (2,)
    run = tmp_path / "run.nc"
    assert main(["simulate", "--preset", "fig1", "--t-end", str(T), "--out", str(run)]) == 0
    import xarray as xr

    with xr.open_dataset(run) as ds:
        assert ds.sizes["time"] == round(T / 1e-6) + 1 and ds.sizes["body"] == 43  # the preset saves every 1 us
