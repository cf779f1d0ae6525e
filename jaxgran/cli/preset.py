"""`jaxgran preset NAME`: a preset printed as a scenario TOML file."""

from __future__ import annotations

import sys


def cmd_preset(args) -> int:
    from ..io import scenario
    from ..model import presets

    try:
        setup = presets.get(args.name)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None
    sys.stdout.write(scenario.dumps(setup, presets.run_defaults(args.name)))
    return 0


def add_parser(sub) -> None:
    s = sub.add_parser("preset", help="print a preset as a scenario TOML file")
    s.add_argument("name")
    s.set_defaults(func=cmd_preset)
