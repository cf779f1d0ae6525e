"""`jaxgran.model.presets` and the other named libraries: an unknown preset,
material or segment is refused listing the valid names."""

import pytest

import jaxgran as jg
from jaxgran.model import materials

D = 4.76e-3


def good_setup(**kw):
    mat = materials.ss316()
    st = kw.pop("striker", jg.Striker(0.45e-3, 0.44, mat))
    segs = kw.pop("segments", [jg.Segment(mat, 3, D)])
    return jg.Setup(st, segs, jg.Wall(mat), **kw)


def test_unknown_names():
    with pytest.raises(ValueError, match="unknown preset 'fig9'; valid names: fig1, fig2, fig3"):
        jg.presets.get("fig9")
    with pytest.raises(ValueError, match="unknown material 'unobtainium'; valid names: alumina"):
        materials.get("unobtainium")
    with pytest.raises(ValueError, match="unknown segment 'copper'"):
        good_setup().bead("copper", 1)
