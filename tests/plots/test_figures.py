"""`jaxgran.plots.figures`, the figures of runs, sweeps and switching curves: the
map and the gauge traces `jaxgran plot` draws read well (tests/figure_checks.py)
and show the run's own readings; a switching curve marks a missing threshold on
the axis edge; matplotlib is imported only to draw and never through pyplot (in
a fresh interpreter)."""

import subprocess
import sys

import numpy as np
import pytest
from figure_checks import check_readable

import jaxgran as jg
from jaxgran.cli import main
from jaxgran.io.results import save_solution
from jaxgran.plots import figures as plots
from jaxgran.workflows import threshold as threshold_mod
from jaxgran.workflows.sweep import SweepResult


@pytest.fixture(scope="module")
def saved(tmp_path_factory, fig2_run):
    """A small saved sweep (reflected fraction over preload x velocity, with
    the units a real sweep records: the registry's and the parameters') and a
    saved single run (the fig2 run), in their own folder."""
    d = tmp_path_factory.mktemp("plot")
    setup = jg.presets.fig2()
    units = {a: jg.model.params.resolve(setup, a).unit for a in ("magnetic_force", "velocity")}
    units["reflected_fraction"] = jg.observe.observables.REGISTRY["reflected_fraction"].unit
    F, v = np.array([0.0, 1.0, 2.38]), np.array([0.3, 0.44])
    res = SweepResult(axes=("magnetic_force", "velocity"), coords={"magnetic_force": F, "velocity": v},
                      grid="product", observables={"reflected_fraction": 0.1 + 0.2 * F[:, None] - 0.2 * v[None, :]},
                      result=np.zeros((3, 2), dtype=int), units=units, timings={}, metadata={})
    res.save(d / "sweep.npz")
    save_solution(d / "run.npz", fig2_run)
    return d


def _capture(monkeypatch, fn_name):
    """Wrap `plots.<fn_name>` so the figures `jaxgran plot` draws are kept."""
    figures = []
    original = getattr(plots, fn_name)

    def keep(*a, **k):
        figures.append(original(*a, **k))
        return figures[-1]

    monkeypatch.setattr(plots, fn_name, keep)
    return figures


def test_sweep_map_reads_well(saved, tmp_path, monkeypatch):
    """The map `jaxgran plot` draws of a sweep: physical names and units on the
    axes, the colour bar and the title ("reflected_fraction (1)" was the label),
    all text inside the figure."""
    figures = _capture(monkeypatch, "sweep_map")
    assert main(["plot", str(saved / "sweep.npz"), "--out", str(tmp_path / "map.png")]) == 0
    (fig,) = figures
    check_readable("sweep map", fig)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "magnetic preload on the top bead (N)"
    assert ax.get_ylabel() == "striker impact velocity (m/s)"
    assert ax.get_title().startswith("reflected energy fraction")
    assert "reflected energy fraction" in fig.axes[1].get_ylabel()  # the colour bar


def test_plot_draws_a_run_s_gauge_traces(saved, tmp_path, monkeypatch, fig2_run):
    """`jaxgran plot RUN` draws the run's four gauges (8th and 4th steel beads
    above the interface, 4th and 8th PTFE below) as lines over the whole run,
    each the gauge's dynamic reading (offset traces: its range is the
    reading's), in a figure that reads well."""
    figures = _capture(monkeypatch, "run_traces")
    assert main(["plot", str(saved / "run.npz"), "--out", str(tmp_path / "run.png")]) == 0
    (fig,) = figures
    check_readable("run", fig)
    (ax,) = fig.axes
    s = fig2_run.setup
    gauges = {"8th steel bead above interface": s.bead("steel", 8, from_end=True),
              "4th steel bead above interface": s.bead("steel", 4, from_end=True),
              "4th PTFE bead below interface": s.bead("ptfe", 4),
              "8th PTFE bead below interface": s.bead("ptfe", 8)}
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert set(gauges) <= set(lines), sorted(lines)
    t_us = np.asarray(fig2_run.ts) * 1e6
    for label, body in gauges.items():
        line = lines[label]
        reading = np.asarray(fig2_run.gauge_at(body))
        np.testing.assert_allclose(line.get_xdata(), t_us)
        np.testing.assert_allclose(np.ptp(line.get_ydata()), np.ptp(reading - reading[0]), rtol=1e-9)
        assert np.ptp(reading) > 0.1  # a pulse passed this gauge: a trace, not a flat line


def test_switching_curve_figure_marks_missing_thresholds(tmp_path):
    """A velocity without a threshold is marked on the axis edge, never drawn
    as a value; the axes carry physical names and units."""
    from jaxgran.plots.figures import switching_curve_figure

    curve = threshold_mod.SwitchingCurve(
        velocities=np.array([0.2, 0.44, 1.0]), thresholds=np.array([0.3, np.nan, 2.6]),
        found=np.array([True, False, True]), derivative=np.array([0.2, np.nan, 0.1]), level=0.3,
        power_law=(2.6, 1.2), iterations=3, n_solves=30, time_unit="s", message="2 of 3")
    fig = switching_curve_figure(curve, tmp_path / "c.svg", param="magnetic_force", unit="N")
    ax = fig.axes[0]
    assert ax.get_xlabel() == "striker impact velocity (m/s)" and ax.get_ylabel().endswith("(N)")
    assert "Switching curve" in ax.get_title() and "2 of 3 velocities" in ax.get_title()
    points, fit, missing = ax.get_lines()
    np.testing.assert_array_equal(points.get_xdata(), [0.2, 1.0])
    np.testing.assert_array_equal(missing.get_xdata(), [0.44])
    assert fit.get_ydata()[0] == pytest.approx(2.6 * 0.2**1.2) and fit.get_xdata()[-1] == 1.0  # C v^p, in N
    assert (tmp_path / "c.svg").exists()


def test_plotting_is_lazy_and_leaves_the_backend_alone():
    """matplotlib is imported only to draw, and never through pyplot: the
    user's backend (a notebook's inline one) is left as it is."""
    code = ("import sys, os, jaxgran, jaxgran.paper.reproduce, jaxgran.cli; "
            "assert 'matplotlib' not in sys.modules, 'imported eagerly'; "
            "import matplotlib; raw = lambda: dict.__getitem__(matplotlib.rcParams, 'backend'); before = raw(); "
            "import jaxgran.plots.figures as p; fig = p.new_figure(); ax = fig.subplots(); ax.plot([0, 1], [0, 1]); "
            "fig.savefig(os.devnull, format='png'); "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'; "
            "assert raw() == before")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
