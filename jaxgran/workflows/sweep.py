"""Parameter sweeps: many lanes of one set-up in one compiled, vmapped program,
reduced to named observables inside it, chunked to a per-chunk memory bound, sharded
over local devices and over processes (`jax.distributed`).

Three layers: `sweep` checks and converts (axes, observables, options); the
chunk driver runs jit(shard_map(vmap(core))) over lanes; the core (`_lane`)
solves one lane and reduces it.

A sweep can keep its finished chunks in a checkpoint directory and resume from
them after a crash, a kill or a Ctrl-C (`jaxgran.workflows.checkpoint`; see
`sweep(checkpoint=..., resume=...)`).
"""

from __future__ import annotations

from typing import Unpack

import contextlib
import dataclasses
import functools
import math
import os
import sys
import time

import jax
import numpy as np

from .._version import __version__, versions
from ..observe import observables as obs_mod
from .._checks import as_floats
from ..model.chain import Setup
from ..integrate.estimate import MEMORY_LIMIT, estimate, lane_bytes
from ..io.datasets import check_sweep_entries, read_netcdf, sweep_dataset, sweep_fields, write_netcdf
from ..integrate.progress import NoProgressMeter, as_meter, metering
from ..io import datasets
from ..io.files import write_npz
from ..model.params import check_distinct, lane, stack, validate
from ..io.scenario import describe
from ..integrate.accuracy import PilotReport
from ..integrate.options import RunKeywords, RunOptions
from ..integrate.prepare import prepare
from ..integrate.solution import SUCCESS, floats_per_save, result_message
from ..integrate.solve import observe, over_lanes, value_pilot
from ..integrate.solvers import FIXED_STEP, solver_name
from .checkpoint import Checkpoint, checkpoint_chunks, fingerprint, remove_checkpoint


# ---- result ----------------------------------------------------------------------


