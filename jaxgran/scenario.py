"""Scenario files: a TOML description of any set-up and its run options.

Layout (all values SI):

    [materials.NAME]          # optional custom materials
    E = 1.46e9                # Pa
    nu = 0.46                 # 1
    density = 2200.0          # kg/m^3

    [striker]
    mass = 4.7e-4             # kg
    velocity = 0.44           # m/s, toward the wall
    material = "alumina"      # a library or [materials] name
    shape = "flat"            # "flat" or "sphere"
    diameter = 4.76e-3        # m, sphere only

    [[segment]]               # one table per segment, impacted end first
    name = "steel"            # optional, defaults to the material name
    material = "ss316"
    count = 20
    diameter = 4.76e-3        # m
    mass = 4.5e-4             # kg, optional (default rho pi d^3 / 6)

    [wall]                    # omit for a free last bead
    material = "ss316"

    [load]
    gravity = 9.81            # m/s^2
    magnetic_force = 2.38     # N, on the first bead
    forces = [0.0, ...]       # N per bead, optional

    [chain]
    damping = 0.0             # N s/m, dashpot between touching neighbours
    interface = 2             # segments on the incident side

    [run]
    t_end = 1e-3              # s
    save_every = 1e-6         # s
    dt = 3e-8                 # s, optional (default: chosen automatically)
    solver = "pefrl"          # or "verlet", "tsit5", "dopri5", "dopri8"
"""

from __future__ import annotations

import tomllib

import numpy as np
import tomli_w

from . import materials as _materials
from .chain import Segment, Setup, Striker, Wall
from .materials import Material

_SCHEMA = {
    "striker": {"mass": float, "velocity": float, "material": str, "shape": str, "diameter": float},
    "segment": {"name": str, "material": str, "count": int, "diameter": float, "mass": float},
    "wall": {"material": str},
    "load": {"gravity": float, "magnetic_force": float, "forces": list},
    "chain": {"damping": float, "interface": int},
    "run": {"t_end": float, "save_every": float, "dt": float, "solver": str},
    "materials": {"E": float, "nu": float, "density": float},
}
_REQUIRED = {
    "striker": ("mass", "velocity", "material"),
    "segment": ("material", "count", "diameter"),
    "wall": ("material",),
    "materials": ("E", "nu", "density"),
}
RUN_KEYS = tuple(_SCHEMA["run"])


class ScenarioError(ValueError):
    """A scenario file has an unknown key, a wrong type or a missing value."""


def _check_table(where: str, kind: str, table) -> dict:
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} must be a table, got {type(table).__name__}")
    schema = _SCHEMA[kind]
    for key, value in table.items():
        if key not in schema:
            raise ScenarioError(f"unknown key {where}.{key}; valid keys: {', '.join(schema)}")
        want = schema[key]
        ok = isinstance(value, want) and not isinstance(value, bool)
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            ok = True
        if not ok:
            raise ScenarioError(
                f"{where}.{key} must be {want.__name__}, got {type(value).__name__} {value!r}"
            )
        if key == "forces" and not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
            raise ScenarioError(f"{where}.forces must be a list of numbers (N), got {value!r}")
    for key in _REQUIRED.get(kind, ()):
        if key not in table:
            raise ScenarioError(f"missing key {where}.{key}")
    return table


def from_dict(doc: dict) -> tuple[Setup, dict]:
    """Build (setup, run options) from a parsed scenario document."""
    allowed = {"striker", "segment", "wall", "load", "chain", "run", "materials"}
    for key in doc:
        if key not in allowed:
            raise ScenarioError(f"unknown table [{key}]; valid: {', '.join(sorted(allowed))}")
    custom = {}
    for name, t in doc.get("materials", {}).items():
        t = _check_table(f"materials.{name}", "materials", t)
        custom[name] = Material(t["E"], t["nu"], t["density"], name=name)

    def material(where, name):
        if name in custom:
            return custom[name]
        try:
            return _materials.get(name)
        except ValueError as e:
            raise ScenarioError(f"{where}: {e} (or define [materials.{name}])") from None

    if "striker" not in doc:
        raise ScenarioError("missing table [striker]")
    st = _check_table("striker", "striker", doc["striker"])
    striker = Striker(
        st["mass"], st["velocity"], material("striker.material", st["material"]),
        shape=st.get("shape", "flat"), diameter=st.get("diameter"),
    )
    segs_doc = doc.get("segment", [])
    if not isinstance(segs_doc, list) or not segs_doc:
        raise ScenarioError("need at least one [[segment]] table")
    segments = []
    for i, t in enumerate(segs_doc):
        t = _check_table(f"segment[{i}]", "segment", t)
        segments.append(
            Segment(material(f"segment[{i}].material", t["material"]), t["count"], t["diameter"],
                    t.get("mass"), name=t.get("name"))
        )
    wall = None
    if "wall" in doc:
        w = _check_table("wall", "wall", doc["wall"])
        wall = Wall(material("wall.material", w["material"]))
    load = _check_table("load", "load", doc.get("load", {}))
    chain = _check_table("chain", "chain", doc.get("chain", {}))
    run = _check_table("run", "run", doc.get("run", {}))
    setup = Setup(
        striker, segments, wall,
        gravity=load.get("gravity", 0.0),
        magnetic_force=load.get("magnetic_force", 0.0),
        forces=load.get("forces"),
        damping=chain.get("damping", 0.0),
        interface=chain.get("interface"),
    )
    return setup, dict(run)


def loads(text: str) -> tuple[Setup, dict]:
    """Parse scenario TOML text into (setup, run options)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"invalid TOML: {e}") from None
    return from_dict(doc)


def load(path) -> tuple[Setup, dict]:
    """Read a scenario file into (setup, run options)."""
    with open(path, encoding="utf-8") as f:
        return loads(f.read())


def to_dict(setup: Setup, run: dict | None = None) -> dict:
    """The scenario document of `setup` (every material written out in full)."""

    def f(x):
        return float(np.asarray(x))

    mats = {}

    def mat(m: Material):
        mats[m.name] = {"E": f(m.E), "nu": f(m.nu), "density": f(m.density)}
        return m.name

    st = setup.striker
    striker = {"mass": f(st.mass), "velocity": f(st.velocity), "material": mat(st.material), "shape": st.shape}
    if st.diameter is not None:
        striker["diameter"] = f(st.diameter)
    segments = []
    for s in setup.segments:
        t = {"name": s.name, "material": mat(s.material), "count": s.count, "diameter": f(s.diameter)}
        if s.mass is not None:
            t["mass"] = f(s.mass)
        segments.append(t)
    doc = {"striker": striker, "segment": segments}
    if setup.wall is not None:
        doc["wall"] = {"material": mat(setup.wall.material)}
    load = {"gravity": f(setup.gravity), "magnetic_force": f(setup.magnetic_force)}
    forces = np.asarray(setup.forces, dtype=float)
    if np.any(forces != 0):
        load["forces"] = forces.tolist()
    doc["load"] = load
    doc["chain"] = {"damping": f(setup.damping), "interface": setup.interface}
    if run:
        doc["run"] = {k: v for k, v in run.items() if v is not None}
    doc["materials"] = mats
    return doc


def dumps(setup: Setup, run: dict | None = None) -> str:
    """Scenario TOML text for `setup` (and run options)."""
    header = "# jaxgran scenario; SI units (kg, m, s, N, Pa). See jaxgran.scenario.\n"
    return header + tomli_w.dumps(to_dict(setup, run))
