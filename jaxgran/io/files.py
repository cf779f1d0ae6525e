"""Writing results safely: every file is written to a temporary file in the
target directory, flushed, and renamed over the destination (atomic on POSIX).
The file gets the mode a plain `open` would give it (0666 less the umask), or
keeps the mode of the file it replaces."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import threading
import zipfile

import numpy as np

from .._json import to_json


def check_writable(path) -> None:
    """Refuse, before any work, an output path that cannot be written: an
    existing directory, or one whose directory cannot be written or created
    (its nearest existing ancestor is a file or not writable). Nothing is
    created here: a run refused later must leave no trace, and the write
    creates the missing directories itself."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{path!r} is a directory; give a file name")
    directory = os.path.dirname(os.path.abspath(path))
    existing = directory
    while not os.path.exists(existing):
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        raise ValueError(f"cannot write {path!r}: {existing!r} is a file, not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write {path!r}: {existing!r} is not a writable directory")


def _tmp_prefix(path: str) -> str:
    """Temporary files of `path` are named `.NAME.jaxgran-tmp-PID-XXXX`: recognisable,
    and tied to the process that writes them."""
    return f".{os.path.basename(path)}.jaxgran-tmp-"


def _remove_stale(path: str) -> None:
    """Remove temporary files of `path` left by processes that no longer run
    (a kill -9 during a save)."""
    directory = os.path.dirname(os.path.abspath(path))
    prefix = _tmp_prefix(path)
    for name in os.listdir(directory):
        if not name.startswith(prefix):
            continue
        try:
            pid = int(name[len(prefix):].split("-", 1)[0])
        except ValueError:
            continue
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(os.path.join(directory, name))
        except PermissionError:  # another user's live process
            pass


#: Held while a temporary is made and registered, and while a finished one is renamed
#: onto its destination. Whatever ends the process at once (the command line's Ctrl-C,
#: `jaxgran.cli.interrupt`) takes it first, so that a destination is either wholly in
#: place or untouched, and every temporary made is known to it.
RENAME_LOCK = threading.Lock()
_PENDING: set[str] = set()  # this process's temporaries not yet renamed
_DEFERRED: list[list[tuple[str, str]]] = []  # renames held back by all_or_none blocks, innermost last


def pending_temporaries() -> list[str]:
    """The temporary files this process has opened and not yet renamed onto
    their destinations (what a process ended at once must remove)."""
    return sorted(_PENDING)


@contextlib.contextmanager
def all_or_none():
    """Within the block, the atomic writes land together: each is written to
    its temporary as usual, and all are renamed into place when the block ends
    (under one hold of `RENAME_LOCK`, so an interrupt finds all of them in
    place or none). If the block raises, none is renamed and the temporaries
    are removed. For a command's outputs that belong together (a fit's JSON
    and its figure); nested blocks land with the outermost.

    Example:
        ```python
        import os, tempfile
        from jaxgran.io.files import all_or_none, write_text
        d = tempfile.mkdtemp()
        with all_or_none():
            write_text(os.path.join(d, "a.txt"), "a")
            write_text(os.path.join(d, "b.txt"), "b")
            assert os.listdir(d) == [] or all(n.startswith(".") for n in os.listdir(d))
        print(sorted(os.listdir(d)))  # ['a.txt', 'b.txt']
        ```
    """
    renames: list[tuple[str, str]] = []
    _DEFERRED.append(renames)
    try:
        yield
    except BaseException:
        _DEFERRED.pop()
        for tmp, _ in renames:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            _PENDING.discard(tmp)
        raise
    _DEFERRED.pop()
    if _DEFERRED:  # nested: land with the enclosing block
        _DEFERRED[-1].extend(renames)
        return
    with RENAME_LOCK:
        for tmp, path in renames:
            os.replace(tmp, path)
            _PENDING.discard(tmp)


