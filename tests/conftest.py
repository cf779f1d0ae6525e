import jax

jax.config.update("jax_enable_x64", True)  # jaxgran needs float64 and leaves the switch to its users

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
