"""Exported programs on disk: a warm command line skips tracing (issue 26).

The persistent compilation cache (`jaxgran.integrate.cache`) skips XLA's
compile, but JAX computes its key from the lowered program, so a warm process
still traces and lowers the solve (about 0.4 s of a 2 s `jaxgran simulate`).
This module keeps the lowered program itself, serialised with `jax.export`,
and a later process deserialises and calls it instead of tracing. The call
lowers only a small wrapper and hits the compilation cache as before; the
program is the same StableHLO, so the results are the same bits.

What is kept: one file per program, `<cache dir>/jaxgran-exported/<key>.jaxexp`,
written atomically (a temporary file, then `os.replace`). The key is a hash of
everything the program depends on: jaxgran's source (every .py file of the
package, so an edited checkout never reuses a stale program), the versions of
jax, jaxlib, diffrax and equinox, the program's name and static configuration,
the tree structure and every leaf's shape, dtype and weak type of its
arguments, x64, the compiler options and the device. Clearing it is deleting that directory (or the
whole cache directory).

It is used only where `use(directory)` turned it on: the command line does,
with the compilation cache (`--no-cache` and `JAXGRAN_CACHE_DIR=off` turn both
off). A program `jax.export` refuses (host callbacks: progress meters), a file
that does not load (truncated, corrupt, another format) or a call that fails
falls back to tracing, and the file is written afresh. Within a process, a
program loaded or exported once is called again through its own jit cache
while its file is unchanged (no read, deserialising or lowering per call).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import os
import pathlib
import threading

import jax

__all__ = ["SUBDIR", "call", "directory", "use"]

#: The folder, inside the compilation cache directory, that holds the exported programs.
SUBDIR = "jaxgran-exported"
_SUFFIX = ".jaxexp"

_state: dict = {"dir": None}


def use(cache_directory) -> None:
    """Keep exported programs under `cache_directory`/`SUBDIR` from now on in
    this process; None: never (every call traces)."""
    _state["dir"] = None if cache_directory is None else os.path.join(os.fspath(cache_directory), SUBDIR)


def directory() -> str | None:
    """Where exported programs are kept in this process, or None (off, or
    `jax.export` cannot serialise here: it needs the flatbuffers package)."""
    return _state["dir"] if _can_serialise() else None


@functools.cache
def _can_serialise() -> bool:
    """Whether `Exported.serialize` can run (it imports flatbuffers)."""
    return importlib.util.find_spec("flatbuffers") is not None


@functools.cache
def _source_hash() -> str:
    """A hash of every .py file of the jaxgran package (paths and bytes): an
    edited source tree gives another key, so no stale program is reused."""
    h = hashlib.sha256()
    root = pathlib.Path(__file__).resolve().parent.parent
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def _versions() -> tuple:
    """The versions of the libraries whose code goes into the program."""
    import diffrax
    import equinox
    import jaxlib

    return jax.__version__, jaxlib.__version__, diffrax.__version__, equinox.__version__


def _key(name: str, static, treedef, leaves, compiler_options) -> str:
    """The file name's hash: everything the program depends on (module doc)."""
    device = jax.devices()[0]
    parts = (
        _source_hash(), _versions(), name, repr(static), str(treedef),
        tuple(repr(jax.typeof(x)) for x in leaves),  # shape, dtype, weak type
        bool(jax.config.jax_enable_x64), tuple(sorted((compiler_options or {}).items())),
        device.platform, device.device_kind, jax.device_count(),
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def _flat(fn, treedef, static, name: str):
    """`fn(args, static)` as a function of the arguments' leaves (the
    serialised program's inputs are then plain arrays, whatever the tree's
    node types)."""

    def program(*leaves):
        return fn(jax.tree_util.tree_unflatten(treedef, leaves), static)

    program.__name__ = name
    return program


def _load(path: str):
    """The Exported kept at `path`, or None when there is none or it does not load."""
    try:
        with open(path, "rb") as f:
            return jax.export.deserialize(bytearray(f.read()))
    except Exception:  # noqa: BLE001 -- missing, truncated, corrupt, other version: trace instead
        return None


def _stamp(path: str):
    """(mtime, size) of the file at `path`, or None where there is none."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_mtime_ns, st.st_size


#: The jitted calls of the programs this process loaded or exported, by path: (the file's `_stamp` then, the
#: call). A later call reuses one while its file is unchanged (no read, no deserialising, no lowering of the
#: wrapper: `jax.jit`'s own cache), as the traced path reuses `jax.jit`'s.
_programs: dict = {}


def _save(path: str, exported) -> None:
    """Write `exported` to `path` atomically; a failure to write only costs the next process a trace."""
    with contextlib.suppress(Exception):  # unwritable directory, disk full: the run goes on
        os.makedirs(os.path.dirname(path), exist_ok=True)
        # 0666 less the umask, as open() gives (mkstemp would make 0600); one name per process and thread
        tmp = f"{path}.{os.getpid()}-{threading.get_ident()}.tmp"
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(exported.serialize())
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise


def _jitted(exported, compiler_options, name: str):
    """`exported`'s call, jitted (compiled through the persistent compilation
    cache) with `compiler_options`."""

    def wrapper(*xs):
        return exported.call(*xs)

    wrapper.__name__ = name
    return jax.jit(wrapper, compiler_options=compiler_options)


def call(fn, args, static, *, traced, name: str, compiler_options=None):
    """`fn(args, static)`, from the exported program kept on disk when there
    is one (module doc), else exported, kept and called. `traced()`: the
    ordinary jitted call, used when this module is off (`use(None)`) or the
    program cannot be exported. `name`: the program's (the compilation
    cache's file names start with `jit_<name>-`).

    `fn`'s results must be a tree of dicts, tuples and lists of arrays (what
    `jax.export` serialises); `args` may be any pytree of arrays; `static`
    must be hashable with a `repr` that says all it holds (it is in the key).
    Arguments that are tracers (the call inside jit, vmap, grad or jvp) take
    `traced()`.
    """
    where = directory()
    if where is None:
        return traced()
    leaves, treedef = jax.tree_util.tree_flatten(args)
    if any(isinstance(x, jax.core.Tracer) for x in leaves):
        # under jit, vmap, grad or jvp: the exported program has no derivative rules (vjp_order=0) and a traced
        # call gains nothing, so the ordinary call, whose tracing the outer transformation does anyway
        return traced()
    path = os.path.join(where, _key(name, static, treedef, leaves, compiler_options) + _SUFFIX)
    stamp = _stamp(path)
    kept = _programs.get(path)
    program = kept[1] if kept is not None and kept[0] == stamp else None
    if program is None and stamp is not None:
        exported = _load(path)
        program = None if exported is None else _jitted(exported, compiler_options, name)
    if program is not None:
        with contextlib.suppress(Exception):  # a program that loads but does not fit: export it afresh
            out = program(*leaves)
            _programs[path] = (stamp, program)
            return out
    try:
        exported = jax.export.export(jax.jit(_flat(fn, treedef, static, name)))(*leaves)
    except Exception:  # noqa: BLE001 -- host callbacks and whatever else jax.export refuses
        return traced()
    _save(path, exported)
    program = _jitted(exported, compiler_options, name)
    out = program(*leaves)
    _programs[path] = (_stamp(path), program)
    return out
