"""Named set-ups from the paper (Nesterenko et al., PRL 95, 158702, 2005),
with the parameters of docs/physics.md ("The experiment and the presets"),
and helpers for graded chains (`tapered`, `decorated`).

- fig1: alumina striker (0.47 g, flat face, 0.44 m/s) on 1 chrome-steel
  magnetic bead, 20 stainless-steel beads, 21 PTFE beads, steel wall; gravity on,
  no magnetic force.
- fig2: fig1 with a 2.38 N magnetic force on the top bead.
- fig3: 1 magnetic + 1899 stainless beads (1900 steel) over 100 PTFE beads, no
  gravity, 2.38 N magnetic force, a striker of the steel bead's mass (a 316
  sphere) at 0.44 m/s.
- fig1_reversed, fig2_reversed: the fig1/fig2 column struck from the PTFE end
  (PTFE, steel, magnetic bead, wall). The preload is a constant force on the
  first (impacted, PTFE) bead, so that the interface carries the same static
  force as in fig2 (our modelling choice: the paper does not say how it
  preloaded the reversed column).
"""

from __future__ import annotations

import numpy as np

from . import materials
from .._checks import check_count, check_positive
from .chain import Segment, Setup, Striker, Wall
from .materials import Material

__all__ = [
    "BEAD_DIAMETER", "GRAVITY", "IMPACT_VELOCITY", "MAGNETIC_FORCE", "PTFE_BEAD_MASS", "RUN_DEFAULTS",
    "STEEL_BEAD_MASS", "STRIKER_MASS", "decorated", "fig1", "fig1_reversed", "fig2", "fig2_reversed", "fig3", "get",
    "names", "protector", "run_defaults", "tapered",
]

BEAD_DIAMETER = 4.76e-3  # m
STEEL_BEAD_MASS = 0.45e-3  # kg
PTFE_BEAD_MASS = 0.123e-3  # kg
STRIKER_MASS = 0.47e-3  # kg, alumina cylinder
IMPACT_VELOCITY = 0.44  # m/s
MAGNETIC_FORCE = 2.38  # N
GRAVITY = 9.81  # m/s^2


def _magnet():
    return Segment(materials.chrome_steel(), 1, BEAD_DIAMETER, STEEL_BEAD_MASS, name="magnet")


def _steel(n=20):
    return Segment(materials.ss316(), n, BEAD_DIAMETER, STEEL_BEAD_MASS, name="steel")


def _ptfe(n=21):
    return Segment(materials.ptfe(), n, BEAD_DIAMETER, PTFE_BEAD_MASS, name="ptfe")


def _alumina_striker():
    return Striker(STRIKER_MASS, IMPACT_VELOCITY, materials.alumina(), shape="flat")


def fig1() -> Setup:
    """Paper Fig. 1: no magnetic preload, gravity on.

    Example:
        ```python
        sol = jg.simulate(jg.presets.fig1(), 3e-4)
        print(f"{float(sol.energy_fraction('transmitted')[-1]):.3f} of E_in in the PTFE at 300 us")
        ```
    """
    return Setup(
        _alumina_striker(), (_magnet(), _steel(), _ptfe()), Wall(materials.ss316()),
        gravity=GRAVITY, magnetic_force=0.0, interface=2,
    )


def fig2() -> Setup:
    """Paper Fig. 2: 2.38 N magnetic preload on the top bead, gravity on.

    Example:
        ```python
        setup = jg.presets.fig2()
        sol = jg.simulate(setup, 3e-4)
        print(f"{float(sol.energy_fraction('transmitted')[-1]):.3f} of E_in in the PTFE at 300 us")
        ```
    """
    return Setup(
        _alumina_striker(), (_magnet(), _steel(), _ptfe()), Wall(materials.ss316()),
        gravity=GRAVITY, magnetic_force=MAGNETIC_FORCE, interface=2,
    )


