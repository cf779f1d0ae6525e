"""What every `jaxgran` command shares: the option groups (argparse parents:
the scenario, the run options, --quiet), the set-up they name, the run
options they fill (`jaxgran.RunOptions`, from a scenario's `[run]` table with
the flags over it), and the mapping of the library's refusals to the flag or
table entry that caused them, so nothing is checked twice.

Nothing here imports JAX at module level: `jaxgran --help` stays fast.
"""

from __future__ import annotations

import argparse
import contextlib
import sys

#: The run options a scenario's [run] table and the flags may give, with their flags.
RUN_FLAGS = {"t_end": "--t-end", "save_every": "--save-every", "dt": "--dt", "solver": "--solver",
             "accuracy": "--accuracy"}


def scenario_parent() -> argparse.ArgumentParser:
    """The set-up: a scenario file or --preset."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("file", nargs="?", help="scenario TOML file")
    p.add_argument("--preset", help="a preset name (fig1, fig2, fig3, fig1_reversed, fig2_reversed)")
    return p


def run_parent(t_end: str = "end time of each simulation, s (default: the [run] table's, else the command's)",
               accuracy: str = "absolute tolerance on what the command reads: the step from a pilot (not with --dt)",
               solvers: str = "pefrl (default, 4th order) or verlet",
               save_every: str = "save interval, s") -> argparse.ArgumentParser:
    """The run options (`jaxgran.RunOptions`): the scenario's [run] table
    fills them, these flags override it."""
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("run options (override the scenario's [run] table)")
    g.add_argument("--t-end", dest="t_end", type=float, help=t_end)
    g.add_argument("--save-every", dest="save_every", type=float, help=save_every)
    g.add_argument("--dt", type=float, help="step, s: the fixed step of pefrl and verlet, the first step of an adaptive "
                                            "solver (default: automatic)")
    g.add_argument("--solver", help=solvers)
    g.add_argument("--accuracy", type=float, metavar="A", help=accuracy)
    return p


def quiet_parent() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--quiet", action="store_true", help="no progress bar (by default one on a terminal's stderr)")
    return p


def run_options(args, table: dict, keep=("t_end", "save_every", "dt", "solver"), **defaults):
    """(`RunOptions`, where each option came from): the command's `defaults`,
    then the [run] table's entries among `keep`, then the flags given. With
    --accuracy, the table's dt yields (the pilot chooses the step); --dt with
    it is refused. A refusal names the flag or the table entry."""
    from ..integrate.options import RunOptions

    values, source = {}, {}
    for k, v in defaults.items():
        values[k], source[k] = v, "the default"
    for k in keep:
        if k in table:
            values[k], source[k] = table[k], f"[run] {k}"
    for k, flag in RUN_FLAGS.items():
        v = getattr(args, k, None)
        if v is not None:
            values[k], source[k] = v, flag
    if "accuracy" in values and source.get("dt", "").startswith("[run]"):
        values.pop("dt")
    with refusals(source):
        return RunOptions(**values), source


@contextlib.contextmanager
def refusals(source: dict):
    """A library `OptionError` as 'error: FLAG: message', FLAG the flag or
    [run] entry that gave the option (`source`: option -> where it came from)."""
    from ..integrate.options import OptionError

    try:
        yield
    except OptionError as e:
        where = source.get(e.option)
        if where in (None, "the default"):
            where = RUN_FLAGS.get(e.option, e.option)
        raise SystemExit(f"error: {where}: {e}") from None


def run_record(opts, dt=None) -> dict:
    """The run options as a scenario's [run] table holds them (what a saved file records)."""
    out = {k: getattr(opts, k) for k in ("t_end", "save_every", "dt", "solver") if getattr(opts, k) is not None}
    if dt is not None:
        out["dt"] = dt
    return out


def load_setup(args):
    from ..io import scenario
    from ..model import presets

    if bool(args.preset) == bool(args.file):
        raise SystemExit("error: give exactly one of --preset NAME or FILE.toml")
    if args.preset:
        try:
            return presets.get(args.preset), presets.run_defaults(args.preset)
        except ValueError as e:
            raise SystemExit(f"error: {e}") from None
    try:
        return scenario.load(args.file)
    except (OSError, ValueError) as e:  # the message names the file
        raise SystemExit(f"error: {e}") from None


def check_out(path, flag: str = "--out") -> None:
    from ..io.files import check_writable

    try:
        check_writable(path)
    except ValueError as e:
        raise SystemExit(f"error: {flag}: {e}") from None


