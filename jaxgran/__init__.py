"""jaxgran: a differentiable simulator of strongly nonlinear granular chains.

Contact overlaps (~1e-7 m) against positions (~0.1 m) need float64, so jaxgran
needs `jax_enable_x64`. Importing jaxgran does not switch it on behind your
back (that would change every other JAX user in the process): it checks, and
the public entry points refuse to run in float32 with a message saying what to
do. The command line and the notebooks switch it on. See the README.

The public names are listed in `__init__.pyi` and loaded on first use
(Scientific Python's SPEC 1, `lazy_loader`): `import jaxgran` and
`jaxgran --help` do not pay for importing JAX, and IDEs and type checkers read
the stub. The layers, bottom to top: `model` (what a chain is), `observe`
(what is read from a run), `integrate` (how it moves in time), `io` (files),
`workflows` (sweeps, sensitivities, thresholds, design, fitting), `plots`,
`paper` (the reproductions) and `cli`.
"""

import lazy_loader as _lazy

from ._version import __version__

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
__all__ = [*__all__, "__version__"]
