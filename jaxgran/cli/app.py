"""The `jaxgran` command line: one module per command (`jaxgran.cli.simulate`,
...), their shared option groups in `jaxgran.cli.common`."""

from __future__ import annotations

import argparse
import os
import sys

from .._version import __version__
from . import fit, interrupt, modes, optimise, plot, preset, reproduce, simulate, sweep, threshold

COMMANDS = (simulate, preset, sweep, plot, optimise, threshold, fit, modes, reproduce)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxgran", description="Differentiable granular-chain simulator (SI units).")
    p.add_argument("--version", action="version", version=f"jaxgran {__version__}")
    _cache_flags(p, None)
    sub = p.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    for s in sub.choices.values():  # also after the command: jaxgran simulate ... --no-cache
        _cache_flags(s, argparse.SUPPRESS)
    return p


def _cache_flags(p: argparse.ArgumentParser, default) -> None:
    g = p.add_argument_group("compilation cache (jaxgran.integrate.cache)")
    g.add_argument("--cache-dir", metavar="DIR", default=default,
                   help="keep compiled programs in DIR (default: $JAXGRAN_CACHE_DIR, else $JAX_COMPILATION_CACHE_DIR, "
                        "else the user's cache directory, ~/.cache/jaxgran/xla on Linux)")
    g.add_argument("--no-cache", action="store_true", default=False if default is None else default,
                   help="compile everything afresh and keep nothing (as JAXGRAN_CACHE_DIR=off)")


def _use_cache(args) -> None:
    """The persistent compilation cache, on by default for the program (issue 26):
    a directory given by the flag or JAXGRAN_CACHE_DIR that cannot be used is
    refused before any work; the default directory, if it cannot be used, is
    skipped with a warning (the run goes on, compiling afresh). The exported
    programs (`jaxgran.integrate.exported`) are kept beside it, and only then."""
    from ..integrate import cache, exported

    exported.use(None)
    if args.no_cache:
        cache.disable_compilation_cache()
        return
    try:
        if args.cache_dir is not None:
            exported.use(cache.enable_compilation_cache(args.cache_dir, name="--cache-dir"))
            return
        explicit = os.environ.get(cache.CACHE_ENV, "").strip() != ""
        where = cache.enable_compilation_cache()
        if where is None:
            cache.disable_compilation_cache()  # JAXGRAN_CACHE_DIR=off: JAX's own default stays off too
        exported.use(where)
    except ValueError as e:
        if args.cache_dir is not None or explicit:
            raise SystemExit(f"error: {e}") from None
        print(f"warning: no compilation cache ({e}); set {cache.CACHE_ENV} to a writable directory, or "
              f"{cache.CACHE_ENV}=off", file=sys.stderr)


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
    if argv is None or args.cache_dir is not None or args.no_cache:
        _use_cache(args)  # the program's own; called in-process, only when a flag asks (the caller owns JAX's config)
    try:
        return args.func(args)
    except KeyboardInterrupt:  # called in-process (main([...])): the caller's SIGINT, as Python delivers it
        print("\n" + interrupt.line(), file=sys.stderr)  # on its own line after a progress bar
        return interrupt.EXIT_INTERRUPTED
