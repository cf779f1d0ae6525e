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
