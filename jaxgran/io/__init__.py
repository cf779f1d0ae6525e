"""Files: atomic writes (`files`), labelled netCDF datasets (`datasets`),
scenario TOML files (`scenario`), measured traces (`traces`) and saved runs
(`results`)."""

from . import datasets, files, results, scenario, traces
from .results import save_solution as save_solution, summary as summary, to_xarray as to_xarray
from .scenario import describe as describe
from .traces import Traces as Traces, read_signal as read_signal, read_traces as read_traces

__all__ = ["Traces", "datasets", "describe", "files", "read_signal", "read_traces", "results", "save_solution",
           "scenario", "summary", "to_xarray", "traces"]
