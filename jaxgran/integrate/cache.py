"""JAX's persistent compilation cache, as jaxgran uses it (issue 26).

A first run spends most of its time compiling (the solve's XLA program: 1-2 s
on a laptop core); the run itself takes milliseconds. JAX can keep each
compiled program on disk and load it in a later process instead of compiling
it again. The command line turns this on by default; a notebook or a script
turns it on with one line, `jg.enable_compilation_cache()`.

Where it lives, in this order:

1. the `path` given (`enable_compilation_cache(path)`, `jaxgran --cache-dir DIR`);
2. the environment variable `JAXGRAN_CACHE_DIR` (`off` turns the cache off);
3. JAX's own `JAX_COMPILATION_CACHE_DIR`, if set (then with JAX's own size
   settings, as the other programs writing it expect);
4. the user's cache directory: `platformdirs.user_cache_dir("jaxgran")` + `/xla`
   (`~/.cache/jaxgran/xla` on Linux, `~/Library/Caches/jaxgran/xla` on macOS).

It is JAX's own cache (`jax_compilation_cache_dir`): its size is bounded by
`jax_compilation_cache_max_size` (least recently used entries go first), and
its reads and writes hold a file lock, so several processes may share one
directory. Every program is kept, however short its compile
(`jax_persistent_cache_min_compile_time_secs = 0`). Clearing it is deleting
the directory. The cache is trusted: do not point it at a directory others
may write to (a cached program runs as your code).
"""

from __future__ import annotations

import os

__all__ = ["CACHE_ENV", "DEFAULT_MAX_SIZE", "cache_dir", "disable_compilation_cache", "enable_compilation_cache"]

#: The environment variable that moves the cache (a directory) or turns it off (`off`).
CACHE_ENV = "JAXGRAN_CACHE_DIR"

#: The cache's default size bound, bytes (1 GiB; a fig2 solve's program is about 1 MB).
DEFAULT_MAX_SIZE = 1 << 30

_OFF = "off"


def cache_dir(path=None, *, jax_env: bool = True) -> str | None:
    """The cache directory `enable_compilation_cache(path)` would use, or None
    when `JAXGRAN_CACHE_DIR=off` (module doc: the order of precedence).
    `jax_env=False` skips JAX's own `JAX_COMPILATION_CACHE_DIR`.

    Example:
        ```python
        from jaxgran.integrate.cache import cache_dir
        print(cache_dir("/tmp/my-cache"))  # the path given wins
        print(cache_dir())                 # JAXGRAN_CACHE_DIR, else the user's cache directory
        ```
    """
    if path is not None:
        return os.fspath(path)
    env = os.environ.get(CACHE_ENV, "").strip()
    if env.lower() == _OFF:
        return None
    if env:
        return env
    if jax_env and os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return os.environ["JAX_COMPILATION_CACHE_DIR"]
    import platformdirs

    return os.path.join(platformdirs.user_cache_dir("jaxgran"), "xla")


def _check_dir(path: str, name: str) -> str:
    """`path` as a writable directory (made if missing), or a ValueError naming `name`."""
    path = os.path.abspath(os.path.expanduser(path))
    if os.path.exists(path) and not os.path.isdir(path):
        raise ValueError(f"{name} {path!r} is a file, not a directory: give a directory for the compilation cache")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as e:
        raise ValueError(f"{name} {path!r} cannot be made a directory for the compilation cache: {e.strerror}") \
            from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise ValueError(f"{name} {path!r} is not writable: give a directory you may write to for the "
                         "compilation cache")
    return path


#: The JAX settings that `enable_compilation_cache` sets for a directory of jaxgran's own, and what they
#: were before it first did ("settings"), given back when it returns to JAX's own directory.
_OWN_SETTINGS = ("jax_compilation_cache_max_size", "jax_persistent_cache_min_compile_time_secs")
_OVERRIDDEN: dict = {}


def enable_compilation_cache(path=None, *, max_size: int = DEFAULT_MAX_SIZE, name: str = "path") -> str | None:
    """Keep compiled programs on disk, so that a later process loads them
    instead of compiling them again (the module doc says where and how).
    Call it once, at the top of a notebook or script; a call after programs
    were compiled switches the directory for those compiled from then on.

    Args:
        path: the cache directory (made if missing). Default: `JAXGRAN_CACHE_DIR`,
            else JAX's `JAX_COMPILATION_CACHE_DIR`, else the user's cache
            directory (`platformdirs.user_cache_dir("jaxgran")`/xla).
        max_size: the most bytes the cache may hold (least recently used
            entries are evicted); -1: no bound. Not applied to JAX's own
            `JAX_COMPILATION_CACHE_DIR` when that is the directory used: it
            keeps JAX's settings (`JAX_COMPILATION_CACHE_MAX_SIZE`), as the
            other JAX programs writing it expect.
        name: what `path` is called in an error (the command line passes its flag).

    Returns:
        The directory in use, or None when `JAXGRAN_CACHE_DIR=off` (and no
        `path` was given): then nothing is changed.

    Raises:
        ValueError: `path` is a file, cannot be made, or is not writable
            (before anything is compiled); `max_size` is not an integer >= -1.

    Example:
        ```python
        import os, tempfile
        where = jg.enable_compilation_cache(tempfile.mkdtemp())  # a cache of its own, in a fresh directory
        jax.jit(lambda x: 2.0 * x + 1.0)(3.0)                     # compiled once, kept on disk for the next process
        print(f"{len(os.listdir(where))} files in {where}")
        print(jg.enable_compilation_cache())                      # a notebook's first cell: the default directory
        ```
    """
    import jax

    if isinstance(max_size, bool) or not isinstance(max_size, int) or max_size < -1:
        raise ValueError(f"max_size must be an integer number of bytes >= -1 (-1: no bound), got {max_size!r}")
    env_given = path is None and os.environ.get(CACHE_ENV, "").strip() != ""
    where = cache_dir(path)
    if where is None:
        return None
    jax_own = path is None and not env_given and where == os.environ.get("JAX_COMPILATION_CACHE_DIR")
    where = _check_dir(where, CACHE_ENV if env_given else name)
    from jax.experimental.compilation_cache import compilation_cache as cc

    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_compilation_cache_dir", where)
    # JAX's own directory keeps JAX's own size settings (JAX_COMPILATION_CACHE_MAX_SIZE, ...): entries an
    # unbounded process wrote have no access-time file, and a bounded one fails on them, so that every later
    # write to that directory fails too (JAX warns "Error writing persistent compilation cache entry")
    if not jax_own:
        _OVERRIDDEN.setdefault("settings", {n: getattr(jax.config, n) for n in _OWN_SETTINGS})
        jax.config.update("jax_compilation_cache_max_size", max_size)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    elif "settings" in _OVERRIDDEN:  # back to JAX's directory after one of ours: JAX's settings, as they were
        for n, v in _OVERRIDDEN.pop("settings").items():
            jax.config.update(n, v)
    cc.reset_cache()  # a cache JAX already opened (programs compiled before this call) reopens here
    return where


def disable_compilation_cache() -> None:
    """Stop reading and writing the persistent compilation cache in this
    process (its files stay; delete the directory to clear it).

    Example:
        ```python
        jg.disable_compilation_cache()
        assert not jax.config.jax_enable_compilation_cache
        jg.enable_compilation_cache()  # on again, in the default directory
        ```
    """
    import jax
    from jax.experimental.compilation_cache import compilation_cache as cc

    jax.config.update("jax_enable_compilation_cache", False)
    cc.reset_cache()
