"""jaxgran benchmarks: `python -m benchmarks [--quick]`."""
