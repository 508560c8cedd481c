"""Errors that gisthoming raises for problems a user can act on.

Every error derives from :class:`GisthomingError`, so a caller can catch one type; the message
names the file, frame or parameter at fault. The simulator's own error,
:class:`gisthoming.sim.errors.SimulationError`, derives from it too.
"""

from __future__ import annotations


class GisthomingError(Exception):
    """Base class of every error gisthoming raises on bad input."""


class ConfigError(GisthomingError, ValueError):
    """A configuration value is out of range or unknown."""


class FrameError(GisthomingError, ValueError):
    """A frame cannot be used (wrong shape, dtype, or empty)."""


class SourceError(GisthomingError):
    """A frame source cannot be opened or read (missing file, empty folder, bad video)."""


class RouteError(GisthomingError):
    """A route is invalid, or cannot be built (for example: no usable frames)."""


class RouteFileError(RouteError):
    """A route file is missing, truncated, corrupt, foreign, or of an unsupported version."""
