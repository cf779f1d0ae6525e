"""A sweep's checkpoint: its finished chunks on disk, so that a crash, a kill
or a Ctrl-C loses at most the chunk in flight and `sweep(resume=True)`
(`jaxgran sweep --resume`) runs only the rest, bit-identical to an
uninterrupted run.

A checkpoint directory (`OUT.jaxgran-chunks` beside a command line's output)
holds
    manifest.json                the inputs' fingerprint and digest, written before the first chunk
    lanes-START-STOP.npz         one per finished chunk (global lanes START..STOP-1): its observables,
                                 result codes and run time, exactly as the in-memory run holds them
    lock                         flock'ed while a sweep uses the directory
Every file is written atomically (`jaxgran.io.files`), so a kill -9 loses at
most the chunk in flight. A checkpoint of different inputs is refused, naming
what differs; one of the same inputs without `resume` is refused too: either
holds finished work, which is never silently discarded or reused.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import sys
import time

import jax
import numpy as np

from .._version import __version__
from ..io.datasets import read_npz, read_text
from ..io.files import LockedError, lock_file, write_json, write_npz
from ..io.scenario import to_dict

CHECKPOINT_SUFFIX = ".jaxgran-chunks"
_MANIFEST = "manifest.json"
_LOCK = "lock"
_MANIFEST_FORMAT = "jaxgran-sweep-checkpoint-1"
_CHUNK_FORMAT = "jaxgran-sweep-chunk-1"
_MANIFEST_EXPECTED = f"the JSON manifest of a jaxgran sweep checkpoint (format {_MANIFEST_FORMAT!r})"
_CHUNK_EXPECTED = f"a chunk of a jaxgran sweep checkpoint (an .npz, format {_CHUNK_FORMAT!r})"
_MAX_MANIFEST_BYTES = 256 << 20  # a fingerprint holds the set-up: a million beads' lists fit


def default_checkpoint(out) -> str:
    """The checkpoint directory of a sweep written to `out`: `OUT.jaxgran-chunks`, beside it."""
    return os.fspath(out) + CHECKPOINT_SUFFIX


def _chunk_name(start: int, stop: int) -> str:
    return f"lanes-{start:09d}-{stop:09d}.npz"


def _is_chunk(name: str) -> bool:
    return name.startswith("lanes-") and name.endswith(".npz")


def _is_ours(name: str) -> bool:
    """A file a checkpoint directory may hold: ours, or a temporary of ours."""
    return (name in (_MANIFEST, _LOCK) or name.startswith(_LOCK + "-") or _is_chunk(name)
            or (name.startswith(".") and ".jaxgran-tmp-" in name))


def read_manifest(path) -> dict:
    """A checkpoint's manifest, read in a bounded way; a ValueError naming the
    file and saying what it is if it is empty, binary, too large, not JSON, not
    an object or not a manifest's format."""
    text = read_text(path, _MANIFEST_EXPECTED, _MAX_MANIFEST_BYTES, what="JSON text")
    try:
        manifest = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e}); expected {_MANIFEST_EXPECTED}") from None
    if not isinstance(manifest, dict):
        raise ValueError(f"{path}: JSON {type(manifest).__name__}, not an object; expected {_MANIFEST_EXPECTED}")
    if manifest.get("format") != _MANIFEST_FORMAT:
        raise ValueError(f"{path}: format {manifest.get('format')!r}; expected {_MANIFEST_EXPECTED}")
    return manifest


def checkpoint_chunks(directory) -> int:
    """The number of finished chunks in a checkpoint directory (0 if there is none)."""
    try:
        return sum(_is_chunk(n) for n in os.listdir(directory))
    except OSError:
        return 0


def remove_checkpoint(directory) -> None:
    """Remove a checkpoint directory: its chunks first and its manifest last (a
    kill half-way leaves a directory that still explains itself), then the
    directory if jaxgran created it and nothing else is in it. Files that are
    not a checkpoint's are never touched."""
    directory = os.fspath(directory)
    try:
        names = os.listdir(directory)
    except FileNotFoundError:
        return
    try:
        created = bool(read_manifest(os.path.join(directory, _MANIFEST)).get("created_directory", False))
    except ValueError:  # missing or damaged: a directory jaxgran may not have made stays
        created = False
    last = [_MANIFEST, _LOCK]
    for name in sorted(n for n in names if _is_ours(n) and n not in last) + last:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(os.path.join(directory, name))
    if created:
        with contextlib.suppress(OSError):  # not empty: someone put files there; leave them
            os.rmdir(directory)


