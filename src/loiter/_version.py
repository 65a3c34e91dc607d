"""The installed version of loiter, read once from the package metadata.

A module of its own so that the modules inside the package (results, sweeps, the analyses) read
the version without importing the package above them.
"""

from __future__ import annotations

from functools import cache

__all__ = ["version"]


@cache
def version() -> str:
    """The installed distribution's version (``0.0.0+unknown`` in a source tree without installation)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as _dist_version

    try:
        return _dist_version("loiter")
    except PackageNotFoundError:
        return "0.0.0+unknown"
