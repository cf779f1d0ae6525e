"""Input validation shared by every public entry point.

Checks run on concrete values only. Values that are JAX tracers (inside `jit`,
`vmap` or `grad`) are left alone here; the public drivers validate the concrete
set-up before they trace it.
"""

from __future__ import annotations

import math

import jax
import numpy as np


class OptionError(ValueError):
    """An argument or run option that cannot act; `option` is its name (the
    command line names the flag that gave it instead).

    Example:
        ```python
        try:
            jg.simulate(jg.presets.fig2(), 3e-4, save_every=1e-3)   # a save interval longer than the run
        except jg.OptionError as e:                                  # refused before any work
            print(e.option, "->", e)
        ```
    """

    def __init__(self, option: str, message: str):
        super().__init__(message)
        self.option = option


def is_concrete(x) -> bool:
    """True when `x` holds a value we can inspect (not a tracer)."""
    return not isinstance(x, jax.core.Tracer)


def host_floats(x):
    """A concrete `x` as a float64 jax array, converted by numpy and put on the
    device: no XLA program (`jnp.asarray` compiles one per shape, issue 26)."""
    return jax.device_put(np.asarray(x, dtype=float))


def as_floats(name: str, x):
    """`x` as a float64 jax array, refusing by name what is not a number:
    strings, and None (which numpy would silently turn into NaN). Arrays and
    tracers pass straight through."""
    import jax.numpy as jnp

    if isinstance(x, jax.Array) and not isinstance(x, jax.core.Tracer) and x.dtype == np.float64:
        return x  # already what is asked: no program
    if isinstance(x, jax.core.Tracer) and np.dtype(x.dtype).kind in "fiub":
        return jnp.asarray(x, dtype=float)
    if isinstance(x, (jax.Array, np.ndarray)) and np.dtype(x.dtype).kind in "fiub":
        return host_floats(x)  # converted on the host, then one transfer: no program
    items = np.asarray(x, dtype=object).ravel() if not isinstance(x, (str, bytes)) else [x]
    if any(v is None or isinstance(v, (str, bytes)) for v in items):
        raise ValueError(f"{name} must be a number or an array of numbers (SI units), got {x!r}")
    try:
        return host_floats(x)  # on the host: no eager program
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or an array of numbers (SI units), got {x!r}") from None


def _values(x):
    return np.asarray(x, dtype=float).ravel()


def _fmt(x):
    arr = np.asarray(x)
    return repr(arr.item()) if arr.size == 1 else np.array2string(arr, threshold=6)


def _where_bad(x, bad) -> str:
    """' (at index i, value v)' for the first offending element of an array."""
    arr = np.asarray(x, dtype=float)
    if arr.size <= 1:
        return ""
    idx = np.unravel_index(int(np.argmax(np.asarray(bad).reshape(arr.shape))), arr.shape)
    return f" (first at index {list(map(int, idx))}: {arr[idx]!r})"


def check_finite(name: str, x) -> None:
    if not is_concrete(x):
        return
    bad = ~np.isfinite(_values(x))
    if np.any(bad):
        raise ValueError(f"{name} must be finite, got {_fmt(x)}{_where_bad(x, bad)}")


def check_positive(name: str, x) -> None:
    """Raise ValueError unless every element of `x` is finite and > 0."""
    if not is_concrete(x):
        return
    check_finite(name, x)
    bad = ~(_values(x) > 0)
    if np.any(bad):
        raise ValueError(f"{name} must be > 0, got {_fmt(x)}{_where_bad(x, bad)}")


def check_nonnegative(name: str, x) -> None:
    if not is_concrete(x):
        return
    check_finite(name, x)
    bad = ~(_values(x) >= 0)
    if np.any(bad):
        raise ValueError(f"{name} must be >= 0, got {_fmt(x)}{_where_bad(x, bad)}")


def check_poisson(name: str, x) -> None:
    """Poisson's ratio of an isotropic solid lies in the open interval (-1, 0.5)."""
    if not is_concrete(x):
        return
    check_finite(name, x)
    v = _values(x)
    bad = ~((v > -1.0) & (v < 0.5))
    if np.any(bad):
        raise ValueError(f"{name} must lie in (-1, 0.5), got {_fmt(x)}{_where_bad(x, bad)}")


def check_count(name: str, n) -> None:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{name} must be a positive integer, got {n!r}")


def finite_float(name: str, x) -> float:
    """`x` as a finite float, or ValueError naming `name`."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {x!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return v


def check_time(name: str, t, *, positive: bool = True) -> float:
    """Return `t` as a float after checking it is finite (and > 0)."""
    try:
        value = float(t)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number of seconds, got {t!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be > 0 s (time cannot run backwards), got {value!r}")
    return value


X64_MESSAGE = (
    "jaxgran needs 64-bit floats: contact overlaps (~1e-7 m) are differences of positions (~0.1 m). "
    "Run `import jax; jax.config.update(\"jax_enable_x64\", True)` before building any set-up "
    "(jaxgran does not switch it on at import, since that would change every other JAX user in the process)"
)


def require_x64() -> None:
    """Raise RuntimeError unless JAX's float64 mode is on."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError(X64_MESSAGE)
