"""Elastic materials and the named library used by the presets.

Units: Young's modulus `E` in Pa, Poisson's ratio `nu` dimensionless, `density`
in kg/m^3.
"""

from __future__ import annotations

import equinox as eqx
from jaxtyping import Array, Float

from .._checks import as_floats, check_poisson, check_positive, require_x64
from ._fields import check_params, parameter

__all__ = [
    "Material", "alumina", "brass", "chrome_steel", "get", "glass", "names", "ptfe", "ptfe_static", "ss316",
    "tungsten_carbide",
]


class Material(eqx.Module):
    """An isotropic linear-elastic solid.

    Attributes:
        E: Young's modulus, Pa (array leaf: can be swept or differentiated). On
            a segment's material it may hold one value per bead, shape (count,).
        nu: Poisson's ratio, in (-1, 0.5).
        density: mass density, kg/m^3.
        name: label (static).

    Example:
        ```python
        steel = jg.Material(E=200e9, nu=0.29, density=7850.0, name="aisi1018")  # Pa, 1, kg/m^3
        beads = jg.Segment(steel, 10, 4.76e-3)  # no mass given: rho pi d^3 / 6 from the density
        print(f"{float(beads.bead_mass) * 1e3:.4f} g per bead")  # 0.4433 g
        ```
    """

    E: Float[Array, "*beads"] = parameter("Pa", check_positive, "Young's modulus", shape="per_bead")
    nu: Float[Array, ""] = parameter("1", check_poisson, "Poisson's ratio")
    density: Float[Array, ""] = parameter("kg/m^3", check_positive, "mass density")
    name: str = eqx.field(static=True, default="custom")

    def __init__(self, E, nu, density, name: str = "custom"):
        require_x64()
        self.E = as_floats(f"Material {name!r}: E", E)
        self.nu = as_floats(f"Material {name!r}: nu", nu)
        self.density = as_floats(f"Material {name!r}: density", density)
        self.name = name

    def __check_init__(self):
        check_params(self, f"Material {self.name!r}:")


def ss316() -> Material:
    """Stainless steel 316: E = 193 GPa, nu = 0.30, rho = 8000 kg/m^3.

    Source: the parameters in common use by Nesterenko's group (docs/physics.md,
    "The experiment and the presets") for E and nu; rho from the AISI 316 datasheet
    (ASM Handbook Vol. 1). A 4.76 mm bead weighs 0.45 g (the paper), i.e. rho_eff
    = 7970 kg/m^3, which is why the presets give the mass explicitly.

    Example:
        ```python
        m = jg.materials.ss316()
        print(f"{float(m.E) / 1e9:.0f} GPa, nu = {float(m.nu)}, {float(m.density):.0f} kg/m^3")
        ```
    """
    return Material(193e9, 0.30, 8000.0, "ss316")


def ptfe() -> Material:
    """PTFE: dynamic E = 1.46 GPa, nu = 0.46, rho = 2200 kg/m^3.

    Source: docs/physics.md, "The experiment and the presets" (dynamic modulus;
    the static modulus is 0.4-0.6 GPa); rho from the DuPont Teflon PTFE datasheet (2.13-2.22 g/cm^3).

    Example:
        ```python
        m = jg.materials.ptfe()
        print(f"{float(m.E) / 1e9} GPa: {float(jg.materials.ss316().E / m.E):.0f} times softer than ss316")
        ```
    """
    return Material(1.46e9, 0.46, 2200.0, "ptfe")


def ptfe_static() -> Material:
    """PTFE with a static modulus, E = 0.5 GPa (mid of 0.4-0.6 GPa, docs/physics.md).

    Used only to show how sensitive results are to the PTFE modulus.

    Example:
        ```python
        m = jg.materials.ptfe_static()
        print(f"{float(m.E) / 1e9} GPa, against {float(jg.materials.ptfe().E) / 1e9} GPa dynamic")
        ```
    """
    return Material(0.5e9, 0.46, 2200.0, "ptfe_static")


