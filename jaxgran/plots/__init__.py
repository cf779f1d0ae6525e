"""Figures of runs, sweeps, switching curves, fits, spectra and transmission (matplotlib's Figure API
only; no pyplot state). Importing this package imports matplotlib."""

from . import figures, fits, spectrum
from .figures import new_figure as new_figure, run_traces as run_traces, sweep_map as sweep_map
from .figures import switching_curve_figure as switching_curve_figure
from .fits import ellipse_figure as ellipse_figure, fit_traces as fit_traces
from .fits import identifiability_figure as identifiability_figure
from .spectrum import modes_figure as modes_figure, transmission_figure as transmission_figure

__all__ = ["ellipse_figure", "figures", "fit_traces", "fits", "identifiability_figure", "modes_figure", "new_figure",
           "run_traces", "spectrum", "sweep_map", "switching_curve_figure", "transmission_figure"]
