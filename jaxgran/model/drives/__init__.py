"""Drives: forces and motions prescribed in time (`AbstractDrive`)."""

from .base import DRIVES, AbstractDrive
from .piston import Piston

__all__ = ["DRIVES", "AbstractDrive", "Piston"]
