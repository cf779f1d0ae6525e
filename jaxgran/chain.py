"""Describing a granular column: striker, bead segments, wall and loads.

Conventions (SI units throughout):
- Bodies are numbered 0 = striker, then 1..N = beads from the impacted end to
  the wall. Displacement is positive along the impact direction (toward the wall).
- Contact c joins body c and body c + 1; with a wall, the last contact, N, is
  bead N against the wall.
- The state is the displacement from the touching, zero-field configuration
  (`physics.md`, "precision trap"); overlaps are differences of displacements.

Physical parameters are array leaves (sweepable, differentiable); bead counts,
names, shapes and the interface position are static structure.
"""

from __future__ import annotations

import functools
import math
import weakref
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._checks import check_count, check_finite, check_nonnegative, check_positive, is_concrete
from .contact import effective_modulus, effective_radius, hertz_prefactor, static_overlap
from .materials import Material


def sphere_mass(diameter, density):
    """m = rho pi d^3 / 6, kg."""
    return density * math.pi * diameter**3 / 6.0


class Segment(eqx.Module):
    """`count` identical spherical beads.

    Attributes:
        material: the beads' `Material`.
        count: number of beads (static).
        diameter: bead diameter, m.
        mass: bead mass, kg; `None` means rho pi d^3 / 6 from the material.
        name: label used in outputs (static); defaults to the material's name.
    """

    material: Material
    diameter: Float[Array, ""]
    mass: Float[Array, ""] | None
    count: int = eqx.field(static=True)
    name: str = eqx.field(static=True)

    def __init__(self, material: Material, count: int, diameter, mass=None, name: str | None = None):
        check_count("Segment.count", count)
        if not isinstance(material, Material):
            raise ValueError(f"Segment.material must be a Material, got {material!r}")
        self.material = material
        self.count = int(count)
        self.diameter = jnp.asarray(diameter, dtype=float)
        self.mass = None if mass is None else jnp.asarray(mass, dtype=float)
        self.name = material.name if name is None else str(name)

    def __check_init__(self):
        check_positive(f"Segment {self.name!r}: diameter", self.diameter)
        if self.mass is not None:
            check_positive(f"Segment {self.name!r}: mass", self.mass)

    @property
    def bead_mass(self):
        """Mass of one bead, kg."""
        if self.mass is not None:
            return self.mass
        return sphere_mass(self.diameter, self.material.density)


class Striker(eqx.Module):
    """The impactor, body 0. It starts touching bead 1 with zero overlap.

    Attributes:
        mass: kg.
        velocity: impact velocity toward the wall, m/s.
        material: its `Material` (for the contact modulus).
        shape: "flat" (R* = the bead's radius, e.g. a cylinder's flat end) or
            "sphere" (static).
        diameter: sphere diameter, m (required for "sphere", ignored for "flat").
    """

    mass: Float[Array, ""]
    velocity: Float[Array, ""]
    material: Material
    diameter: Float[Array, ""] | None
    shape: Literal["flat", "sphere"] = eqx.field(static=True)

    def __init__(self, mass, velocity, material: Material, shape: str = "flat", diameter=None):
        if shape not in ("flat", "sphere"):
            raise ValueError(f"Striker.shape must be 'flat' or 'sphere', got {shape!r}")
        if shape == "sphere" and diameter is None:
            raise ValueError("Striker.diameter is required for shape='sphere'")
        if not isinstance(material, Material):
            raise ValueError(f"Striker.material must be a Material, got {material!r}")
        self.mass = jnp.asarray(mass, dtype=float)
        self.velocity = jnp.asarray(velocity, dtype=float)
        self.material = material
        self.shape = shape
        self.diameter = None if shape == "flat" else jnp.asarray(diameter, dtype=float)

    def __check_init__(self):
        check_positive("Striker.mass", self.mass)
        check_finite("Striker.velocity", self.velocity)
        if self.diameter is not None:
            check_positive("Striker.diameter", self.diameter)


class Wall(eqx.Module):
    """A fixed, rigid support under the last bead: a Hertzian flat of `material`."""

    material: Material


