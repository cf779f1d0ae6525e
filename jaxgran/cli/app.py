"""The `jaxgran` command line: one module per command (`jaxgran.cli.simulate`,
...), their shared option groups in `jaxgran.cli.common`."""

from __future__ import annotations

import argparse
import sys

from .._version import __version__
from . import fit, interrupt, modes, optimise, plot, preset, reproduce, simulate, sweep, threshold

COMMANDS = (simulate, preset, sweep, plot, optimise, threshold, fit, modes, reproduce)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxgran", description="Differentiable granular-chain simulator (SI units).")
    p.add_argument("--version", action="version", version=f"jaxgran {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return p


def main(argv=None) -> int:
    if argv is None:  # run as the program: Ctrl-C ends it the same way whatever it is doing (cli.interrupt)
        interrupt.install()
    args = build_parser().parse_args(argv)
    if argv is None:  # run as the program (not called in-process): one CPU device per core, before JAX starts
        from ..integrate.devices import default_cpu_devices

        try:
            default_cpu_devices()
        except ValueError as e:
            raise SystemExit(f"error: {e}") from None
    import jax

    jax.config.update("jax_enable_x64", True)  # the CLI owns its process: float64, as jaxgran needs
    try:
        return args.func(args)
    except KeyboardInterrupt:  # called in-process (main([...])): the caller's SIGINT, as Python delivers it
        print("\n" + interrupt.line(), file=sys.stderr)  # on its own line after a progress bar
        return interrupt.EXIT_INTERRUPTED
