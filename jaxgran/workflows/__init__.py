"""What users ask for: sweeps, sensitivities, thresholds, design and fitting."""

from . import fit, optimise, refine, sensitivity, sweep, threshold
