"""`jaxgran.plots.modes_figure`: the spectrum panel shows every mode at its
frequency and each segment's band top, the shapes panel the localised modes
only, each normalised to its largest displacement; the figure reads well
(tests/figure_checks.py); a bad extension is refused before drawing."""

import numpy as np
import pytest
from figure_checks import check_readable

import jaxgran as jg

D = 4.76e-3


def _defect_chain():
    steel = jg.materials.ss316()
    segs = [jg.Segment(steel, 10, D, 0.45e-3, name="upper"), jg.Segment(steel, 1, D, 0.2e-3, name="light"),
            jg.Segment(jg.materials.ptfe(), 10, D, 0.123e-3, name="ptfe")]
    return jg.Setup(jg.Striker(0.47e-3, 0.44, steel), segs, jg.Wall(steel), gravity=9.81, magnetic_force=1.0)


def test_the_figure_shows_the_modes_and_the_localised_shapes(tmp_path):
    setup = _defect_chain()
    m = jg.modes(setup)
    bands = {n: b["band_top_hz"] for n, b in jg.model.spectrum.segment_bands(setup).items() if "band_top_hz" in b}
    assert set(bands) == {"upper", "ptfe"}
    fig = jg.plots.modes_figure(m, tmp_path / "m.png", bands=bands)
    check_readable("modes_figure", fig)
    ax = fig.axes[0]
    ax2 = next(a for a in fig.axes if a.get_title().startswith("localised modes"))
    xy = ax.collections[0].get_offsets()
    np.testing.assert_allclose(xy[:, 1], np.asarray(m.frequencies_hz) / 1e3)
    tops = sorted(line.get_ydata()[0] for line in ax.get_lines())
    np.testing.assert_allclose(tops, sorted(hi / 1e3 for _, hi in bands.values()))
    (j,) = m.localised()
    (line,) = ax2.get_lines()
    u = np.asarray(m.shapes[:, j])
    np.testing.assert_allclose(line.get_ydata(), u / np.max(np.abs(u)))
    assert np.argmax(np.abs(line.get_ydata())) + 1 == setup.bead("light", 1)
    assert (tmp_path / "m.png").stat().st_size > 0


def test_a_bad_extension_is_refused_before_drawing(tmp_path):
    m = jg.modes(_defect_chain())
    with pytest.raises(ValueError, match=r"cannot write a figure with extension '.jpg'"):
        jg.plots.modes_figure(m, tmp_path / "m.jpg")
    assert not list(tmp_path.iterdir())


def test_the_transmission_figure_draws_each_amplitude_and_the_band_edges(tmp_path):
    """`transmission_figure` on a result-like object: each amplitude's curve is its transmission against
    the frequency in kHz (a failed lane left out), the y axis is logarithmic, and the band top and the
    highest mode are vertical lines at their frequencies."""
    import types

    f = np.array([5e3, 1e4, 2e4, 4e4])
    T = np.array([[1.0, 1.1], [0.9, 0.95], [0.5, 0.6], [1e-4, 2e-4]])
    failed = np.zeros_like(T, dtype=bool)
    failed[2, 1] = True
    res = types.SimpleNamespace(frequencies=f, amplitudes=np.array([1e-4, 2e-4]), amplitude_unit="N",
                                transmission=T, transmission_unit="1", failed=failed, window=(4e-3, 8e-3),
                                band_tops_hz={"steel": (31166.5, 31166.5)}, highest_mode_hz=30675.2)
    fig = jg.plots.transmission_figure(res, tmp_path / "t.png")
    check_readable("transmission_figure", fig)
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    curves = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    np.testing.assert_allclose(curves[0].get_xdata(), f / 1e3)
    np.testing.assert_allclose(curves[0].get_ydata(), T[:, 0])
    np.testing.assert_allclose(curves[1].get_ydata(), T[[0, 1, 3], 1])  # the failed lane is not drawn
    edges = sorted(ln.get_xdata()[0] for ln in ax.get_lines() if len(ln.get_xdata()) == 2)
    np.testing.assert_allclose(edges, [30.6752, 31.1665])
    assert (tmp_path / "t.png").stat().st_size > 0
    with pytest.raises(ValueError):
        jg.plots.transmission_figure(res, tmp_path / "t.bmp")
