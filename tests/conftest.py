import pytest

import jaxgran as jg


@pytest.fixture(scope="session")
def fig2_run():
    return jg.simulate(jg.presets.fig2(), 1e-3, save_every=1e-6)


@pytest.fixture(scope="session")
def fig1_run():
    return jg.simulate(jg.presets.fig1(), 1e-3, save_every=1e-6)
