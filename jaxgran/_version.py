import functools

__version__ = "0.1.0"


def versions() -> dict:
    """The versions the numbers depend on: jaxgran, Python and the numerical
    stack, recorded with every saved result (a copy of `_versions`)."""
    return dict(_versions())


@functools.cache
def _versions() -> dict:
    # looked up once per process: importlib.metadata takes ~3 ms a call, and every sweep asks
    import platform
    from importlib import metadata

    out = {"jaxgran": __version__, "python": platform.python_version()}
    for dist in ("jax", "jaxlib", "diffrax", "equinox", "numpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out
