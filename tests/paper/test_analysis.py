"""`jaxgran.paper.analysis`: `analyse_column` finds the gaps that open near the
interface in the 1 ms Fig. 1 and Fig. 2 runs of tests/conftest.py."""

from jaxgran.paper.analysis import analyse_column


def test_gaps_open_near_interface_in_both_cases(fig1_run, fig2_run):
    for sol in (fig1_run, fig2_run):
        an = analyse_column(sol, "steel", "ptfe")
        assert any(g["opened"] for g in an["gaps"])
