"""The reproduction of the seed paper (`reproduce`, its `analysis`, the
`dissipation` revisit and its `figures`) and the documented design problems
(`design`)."""

from . import analysis, design, dissipation, reproduce
from .reproduce import reproduce as run_reproduction

__all__ = ["analysis", "design", "dissipation", "reproduce", "run_reproduction"]

# the figures (paper.figures) import matplotlib: loaded when first drawn
