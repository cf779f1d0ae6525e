"""Turning a `Solution` into files and summaries."""

from __future__ import annotations

import os

import numpy as np

from .._version import __version__, versions
from .datasets import solution_dataset, sweep_dataset, write_netcdf
from ..model.energy import sides
from .files import write_npz
from .scenario import describe
from ..integrate.solution import FIELD_UNITS, Solution, result_message


def solution_metadata(sol: Solution, run: dict | None = None) -> dict:
    """Every parameter, the run options, the units and the version, as JSON."""
    return {
        "jaxgran_version": __version__, "versions": versions(),
        "setup": describe(sol.setup),
        "run": dict(run or {}),
        "dt": sol.dt,
        "n_steps": int(np.asarray(sol.n_steps)),
        "result": int(np.asarray(sol.result_code)),
        "result_message": result_message(sol.result_code),
        "input_energy": float(np.asarray(sol.input_energy)),
        "segment_energy_columns": list(sol.groups),
        "sides": {k: list(v) for k, v in sides(sol.setup).items()},
        "units": {k: FIELD_UNITS[k] for k in ("t", *sol.fields)} | {"input_energy": "J"},
        "conventions": (
            "bodies: 0 = striker, 1..N = beads from the impacted end; contact c joins bodies c and c+1, "
            "the last is the wall; displacements from the touching zero-field configuration, positive "
            "toward the wall; compression positive"
        ),
    }


def to_xarray(result, run: dict | None = None):
    """A run (`Solution`) or a sweep (`SweepResult`) as an `xarray.Dataset`:
    a run's dimensions are time, body, bead, contact and group, with units in
    attrs and `run` (its options) in the metadata; a sweep's are its axes
    (`jaxgran.io.datasets`).

    Example:
        ```python
        sol = jg.simulate(jg.presets.fig2(), 3e-4)
        ds = jg.io.to_xarray(sol)                  # labelled: time, body, bead, contact, group
        print(dict(ds.sizes))
        peak = ds["gauge"].max("time")             # the largest reading of each bead
        print(f"largest gauge reading {float(peak.max()):.2f} {ds['gauge'].attrs['units']}")
        ```
    """
    if isinstance(result, Solution):
        return solution_dataset(result, solution_metadata(result, run))
    if run is not None:
        raise ValueError("run= describes a single run's options; a sweep's are in its own metadata")
    return sweep_dataset(result)


def save_solution(path, sol: Solution, run: dict | None = None) -> None:
    """Write `sol` atomically: `.nc` as netCDF4 (an xarray Dataset with
    dimensions time, body, bead, contact and group, compressed), `.npz` as
    numpy arrays with a JSON `metadata` entry.

    Example:
        ```python
        import json

        sol = jg.simulate(jg.presets.fig2(), 3e-4, save_every=1e-6)
        jg.io.save_solution("run.npz", sol, run={"t_end": 3e-4, "save_every": 1e-6})   # or "run.nc"
        with np.load("run.npz") as f:
            meta = json.loads(str(f["metadata"]))   # parameters, run options, units, versions
            print(f["t"].shape, f["gauge"].shape, meta["units"]["gauge"], meta["run"])
        ```
    """
    path = str(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".nc":
        write_netcdf(path, solution_dataset(sol, solution_metadata(sol, run)))
    elif ext == ".npz":
        write_npz(path, {"t": sol.ts, **sol.fields}, solution_metadata(sol, run))
    else:
        raise ValueError(f"{path!r}: a run is written as .nc (netCDF4, labelled) or .npz (numpy + JSON); "
                         f"got extension {ext or '(none)'!r}")


def summary(sol: Solution) -> str:
    """A one-screen text summary: peak gauge forces, energy fractions, energy error.

    Example:
        ```python
        sol = jg.simulate(jg.presets.fig2(), 3e-4)
        print(jg.io.summary(sol))   # peak dynamic gauge forces (N), shares of E_in, max |energy_error|
        ```
    """
    lines = []
    setup = sol.setup
    t = np.asarray(sol.ts)
    lines.append(
        f"jaxgran {__version__}: {setup.n_beads} beads, t_end = {t[-1] * 1e6:.1f} us, dt = {sol.dt:.3g} s, "
        f"{int(np.asarray(sol.n_steps))} diffrax steps, result: {result_message(sol.result_code)}"
    )
    lines.append(f"input energy E_in = {float(np.asarray(sol.input_energy)):.4e} J")
    if "gauge" in sol.fields:
        g = np.asarray(sol.gauge)
        dyn = g - g[0]
        lines.append("peak gauge force (dynamic part = reading - static reading), per segment:")
        for name, bodies in setup.segment_bodies().items():
            cols = np.asarray(list(bodies)) - 1
            j = cols[np.argmax(dyn[:, cols].max(axis=0))]
            k = np.argmax(dyn[:, j])
            lines.append(
                f"  {name:>14}: {dyn[k, j]:9.4f} N at bead {j + 1} ({k and t[k] * 1e6:.1f} us); "
                f"static {g[0, j]:.4f} N"
            )
    if "peak_force" in sol.fields and setup.wall is not None:
        F = np.asarray(sol.peak_force)[-1, -1] - np.asarray(sol.contact_force)[0, -1] if "contact_force" in sol.fields \
            else None
        lines.append(f"peak wall force over every step: {np.asarray(sol.peak_force)[-1, -1]:.6g} N"
                     + ("" if F is None else f" (dynamic part {F:.6g} N)"))
    e_in = float(np.asarray(sol.input_energy))
    if "segment_energy" in sol.fields and e_in > 0:
        lines.append("energy fractions at t_end (exact partition, docs/physics.md; share of E_in):")
        for side, e in sol.side_energy().items():
            lines.append(f"  {side:>14}: {float(np.asarray(e)[-1]) / e_in:9.5f}")
    elif "segment_energy" in sol.fields:  # a drive does the work: no impact energy to share out
        lines.append("energy at t_end (exact partition, docs/physics.md; E_in = 0: a drive does the work), J:")
        for side, e in sol.side_energy().items():
            lines.append(f"  {side:>14}: {float(np.asarray(e)[-1]):9.4e}")
    if "energy_error" in sol.fields:
        lines.append(f"max |energy_error| = {np.max(np.abs(np.asarray(sol.energy_error))):.3e}")
    return "\n".join(lines)