class Setup(eqx.Module):
    """A complete column: striker, segments (impacted end first), wall and loads.

    Attributes:
        striker: the `Striker`.
        segments: tuple of `Segment`, in order from the impacted end.
        wall: a `Wall`, or None for a free last bead.
        gravity: g, m/s^2, acting toward the wall on every body (0 allowed).
        magnetic_force: constant force on bead 1 toward the wall, N (the
            magnet's reaction acts on the frame, `physics.md`).
        forces: extra constant forces per bead (shape (N,)), N, toward the wall.
        damping: linear dashpot between touching neighbours, N s/m (default 0).
        interface: number of segments on the incident side (static); the
            contact between segment `interface - 1` and `interface` is "the
            interface". Defaults to the last segment boundary.
    """

    striker: Striker
    segments: tuple[Segment, ...]
    wall: Wall | None
    gravity: Float[Array, ""]
    magnetic_force: Float[Array, ""]
    forces: Float[Array, " N"]
    damping: Float[Array, ""]
    interface: int = eqx.field(static=True)

    def __init__(
        self,
        striker: Striker,
        segments,
        wall: Wall | None = None,
        gravity=0.0,
        magnetic_force=0.0,
        forces=None,
        damping=0.0,
        interface: int | None = None,
    ):
        segments = tuple(segments)
        if len(segments) == 0:
            raise ValueError("Setup.segments must hold at least one Segment (got an empty chain)")
        for s in segments:
            if not isinstance(s, Segment):
                raise ValueError(f"Setup.segments must hold Segment objects, got {s!r}")
        seg_names = [s.name for s in segments]
        if len(set(seg_names)) != len(seg_names):
            raise ValueError(f"Setup.segments need unique names, got {seg_names}; pass Segment(name=...)")
        n = sum(s.count for s in segments)
        if interface is None:
            interface = max(len(segments) - 1, 0)
        if not (0 <= interface <= len(segments)) or isinstance(interface, bool):
            raise ValueError(f"Setup.interface must be in [0, {len(segments)}], got {interface!r}")
        self.striker = striker
        self.segments = segments
        self.wall = wall
        self.gravity = jnp.asarray(gravity, dtype=float)
        self.magnetic_force = jnp.asarray(magnetic_force, dtype=float)
        self.forces = jnp.zeros(n) if forces is None else jnp.asarray(forces, dtype=float)
        self.damping = jnp.asarray(damping, dtype=float)
        self.interface = int(interface)

    def __check_init__(self):
        if self.forces.shape != (self.n_beads,):
            raise ValueError(
                f"Setup.forces must have shape ({self.n_beads},), one per bead, got {self.forces.shape}"
            )
        check_finite("Setup.gravity", self.gravity)
        check_finite("Setup.magnetic_force", self.magnetic_force)
        check_finite("Setup.forces", self.forces)
        check_nonnegative("Setup.damping", self.damping)
        if self.wall is None and all(
            is_concrete(x) for x in (self.gravity, self.magnetic_force, self.forces)
        ):
            if self.gravity != 0 or self.magnetic_force != 0 or np.any(np.asarray(self.forces) != 0):
                raise ValueError(
                    "Setup.wall is None but gravity/magnetic_force/forces are non-zero: a free "
                    "chain under a load has no static equilibrium; add a Wall or remove the load"
                )

    # ---- static structure -------------------------------------------------
    @property
    def n_beads(self) -> int:
        return sum(s.count for s in self.segments)

    @property
    def n_bodies(self) -> int:
        return self.n_beads + 1

    @property
    def n_contacts(self) -> int:
        return self.n_beads + (1 if self.wall is not None else 0)

    def segment_bodies(self) -> dict[str, range]:
        """Body indices of each segment's beads."""
        out, start = {}, 1
        for s in self.segments:
            out[s.name] = range(start, start + s.count)
            start += s.count
        return out

    def bead(self, segment: str, k: int, *, from_end: bool = False) -> int:
        """Body index of the k-th bead (1-based) of `segment`, counted from its
        impacted end, or from its far end with `from_end=True`."""
        bodies = self.segment_bodies()
        if segment not in bodies:
            raise ValueError(f"unknown segment {segment!r}; segments: {list(bodies)}")
        r = bodies[segment]
        if not 1 <= k <= len(r):
            raise ValueError(f"k must be in [1, {len(r)}] for segment {segment!r}, got {k}")
        return r[-k] if from_end else r[k - 1]

    def interface_contact(self) -> int | None:
        """Index of the interface contact, or None for a single-segment chain."""
        if not 0 < self.interface < len(self.segments):
            return None
        return sum(s.count for s in self.segments[: self.interface])

    def energy_groups(self) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """Energy bookkeeping: (group names, group of each body, group of each
        contact); see `jaxgran.chain.energy_groups`."""
        return energy_groups(self)

    def side_bodies(self, side: str) -> list[int]:
        """Body indices of the beads on `side` ('incident' or 'transmitted'), or
        [0] for 'striker'."""
        if side == "striker":
            return [0]
        names = [s.name for s in self.segments]
        chosen = {"incident": names[: self.interface], "transmitted": names[self.interface :]}
        if side not in chosen:
            raise ValueError(f"side must be 'striker', 'incident' or 'transmitted', got {side!r}")
        bodies = self.segment_bodies()
        return [b for n in chosen[side] for b in bodies[n]]

    def sides(self) -> dict[str, tuple[str, ...]]:
        """Energy groups on each side; see `jaxgran.chain.sides`."""
        return sides(self)


