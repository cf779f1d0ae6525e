"""Files: atomic writes, netCDF datasets, scenario TOML files, measured traces and saved runs."""

from . import datasets, files, results, scenario, traces
from .results import save_solution, summary, to_xarray

__all__ = ["datasets", "files", "results", "save_solution", "scenario", "summary", "to_xarray", "traces"]
