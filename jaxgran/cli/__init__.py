"""The `jaxgran` command line: one module per command, their shared option
groups in `common`. Imports JAX only once a command runs."""

from .app import build_parser, main

__all__ = ["build_parser", "main"]
