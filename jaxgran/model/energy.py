"""The exact energy partition: where the striker's energy goes.

Measured from the loaded static state, the excess energy splits exactly into
non-negative local parts (docs/physics.md, "Energy partition"):
- the kinetic energy of each bead, and the striker's kinetic energy plus its
  gravitational energy relative to the start;
- for each contact, e_c = U(delta_c) - U(delta0_c) - F0_c (delta_c - delta0_c),
  non-negative by the convexity of U (the work of the constant loads is
  absorbed by virtual work).
The parts add up to the striker's kinetic energy E_in at all times; with
dissipation, the parts and the dissipated work W do ("dissipated", the fifth
share beside the four sides).

Groups: "striker" (its body and the striker contact), one per segment (its
beads and internal contacts; the last segment also owns the wall contact), and
one per inter-segment contact, "upper|lower". Sides: "striker", "near" (the
impacted side of the interface: the reflected energy ends up here), "interface" (the interface contact) and "transmitted" (the far
side, wall contact included).
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np

from .._checks import is_concrete

SIDES = ("striker", "near", "interface", "transmitted")
#: The shares of E_in: the four sides and the work of the dissipative forces.
SHARES = (*SIDES, "dissipated")
def side_name(side: str, *, dissipated: bool = False) -> str:
    """`side`, checked: one of `SIDES` (with `dissipated`, of `SHARES`)."""
    valid = SHARES if dissipated else SIDES
    if side not in valid:
        raise ValueError(f"unknown side {side!r}; valid: {', '.join(valid)}")
    return side


# ---- structure (static, plain Python, cached per chain structure) ---------------


def _structure(setup) -> tuple:
    return tuple((s.name, s.count) for s in setup.segments), setup.wall is not None, setup.interface


def energy_groups(setup) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(group names, group of each body, group of each contact); read-only arrays."""
    segments, has_wall, _ = _structure(setup)
    return _energy_groups(segments, has_wall)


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


def sides(setup) -> dict[str, tuple[str, ...]]:
    """The energy groups on each side (see module doc)."""
    return dict(_sides(*_structure(setup)))


@functools.lru_cache(maxsize=256)
def _sides(segments, has_wall, k):
    names = [n for n, _ in segments]
    near = names[:k] + [f"{a}|{b}" for a, b in zip(names[: k - 1], names[1:k])] if k > 0 else []
    far = names[k:] + [f"{a}|{b}" for a, b in zip(names[k:-1], names[k + 1 :])]
    iface = [f"{names[k - 1]}|{names[k]}"] if 0 < k < len(names) else []
    return (("striker", ("striker",)), ("near", tuple(near)), ("interface", tuple(iface)),
            ("transmitted", tuple(far)))


def side_bodies(setup, side: str) -> list[int]:
    """Body indices on `side`: [0] for 'striker', the beads of the 'near' or
    'transmitted' segments ('interface' has no bodies)."""
    side = side_name(side)
    if side == "striker":
        return [0]
    segs = set(sides(setup)[side])
    return [b for name, r in setup.segment_bodies().items() if name in segs for b in r]


def side_columns(groups: tuple[str, ...], setup, side: str) -> np.ndarray:
    """Indices of the group columns (of `groups`) that make up `side`."""
    side = side_name(side)
    return np.asarray([groups.index(g) for g in sides(setup)[side]], dtype=int)


def group_matrix(setup) -> np.ndarray:
    """The constant 0/1 matrix (groups x (bodies + contacts)) that sums local
    parts into groups: one matrix product per save, where a scatter-add or
    per-group reductions would take several kernels."""
    names, body_group, contact_group = energy_groups(setup)
    groups = np.concatenate([body_group, contact_group])
    return np.equal.outer(np.arange(len(names)), groups).astype(float)


# ---- local parts (pure jnp, traceable) ------------------------------------------


def kinetic_energy(mass, v):
    """m v^2 / 2 per body, J."""
    return 0.5 * mass * v**2


def contact_excess_energy(law, delta, U0, F0, delta0):
    """e_c = U(delta_c) - U(delta0_c) - F0_c (delta_c - delta0_c) >= 0, J."""
    return law.potential(delta) - U0 - F0 * (delta - delta0)


def body_excess_energy(mass, v, u, f_striker, u0_striker):
    """Kinetic energy of each body, plus the striker's gravitational energy
    -f_0 (u_0 - u_0(0)): what the virtual work of the loads leaves over."""
    striker = jnp.arange(v.shape[0]) == 0  # elementwise, so it fuses (a scatter would not)
    return kinetic_energy(mass, v) - jnp.where(striker, f_striker * (u[0] - u0_striker), 0.0)


def side_share(segment_energy, dissipated, groups, setup, side: str, input_energy):
    """The share of `input_energy` (J) on `side` (a side or 'dissipated'):
    the sum of the side's group columns of `segment_energy` (J), or the
    dissipated work `dissipated` (J), over E_in. The one place a share is
    computed: `Solution.energy_fraction` and `observables.EnergyFraction` read it."""
    e = dissipated if side == "dissipated" else side_sum(segment_energy, groups, setup, side)
    return e / input_energy


def side_sum(segment_energy, groups, setup, side: str):
    """Sum of the group columns of `side` of `segment_energy` (J); numpy for
    concrete values (eager jax ops cost ~50 us each), jnp inside a trace."""
    cols = side_columns(groups, setup, side)
    if is_concrete(segment_energy):
        return np.sum(np.asarray(segment_energy)[..., cols], axis=-1)
    return jnp.sum(jnp.take(segment_energy, jnp.asarray(cols), axis=-1), axis=-1)
