"""What a chain is: materials, contact laws, the set-up, the parameter table,
the energy partition, the equations of motion and the presets."""

from . import _fields, chain, contact, dynamics, energy, materials, params, presets
