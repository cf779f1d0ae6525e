"""Parameter sweeps: many lanes of one set-up in one compiled, vmapped program,
reduced to named observables inside it, chunked to a memory budget, sharded
over local devices and over processes (`jax.distributed`).

Three layers: `sweep` checks and converts (axes, observables, options); the
chunk driver runs jit(shard_map(vmap(core))) over lanes; the core (`_lane`)
solves one lane and reduces it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._version import __version__
from . import observables as obs_mod
from ._checks import check_time
from .batch import choose_dt_batch
from .chain import Setup
from .datasets import read_netcdf, sweep_dataset, sweep_fields, write_netcdf
from .io import read_npz, write_npz
from .params import check_distinct, lane, stack, validate
from .scenario import describe
from .solution import FIELDS, SUCCESS, Result, floats_per_save, result_code, result_message
from .solve import has_damping, make_config, solve_setup, wrap
from .solvers import DEFAULT_SOLVER, solver_name


# ---- result ----------------------------------------------------------------------


@dataclasses.dataclass
class SweepResult:
    """Reduced observables over a grid of parameters.

    Attributes:
        axes: axis names, in order.
        coords: {axis: values}; for mode "product" the grid is their outer
            product (arrays shaped by the axes' lengths), for "zip" one axis of lanes.
        mode: "product" or "zip".
        observables: {name: array on the grid}.
        result: integer `Result` code of each lane (0 = success); `failed` = result != 0.
        units: {name: SI unit} for axes and observables.
        timings: seconds spent (compile and run, per chunk).
        metadata: the base set-up, run options and version.
    """

    axes: tuple[str, ...]
    coords: dict
    mode: str
    observables: dict
    result: np.ndarray
    units: dict
    timings: dict
    metadata: dict

    @property
    def failed(self) -> np.ndarray:
        return self.result != SUCCESS

    @property
    def shape(self) -> tuple[int, ...]:
        return self.result.shape

    def lane_parameters(self) -> dict:
        """{axis: value of each lane on the grid} (arrays of `shape`)."""
        values, _ = _lane_values({a: np.asarray(self.coords[a]) for a in self.axes}, self.mode)
        return {a: v.reshape(self.shape + v.shape[1:]) for a, v in values.items()}

    def failures(self) -> list[dict]:
        """Parameters and result message of every failed lane."""
        params = self.lane_parameters()
        out = []
        for idx in zip(*np.nonzero(self.failed)):
            out.append({**{a: np.asarray(params[a][idx]).tolist() for a in self.axes},
                        "result": int(self.result[idx]), "message": result_message(self.result[idx])})
        return out

    def summary(self) -> str:
        n = self.result.size
        bad = int(self.failed.sum())
        lines = [f"sweep over {' x '.join(f'{a}[{len(self.coords[a])}]' for a in self.axes)} ({self.mode}): "
                 f"{n} lanes, {bad} failed, {self.timings.get('total_s', 0):.1f} s"]
        for name, v in self.observables.items():
            ok = np.asarray(v)[~self.failed]
            if ok.size:
                lines.append(f"  {name} [{self.units.get(name, '?')}]: min {ok.min():.4g}, max {ok.max():.4g}")
        for f in self.failures()[:10]:
            lines.append(f"  failed lane: {f}")
        return "\n".join(lines)

    def to_xarray(self):
        """The result as an `xarray.Dataset` (`jaxgran.datasets.sweep_dataset`)."""
        return sweep_dataset(self)

    def save(self, path) -> None:
        """Write the result atomically: `.nc` as netCDF4 (an xarray Dataset,
        compressed; opens with plain `xarray.open_dataset`), `.npz` as numpy
        arrays with a JSON `metadata` entry."""
        path = str(path)
        kind = _file_kind(path)
        if kind == "nc":
            write_netcdf(path, self.to_xarray())
            return
        arrays = {f"coord:{a}": np.asarray(self.coords[a]) for a in self.axes}
        arrays |= {f"obs:{k}": np.asarray(v) for k, v in self.observables.items()}
        arrays["result"] = np.asarray(self.result)
        meta = {"format": "jaxgran-sweep-1", "axes": list(self.axes), "mode": self.mode, "units": self.units,
                "timings": self.timings, "metadata": self.metadata, "observables": list(self.observables)}
        write_npz(path, arrays, meta)


def _file_kind(path: str) -> str:
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".nc", ".npz"):
        raise ValueError(f"{path!r}: sweep results are written as .nc (netCDF4, labelled) or .npz (numpy + JSON); "
                         f"got extension {ext or '(none)'!r}")
    return ext[1:]


def load_sweep(path) -> SweepResult:
    """Read a file written by `SweepResult.save` (.nc or .npz), exactly."""
    path = str(path)
    if _file_kind(path) == "nc":
        return sweep_from_dataset(read_netcdf(path), path)
    return sweep_from_npz(*read_npz(path), path)


def sweep_from_dataset(ds, path="dataset") -> SweepResult:
    """The `SweepResult` of a Dataset read from a jaxgran .nc file."""
    return SweepResult(**sweep_fields(ds, path))


def sweep_from_npz(arrays: dict, meta: dict, path="arrays") -> SweepResult:
    """The `SweepResult` of the arrays and metadata read from a jaxgran .npz file."""
    if meta.get("format") != "jaxgran-sweep-1":
        raise ValueError(f"{path}: not a jaxgran sweep file")
    axes = tuple(meta["axes"])
    return SweepResult(
        axes=axes,
        coords={a: arrays[f"coord:{a}"] for a in axes},
        mode=meta["mode"],
        observables={k: arrays[f"obs:{k}"] for k in meta["observables"]},
        result=arrays["result"],
        units=meta["units"],
        timings=meta["timings"],
        metadata=meta["metadata"],
    )


# ---- core: one lane -------------------------------------------------------------------


def _lane(setup: Setup, cfg, observables: tuple):
    """One lane: solve, reduce to the observables ({label: Observable}), and
    mark non-finite values as a failure of the lane."""
    sol = wrap(setup, cfg, *solve_setup(setup, cfg))
    code = result_code(sol.result)
    values = {label: jnp.asarray(o(sol), dtype=float) for label, o in observables}
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in values.values()]))
    code = jnp.where((code == SUCCESS) & ~finite, result_code(Result.nonfinite), code)
    return values, code


def _axis_values(param, values) -> np.ndarray:
    """An axis as a float array of shape (n,) or (n, count) for a whole per-bead array."""
    try:
        v = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"axis {param.name!r}: values must be numbers, got {values!r}") from None
    v = np.atleast_1d(v)
    size = param.entry.size if param.index is None and param.entry.spec.shape != "scalar" else None
    ok = v.ndim == 1 or (v.ndim == 2 and size is not None and v.shape[1] == size)
    if not ok or v.shape[0] == 0:
        want = "a non-empty 1-D array" + (f", or 2-D of shape (n, {size})" if size else "")
        raise ValueError(f"axis {param.name!r} must be {want}, got shape {v.shape}")
    return v


# ---- driver: chunks over devices --------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Plan:
    cfg: object
    observables: tuple
    n_devices: int


@functools.lru_cache(maxsize=32)
def _compiled(plan: _Plan, devices: tuple):
    """The compiled chunk program of a plan (bounded cache: a notebook that
    sweeps many observables does not keep every program alive)."""

    def run(stacked):
        return jax.vmap(lambda s: _lane(s, plan.cfg, plan.observables))(stacked)

    if len(devices) > 1:
        from jax.sharding import Mesh, PartitionSpec as P

        mesh = Mesh(np.asarray(devices), ("lanes",))
        run = jax.shard_map(run, mesh=mesh, in_specs=P("lanes"), out_specs=P("lanes"), check_vma=False)
    return eqx.filter_jit(run)


def _bytes_per_lane(setup: Setup, cfg) -> int:
    floats = cfg.n_saves * floats_per_save(setup, cfg.fields) + 20 * setup.n_bodies
    return 8 * floats * 3  # outputs, the observables' temporaries, and slack


def _progress(done: int, total: int, lanes: int, elapsed: float, stream=sys.stderr) -> None:
    width = 30
    fill = int(width * done / total)
    stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] chunk {done}/{total}, {lanes} lanes, {elapsed:.1f} s")
    if done == total:
        stream.write("\n")
    stream.flush()


def _lane_values(axes: dict, mode: str) -> tuple[dict, tuple[int, ...]]:
    """{axis: value of each lane (lanes first)} and the grid shape. An axis is
    (n,) or, for a whole per-bead array, (n, count)."""
    if mode == "product":
        grids = np.meshgrid(*[np.arange(len(v)) for v in axes.values()], indexing="ij")
        shape = grids[0].shape
        return {a: np.asarray(v)[g.ravel()] for (a, v), g in zip(axes.items(), grids)}, shape
    if mode == "zip":
        sizes = {len(v) for v in axes.values()}
        if len(sizes) != 1:
            raise ValueError(f"mode='zip' needs axes of one length, got {[len(v) for v in axes.values()]}")
        return dict(axes), (sizes.pop(),)
    raise ValueError(f"mode must be 'product' or 'zip', got {mode!r}")


def sweep(
    setup: Setup,
    axes: dict,
    observables=("reflected_fraction",),
    t_end: float = 1e-3,
    *,
    mode: str = "product",
    save_every: float = 1e-6,
    dt: float | None = None,
    solver=DEFAULT_SOLVER,
    chunk_size: int | None = None,
    memory_budget: float = 2e9,
    devices=None,
    progress: bool = True,
    energy_tol: float | None = 1e-3,
) -> SweepResult:
    """Sweep `setup` over parameter axes and reduce each lane to observables.

    Args:
        setup: the base set-up.
        axes: {parameter name: values} (names and units: `jaxgran.params`): 1-D,
            or 2-D (values, count) for a whole per-bead array such as `steel.mass`.
        observables: `Observable`s or registry names (`jaxgran.observables.REGISTRY`).
        t_end: end time, s.
        mode: "product" (outer product of the axes) or "zip" (lane i takes value i
            of every axis).
        save_every: save interval inside each lane, s (observables see these saves).
        dt: fixed step, s (default: the smallest any lane needs).
        solver: "pefrl" (default) or "verlet" (see `jaxgran.simulate`).
        chunk_size: lanes per compiled call (default: from `memory_budget`, bytes).
        devices: local devices to shard lanes over (default: all local devices).
        progress: print a progress bar per chunk (stderr).
        energy_tol: lanes whose |energy_error| exceeds it are flagged.

    Returns:
        A `SweepResult`; failed lanes are flagged in `result`, never dropped.
        Under `jax.distributed` every process computes a share of the lanes and
        returns the whole result.
    """
    t_start = time.time()
    validate(setup)
    t_end = check_time("t_end", t_end)
    if not axes:
        raise ValueError("axes must name at least one parameter")
    params = check_distinct(setup, list(axes))
    axes = {name: _axis_values(p, v) for p, (name, v) in zip(params, axes.items())}
    obs = obs_mod.resolve_many(observables)
    labels = [label for label, _ in obs]
    if len(set(labels)) != len(labels):
        raise ValueError(f"observable names must be unique, got {labels}")
    fields = tuple(f for f in FIELDS if any(f in o.fields for _, o in obs) or f == "energy_error")
    values, shape = _lane_values(axes, mode)
    n_lanes = int(np.prod(shape))

    stacked_all = stack(setup, values)
    obs_mod.check_covered(obs, stacked_all, t_end)
    if dt is None:
        dt = choose_dt_batch(stacked_all, solver=solver)
    cfg = make_config(lane(stacked_all, 0), t_end, save_every=save_every, fields=fields, dt=dt, solver=solver,
                      energy_tol=energy_tol, damped=has_damping(stacked_all))
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must name at least one device (default: all local devices)")
    if chunk_size is None and not (isinstance(memory_budget, (int, float)) and math.isfinite(memory_budget)
                                   and memory_budget > 0):
        raise ValueError(f"memory_budget must be a positive number of bytes, got {memory_budget!r}")
    n_dev = len(devices)
    if chunk_size is None:
        chunk_size = max(1, int(memory_budget // _bytes_per_lane(setup, cfg)))
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    n_proc, proc = jax.process_count(), jax.process_index()
    # this process's contiguous share of the lanes
    share = math.ceil(n_lanes / n_proc)
    mine = np.arange(proc * share, min((proc + 1) * share, n_lanes))
    chunk = min(chunk_size, max(len(mine), 1))
    chunk = n_dev * math.ceil(chunk / n_dev)
    plan = _Plan(cfg, tuple(obs), n_dev)
    fn = _compiled(plan, tuple(devices))

    local_vals = {label: np.empty(len(mine)) for label in labels}
    local_code = np.empty(len(mine), dtype=np.int64)
    chunk_times = []
    n_chunks = max(1, math.ceil(len(mine) / chunk))
    for c in range(n_chunks):
        t0 = time.time()
        idx = mine[c * chunk : (c + 1) * chunk]
        if idx.size == 0:
            break
        padded = np.concatenate([idx, np.full(chunk - idx.size, idx[-1])])
        part = jax.tree_util.tree_map(lambda x: x[padded], stacked_all)
        vals, code = fn(part)
        code = np.asarray(code)
        sl = slice(c * chunk, c * chunk + idx.size)
        for k in local_vals:
            local_vals[k][sl] = np.asarray(vals[k])[: idx.size]
        local_code[sl] = code[: idx.size]
        chunk_times.append(time.time() - t0)
        if progress and proc == 0:
            _progress(c + 1, n_chunks, chunk, time.time() - t_start)

    if n_proc > 1:
        from jax.experimental import multihost_utils

        pad = share - len(mine)
        gathered = multihost_utils.process_allgather(
            {"code": np.pad(local_code, (0, pad)), **{k: np.pad(v, (0, pad)) for k, v in local_vals.items()}}
        )
        code_all = np.asarray(gathered["code"]).reshape(-1)[:n_lanes]
        vals_all = {k: np.asarray(gathered[k]).reshape(-1)[:n_lanes] for k in local_vals}
    else:
        code_all, vals_all = local_code, local_vals

    units = {name: p.unit for p, name in zip(params, axes)} | {label: o.unit for label, o in obs}
    metadata = {
        "jaxgran_version": __version__,
        "setup": describe(setup),
        "t_end": t_end, "save_every": save_every, "dt": cfg.dt, "solver": solver_name(cfg.solver), "energy_tol": energy_tol,
        "fields": list(fields), "chunk_size": chunk, "devices": n_dev, "processes": n_proc,
    }
    timings = {"total_s": time.time() - t_start, "chunks_s": chunk_times,
               "first_chunk_s": chunk_times[0] if chunk_times else 0.0}
    result = SweepResult(
        axes=tuple(axes), coords={a: v for a, v in axes.items()}, mode=mode,
        observables={k: v.reshape(shape) for k, v in vals_all.items()},
        result=code_all.reshape(shape), units=units, timings=timings, metadata=metadata,
    )
    if progress and proc == 0 and result.failed.any():
        print(f"jaxgran.sweep: {int(result.failed.sum())} of {n_lanes} lanes failed; see SweepResult.failures()",
              file=sys.stderr)
    return result
