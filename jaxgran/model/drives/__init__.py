"""Drives: forces and motions prescribed in time (`AbstractDrive`)."""

from .base import DRIVES, AbstractDrive

__all__ = ["DRIVES", "AbstractDrive"]
