"""`jaxgran.integrate.simulate`, the entry point's own checks: a set-up changed
with eqx.tree_at (which bypasses __init__) is validated again before it runs."""

import equinox as eqx
import pytest

import jaxgran as jg
from jaxgran.model import materials

D = 4.76e-3


def good_setup(**kw):
    mat = materials.ss316()
    st = kw.pop("striker", jg.Striker(0.45e-3, 0.44, mat))
    segs = kw.pop("segments", [jg.Segment(mat, 3, D)])
    return jg.Setup(st, segs, jg.Wall(mat), **kw)


def test_modified_setup_is_revalidated():
    """tree_at bypasses __init__; simulate re-checks the concrete set-up."""
    bad = eqx.tree_at(lambda s: s.segments[0].material.E, good_setup(), -5.0)
    with pytest.raises(ValueError, match="E must be > 0, got -5.0"):
        jg.simulate(bad, 1e-5)