@dataclasses.dataclass
class SweepResult:
    """Reduced observables over a grid of parameters.

    Attributes:
        axes: axis names, in order.
        coords: {axis: values}; for grid "product" the grid is their outer
            product (arrays shaped by the axes' lengths), for "zip" one axis of lanes.
        grid: "product" or "zip".
        observables: {name: array on the grid}.
        result: integer `Result` code of each lane (0 = success); `failed` = result != 0.
        units: {name: SI unit} for axes and observables.
        timings: seconds spent (compile and run, per chunk; `chunks_resumed`:
            how many chunks were read back from a checkpoint instead of run).
        metadata: the base set-up, run options and version.
        checkpoint: the checkpoint directory that holds this result's chunks,
            or None; `save` removes it once the file is written.

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        # a 3 x 2 grid over the preload (N) and the impact velocity (m/s)
        res = jg.sweep(setup, {"magnetic_force": [0.0, 1.5, 3.0], "velocity": [0.3, 0.44]},
                       [reflected, "peak_gauge_steel8"], t_end=3e-4, progress_meter=jg.NoProgressMeter())
        print("reflected share, rows F = 0, 1.5, 3 N, columns v = 0.3, 0.44 m/s:")
        print(np.round(res.observables[reflected.name], 3))
        print(f"peak dynamic gauge, 8th steel bead: {res.observables['peak_gauge_steel8'].max():.2f}",
              res.units["peak_gauge_steel8"])
        res.save("preload.npz")  # or .nc (netCDF, an xarray Dataset); read back with jg.load_sweep
        assert res.shape == (3, 2) and res.failures() == []
        ```
    """

    axes: tuple[str, ...]
    coords: dict
    grid: str
    observables: dict
    result: np.ndarray
    units: dict
    timings: dict
    metadata: dict
    checkpoint: str | None = dataclasses.field(default=None, repr=False, compare=False)

    @property
    def failed(self) -> np.ndarray:
        return self.result != SUCCESS

    @property
    def pilot(self):
        """The accuracy pilot's report (`jaxgran.integrate.accuracy.PilotReport`),
        or None: what `metadata["accuracy"]` keeps."""
        report = self.metadata.get("accuracy")
        return None if report is None else PilotReport.from_dict(report)

    @property
    def shape(self) -> tuple[int, ...]:
        return self.result.shape

    def lane_parameters(self) -> dict:
        """{axis: value of each lane on the grid} (arrays of `shape`)."""
        values, _ = _lane_values({a: np.asarray(self.coords[a]) for a in self.axes}, self.grid)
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
        lines = [f"sweep over {' x '.join(f'{a}[{len(self.coords[a])}]' for a in self.axes)} ({self.grid}): "
                 f"{n} lanes, {bad} failed, {self.timings.get('total_s', 0):.1f} s"]
        for name, v in self.observables.items():
            ok = np.asarray(v)[~self.failed]
            if ok.size:
                lines.append(f"  {name} [{self.units.get(name, '?')}]: min {ok.min():.4g}, max {ok.max():.4g}")
        for f in self.failures()[:10]:
            lines.append(f"  failed lane: {f}")
        return "\n".join(lines)

    def to_xarray(self):
        """The result as an `xarray.Dataset` (`jaxgran.io.datasets.sweep_dataset`)."""
        return sweep_dataset(self)

    def save(self, path) -> None:
        """Write the result atomically: `.nc` as netCDF4 (an xarray Dataset,
        compressed; opens with plain `xarray.open_dataset`), `.npz` as numpy
        arrays with a JSON `metadata` entry. Then remove the checkpoint
        directory of the sweep, if any: the file now holds all it held."""
        self._write(str(path))
        if self.checkpoint is not None:
            remove_checkpoint(self.checkpoint)
            self.checkpoint = None

    def _write(self, path: str) -> None:
        kind = _file_kind(path)
        if kind == "nc":
            write_netcdf(path, self.to_xarray())
            return
        arrays = {f"coord:{a}": np.asarray(self.coords[a]) for a in self.axes}
        arrays |= {f"obs:{k}": np.asarray(v) for k, v in self.observables.items()}
        arrays["result"] = np.asarray(self.result)
        meta = {"format": "jaxgran-sweep-1", "axes": list(self.axes), "grid": self.grid, "units": self.units,
                "timings": self.timings, "metadata": self.metadata, "observables": list(self.observables)}
        write_npz(path, arrays, meta)


def _file_kind(path: str) -> str:
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".nc", ".npz"):
        raise ValueError(f"{path!r}: sweep results are written as .nc (netCDF4, labelled) or .npz (numpy + JSON); "
                         f"got extension {ext or '(none)'!r}")
    return ext[1:]


def load_sweep(path) -> SweepResult:
    """Read a file written by `SweepResult.save` (.nc or .npz), exactly.

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        res = jg.sweep(setup, {"magnetic_force": [0.0, 1.5, 3.0], "velocity": [0.3, 0.44]},
                       [reflected, "peak_gauge_steel8"], t_end=3e-4, progress_meter=jg.NoProgressMeter())
        res.save("preload.nc")  # netCDF4; .npz works the same way
        back = jg.load_sweep("preload.nc")
        assert np.array_equal(back.observables[reflected.name], res.observables[reflected.name])  # exactly
        print(back.axes, back.coords["magnetic_force"], back.units["magnetic_force"], back.metadata["dt"], "s")
        ```
    """
    path = str(path)
    if _file_kind(path) == "nc":
        return sweep_from_dataset(read_netcdf(path), path)
    return sweep_from_npz(*datasets.read_npz(path, "a jaxgran sweep file"), path)


def sweep_from_dataset(ds, path="dataset") -> SweepResult:
    """The `SweepResult` of a Dataset read from a jaxgran .nc file."""
    return SweepResult(**sweep_fields(ds, path))


