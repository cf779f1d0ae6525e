"""Files: atomic writes, netCDF datasets, scenario TOML files, measured traces and saved runs."""

from . import datasets, files, results, scenario, traces
