"""Figures of runs, sweeps, switching curves and fits (matplotlib's Figure API
only; no pyplot state). Importing this package imports matplotlib."""

from . import figures, fits
from .figures import new_figure as new_figure, run_traces as run_traces, sweep_map as sweep_map
from .figures import switching_curve_figure as switching_curve_figure
from .fits import ellipse_figure as ellipse_figure, fit_traces as fit_traces
from .fits import identifiability_figure as identifiability_figure

__all__ = ["ellipse_figure", "figures", "fit_traces", "fits", "identifiability_figure", "new_figure", "run_traces",
           "sweep_map", "switching_curve_figure"]