def fig3() -> Setup:
    """Paper Fig. 3: 1900 steel + 100 PTFE beads, no gravity, 2.38 N preload,
    a striker of the steel bead's mass.

    Example:
        ```python
        setup = jg.presets.fig3()
        print({seg.name: seg.count for seg in setup.segments}, setup.striker.shape, "striker")
        print(jg.presets.run_defaults("fig3"))  # a 20 ms run, s
        ```
    """
    striker = Striker(STEEL_BEAD_MASS, IMPACT_VELOCITY, materials.ss316(), shape="sphere", diameter=BEAD_DIAMETER)
    return Setup(
        striker, (_magnet(), _steel(1899), _ptfe(100)), Wall(materials.ss316()),
        gravity=0.0, magnetic_force=MAGNETIC_FORCE, interface=2,
    )


def _reversed(force: float) -> Setup:
    return Setup(
        _alumina_striker(), (_ptfe(), _steel(), _magnet()), Wall(materials.ss316()),
        gravity=GRAVITY, magnetic_force=force, interface=1,
    )


def fig1_reversed() -> Setup:
    """The fig1 column struck from the PTFE end (no preload).

    Example:
        ```python
        setup = jg.presets.fig1_reversed()
        print([seg.name for seg in setup.segments])  # ['ptfe', 'steel', 'magnet']: the PTFE end is struck
        print(float(setup.magnetic_force), "N preload")
        ```
    """
    return _reversed(0.0)


def fig2_reversed() -> Setup:
    """The fig2 column struck from the PTFE end, 2.38 N on the impacted bead.

    Example:
        ```python
        setup = jg.presets.fig2_reversed()
        F0 = jg.static_state(setup)[0]  # N
        print(f"{float(setup.magnetic_force)} N on the first PTFE bead; {float(F0[setup.interface_contact()]):.3f} N "
              "at the interface")
        ```
    """
    return _reversed(MAGNETIC_FORCE)


_PRESETS = {f.__name__: f for f in (fig1, fig2, fig3, fig1_reversed, fig2_reversed)}


def names() -> tuple[str, ...]:
    """Valid preset names.

    Example:
        ```python
        for name in jg.presets.names():
            print(name, jg.presets.get(name).n_beads, "beads")
        ```
    """
    return tuple(_PRESETS)


def get(name: str) -> Setup:
    """The preset called `name`; raises ValueError listing the valid names.

    Example:
        ```python
        setup = jg.presets.get("fig2")
        print(setup.n_beads, "beads,", float(setup.magnetic_force), "N preload")
        try:
            jg.presets.get("fig4")
        except ValueError as err:
            print(err)  # unknown preset 'fig4'; valid names: fig1, fig2, ...
        ```
    """
    try:
        return _PRESETS[name]()
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; valid names: {', '.join(names())}") from None


#: Default run options of each preset (seconds).
RUN_DEFAULTS = {
    "fig1": {"t_end": 1e-3, "save_every": 1e-6},
    "fig2": {"t_end": 1e-3, "save_every": 1e-6},
    "fig3": {"t_end": 20e-3, "save_every": 2e-5},
    "fig1_reversed": {"t_end": 1e-3, "save_every": 1e-6},
    "fig2_reversed": {"t_end": 1e-3, "save_every": 1e-6},
}


def run_defaults(name: str) -> dict:
    """Default run options (t_end, save_every) of the preset `name`.

    Example:
        ```python
        opts = jg.presets.run_defaults("fig2")  # for jg.simulate(jg.presets.get("fig2"), **opts)
        print(opts)  # {'t_end': 0.001, 'save_every': 1e-06}, s
        print(round(opts["t_end"] / opts["save_every"]) + 1, "saves")
        ```
    """
    get(name)
    return dict(RUN_DEFAULTS[name])


# ---- graded chains -------------------------------------------------------------------