def given_once(flag: str, names, what: str) -> None:
    """Refuse a repeatable flag that names the same thing twice (the first would be dropped)."""
    twice = sorted({n for n in names if list(names).count(n) > 1})
    if twice:
        raise SystemExit(f"error: {flag} {', '.join(twice)} given more than once; give each {what} once")


def parse_param_range(text: str, usage: str, *, allow_start: bool = False):
    """NAME=LO:HI (or, with allow_start, NAME=LO:HI:START), SI units -> (name, lo,
    hi, start or None); SystemExit(usage) for anything else."""
    if "=" not in text:
        raise SystemExit(usage)
    name, spec = (x.strip() for x in text.split("=", 1))
    parts = spec.split(":")
    if not name or len(parts) not in ((2, 3) if allow_start else (2,)):
        raise SystemExit(usage)
    try:
        lo, hi, *start = (float(x) for x in parts)
    except ValueError:
        raise SystemExit(usage) from None
    return name, lo, hi, (start[0] if start else None)


def meter(args):
    """--quiet: no meter; else the default (a bar where stderr is a terminal)."""
    from ..integrate.progress import AutoProgressMeter, NoProgressMeter

    return NoProgressMeter() if getattr(args, "quiet", False) else AutoProgressMeter()


def note(est) -> None:
    """The estimate on stderr, one line, before a large run."""
    if est.large:
        print(f"jaxgran: large run: {est}", file=sys.stderr)


def write_or_recover(write, out, kept: str = "") -> None:
    """`write(out)`; if it fails, write the results to a recovery file with the
    same writer and exit 1 with a message that names it."""
    from ..io.files import write_recovered

    try:
        write(out)
    except (OSError, RuntimeError) as e:
        where = write_recovered(write, out)
        saved = (f"the results are in {where}" if where is not None
                 else "no recovery file could be written either; the results are lost")
        raise SystemExit(f"error: cannot write {out} ({getattr(e, 'strerror', None) or e}); {saved}{kept}") from None


def failed_path(out) -> str:
    """Where a failed run is kept for diagnosis: NAME.failed.EXT beside `out`."""
    import os

    stem, ext = os.path.splitext(str(out))
    return f"{stem}.failed{ext}"


def step_hint(setup, opts, source: dict) -> str:
    """For a run that failed at a step the user chose: which flag or [run]
    entry gave it, and the step `choose_dt` would take; else ''."""
    from ..integrate.stepping import choose_dt

    where = source.get("dt")
    if opts.dt is None or where in (None, "the default"):
        return ""
    try:
        default = choose_dt(setup, solver=opts.solver)
    except ValueError:
        return ""
    return (f"; the step came from {where} = {opts.dt:g} s, {opts.dt / default:.3g} times the {default:.4g} s "
            f"that choose_dt takes for this set-up: lower it, or leave it to the default")


def keep_failed(write, out) -> str:
    """Write a failed run to `failed_path(out)` (nothing at `out`), and return
    the words that name where it went."""
    from ..io.files import write_recovered

    failed = failed_path(out)
    try:
        write(failed)
        return f"nothing was written at {out}; the failed run is in {failed} for diagnosis"
    except (OSError, RuntimeError):
        where = write_recovered(write, failed)
        kept = f"the failed run is in {where}" if where is not None else "the failed run could not be written"
        return f"nothing was written at {out}; {kept}"


LIMITS_HELP = """limits:
  Before any compiling, jaxgran estimates the steps, the saved bytes and the
  output size; a large run (over ~10 s or 100 MB) prints that estimate on stderr
  first. A run of more than 1e9 fixed steps (e.g. a dt far too small), one whose
  saved fields would pass 4 GB, or a chain of more than 1e6 beads is refused with
  'error: ...' saying what to change (dt, t_end, save_every, the counts).
  If the output file cannot be written at the end, the results go to a recovery
  file (OUT.recovered-PID.EXT beside it, else in the temp directory), the error
  names it, and the exit status is 1. A run that fails (a non-finite state, the
  energy tolerance exceeded, every lane of a sweep failed) writes nothing at the
  output path: it is kept as OUT.failed.EXT, named in the error, exit status 1."""


def check_seed(args) -> None:
    """Refuse --seed with one start: the seed places the starts after the first (fit, optimise)."""
    if args.seed is not None and args.starts == 1:
        raise SystemExit("error: --seed places the starts after the first, and --starts is 1: give --starts K > 1, "
                         "or no --seed")
