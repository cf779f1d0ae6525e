"""Using every CPU core: JAX sees one CPU device by default, and a vmapped sweep
on it runs on one core. `use_cpu_devices` exposes one XLA host device per core
so that `jaxgran.sweep` shards lanes over them. It must run before JAX starts
its backends, i.e. before the first computation (building a preset counts)."""

from __future__ import annotations

import os
import re

import jax


def _backends_started() -> bool:
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # private API moved: fall back to checking afterwards
        return False


def use_cpu_devices(n: int | None = None) -> int:
    """Ask XLA for `n` host CPU devices (default: the number of cores) and
    return how many JAX sees. Raises RuntimeError if JAX has already started
    with another number (call this first thing, before any computation)."""
    n = (os.cpu_count() or 1) if n is None else int(n)
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if not _backends_started():
        flags = re.sub(r"--xla_force_host_platform_device_count=\d+", "", os.environ.get("XLA_FLAGS", ""))
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={n}".strip()
    have = len(jax.devices("cpu"))
    if have != n:
        raise RuntimeError(
            f"JAX already started with {have} CPU device(s); call jaxgran.use_cpu_devices({n}) before any "
            f"computation, or set XLA_FLAGS=--xla_force_host_platform_device_count={n} before starting Python"
        )
    return have
