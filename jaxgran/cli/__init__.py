"""The `jaxgran` command line (imports JAX only once a command runs)."""

from .commands import build_parser, main

__all__ = ["build_parser", "main"]
