"""What is read from a run: pure signal functions, observables and design objectives."""

from . import objectives, observables, reductions, signals
