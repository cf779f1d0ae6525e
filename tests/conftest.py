import math
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # jaxgran needs float64 and leaves the switch to its users


def _compilation_cache() -> str:
    """JAX's persistent compilation cache for the test session and the processes
    it starts (the CLI, the notebooks, the 2-device workers): an already-set
    JAX_COMPILATION_CACHE_DIR, else JAXGRAN_TEST_CACHE_DIR, else
    .pytest_cache/jax-compilation-cache beside tests/ (ignored by git; kept
    between the default and the slow pass of one CI run). Every program is
    cached (JAX's default skips those that compile in under 1 s: on CPU, most of
    them). Set in the environment for the subprocesses, which read it when they
    import JAX, and in jax.config for this process, before anything compiles."""
    default = Path(__file__).resolve().parent.parent / ".pytest_cache" / "jax-compilation-cache"
    path = os.environ.get("JAX_COMPILATION_CACHE_DIR") or os.environ.get("JAXGRAN_TEST_CACHE_DIR") or str(default)
    os.makedirs(path, exist_ok=True)
    os.environ["JAX_COMPILATION_CACHE_DIR"] = path
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "-1")  # no size floor
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs",
                      float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes",
                      int(os.environ["JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES"]))
    return path


COMPILATION_CACHE = _compilation_cache()

import pytest  # noqa: E402

import jaxgran as jg  # noqa: E402


@pytest.fixture(scope="session")
def fig2_run():
    return jg.simulate(jg.presets.fig2(), 1e-3, save_every=1e-6)


@pytest.fixture(scope="session")
def fig1_run():
    return jg.simulate(jg.presets.fig1(), 1e-3, save_every=1e-6)


def _mappings() -> int:
    """Memory mappings this process holds (Linux; 0 elsewhere)."""
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return 0


def _mapping_limit() -> int:
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            return int(f.read())
    except (OSError, ValueError):
        return 65530


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """After a test module, drop JAX's compiled programs once the process holds
    over half the kernel's memory mappings. XLA's CPU backend maps each
    compiled kernel on its own, ~1,300 mappings a minute through the slow pass,
    and at vm.max_map_count (65,530 by default) the next compile crashed inside
    XLA (SIGSEGV or SIGABRT, no message) instead of failing cleanly."""
    yield
    if _mappings() > _mapping_limit() // 2:
        jax.clear_caches()


# ---- refusals come before the work ---------------------------------------------------------


def _solve_started(*args, **kwargs):
    raise AssertionError("a solve started")


@pytest.fixture
def no_solve(monkeypatch):
    """Make every point where a run starts raise AssertionError("a solve started"),
    so that a refusal that came after the work fails the test (whatever the
    machine's speed). Patched: `diffrax.diffeqsolve` (which
    `jaxgran.integrate.solve` calls as `diffrax.diffeqsolve` when a run is
    traced), the core of `jaxgran.integrate.solve` (`solve_setup`,
    `solve_reduced`, `observe`, `over_lanes`, `value_pilot`), and the compiled
    programs the entry points call, which a compile of an earlier test would
    otherwise let run without tracing: `simulate`'s `_solve_jit` and its pilot,
    and the sweep's chunk program (`_compiled`), its `over_lanes` and its pilot.
    An attribute that is gone fails here, so the list follows the code."""
    import diffrax

    import jaxgran.integrate.simulate as simulate_mod
    import jaxgran.integrate.solve as solve_mod
    import jaxgran.workflows.sweep as sweep_mod

    monkeypatch.setattr(diffrax, "diffeqsolve", _solve_started)
    for name in ("solve_setup", "solve_reduced", "observe", "over_lanes", "value_pilot"):
        monkeypatch.setattr(solve_mod, name, _solve_started)
    for name in ("_solve_jit", "value_pilot"):
        monkeypatch.setattr(simulate_mod, name, _solve_started)
    for name in ("_compiled", "over_lanes", "value_pilot"):
        monkeypatch.setattr(sweep_mod, name, _solve_started)


#: The most elements an array built under `no_allocation` may hold (80 MB of float64).
ALLOCATION_LIMIT = 10**7


def _checked_size(n, what):
    if n > ALLOCATION_LIMIT:
        raise AssertionError(f"an array of {n:,} elements was built ({what})")


def _shape_size(shape) -> int:
    return math.prod(shape) if isinstance(shape, (tuple, list)) else int(shape)


def _arange_size(*args, **kwargs) -> int:
    start, stop, step = (0, args[0], 1) if len(args) == 1 else (args + (1,))[:3]
    return max(0, math.ceil((stop - start) / step))


class _SizedArrays:
    """A stand-in for the numpy or jax.numpy module of a jaxgran module whose
    array constructors check the size asked for before they build it."""

    _SIZE = {"zeros": lambda shape, *a, **k: _shape_size(shape), "ones": lambda shape, *a, **k: _shape_size(shape),
             "empty": lambda shape, *a, **k: _shape_size(shape), "full": lambda shape, *a, **k: _shape_size(shape),
             "arange": _arange_size}

    def __init__(self, module, where):
        self._module, self._where = module, where

    def __getattr__(self, name):
        value = getattr(self._module, name)
        if name not in self._SIZE:
            return value

        def checked(*args, **kwargs):
            try:
                n = self._SIZE[name](*args, **kwargs)
            except (TypeError, ValueError, IndexError):  # a size this check cannot read: let it through
                n = 0
            _checked_size(n, f"{self._where}: {self._module.__name__}.{name}")
            return value(*args, **kwargs)

        return checked


@pytest.fixture
def no_allocation(monkeypatch):
    """Make building a large per-bead, per-contact or per-lane array (over
    ALLOCATION_LIMIT elements) raise AssertionError("an array of N elements was
    built"), so that a refusal of a huge chain or sweep must come before its
    arrays exist. Watched: the array constructors (zeros, ones, empty, full,
    arange) of `jaxgran.model.chain`'s numpy and jax.numpy and its contact
    labels (`_contact_labels`: one string per contact), where a `Setup` builds
    its per-bead arrays; and the lanes of `jaxgran.workflows.sweep`
    (`_lane_values`, `stack`). Small arrays pass, so presets can still be built."""
    import jaxgran.model.chain as chain_mod
    import jaxgran.workflows.sweep as sweep_mod

    monkeypatch.setattr(chain_mod, "np", _SizedArrays(chain_mod.np, "jaxgran.model.chain"))
    monkeypatch.setattr(chain_mod, "jnp", _SizedArrays(chain_mod.jnp, "jaxgran.model.chain"))
    labels = chain_mod._contact_labels

    def contact_labels(segments, has_wall):
        _checked_size(sum(count for _, count in segments), "jaxgran.model.chain._contact_labels")
        return labels(segments, has_wall)

    monkeypatch.setattr(chain_mod, "_contact_labels", contact_labels)
    lane_values, stack = sweep_mod._lane_values, sweep_mod.stack

    def checked_lane_values(axes, grid):
        n = math.prod(len(v) for v in axes.values()) if grid == "product" else len(next(iter(axes.values())))
        _checked_size(n, "jaxgran.workflows.sweep._lane_values")
        return lane_values(axes, grid)

    def checked_stack(setup, values):
        _checked_size(len(next(iter(values.values()))), "jaxgran.workflows.sweep.stack")
        return stack(setup, values)

    monkeypatch.setattr(sweep_mod, "_lane_values", checked_lane_values)
    monkeypatch.setattr(sweep_mod, "stack", checked_stack)