def tapered(material: Material, count: int, d0: float, ratio: float, *, name: str | None = None) -> Segment:
    """A tapered segment: bead diameters d_k = d0 (1 - ratio)^k, k = 0..count-1
    from the impacted end, masses rho pi d_k^3 / 6 from the material's density.

    `ratio` in [0, 1): 0 is a uniform chain; a positive ratio shrinks the beads
    toward the far end (the shock-absorbing taper). Source: R. L. Doney and
    S. Sen, Phys. Rev. Lett. 97, 155502 (2006); docs/physics.md, "Per-bead
    parameters".

    Example:
        ```python
        steel = jg.materials.ss316()
        taper = jg.presets.tapered(steel, 8, 6e-3, 0.05, name="taper")  # 6 mm first, each bead 5 % smaller
        print(np.round(taper.diameter * 1e3, 3), "mm")
        striker = jg.Striker(1e-3, 0.44, steel, shape="sphere", diameter=6e-3)  # 1 g, 0.44 m/s
        sol = jg.simulate(jg.Setup(striker, [taper], jg.Wall(steel)), 1e-4, fields=("contact_force",))
        print(f"peak wall force {float(sol.contact_force[:, -1].max()):.2f} N")
        ```
    """
    check_count("tapered: count", count)
    check_positive("tapered: d0", d0)
    try:
        ratio = float(ratio)
    except (TypeError, ValueError):
        raise ValueError(f"tapered: ratio must be a number in [0, 1), got {ratio!r}") from None
    if not 0.0 <= ratio < 1.0:
        raise ValueError(f"tapered: ratio must lie in [0, 1), got {ratio!r}")
    d = float(d0) * (1.0 - ratio) ** np.arange(count)
    if not d[-1] > 1e-9 * float(d0):  # the last beads would shrink to nothing (or underflow to 0)
        raise ValueError(f"tapered: with ratio {ratio!r} over {count} beads the last bead's diameter is "
                         f"{d[-1]:.3g} m, under 1e-9 of d0: use a smaller ratio or fewer beads")
    return Segment(material, count, d, name=name)


def decorated(material: Material, count: int, d_large: float, d_small: float, *,
              name: str | None = None) -> Segment:
    """A decorated segment: `count` beads alternating large (diameter d_large,
    first at the impacted end) and small (d_small), of one material, masses
    from its density. Source: Doney and Sen (2006); docs/physics.md,
    "Per-bead parameters".

    Example:
        ```python
        seg = jg.presets.decorated(jg.materials.ss316(), 6, 6e-3, 3e-3, name="decorated")  # m
        print(seg.diameter * 1e3, "mm")  # [6. 3. 6. 3. 6. 3.]
        print(np.round(seg.bead_mass * 1e3, 4), "g")
        ```
    """
    check_count("decorated: count", count)
    check_positive("decorated: d_large", d_large)
    check_positive("decorated: d_small", d_small)
    d = np.where(np.arange(count) % 2 == 0, float(d_large), float(d_small))
    return Segment(material, count, d, name=name)


# ---- design problems -----------------------------------------------------------------


def protector(n_chain: int = 10, n_protector: int = 10) -> Setup:
    """A granular protector (the design problem of `jaxgran.optimise`): a
    stainless-steel sphere (the steel bead's mass, 0.44 m/s) strikes
    `n_chain` stainless-steel beads, which carry the pulse into `n_protector`
    beads in front of a steel wall. The protector starts as stainless-steel
    beads (one mass and modulus per bead, so that each can be designed); no
    gravity, no preload. After Fraternali, Porter and Daraio, Mech. Adv.
    Mat. Struct. 17, 1 (2010), where the protector's layers are designed to
    lower the force on the wall.

    Example:
        ```python
        setup = jg.presets.protector(n_chain=10, n_protector=10)
        print(setup.segments[1].material.E.shape, "moduli to design, Pa")  # (10,): one per protector bead
        sol = jg.simulate(setup, 3e-4, fields=("contact_force",))
        print(f"peak wall force {float(jg.PeakWallForce()((sol,))):.2f} N")  # the objective to lower
        ```
    """
    check_count("protector: n_chain", n_chain)
    check_count("protector: n_protector", n_protector)
    steel = materials.ss316()
    striker = Striker(STEEL_BEAD_MASS, IMPACT_VELOCITY, steel, shape="sphere", diameter=BEAD_DIAMETER)
    shield = Material(np.full(n_protector, float(steel.E)), steel.nu, steel.density, name="protector")
    return Setup(
        striker,
        (Segment(steel, n_chain, BEAD_DIAMETER, STEEL_BEAD_MASS, name="steel"),
         Segment(shield, n_protector, np.full(n_protector, BEAD_DIAMETER), np.full(n_protector, STEEL_BEAD_MASS),
                 name="protector")),
        Wall(materials.ss316()), interface=1,
    )


_PRESETS["protector"] = protector
RUN_DEFAULTS["protector"] = {"t_end": 1e-3, "save_every": 1e-6}
