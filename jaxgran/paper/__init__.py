"""The reproductions of the papers and the documented design problems."""

from . import analysis, design, dissipation, reproduce

# the figures (paper.figures) import matplotlib: loaded when first drawn
