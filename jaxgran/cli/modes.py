"""`jaxgran modes`: the normal modes of a scenario's loaded static state
(`jaxgran.modes`), the bulk band of each segment, the localised modes; a JSON
record and a figure."""

from __future__ import annotations

import argparse

from .common import check_out, load_setup, scenario_parent

MODES_EPILOG = """output:
  Prints the number of modes and their frequencies (Hz), the bulk band of each
  segment's periodic chain (pass band [0, 2 sqrt(K/m)], K = dF/d delta at the
  segment's static contact forces: a range where gravity grows them along it),
  and the localised modes: participation ratio P = (sum u^2)^2 / sum u^4 below
  --localised-below beads (default 5), with the bead that moves most.
  Writes --out (default modes.json: every frequency, P, K_c and F0_c of each
  contact, the bands, and the shapes of the localised modes; format
  jaxgran-modes-1) and its figure --plot (default beside --out, .png), together
  or not at all. The striker is not a body of the spectrum (it rests on bead 1
  at zero force); every other contact must be loaded at rest: a chain with an
  open contact (no magnet, no gravity) is refused, naming the contact.
  See docs/physics.md, "Linear spectrum"."""


def cmd_modes(args) -> int:
    from ..io.files import all_or_none, write_json
    from ..model.spectrum import modes, segment_bands
    from ..plots.figures import format_of
    from ..plots.spectrum import modes_figure

    if not args.localised_below > 0:
        raise SystemExit(f"error: --localised-below must be > 0 beads, got {args.localised_below!r}")
    setup, _ = load_setup(args)
    out = args.out
    if not str(out).lower().endswith(".json"):
        raise SystemExit(f"error: --out {out!r}: the spectrum is written as .json")
    check_out(out)
    plot = args.plot or str(out)[: -len(".json")] + ".png"
    try:
        format_of(plot)
    except ValueError as e:
        raise SystemExit(f"error: --plot: {e}") from None
    check_out(plot, "--plot")
    try:
        result = modes(setup)
        bands = segment_bands(setup)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None

    import numpy as np

    f = np.asarray(result.frequencies_hz)
    P = np.asarray(result.participation)
    shapes = np.asarray(result.shapes)
    owner = [name for name, r in setup.segment_bodies().items() for _ in r]
    print(f"{f.size} modes of the loaded static state (beads 1..{f.size}; the striker is not a body): "
          f"{f[0]:.6g} Hz to {f[-1]:.6g} Hz")
    print("frequencies (Hz): " + " ".join(f"{x:.6g}" for x in f))
    print("bulk bands (pass band [0, 2 sqrt(K/m)] of each segment's periodic chain at its static forces):")
    for name, b in bands.items():
        if "reason" in b:
            print(f"  {name}: {b['beads']} bead(s), no band ({b['reason']})")
        else:
            (F_lo, F_hi), (t_lo, t_hi) = b["static_force"], b["band_top_hz"]
            print(f"  {name}: {b['beads']} beads, F0 {F_lo:.6g} to {F_hi:.6g} N, band top {t_lo:.6g} to {t_hi:.6g} Hz")
    chosen = result.localised(args.localised_below)
    localised = []
    for j in chosen:
        bead = int(np.argmax(np.abs(shapes[:, j])))
        localised.append({"mode": int(j) + 1, "frequency_hz": float(f[j]), "participation": float(P[j]),
                          "peak_bead": bead + 1, "segment": owner[bead], "shape": shapes[:, j]})
    print(f"localised modes (P < {args.localised_below:g} beads): " + ("none" if not localised else ""))
    for m in localised:
        print(f"  mode {m['mode']}: {m['frequency_hz']:.6g} Hz, P = {m['participation']:.4g}, largest at bead "
              f"{m['peak_bead']} ({m['segment']})")
    record = {
        "format": "jaxgran-modes-1",
        "source": args.file or f"preset {args.preset}",
        "units": {"frequencies_hz": "Hz", "omega": "rad/s", "participation": "beads", "stiffness": "N/m",
                  "static_force": "N", "masses": "kg", "shape": "kg^-1/2 (u^T M u = 1)"},
        "frequencies_hz": f, "omega": result.omega, "participation": P,
        "contacts": list(result.labels), "stiffness": result.stiffness, "static_force": result.static_force,
        "masses": result.masses, "bands": bands, "localised_below": args.localised_below, "localised": localised,
    }
    plot_bands = {n: b["band_top_hz"] for n, b in bands.items() if "band_top_hz" in b}
    with all_or_none():  # the record and its figure land together
        write_json(out, record)
        modes_figure(result, plot, localised_below=args.localised_below, bands=plot_bands)
    print(f"wrote {out} and {plot}")
    return 0


def add_parser(sub) -> None:
    s = sub.add_parser(
        "modes", help="normal modes of the loaded static state: frequencies, bands, localised modes",
        parents=[scenario_parent()], formatter_class=argparse.RawDescriptionHelpFormatter, epilog=MODES_EPILOG)
    s.add_argument("--out", default="modes.json", help="output .json (default modes.json)")
    s.add_argument("--plot", help="figure .png/.pdf/.svg (default: beside --out, .png)")
    s.add_argument("--localised-below", dest="localised_below", type=float, default=5.0, metavar="P",
                   help="a mode is localised when its participation ratio is below P beads (default 5)")
    s.set_defaults(func=cmd_modes)