# ---- structure (static, plain Python) -----------------------------------------
# Module-level functions rather than methods: binding a method of an equinox
# Module costs ~40 us per access, which the read-outs of a solution would pay
# on every call.


def energy_groups(setup: Setup) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Energy bookkeeping: (group names, group of each body, group of each contact).

    Groups: "striker" (its kinetic and gravitational energy plus the striker
    contact), one per segment (its beads and its internal contacts; the last
    segment also owns the wall contact), and one per inter-segment contact,
    named "upper|lower". The arrays are read-only (cached per structure).
    """
    return _energy_groups(tuple((s.name, s.count) for s in setup.segments), setup.wall is not None)


@functools.lru_cache(maxsize=256)
def _energy_groups(segments: tuple[tuple[str, int], ...], has_wall: bool):
    names = ["striker"]
    body_group = [0]
    contact_group = [0]
    for j, (name, count) in enumerate(segments):
        names.append(name)
        g = len(names) - 1
        body_group += [g] * count
        contact_group += [g] * (count - 1)
        if j + 1 < len(segments):
            names.append(f"{name}|{segments[j + 1][0]}")
            contact_group.append(len(names) - 1)
    if has_wall:
        contact_group.append(len(names) - 1)
    body, contact = np.asarray(body_group), np.asarray(contact_group)
    body.flags.writeable = False
    contact.flags.writeable = False
    return tuple(names), body, contact


def sides(setup: Setup) -> dict[str, tuple[str, ...]]:
    """Energy groups on each side: 'striker', 'incident' (reflected energy),
    'interface' and 'transmitted' (wall contact included)."""
    names = [s.name for s in setup.segments]
    k = setup.interface
    inc = names[:k] + [f"{a}|{b}" for a, b in zip(names[: k - 1], names[1:k])] if k > 0 else []
    tr = names[k:] + [f"{a}|{b}" for a, b in zip(names[k:-1], names[k + 1 :])]
    iface = [f"{names[k - 1]}|{names[k]}"] if 0 < k < len(names) else []
    return {
        "striker": ("striker",),
        "incident": tuple(inc),
        "interface": tuple(iface),
        "transmitted": tuple(tr),
    }


# ---- derived arrays (pure jnp, traceable) -------------------------------------


def body_masses(setup: Setup):
    """Masses of bodies 0..N, kg."""
    parts = [jnp.reshape(setup.striker.mass, (1,))]
    parts += [jnp.full((s.count,), s.bead_mass) for s in setup.segments]
    return jnp.concatenate(parts)


def _bead_arrays(setup: Setup):
    E = jnp.concatenate([jnp.full((s.count,), s.material.E) for s in setup.segments])
    nu = jnp.concatenate([jnp.full((s.count,), s.material.nu) for s in setup.segments])
    R = jnp.concatenate([jnp.full((s.count,), s.diameter / 2) for s in setup.segments])
    return E, nu, R


def contact_prefactors(setup: Setup):
    """Hertz prefactors A_c of contacts 0..n_contacts-1, N/m^(3/2)."""
    E, nu, R = _bead_arrays(setup)
    st = setup.striker
    E_s = effective_modulus(st.material.E, st.material.nu, E[0], nu[0])
    R_s = R[0] if st.shape == "flat" else effective_radius(st.diameter / 2, R[0])
    A = [jnp.reshape(hertz_prefactor(E_s, R_s), (1,))]
    A.append(hertz_prefactor(effective_modulus(E[:-1], nu[:-1], E[1:], nu[1:]), effective_radius(R[:-1], R[1:])))
    if setup.wall is not None:
        w = setup.wall.material
        A.append(jnp.reshape(hertz_prefactor(effective_modulus(E[-1], nu[-1], w.E, w.nu), R[-1]), (1,)))
    return jnp.concatenate(A)


def external_forces(setup: Setup):
    """Constant forces on bodies 0..N toward the wall, N: gravity on every body,
    the magnetic force on bead 1, and `Setup.forces`."""
    f = body_masses(setup) * setup.gravity
    f = f.at[1:].add(setup.forces)
    return f.at[1].add(setup.magnetic_force)


def static_contact_forces(setup: Setup):
    """Loaded static equilibrium (closed form in 1D): contact c >= 1 carries
    F0_c = sum of the loads on beads 1..c; the striker contact carries none.
    Source: `physics.md`, "static initial state"."""
    f = external_forces(setup)
    F0 = jnp.concatenate([jnp.zeros(1), jnp.cumsum(f[1:])])
    return F0[: setup.n_contacts]


def static_state(setup: Setup):
    """(F0, delta0, u0): static contact forces, overlaps and displacements.

    u of bead i is the sum of the static overlaps between it and the wall; the
    striker sits on bead 1 with zero overlap. Without a wall nothing is loaded.
    """
    A = contact_prefactors(setup)
    F0 = static_contact_forces(setup)
    delta0 = static_overlap(F0, A)
    if setup.wall is None:
        u_beads = jnp.zeros(setup.n_beads)
    else:
        u_beads = jnp.cumsum(delta0[1:][::-1])[::-1]
    u0 = jnp.concatenate([u_beads[:1], u_beads])
    return F0, delta0, u0


def describe(setup: Setup) -> dict:
    """Every parameter of `setup` as plain JSON-ready Python values (SI units)."""

    def val(x):
        a = np.asarray(x)
        return a.item() if a.ndim == 0 else a.tolist()

    def mat(m: Material):
        return {"name": m.name, "E": val(m.E), "nu": val(m.nu), "density": val(m.density)}

    st = setup.striker
    return {
        "striker": {
            "mass": val(st.mass),
            "velocity": val(st.velocity),
            "material": mat(st.material),
            "shape": st.shape,
            "diameter": None if st.diameter is None else val(st.diameter),
        },
        "segments": [
            {
                "name": s.name,
                "material": mat(s.material),
                "count": s.count,
                "diameter": val(s.diameter),
                "mass": None if s.mass is None else val(s.mass),
            }
            for s in setup.segments
        ],
        "wall": None if setup.wall is None else {"material": mat(setup.wall.material)},
        "gravity": val(setup.gravity),
        "magnetic_force": val(setup.magnetic_force),
        "forces": val(setup.forces),
        "damping": val(setup.damping),
        "interface": setup.interface,
        "units": {
            "mass": "kg", "velocity": "m/s", "E": "Pa", "nu": "1", "density": "kg/m^3",
            "diameter": "m", "gravity": "m/s^2", "magnetic_force": "N", "forces": "N",
            "damping": "N s/m",
        },
    }


# Set-ups that passed `validate`, by id. Only set-ups whose leaves are all
# concrete jax Arrays are remembered: Modules are frozen and jax Arrays
# immutable, so such a set-up stays valid for its whole life.
_VALIDATED: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def validate(setup: Setup) -> None:
    """Re-run every value check on a (possibly modified) set-up.

    `eqx.tree_at` and sweeps build set-ups without `__init__`, so the public
    entry points call this on the concrete set-up before tracing it. A set-up
    already checked is not checked again (repeated calls cost ~1 us).
    """
    if _VALIDATED.get(id(setup)) is setup:
        return
    if not isinstance(setup, Setup):
        raise ValueError(f"setup must be a jaxgran Setup, got {type(setup).__name__}")
    mats = [setup.striker.material] + [s.material for s in setup.segments]
    if setup.wall is not None:
        mats.append(setup.wall.material)
    for m in mats:
        m.__check_init__()
    for s in setup.segments:
        s.__check_init__()
    setup.striker.__check_init__()
    setup.__check_init__()
    leaves = jax.tree_util.tree_leaves(setup)
    if all(isinstance(x, jax.Array) and is_concrete(x) for x in leaves):
        _VALIDATED[id(setup)] = setup