def fingerprint(setup, axes: dict, grid: str, labels, cfg, chunk: int, n_dev: int, n_proc: int,
                 platform: str) -> dict:
    """Everything that decides the bits of a sweep's result. Custom observables
    enter by name only: changing one's function without renaming it is not seen."""
    axes_fp = {}
    for name, v in axes.items():
        v = np.ascontiguousarray(v, dtype=float)
        axes_fp[name] = {"shape": list(v.shape), "sha256": hashlib.sha256(v.tobytes()).hexdigest()}
    return {
        "jaxgran_version": __version__, "jax_version": jax.__version__, "platform": platform,
        "devices": n_dev, "processes": n_proc, "setup": to_dict(setup), "axes": axes_fp, "grid": grid,
        "observables": list(labels), "config": json.loads(json.dumps(dataclasses.asdict(cfg))),
        "dt": cfg.dt, "chunk_size": chunk,
    }


def _digest(fingerprint: dict) -> str:
    return hashlib.sha256(json.dumps(fingerprint, sort_keys=True).encode()).hexdigest()


def _flat(d, prefix=""):
    if isinstance(d, dict):
        out = {}
        for k, v in d.items():
            out |= _flat(v, f"{prefix}{k}.")
        return out
    if isinstance(d, list) and d and all(isinstance(x, dict) for x in d):  # e.g. the segments
        out = {}
        for i, v in enumerate(d):
            out |= _flat(v, f"{prefix}{i}.")
        return out
    return {prefix[:-1]: d}


def _differences(old: dict, new: dict, most: int = 6) -> str:
    a, b = _flat(old), _flat(new)
    keys = [k for k in sorted(a.keys() | b.keys()) if a.get(k, "(absent)") != b.get(k, "(absent)")]
    text = ", ".join(f"{k}: {a.get(k, '(absent)')!r} -> {b.get(k, '(absent)')!r}"
                     if len(repr(a.get(k))) + len(repr(b.get(k))) < 80 else k for k in keys[:most])
    return text + (f" and {len(keys) - most} more" if len(keys) > most else "") if keys else "(unknown)"