def chrome_steel() -> Material:
    """Chrome (AISI 52100) steel: E = 205 GPa, nu = 0.29, rho = 7830 kg/m^3.

    Source: docs/physics.md gives E ~ 200-210 GPa (we take the middle) and
    nu ~ 0.29; rho from the AISI 52100 datasheet (ASM Handbook Vol. 1).

    Example:
        ```python
        m = jg.materials.chrome_steel()  # the presets' magnetic bead
        print(f"{float(m.E) / 1e9:.0f} GPa, nu = {float(m.nu)}, {float(m.density):.0f} kg/m^3")
        ```
    """
    return Material(205e9, 0.29, 7830.0, "chrome_steel")


def alumina() -> Material:
    """Alumina (99.5 % Al2O3): E = 393 GPa, nu = 0.23, rho = 3900 kg/m^3.

    Source: docs/physics.md gives E ~ 370-416 GPa (we take the middle) and
    nu ~ 0.23; rho from the CoorsTek AD-995 datasheet (3.90 g/cm^3).

    Example:
        ```python
        m = jg.materials.alumina()  # the presets' striker
        print(f"{float(m.E) / 1e9:.0f} GPa, nu = {float(m.nu)}, {float(m.density):.0f} kg/m^3")
        ```
    """
    return Material(393e9, 0.23, 3900.0, "alumina")


def brass() -> Material:
    """Cartridge brass (C26000): E = 110 GPa, nu = 0.375, rho = 8530 kg/m^3.

    Source: ASM Handbook Vol. 2 / Copper Development Association datasheet C26000.

    Example:
        ```python
        m = jg.materials.brass()
        bead = jg.Segment(m, 1, 4.76e-3)  # its mass from the density
        print(f"{float(m.E) / 1e9:.0f} GPa; a 4.76 mm bead weighs {float(bead.bead_mass) * 1e3:.3f} g")
        ```
    """
    return Material(110e9, 0.375, 8530.0, "brass")


def tungsten_carbide() -> Material:
    """Tungsten carbide (WC, 6 % Co): E = 628 GPa, nu = 0.21, rho = 14 950 kg/m^3.

    Source: Kennametal / Sandvik grade datasheets for WC-6Co (cemented carbide).

    Example:
        ```python
        m = jg.materials.tungsten_carbide()
        print(f"{float(m.E) / 1e9:.0f} GPa, {float(m.density):.0f} kg/m^3")
        ```
    """
    return Material(628e9, 0.21, 14950.0, "tungsten_carbide")


def glass() -> Material:
    """Soda-lime glass: E = 72 GPa, nu = 0.22, rho = 2500 kg/m^3.

    Source: CRC Handbook of Chemistry and Physics, "Properties of glasses".

    Example:
        ```python
        m = jg.materials.glass()
        print(f"{float(m.E) / 1e9:.0f} GPa, nu = {float(m.nu)}, {float(m.density):.0f} kg/m^3")
        ```
    """
    return Material(72e9, 0.22, 2500.0, "glass")


_LIBRARY = {
    f.__name__: f
    for f in (ss316, ptfe, ptfe_static, chrome_steel, alumina, brass, tungsten_carbide, glass)
}


def names() -> tuple[str, ...]:
    """Names of the materials in the library.

    Example:
        ```python
        print(jg.materials.names())  # ('alumina', 'brass', ..., 'tungsten_carbide')
        ```
    """
    return tuple(sorted(_LIBRARY))


def get(name: str) -> Material:
    """Return the library material called `name` (see `names()`).

    Example:
        ```python
        m = jg.materials.get("glass")
        print(m.name, float(m.E), "Pa")
        try:
            jg.materials.get("steel")
        except ValueError as err:
            print(err)  # unknown material 'steel'; valid names: ...
        ```
    """
    try:
        return _LIBRARY[name]()
    except KeyError:
        raise ValueError(
            f"unknown material {name!r}; valid names: {', '.join(names())}"
        ) from None
