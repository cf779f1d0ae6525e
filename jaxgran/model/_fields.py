"""Declaring physical parameters on the Modules that hold them.

A parameter is an array field declared with `parameter(unit, check, doc)`:
the unit, the value check and the description live in the field's metadata,
beside the field itself. `jaxgran.model.params` enumerates them to build the one
parameter table that sweeps, sensitivities, scenario files, `describe` and
saved metadata use. Its `shape` says what array it holds: "scalar"; "per_bead"
(a segment field holding one value for the segment or one per bead, shape
(count,)); "chain" (one value per bead of the whole chain, shape (N,)); or
"contact" (a dissipation coefficient: one value for every contact, or one per
contact, shape (n_contacts,)).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import equinox as eqx


SHAPES = ("scalar", "per_bead", "chain", "contact")


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """What the parameter table knows about one field.

    Attributes:
        unit: SI unit.
        check: `check(name, value)` raising ValueError for invalid values
            (elementwise, so it also checks stacked lanes).
        doc: one-line description.
        shape: "scalar", "per_bead", "chain" or "contact" (see module doc).
    """

    unit: str
    check: Callable
    doc: str
    shape: str = "scalar"

    @property
    def per_bead(self) -> bool:
        return self.shape == "per_bead"


def parameter(unit: str, check: Callable, doc: str, *, shape: str = "scalar", **kwargs):
    """An `eqx.field` declaring a physical parameter (see module doc).

    Example:
        ```python
        from jaxgran.model.contact import hertz_prefactor

        def positive(name, value):
            if np.any(np.asarray(value) <= 0):
                raise ValueError(f"{name} must be > 0, got {value}")

        class ScaledHertz(jg.Hertz):
            # Hertz's law with its prefactor scaled by a factor to calibrate (one for all contacts or one each)
            scale: jax.Array = jg.parameter("1", positive, "factor on Hertz's prefactor", shape="contact",
                                            default=1.0)

            def bind(self, pairs):
                return jg.Hertz(self.scale * hertz_prefactor(pairs.E_star, pairs.R_star))

        s = jg.presets.fig2()
        setup = jg.Setup(s.striker, s.segments, s.wall, gravity=s.gravity, magnetic_force=s.magnetic_force,
                         interface=s.interface, contact=ScaledHertz())
        softer = jg.set_params(setup, {"contact.scale": 0.5})  # its name in the parameter table
        ratio = jg.static_state(softer)[1][-1] / jg.static_state(setup)[1][-1]  # wall contact's overlap
        print(f"half the stiffness: {float(ratio):.4f} x the static overlap")  # 0.5^(-2/3) = 1.5874
        ```
    """
    if shape not in SHAPES:
        raise ValueError(f"shape must be one of {', '.join(map(repr, SHAPES))}, got {shape!r}")
    return eqx.field(metadata={"param": ParamSpec(unit, check, doc, shape)}, **kwargs)


def param_specs(module) -> dict[str, ParamSpec]:
    """{field name: ParamSpec} of the parameter fields of a Module (class or instance)."""
    return dict(_specs(module if isinstance(module, type) else type(module)))


@functools.lru_cache(maxsize=None)
def _specs(cls) -> tuple:
    # per class, once: the eager path asks on every simulate call
    return tuple((f.name, f.metadata["param"]) for f in dataclasses.fields(cls) if "param" in f.metadata)


def check_params(module, where: str) -> None:
    """Run every parameter check of `module` on its concrete values; names in
    messages are `where.field` (`where field` when `where` ends with ':').
    Fields that are None are skipped, and so are values by contact group (a
    dict, checked once `Setup` has spread it over the contacts)."""
    for name, spec in param_specs(module).items():
        value = getattr(module, name)
        if value is not None and not isinstance(value, dict):
            spec.check(f"{where} {name}" if where.endswith(":") else f"{where}.{name}", value)