class Checkpoint:
    """The checkpoint directory of one sweep in this process (see the section comment)."""

    def __init__(self, directory, fingerprint: dict, resume: bool, proc: int, n_proc: int):
        self.dir = os.path.abspath(os.fspath(directory))
        self.shown = os.fspath(directory)
        self.fingerprint = fingerprint
        self.digest = _digest(fingerprint)
        self.resume = resume
        self.proc, self.n_proc = proc, n_proc
        self._lock = None
        self.opened = False  # True once this sweep has checked, locked and taken the directory
        self.failed = False  # a chunk could not be written: no more checkpoints this run

    def _refuse(self, why: str):
        raise ValueError(f"checkpoint {self.shown!r}: {why}")

    def open(self) -> None:
        """Check the directory against this sweep and take it: refuse another
        sweep's chunks, and this sweep's chunks without `resume` (both are
        someone's finished work); then lock it and write the manifest."""
        d = self.dir
        if os.path.exists(d) and not os.path.isdir(d):
            self._refuse("exists and is not a directory")
        created = not os.path.exists(d)
        names = [] if created else os.listdir(d)
        foreign = sorted(n for n in names if not _is_ours(n))
        if foreign:
            self._refuse(f"the directory holds files that are not a jaxgran checkpoint's ({', '.join(foreign[:3])}); "
                         "give an empty or new directory")
        chunks = [n for n in names if _is_chunk(n)]
        manifest = None
        if _MANIFEST in names:
            try:
                manifest = read_manifest(os.path.join(d, _MANIFEST))
            except ValueError as e:
                self._refuse(f"its {_MANIFEST} is unreadable: {e}; remove the directory to start over")
            created = bool(manifest.get("created_directory", False))
        if chunks and manifest is None:
            self._refuse(f"holds {len(chunks)} chunk files but no {_MANIFEST}: cannot tell what they are; "
                         "remove the directory to start over")
        if chunks:  # finished work: never discard it silently
            n_total = manifest.get("n_chunks", "?")
            if manifest.get("digest") != self.digest:
                self._refuse(f"holds {len(chunks)} finished chunks of a different sweep (it differs in "
                             f"{_differences(manifest.get('fingerprint', {}), self.fingerprint)}). To finish that "
                             "sweep, rerun its own command with --resume (resume=True); to run this one, remove "
                             "the directory or give another --checkpoint")
            if not self.resume:
                self._refuse(f"holds {len(chunks)} of {n_total} finished chunks of this same sweep: rerun with "
                             "--resume (resume=True) to skip them, or remove the directory to start over")
        # No chunks: nothing to lose. A manifest without chunks (a run stopped before its
        # first chunk finished) is simply replaced.
        self.created = created
        self._had_chunks = bool(chunks)
        try:
            os.makedirs(d, exist_ok=True)
            lock = lock_file(os.path.join(d, _LOCK if self.n_proc == 1 else f"{_LOCK}-{self.proc}"))
            lock.__enter__()
        except LockedError:
            self._refuse("another running sweep is using it; wait for it to end or give another --checkpoint")
        except OSError as e:
            self._refuse(f"cannot create or write it ({e.strerror or e})")
        self._lock, self.opened = lock, True  # last: an interrupt before here leaves nothing held

    def write_manifest(self, n_chunks: int, n_lanes: int) -> None:
        if self._had_chunks:
            return  # the manifest there is this sweep's already
        try:
            write_json(os.path.join(self.dir, _MANIFEST), {
                "format": _MANIFEST_FORMAT,
                "about": "finished chunks of a jaxgran sweep: rerun the same command with --resume to skip them, "
                         "or remove this directory to start over",
                "digest": self.digest, "fingerprint": self.fingerprint, "n_chunks": n_chunks, "n_lanes": n_lanes,
                "created_directory": self.created, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            })
        except OSError as e:  # before any compiling: refuse (the caller removes what it made)
            self._refuse(f"cannot write its {_MANIFEST} ({e.strerror or e}); free space there or give another "
                         "--checkpoint (checkpoint=)")

    def load(self, start: int, stop: int, labels) -> tuple[dict, np.ndarray, float] | None:
        """A finished chunk's (observables, result codes, seconds), or None if it
        is not there; a damaged or foreign chunk file is run again (and said so)."""
        path = os.path.join(self.dir, _chunk_name(start, stop))
        if not os.path.exists(path):
            return None
        try:
            arrays, meta = read_npz(path, _CHUNK_EXPECTED)
            if meta.get("format") != _CHUNK_FORMAT or meta.get("digest") != self.digest:
                raise ValueError("written by another sweep")
            vals = {k: arrays[f"obs:{k}"] for k in labels}
            code = arrays["result"]
            n = stop - start
            if code.shape != (n,) or code.dtype != np.int64 or any(v.shape != (n,) or v.dtype != np.float64
                                                                   for v in vals.values()):
                raise ValueError("arrays of the wrong shape or type")
            return vals, code, float(meta.get("seconds", 0.0))
        except (ValueError, KeyError, TypeError) as e:
            print(f"jaxgran.sweep: {path}: {e}; running that chunk again", file=sys.stderr)
            return None

    def save(self, start: int, stop: int, vals: dict, code: np.ndarray, seconds: float) -> None:
        """Write a finished chunk. If that fails (a full disk), say so once and
        go on without checkpoints: the results are still in memory, and the
        final write has its own recovery."""
        if self.failed:
            return
        arrays = {f"obs:{k}": v for k, v in vals.items()} | {"result": code}
        try:
            write_npz(os.path.join(self.dir, _chunk_name(start, stop)), arrays,
                      {"format": _CHUNK_FORMAT, "digest": self.digest, "start": start, "stop": stop,
                       "seconds": seconds})
        except OSError as e:
            self.failed = True
            print(f"jaxgran.sweep: warning: checkpoint {self.shown!r}: cannot write a chunk ({e.strerror or e}); "
                  "going on without checkpoints (a --resume would rerun the chunks from here on)", file=sys.stderr)

    def close(self) -> None:
        if self._lock is not None:
            self._lock.__exit__(None, None, None)
            self._lock = None


