"""`jaxgran.model.materials`: a bad modulus, Poisson's ratio or density is
refused with a message that names the argument and the value."""

import math

import pytest

import jaxgran as jg


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(E=0.0, nu=0.3, density=8000), "E must be > 0"),
        (dict(E=-1e9, nu=0.3, density=8000), "E must be > 0"),
        (dict(E=193e9, nu=0.5, density=8000), r"nu must lie in \(-1, 0.5\)"),
        (dict(E=193e9, nu=-1.0, density=8000), r"nu must lie in \(-1, 0.5\)"),
        (dict(E=193e9, nu=0.3, density=0.0), "density must be > 0"),
        (dict(E=math.nan, nu=0.3, density=8000), "E must be finite, got nan"),
        (dict(E=193e9, nu=math.inf, density=8000), "nu must be finite"),
    ],
)
def test_bad_material(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jg.Material(**kwargs)
