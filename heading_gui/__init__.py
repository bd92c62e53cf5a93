"""heading-gui: intercomparison of inertial heading sensors after sea trials."""

from ._version import __version__

__all__ = ["__version__"]
