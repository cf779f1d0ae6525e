__version__ = "0.1.0"


def versions() -> dict:
    """The versions the numbers depend on: jaxgran, Python and the numerical
    stack, recorded with every saved result."""
    import platform
    from importlib import metadata

    out = {"jaxgran": __version__, "python": platform.python_version()}
    for dist in ("jax", "jaxlib", "diffrax", "equinox", "numpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out
