"""Drives: forces and motions prescribed in time (`AbstractDrive`)."""

from .base import DRIVES, AbstractDrive
from .harmonic import Force, Harmonic
from .piston import Piston

__all__ = ["DRIVES", "AbstractDrive", "Force", "Harmonic", "Piston"]
