"""Batches of simulations: named parameters of a set-up, and `simulate_batch`,
which runs many variants of one set-up as lanes of one compiled, vmapped program.

Parameter names (SI units):
    magnetic_force (N), gravity (m/s^2), damping (N s/m), forces (N, one per bead: an array),
    velocity or striker.velocity (m/s), striker.mass (kg), striker.E (Pa), striker.nu,
    SEGMENT.E (Pa), SEGMENT.nu, SEGMENT.density (kg/m^3), SEGMENT.mass (kg),
    SEGMENT.diameter (m), wall.E (Pa), wall.nu  -- SEGMENT is a segment's name.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._checks import check_finite, check_nonnegative, check_poisson, check_positive
from .chain import Setup, validate
from .solve import (
    DEFAULT_SOLVER,
    Result,
    Solution,
    SolverError,
    contact_frequencies,
    has_damping,
    make_config,
    solve_setup,
    step_factor,
)

UNITS = {
    "magnetic_force": "N", "forces": "N", "gravity": "m/s^2", "damping": "N s/m", "velocity": "m/s", "mass": "kg",
    "E": "Pa", "nu": "1", "density": "kg/m^3", "diameter": "m",
}
_CHECKS = {
    "E": check_positive, "nu": check_poisson, "density": check_positive, "mass": check_positive,
    "diameter": check_positive, "velocity": check_finite, "magnetic_force": check_finite,
    "gravity": check_finite, "damping": check_nonnegative, "forces": check_finite,
}


def _accessor(setup: Setup, name: str):
    """A function setup -> the leaf called `name` (for eqx.tree_at)."""
    parts = name.split(".")
    if name == "velocity":
        parts = ["striker", "velocity"]
    if len(parts) == 1 and parts[0] in ("magnetic_force", "gravity", "damping", "forces"):
        return lambda s: getattr(s, parts[0])
    if len(parts) == 2:
        owner, attr = parts
        if owner == "striker" and attr in ("velocity", "mass"):
            return lambda s: getattr(s.striker, attr)
        if owner == "striker" and attr in ("E", "nu"):
            return lambda s: getattr(s.striker.material, attr)
        if owner == "wall" and attr in ("E", "nu"):
            if setup.wall is None:
                raise ValueError(f"parameter {name!r}: the set-up has no wall")
            return lambda s: getattr(s.wall.material, attr)
        names = [seg.name for seg in setup.segments]
        if owner in names:
            i = names.index(owner)
            if attr in ("E", "nu", "density"):
                return lambda s: getattr(s.segments[i].material, attr)
            if attr == "diameter":
                return lambda s: s.segments[i].diameter
            if attr == "mass":
                if setup.segments[i].mass is None:
                    raise ValueError(
                        f"parameter {name!r}: segment {owner!r} has no explicit mass (it follows its "
                        f"density); give Segment(mass=...) or sweep {owner}.density"
                    )
                return lambda s: s.segments[i].mass
    raise ValueError(
        f"unknown parameter {name!r}; valid: magnetic_force, gravity, damping, velocity, striker.mass, "
        f"striker.E, striker.nu, wall.E, wall.nu, and SEGMENT.(E|nu|density|mass|diameter) for segments "
        f"{[s.name for s in setup.segments]}"
    )


def param_unit(name: str) -> str:
    return UNITS.get(name.split(".")[-1], "?")


def get_param(setup: Setup, name: str):
    """The value of parameter `name` in `setup`."""
    return _accessor(setup, name)(setup)


def set_params(setup: Setup, values: dict) -> Setup:
    """A copy of `setup` with the named parameters replaced (values may be
    arrays with a leading batch axis, or tracers)."""
    for name, value in values.items():
        value = jnp.asarray(value, dtype=float)
        _CHECKS[name.split(".")[-1] if name != "velocity" else "velocity"](name, value)
        get = _accessor(setup, name)
        old = jnp.shape(get(setup))
        # array leaves (forces) keep their trailing shape; a leading batch axis is allowed
        if old and jnp.shape(value)[-len(old):] != old:
            raise ValueError(f"parameter {name!r} must have shape {old}, got {jnp.shape(value)}")
        setup = eqx.tree_at(get, setup, value)
    return setup


def batch_size(values: dict) -> int:
    sizes = {np.shape(v)[0] if np.ndim(v) else 1 for v in values.values()}
    if len(sizes) != 1:
        raise ValueError(f"batched parameters must share one length, got {sizes}")
    return sizes.pop()


def stack(setup: Setup, values: dict) -> Setup:
    """A set-up whose every array leaf has a leading batch axis: the named
    parameters take their (B,) values, all others are broadcast."""
    validate(setup)
    B = batch_size(values)
    for name, v in values.items():
        if np.ndim(v) != 1:
            raise ValueError(f"parameter {name!r} must be a 1-D array of lane values, got shape {np.shape(v)}")
        get_param(setup, name)  # raises for unknown names
    base = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (B,) + jnp.shape(x)), setup)
    return set_params(base, values)


@eqx.filter_jit
def _max_frequency(stacked):
    return jnp.max(jax.vmap(lambda s: jnp.max(contact_frequencies(s)))(stacked))


def choose_dt_batch(stacked: Setup, factor: float | None = None, *, solver: str = DEFAULT_SOLVER) -> float:
    """One step for all lanes: `factor / omega_max` over the batch, s
    (`factor` defaults to `STEP_FACTORS[solver]`, as in `choose_dt`)."""
    factor = step_factor(solver) if factor is None else factor
    return factor / float(_max_frequency(stacked))


@eqx.filter_jit
def _solve_lanes(stacked, cfg):
    return jax.vmap(solve_setup, in_axes=(0, None))(stacked, cfg)


def lane(stacked: Setup, i: int) -> Setup:
    """Lane i of a stacked set-up."""
    return jax.tree_util.tree_map(lambda x: x[i], stacked)


def simulate_batch(setup: Setup, values: dict, t_end, *, dt=None, throw: bool = False, **options) -> Solution:
    """Run `setup` once per lane of the named parameter arrays (zipped), as one
    vmapped program. Failed lanes are marked in `Solution.result`, the others
    are kept; `throw=True` raises if any lane failed.

    Args:
        setup: the base set-up.
        values: {parameter name: 1-D array of lane values} (see module doc).
        t_end, dt and options: as for `jaxgran.simulate`; the default dt is the
            smallest that any lane needs.
    """
    stacked = stack(setup, values)
    if dt is None:
        dt = choose_dt_batch(stacked, solver=options.get("solver", DEFAULT_SOLVER))
    cfg = make_config(lane(stacked, 0), t_end, dt=dt, damped=has_damping(stacked), **options)
    sol = Solution.from_core(stacked, cfg, *_solve_lanes(stacked, cfg))
    code = np.asarray(sol.result)
    if throw and np.any(code != Result.SUCCESS):
        bad = np.flatnonzero(np.asarray(code) != Result.SUCCESS)
        raise SolverError(f"{bad.size} lane(s) failed: {sol.message()}; lanes {bad[:10].tolist()}")
    return sol
