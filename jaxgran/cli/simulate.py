"""`jaxgran simulate`: one run of a scenario or preset, written to .nc or .npz."""

from __future__ import annotations

import argparse
import sys

from .common import LIMITS_HELP, check_out, keep_failed, load_setup, meter, note, quiet_parent, refusals, \
    run_options, run_parent, run_record, scenario_parent, step_hint, write_or_recover


def cmd_simulate(args) -> int:
    from ..integrate.estimate import estimate
    from ..integrate.solution import check_fields
    from ..integrate.simulate import simulate
    from ..integrate.solve import make_config
    from ..io.results import save_solution, summary
    from ..model.params import validate

    setup, table = load_setup(args)
    opts, source = run_options(args, table, t_end=1e-3)
    if not str(args.out).endswith((".npz", ".nc")):
        raise SystemExit(f"error: --out {args.out!r}: a run is written as .nc (netCDF4) or .npz")
    check_out(args.out)
    try:
        fields = None if args.fields is None else check_fields([f.strip() for f in args.fields.split(",")], setup)
    except ValueError as e:
        raise SystemExit(f"error: --fields {args.fields!r}: {e}") from None
    try:
        with refusals(source):
            validate(setup)
            # refusals (jaxgran.integrate.estimate) come here; with --accuracy, at the default step
            # first, and again at the pilot's (simulate checks its own configuration)
            note(estimate(setup, make_config(setup, options=opts.replace(accuracy=None), fields=fields)))
            sol = simulate(setup, options=opts, fields=fields, throw=False, progress_meter=meter(args))
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    if sol.pilot is not None:
        print(sol.pilot)
    run = run_record(opts, sol.dt if sol.pilot is not None else None)
    print(summary(sol))
    if not bool(sol.ok):
        kept = keep_failed(lambda path: save_solution(path, sol, run), args.out)
        print(f"error: {sol.message()}{step_hint(setup, opts, source)}; {kept}", file=sys.stderr)
        return 1
    write_or_recover(lambda path: save_solution(path, sol, run), args.out)
    print(f"wrote {args.out}")
    return 0


def add_parser(sub) -> None:
    s = sub.add_parser(
        "simulate", help="run one set-up and write an .nc or .npz",
        parents=[scenario_parent(), run_parent(
            t_end="end time, s (default: the [run] table's, else 1e-3)",
            accuracy="absolute tolerance on the final reflected and transmitted energy fractions: the step from a "
                     "pilot (not with --dt)",
            solvers="pefrl (default, 4th order), verlet, tsit5, dopri5, dopri8"), quiet_parent()],
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=LIMITS_HELP)
    s.add_argument("--out", default="run.npz", help="output .nc (netCDF4) or .npz (default run.npz)")
    s.add_argument("--fields", metavar="NAME[,NAME...]",
                   help="fields to save (default: every field that applies; the running maxima over every step, "
                        "peak_force and peak_contact_energy, only when named); a name not known lists the valid ones")
    s.set_defaults(func=cmd_simulate)
