"""scpg: spiking central pattern generators on a fast Rust NEF core, from Python."""

from ._scpg import __version__

__all__ = ["__version__"]
