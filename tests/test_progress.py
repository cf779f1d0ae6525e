"""Progress bars: a long single simulation and the reproduction show one on
stderr when asked (or on a terminal), and the bar changes no number."""

import numpy as np
import pytest

import jaxgran as jg


@pytest.mark.slow  # three compiles of fig2: ~7 s on 2 cores
def test_a_simulation_with_a_bar_gives_the_same_bits(capsys):
    s = jg.presets.fig2()
    quiet = jg.simulate(s, 1e-4, fields=("u", "energy_error"))
    shown = jg.simulate(s, 1e-4, fields=("u", "energy_error"), progress=True)
    err = capsys.readouterr().err
    assert "simulate: 100%" in err
    np.testing.assert_array_equal(np.asarray(quiet.u), np.asarray(shown.u))
    # progress=None: no terminal here (pytest captures stderr), so no bar
    jg.simulate(s, 1e-4, fields=("u",), progress=None)
    assert "simulate:" not in capsys.readouterr().err


def test_reproduce_plans_one_bar_step_per_logged_run():
    from jaxgran.reproduce import PARTS, _plan

    # fig1 and fig2 with their variants (3 + 6 full, 3 fast), two reversed, threshold, dissipation, fig3, figures
    assert _plan(PARTS, fast=False) == 9 + 2 + 1 + 1 + 1 + 1
    assert _plan(("reverse",), fast=True) == 3
