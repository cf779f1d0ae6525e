"""`jaxgran.io.traces`, measured gauge traces (docs/physics.md, "Identification
from gauge traces"): the CSV and .npz formats, NaN gaps and columns of different
lengths, the gauge names the paper uses (bodies 18, 14, 25, 29 of fig2), and
clear errors for wrong data."""

import numpy as np
import pytest

import jaxgran as jg
from jaxgran.io.traces import (
    Traces,
    gauge_bodies,
    gauge_body,
    read_traces,
    write_traces,
)


def test_paper_gauges_are_counted_from_the_interface():
    """steel:K counts up from the interfacial steel bead (the 1st), ptfe:K down from the first PTFE
    bead: in fig1/fig2 the paper's four gauges are bodies 18, 14, 25, 29 (docs/physics.md,
    "Gauges"); bead:I is body I."""
    setup = jg.presets.fig2()
    assert [gauge_body(setup, g) for g in ("steel:4", "steel:8", "ptfe:4", "ptfe:8")] == [18, 14, 25, 29]
    assert gauge_body(setup, "steel:1") == setup.interface_contact()  # the bead just above the interface
    assert gauge_body(setup, "ptfe:1") == setup.interface_contact() + 1
    assert gauge_body(setup, " bead : 18 ") == 18
    # the magnet segment sits on the near side too: counted from its end that faces the interface
    assert gauge_body(setup, "magnet:1") == 1
    # the reversed column: the PTFE is struck first, so ptfe:1 is the last PTFE bead above the steel
    rev = jg.presets.fig2_reversed()
    assert gauge_body(rev, "ptfe:1") == 21 and gauge_body(rev, "steel:1") == 22


@pytest.mark.parametrize("name,match", [
    ("steel8", "expected SEGMENT:K"),
    ("steel:x", "expected SEGMENT:K"),
    ("brass:2", "unknown segment 'brass'"),
    ("steel:21", r"K must be in \[1, 20\]"),
    ("steel:0", r"K must be in \[1, 20\]"),
    ("bead:43", r"I must be in \[1, 42\]"),
])
def test_bad_gauge_names_are_refused_with_the_reason(name, match):
    with pytest.raises(ValueError, match=match):
        gauge_body(jg.presets.fig2(), name)


def test_segment_gauges_need_an_interface_and_beads_are_named_once():
    single = jg.Setup(jg.presets._alumina_striker(), [jg.presets._steel(5)], jg.Wall(jg.materials.ss316()))
    with pytest.raises(ValueError, match="this set-up has none; name it bead:I"):
        gauge_body(single, "steel:2")
    assert gauge_body(single, "bead:2") == 2
    with pytest.raises(ValueError, match="'steel:4' and 'bead:18' are the same bead"):
        gauge_bodies(jg.presets.fig2(), ["steel:4", "bead:18"])


def test_csv_with_gaps_ragged_columns_and_comments(tmp_path):
    """Empty cells and NaN are gaps; a column shorter than t ends early; # lines are comments."""
    path = tmp_path / "traces.csv"
    path.write_text("# measured 2026-01-01\n"
                    "t,steel:8,ptfe:4\n"
                    "0.0,2.4,2.5\n"
                    "1e-6,,2.6\n"
                    "2e-6,2.6,NaN\n"
                    "3e-6,2.7\n"
                    "\n")
    tr = read_traces(path)
    np.testing.assert_array_equal(tr.t, [0.0, 1e-6, 2e-6, 3e-6])
    np.testing.assert_array_equal(tr.columns["steel:8"], [2.4, np.nan, 2.6, 2.7])
    np.testing.assert_array_equal(tr.columns["ptfe:4"], [2.5, 2.6, np.nan, np.nan])
    t, y = tr.samples("ptfe:4")
    np.testing.assert_array_equal(t, [0.0, 1e-6])
    np.testing.assert_array_equal(y, [2.5, 2.6])
    assert tr.n_samples("steel:8") == 3 and tr.gauges == ("steel:8", "ptfe:4")


def test_npz_columns_of_different_lengths_and_round_trips(tmp_path):
    t = np.linspace(0, 1e-4, 11)
    a = np.arange(11.0)
    a[3] = np.nan
    np.savez(tmp_path / "d.npz", t=t, **{"steel:8": a, "ptfe:4": np.ones(6)})
    tr = read_traces(tmp_path / "d.npz")
    assert np.isnan(tr.columns["ptfe:4"][6:]).all() and tr.n_samples("ptfe:4") == 6
    assert tr.n_samples("steel:8") == 10
    for ext in ("csv", "npz"):  # written and read back exactly, gaps included
        write_traces(tmp_path / f"back.{ext}", tr)
        again = read_traces(tmp_path / f"back.{ext}")
        np.testing.assert_array_equal(again.t, tr.t)
        for g in tr.columns:
            np.testing.assert_array_equal(again.columns[g], tr.columns[g])
    assert isinstance(read_traces({"t": t, "bead:3": a}), Traces)


@pytest.mark.parametrize("text,match", [
    ("time,steel:8\n0,1\n", "no time column 't'"),
    ("t,steel:8\n0,1\n2e-6,1\n1e-6,1\n", r"increase strictly: t\[1\] = 2e-06 s is followed by t\[2\] = 1e-06"),
    ("t,steel:8\n0,1\n0,1\n", "times must increase strictly"),
    ("t,steel:8\n0,1\n,2\n1e-6,3\n", "line 3: no time in column 't'"),
    ("t,steel:8\n0,1\n1e-6,abc\n", r"line 3, column 'steel:8': 'abc' is not a number"),
    ("t,steel:8\n0,1,5\n", "line 2: 3 cells but the header names 2 columns"),
    ("t,steel_8\n0,1\n", "gauge name 'steel_8': expected SEGMENT:K"),
    ("t,steel:8,steel:8\n0,1,2\n", "'steel:8' appear more than once"),
    ("t,steel:8\n0,\n1e-6,\n", "gauge column 'steel:8' holds no values"),
    ("t,steel:8\n0,inf\n", "readings must be finite"),
    ("t\n0\n", "no gauge columns"),
])
def test_wrong_csv_gets_a_clear_error(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_traces(path)


def test_wrong_sources_get_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        read_traces(tmp_path / "missing.csv")
    (tmp_path / "d.txt").write_text("t,steel:8\n")
    with pytest.raises(ValueError, match="read from .csv or .npz"):
        read_traces(tmp_path / "d.txt")
    with pytest.raises(ValueError, match="has 3 values but 't' has 2"):
        read_traces({"t": [0.0, 1.0], "steel:8": [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match="time t must be finite"):
        read_traces({"t": [0.0, np.nan], "steel:8": [1.0, 2.0]})
    with pytest.raises(ValueError, match="data must be"):
        read_traces(42)
