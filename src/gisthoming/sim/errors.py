"""The error of the simulator (:mod:`gisthoming.sim`)."""

from __future__ import annotations

from gisthoming.errors import GisthomingError

__all__ = ["SimulationError"]


class SimulationError(GisthomingError):
    """A simulated world, route or renderer cannot be used (missing extra, bad MJCF or CSV)."""
