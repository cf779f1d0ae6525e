"""Using every CPU core. JAX shows a CPU as one device, and a vmapped sweep on it
runs on one core (XLA splits its larger loops over a second thread, which on
this workload costs more than it gains). `use_cpu_devices` exposes one XLA host
device per core, so that `jaxgran.sweep` shards lanes over them, one core each.

The count can only be chosen before JAX starts its backends, i.e. before the
first computation (building a preset counts). The `jaxgran` command line does
it for its own process (`default_cpu_devices`); a script or notebook calls
`jaxgran.use_cpu_devices()` first thing. `JAXGRAN_CPU_DEVICES=N` picks the
count for both (1: leave JAX's single device alone); a device count already
given to JAX (`XLA_FLAGS=--xla_force_host_platform_device_count=N`,
`JAX_NUM_CPU_DEVICES`, or `jax.config.update("jax_num_cpu_devices", N)`) is
kept by the command line."""

from __future__ import annotations

import os
import re
import sys

ENV = "JAXGRAN_CPU_DEVICES"
_FLAG = re.compile(r"--xla_force_host_platform_device_count=(\d+)")


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, so `taskset` and
    container CPU sets count; a cgroup CPU quota does not)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def requested_cpu_devices() -> int | None:
    """The count `JAXGRAN_CPU_DEVICES` asks for: None when unset, empty or
    'auto' (one per usable core); ValueError for anything but a positive integer."""
    text = os.environ.get(ENV, "").strip()
    if text.lower() in ("", "auto"):
        return None
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{ENV}={text!r}: give a positive number of CPU devices, or 'auto' (one per core)")
    return n


def _backends_started() -> bool:
    if "jax" not in sys.modules:
        return False
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # private API moved: fall back to checking afterwards
        return False


def _given_to_jax() -> bool:
    """Whether the user already told JAX how many CPU devices to make."""
    if _FLAG.search(os.environ.get("XLA_FLAGS", "")) or os.environ.get("JAX_NUM_CPU_DEVICES", "").strip():
        return True
    import jax

    return int(getattr(jax.config, "jax_num_cpu_devices", -1)) >= 0


def _set_count(n: int) -> None:
    import jax

    jax.config.update("jax_num_cpu_devices", n)  # this process only (XLA_FLAGS would reach child processes)


def use_cpu_devices(n: int | None = None) -> int:
    """Ask XLA for `n` host CPU devices (default: `JAXGRAN_CPU_DEVICES`, else
    one per usable core) and return how many JAX sees. Raises RuntimeError if
    JAX has already started with another number (call this first thing,
    before any computation).

    Example:
        ```python
        # First thing in a script, before any computation (building a preset counts):
        #     jg.use_cpu_devices()        # one XLA CPU device per usable core
        # JAX has already started here, so its device count is fixed: asking for the
        # count it has returns it, and asking for another raises RuntimeError.
        n = len(jax.devices("cpu"))
        print(jg.use_cpu_devices(n), "CPU device(s)")
        try:
            jg.use_cpu_devices(n + 1)
        except RuntimeError as e:
            print("refused:", str(e).split(";")[0])
        ```
    """
    if n is None:
        n = requested_cpu_devices() or usable_cores()
    n = int(n)
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    import jax

    if not _backends_started():
        _set_count(n)  # wins over a count in XLA_FLAGS
    have = len(jax.devices("cpu"))
    if have != n:
        raise RuntimeError(
            f"JAX already started with {have} CPU device(s); call jaxgran.use_cpu_devices({n}) before any "
            f"computation, or set XLA_FLAGS=--xla_force_host_platform_device_count={n} before starting Python"
        )
    return have


def default_cpu_devices() -> int | None:
    """What the `jaxgran` command line does at start, before JAX starts: one
    CPU device per usable core (or `JAXGRAN_CPU_DEVICES`), unless JAX has
    started already or was given a count. Returns the count it set, or None
    when it left JAX alone. Raises ValueError for a malformed `JAXGRAN_CPU_DEVICES`."""
    n = requested_cpu_devices()
    if _backends_started() or _given_to_jax():
        return None
    n = usable_cores() if n is None else n
    if n == 1:
        return None  # JAX's default already
    _set_count(n)
    return n