def sweep_from_npz(arrays: dict, meta: dict, path="arrays") -> SweepResult:
    """The `SweepResult` of the arrays and metadata read from a jaxgran .npz file."""
    if meta.get("format") != "jaxgran-sweep-1":
        raise ValueError(f"{path}: not a jaxgran sweep file")
    meta = check_sweep_entries(meta, str(path))
    axes = tuple(meta["axes"])
    try:
        return SweepResult(
            axes=axes,
            coords={a: arrays[f"coord:{a}"] for a in axes},
            grid=meta["grid"],
            observables={k: arrays[f"obs:{k}"] for k in meta["observables"]},
            result=arrays["result"],
            units=meta["units"],
            timings=meta["timings"],
            metadata=meta["metadata"],
        )
    except KeyError as e:
        raise ValueError(f"{path}: a jaxgran sweep file with missing or damaged entries (array {e} is missing)") \
            from None


# ---- core: one lane -------------------------------------------------------------------


def _axis_values(param, values) -> np.ndarray:
    """An axis as a float array of shape (n,) or (n, count) for a whole per-bead array."""
    try:
        v = np.asarray(as_floats(f"axis {param.name!r}: values", values))
    except (TypeError, ValueError):
        raise ValueError(f"axis {param.name!r}: values must be numbers (SI units), got {values!r}") from None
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
        return jax.vmap(lambda s: observe(s, plan.cfg, plan.observables))(stacked)

    return over_lanes(run, devices)


def _bytes_per_lane(setup: Setup, cfg) -> int:
    # reduced in the loop, a lane holds one save's fields (the sample being
    # folded in) instead of all of them
    saves = 1 if cfg.in_loop else cfg.n_saves
    floats = saves * floats_per_save(setup, cfg.fields) + 20 * setup.n_bodies
    return 8 * floats * 3  # outputs, the observables' temporaries, and slack


# Work of one default chunk on one device, in body-force evaluations (lanes x
# steps x force evaluations per step x bodies). On a CPU core one costs ~5 ns
# (fig2, PEFRL, measured), so a chunk takes ~1 s and the progress bar moves that
# often (a 1024-lane, 1 ms fig2 sweep on 2 devices: 3 chunks, where 4e8 gave one
# and the bar jumped from 0 to done; 342-lane chunks ran as fast as 1024-lane
# ones, 2.36-2.60 s against 2.54-2.75 s); GPUs and TPUs need wide batches to be
# busy, so they get far more.
_CHUNK_WORK = {"cpu": 1.5e8}
_CHUNK_WORK_ACCELERATOR = 2e10

#: Bytes one chunk of a sweep may use by default (`sweep(chunk_memory=)`, `--chunk-memory`).
CHUNK_MEMORY = 2e9
_FORCE_EVALS = {"verlet": 1, "pefrl": 4, "tsit5": 6, "dopri5": 6, "dopri8": 12}


