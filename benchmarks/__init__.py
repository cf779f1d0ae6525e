"""jaxgran benchmarks: `python -m benchmarks [--quick]`.

Importing the package (which every `python -m benchmarks...` does first)
turns on float64, which jaxgran needs, and pins JAX's default backend to the
CPU before any computation: the suite's rows compare jaxgran with numba and
scipy on the same cores, so they must not move to a GPU that happens to be
visible. A visible GPU or TPU gets rows of its own (`benchmarks.run.
accelerator_rows`), placed explicitly with `jax.default_device` and
`sweep(devices=...)`; nothing has to change in the code for that.
"""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platform_name", "cpu")
