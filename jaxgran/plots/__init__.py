"""Figures (matplotlib's Figure API only; no pyplot state)."""

from . import figures, fits