def _default_chunk(setup: Setup, cfg, n_lanes: int, n_dev: int, chunk_memory: float, platform: str) -> int:
    """Lanes per chunk when `chunk_size` is not given: at most `chunk_memory`
    bytes and about one second of work per device (see `_CHUNK_WORK`), then
    evened out over the chunks so that the last one is not mostly padding.
    A function of the inputs alone (never of timings or free memory), so a
    resumed sweep cuts its lanes into the same chunks."""
    by_memory = max(1, int(chunk_memory // _bytes_per_lane(setup, cfg)))
    steps = max(1, math.ceil(cfg.t_end / cfg.dt * (1 - 1e-9)))
    per_lane = steps * _FORCE_EVALS.get(cfg.solver, 6) * setup.n_bodies
    by_work = n_dev * max(1, int(_CHUNK_WORK.get(platform, _CHUNK_WORK_ACCELERATOR) // per_lane))
    cap = min(by_memory, by_work)
    n = max(n_lanes, 1)
    return math.ceil(n / math.ceil(n / cap))


def _progress_desc(devices) -> str:
    """The bar's label, short enough for an 80-column bar: the devices the lanes
    are sharded over ('sweep on 2 cpus'), and the cores when one CPU device
    leaves some idle ('sweep on 1 of 2 cpus': see `jaxgran.use_cpu_devices`)."""
    from ..integrate.devices import usable_cores

    n, kind = len(devices), devices[0].platform
    cores = usable_cores() if kind == "cpu" and n == 1 else 1
    return f"sweep on {n}{f' of {cores}' if cores > 1 else ''} {kind}{'s' * (max(n, cores) > 1)}"


def _in_loop(in_loop, observables, solver) -> bool:
    """`sweep(in_loop=...)` resolved against the observables and the solver."""
    if in_loop is not None and not isinstance(in_loop, (bool, np.bool_)):
        raise TypeError(f"in_loop must be True, False or None, got {in_loop!r}")
    frames = [label for label, o in observables if not o.reducible]
    fixed = solver_name(solver) in FIXED_STEP
    if in_loop and (frames or not fixed):
        why = (f"the observables {frames} read the whole trace" if frames else
               f"solver {solver_name(solver)!r} is adaptive (the reductions need fixed steps)")
        raise ValueError(f"in_loop=True: {why}; use in_loop=None or False to reduce on saved frames")
    return bool(in_loop) if in_loop is not None else not frames and fixed


def _lane_values(axes: dict, grid: str) -> tuple[dict, tuple[int, ...]]:
    """{axis: value of each lane (lanes first)} and the grid shape. An axis is
    (n,) or, for a whole per-bead array, (n, count)."""
    if grid == "product":
        grids = np.meshgrid(*[np.arange(len(v)) for v in axes.values()], indexing="ij")
        shape = grids[0].shape
        return {a: np.asarray(v)[g.ravel()] for (a, v), g in zip(axes.items(), grids)}, shape
    if grid == "zip":
        sizes = {len(v) for v in axes.values()}
        if len(sizes) != 1:
            raise ValueError(f"grid='zip' needs axes of one length, got {[len(v) for v in axes.values()]}")
        return dict(axes), (sizes.pop(),)
    raise ValueError(f"grid must be 'product' or 'zip', got {grid!r}")


def sweep(
    setup: Setup,
    axes: dict,
    observables=("reflected_fraction",),
    t_end: float | None = None,
    *,
    grid: str = "product",
    chunk_size: int | None = None,
    chunk_memory: float = CHUNK_MEMORY,
    devices=None,
    progress_meter=None,
    in_loop: bool | None = None,
    checkpoint=None,
    resume: bool = False,
    options: RunOptions | None = None,
    **run: Unpack[RunKeywords],
) -> SweepResult:
    """Sweep `setup` over parameter axes and reduce each lane to observables.

    Args:
        setup: the base set-up.
        axes: {parameter name: values} (names and units: `jaxgran.model.params`): 1-D,
            or 2-D (values, count) for a whole per-bead array such as `steel.mass`.
        observables: `Observable`s or registry names (`jaxgran.observe.observables.REGISTRY`).
        t_end: end time, s (default 1 ms; or `options.t_end`).
        grid: "product" (outer product of the axes) or "zip" (lane i takes value i
            of every axis).
        options: a `jaxgran.RunOptions`, or None.
        **run: the run options (`jaxgran.RunOptions`), as one object or
            as keywords: save_every (inside each lane, s; the observables see
            these saves; default 1 us), dt (default: the smallest any lane
            needs, or the pilot's with `accuracy`), solver ("pefrl", the
            default, or "verlet"; see `jaxgran.simulate`), energy_tol (lanes
            whose |energy_error| exceeds it are flagged), accuracy (an absolute
            tolerance on every observable, in its unit, or a `jaxgran.Accuracy`:
            the step is the largest that a short pilot on a few lanes spanning
            the sweep, the extremes of each axis, the stiffest lane and evenly
            spaced ones, estimates to meet it (`jaxgran.integrate.accuracy`);
            the pilot's report is in `metadata["accuracy"]`; not with `dt`).
        chunk_size: lanes per compiled call. Default: at most `chunk_memory`
            bytes and about 1 s of work per device on a CPU (much more on GPUs),
            evened out over the chunks; a function of the inputs only, never of
            timings, so the same inputs always give the same chunks (and bits).
        chunk_memory: bytes of ONE CHUNK's working memory (its lanes' saved
            fields, the observables' temporaries and slack), which sets the
            default chunk size; not the memory of the whole sweep. Besides the
            chunk in flight, the sweep holds the stacked set-up of every lane
            for its whole run (8 bytes per parameter value per lane: 544 B a
            lane for fig2; refused beyond `jaxgran.integrate.estimate.MEMORY_LIMIT`, 4 GB),
            the lanes' axis values and the results (8 bytes per observable per
            lane), and the temporaries of building and checking the stack
            (a few times its size, briefly). A large sweep prints its estimate
            first.
        devices: local devices to shard lanes over (default: all local devices).
        progress_meter: a `jaxgran.integrate.progress` meter in lanes, moved
            once per chunk (hence the ~1 s default chunks: a meter that moved
            within a chunk would need a host callback inside the compiled time
            loop, which costs every step). Default (`AutoProgressMeter`): a bar
            where stderr is a terminal or in a notebook, nothing in pipes and logs.
        in_loop: reduce the observables as the integration runs, at the same
            save times, instead of saving every field at every save and
            reducing the frames after (`jaxgran.integrate.solve.solve_reduced`): a lane
            then holds no frames, so the default chunks can be larger. The
            values agree with the frames' to rounding (1e-12). None (default):
            in the loop when every observable is reducible
            (`Observable.reducible`) and the solver is a fixed-step one, else
            on frames (a sweep with one observable that needs the whole trace
            runs all of them on frames); True: in the loop, refused otherwise;
            False: on frames. `metadata["reduction"]` says which ran.
        checkpoint: a directory that keeps every finished chunk (written
            atomically: a crash, a kill -9 or a Ctrl-C loses at most the chunk
            in flight), with a manifest holding a fingerprint of the inputs (the
            set-up, the axes' values, the observables' names, the run options,
            the chunking, the devices and the versions). It is kept when `sweep`
            returns and removed by `SweepResult.save` once the file is written
            (or by `remove_checkpoint`). None (default): no checkpoint.
        resume: with `checkpoint`, skip the chunks it holds; the result is then
            bit-identical to an uninterrupted run (only `timings` differ). A
            checkpoint of different inputs is refused, naming what differs, and
            so is one of the same inputs without `resume=True`: either holds
            finished work, which is never silently discarded or reused.
            `resume=True` with no checkpoint yet runs the whole sweep.

    Returns:
        A `SweepResult`; failed lanes are flagged in `result`, never dropped.
        Under `jax.distributed` every process computes a share of the lanes and
        returns the whole result (with a checkpoint, each process writes the
        chunks of its share, named by their global lanes, and process 0 the
        manifest; save the result from process 0).

    Example:
        ```python
        setup = jg.presets.fig2()
        # the steel-side (reflected) share of the input energy, averaged over 200-300 us
        reflected = jg.EnergyFraction("near", window=(2e-4, 3e-4))
        # a 3 x 2 grid of preloads (N) and impact velocities (m/s): 6 lanes in one compiled, vmapped program
        res = jg.sweep(setup, {"magnetic_force": [0.0, 1.5, 3.0], "velocity": [0.3, 0.44]},
                       [reflected, "peak_gauge_steel8"], t_end=3e-4, progress_meter=jg.NoProgressMeter())
        print(res.summary())  # each observable's range, with its unit
        assert res.shape == (3, 2) and not res.failed.any()
        ```
    """
    t_start = time.time()
    validate(setup)
    opts = RunOptions.of(options, **run, **({} if t_end is None else {"t_end": t_end}))
    opts = opts.with_defaults(t_end=1e-3, save_every=1e-6)
    if not axes:
        raise ValueError("axes must name at least one parameter")
    params = check_distinct(setup, list(axes))
    axes = {name: _axis_values(p, v) for p, (name, v) in zip(params, axes.items())}
    obs = obs_mod.resolve_many(observables)
    labels = [label for label, _ in obs]
    in_loop = _in_loop(in_loop, obs, opts.solver)
    if chunk_size is None and not (isinstance(chunk_memory, (int, float)) and math.isfinite(chunk_memory)
                                   and chunk_memory > 0):
        raise ValueError(f"chunk_memory must be a positive number of bytes, got {chunk_memory!r}")
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer))
                                   or chunk_size < 1):
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    if resume and checkpoint is None:
        raise ValueError("resume=True needs checkpoint= (the directory of the finished chunks)")
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise ValueError("devices must name at least one device (default: all local devices)")
    # the lanes' values and the stacked set-up of every lane are built here and
    # held for the whole sweep (chunk_memory bounds one chunk, not this):
    # refuse them beyond the limit, before building either
    n_lanes = math.prod(len(v) for v in axes.values()) if grid == "product" else len(next(iter(axes.values())))
    setup_bytes = n_lanes * lane_bytes(setup)
    held = setup_bytes + n_lanes * 8 * sum(int(np.prod(v.shape[1:])) for v in axes.values())
    if held > MEMORY_LIMIT:
        raise ValueError(f"the stacked set-up of {n_lanes:,} lanes would take {held / 1e9:.3g} GB, more than "
                         f"the limit of {MEMORY_LIMIT / 1e9:.3g} GB (jaxgran.integrate.estimate.MEMORY_LIMIT): use fewer "
                         "lanes per sweep (split the axes) or raise the limit to go beyond")
    values, shape = _lane_values(axes, grid)
    n_lanes = int(np.prod(shape))
    stacked_all = stack(setup, values)
    obs_mod.check_covered(obs, stacked_all, opts.t_end, opts.save_every)
    quantities = [o for _, o in obs]
    prep = prepare(stacked_all, quantities, options=opts, in_loop=in_loop,
                   pilot=lambda pcfg: value_pilot(stacked_all, obs, pcfg, opts.accuracy, devices=devices))
    cfg, pilot = prep.cfg, prep.pilot
    est = estimate(lane(stacked_all, 0), cfg, n_lanes, outputs_per_lane=len(labels) + 1)
    if est.large and jax.process_index() == 0:
        print(f"jaxgran.sweep: large sweep: {est}; the stacked set-up holds {setup_bytes / 1e6:.3g} MB",
              file=sys.stderr)
    n_dev = len(devices)
    platform = devices[0].platform
    n_proc, proc = jax.process_count(), jax.process_index()
    # this process's contiguous share of the lanes
    share = math.ceil(n_lanes / n_proc)
    mine = np.arange(proc * share, min((proc + 1) * share, n_lanes))
    # the chunking follows from the share, not from this process's lanes, so that
    # every process (and every resume) cuts the same chunks and has the same fingerprint
    if chunk_size is None:
        chunk_size = _default_chunk(setup, cfg, share, n_dev, chunk_memory, platform)
    chunk = min(chunk_size, max(share, 1))
    chunk = n_dev * math.ceil(chunk / n_dev)
    n_chunks = math.ceil(len(mine) / chunk)
    bounds = [(int(mine[c * chunk]), int(mine[min((c + 1) * chunk, len(mine)) - 1]) + 1) for c in range(n_chunks)]

    ckpt = None
    try:
        if checkpoint is not None:
            fp = fingerprint(setup, axes, grid, labels, cfg, chunk, n_dev, n_proc, platform)
            ckpt = Checkpoint(checkpoint, fp, bool(resume), proc, n_proc)
            ckpt.open()  # refusals come here, before any compiling
        if ckpt is not None and n_proc > 1:
            from jax.experimental import multihost_utils

            # every process has checked the directory before process 0 writes to it
            multihost_utils.sync_global_devices("jaxgran.sweep checkpoint")
        if ckpt is not None and proc == 0:
            ckpt.write_manifest(sum(math.ceil(min(share, n_lanes - p * share) / chunk)
                                    for p in range(n_proc) if p * share < n_lanes), n_lanes)

        local_vals = {label: np.empty(len(mine)) for label in labels}
        local_code = np.empty(len(mine), dtype=np.int64)
        chunk_times = [0.0] * n_chunks
        todo = []
        for c, (start, stop) in enumerate(bounds):
            got = None if ckpt is None or not resume else ckpt.load(start, stop, labels)
            if got is None:
                todo.append(c)
                continue
            sl = slice(c * chunk, c * chunk + stop - start)
            for k in labels:
                local_vals[k][sl] = got[0][k]
            local_code[sl] = got[1]
            chunk_times[c] = got[2]
        n_resumed = n_chunks - len(todo)

        meter = as_meter(progress_meter) if proc == 0 else as_meter(NoProgressMeter())
        done = len(mine) - sum(bounds[c][1] - bounds[c][0] for c in todo)
        with metering(meter, len(mine), _progress_desc(devices), "lane", done) as progress:
            if todo:
                fn = _compiled(_Plan(cfg, tuple(obs), n_dev), tuple(devices))
                # the lanes on the host, so that cutting a chunk is a numpy copy, not one
                # dispatched JAX gather per leaf (~30 ms a chunk for fig2, serial to the devices)
                host = jax.tree_util.tree_map(np.asarray, stacked_all)
                progress.step(done, "compiling")  # the first chunk waits for XLA
            for i, c in enumerate(todo):
                t0 = time.time()
                start, stop = bounds[c]
                idx = mine[c * chunk : c * chunk + stop - start]
                padded = np.concatenate([idx, np.full(chunk - idx.size, idx[-1])])
                part = jax.tree_util.tree_map(lambda x: x[padded], host)
                vals, code = fn(part)
                # the types of the result's arrays, so that a chunk read back is the same bits
                code = np.asarray(code, dtype=np.int64)[: idx.size]
                vals = {k: np.asarray(vals[k], dtype=np.float64)[: idx.size] for k in labels}
                sl = slice(c * chunk, c * chunk + idx.size)
                for k in labels:
                    local_vals[k][sl] = vals[k]
                local_code[sl] = code
                chunk_times[c] = time.time() - t0
                if ckpt is not None:
                    ckpt.save(start, stop, vals, code, chunk_times[c])
                done += idx.size
                progress.step(done, f"chunk {n_resumed + i + 1}/{n_chunks}")
    except BaseException:
        if ckpt is not None and ckpt.opened and n_proc == 1 and checkpoint_chunks(ckpt.dir) == 0:
            ckpt.close()  # stopped before any chunk finished: nothing to keep
            remove_checkpoint(ckpt.dir)
            if ckpt.created:
                with contextlib.suppress(OSError):
                    os.rmdir(ckpt.dir)
        raise
    finally:
        if ckpt is not None:
            ckpt.close()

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
        "jaxgran_version": __version__, "versions": versions(),
        "setup": describe(setup),
        "t_end": cfg.t_end, "save_every": cfg.save_every, "dt": cfg.dt, "solver": cfg.solver,
        "energy_tol": cfg.energy_tol, "fields": list(cfg.fields), "chunk_size": chunk, "devices": n_dev, "processes": n_proc,
        "reduction": "in-loop" if cfg.in_loop else "frames",
    }
    if pilot is not None:
        metadata["accuracy"] = pilot.as_dict()
    timings = {"total_s": time.time() - t_start, "chunks_s": chunk_times,
               "first_chunk_s": chunk_times[0] if chunk_times else 0.0, "chunks_resumed": n_resumed}
    result = SweepResult(
        axes=tuple(axes), coords={a: v for a, v in axes.items()}, grid=grid,
        observables={k: v.reshape(shape) for k, v in vals_all.items()},
        result=code_all.reshape(shape), units=units, timings=timings, metadata=metadata,
        checkpoint=None if ckpt is None else ckpt.dir,
    )
    if proc == 0 and result.failed.any():
        print(f"jaxgran.sweep: {int(result.failed.sum())} of {n_lanes} lanes failed; see SweepResult.failures()",
              file=sys.stderr)
    return result