@contextlib.contextmanager
def atomic_path(path, suffix: str = ""):
    """Yield a temporary path beside `path`; rename it onto `path` on success.
    The rename holds `RENAME_LOCK`."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    _remove_stale(path)
    with RENAME_LOCK:  # made and registered at once: a process ended at once removes it or never sees it made
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f"{_tmp_prefix(path)}{os.getpid()}-",
                                   suffix=suffix or os.path.splitext(path)[1])
        _PENDING.add(tmp)
    os.close(fd)
    try:
        yield tmp
        # mkstemp makes 0600 whatever the umask: give the file the mode open() would
        try:
            mode = os.stat(path).st_mode & 0o7777
        except FileNotFoundError:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        if _DEFERRED:  # an all_or_none block renames it with the others
            _DEFERRED[-1].append((tmp, path))
            return
        with RENAME_LOCK:
            os.replace(tmp, path)
            _PENDING.discard(tmp)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        _PENDING.discard(tmp)
        raise


def write_text(path, text: str) -> None:
    """Write `text` to `path` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())


def write_json(path, obj) -> None:
    """Write `obj` as JSON atomically, through the one JSON protocol
    (`jaxgran._json.to_json`: numpy values, reports and NaN handled)."""
    write_text(path, json.dumps(to_json(obj), indent=2, sort_keys=True) + "\n")


def write_npz(path, arrays: dict, metadata: dict) -> None:
    """Write `arrays` and a JSON `metadata` string to an .npz file atomically."""
    payload = {k: np.asarray(v) for k, v in arrays.items()}
    payload["metadata"] = np.asarray(json.dumps(metadata, sort_keys=True))
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **payload)
            f.flush()
            os.fsync(f.fileno())


def read_npz(path) -> tuple[dict, dict]:
    """(arrays, metadata) from a file written by `write_npz`."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files if k != "metadata"}
            text = str(data["metadata"]) if "metadata" in data.files else "{}"
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path}: not a readable .npz file written by jaxgran ({e})") from None
    try:
        metadata = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: its metadata entry is not valid JSON ({e}); the file is damaged or not "
                         "written by jaxgran") from None
    return arrays, metadata


class LockedError(RuntimeError):
    """Another live process holds the lock."""


@contextlib.contextmanager
def lock_file(path):
    """Hold an exclusive `flock` on `path` (created if needed) for the block;
    raise `LockedError` at once if another process holds it. The kernel drops
    the lock when its holder dies, even by kill -9, so a lock is never stale.
    Where the file system has no `flock` the block runs unlocked."""
    import fcntl

    path = os.fspath(path)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)  # 0666 less the umask, as open() gives
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise LockedError(f"{path} is locked by another running process") from None
        except OSError:
            pass  # no flock here (some network file systems): go on without it
        yield
    finally:
        os.close(fd)  # releases the lock


def recovery_paths(path) -> list[str]:
    """Where `write_recovered` tries to put results whose write to `path`
    failed: beside it as `NAME.recovered-PID.EXT`, then in the system temp
    directory as `jaxgran-recovered-PID-NAME.EXT`, then the same as .npz."""
    path = os.fspath(path)
    stem, ext = os.path.splitext(os.path.basename(path))
    pid = os.getpid()
    tmp = tempfile.gettempdir()
    out = [os.path.join(os.path.dirname(os.path.abspath(path)), f"{stem}.recovered-{pid}{ext}"),
           os.path.join(tmp, f"jaxgran-recovered-{pid}-{stem}{ext}")]
    if ext.lower() != ".npz":
        out.append(os.path.join(tmp, f"jaxgran-recovered-{pid}-{stem}.npz"))
    return out


def write_recovered(write, path) -> str | None:
    """After `write(path)` failed, call `write(other)` for each of
    `recovery_paths(path)` until one succeeds; return it (None if all failed).
    `write` is the same writer, so the file reads back as the target would."""
    for other in recovery_paths(path):
        try:
            write(other)
            return other
        except (OSError, ValueError, RuntimeError):  # netCDF reports some write errors as RuntimeError
            continue
    return None
