"""gisthoming: mapless monocular visual teach-and-repeat with Gabor-gist eigensegments.

Teach a route from a stream of frames, save it, and repeat it frame by frame::

    from gisthoming import Teacher, Repeater, save_route, load_route

    teacher = Teacher()
    for image in frames:
        teacher.add(image)
    save_route(teacher.finish(), "hall.route")

    repeater = Repeater(load_route("hall.route"))
    result = repeater.step(image)          # every new camera frame
    result.command.angular                 # rad/s, positive = turn left
"""

import sys
import types
from importlib import import_module
from typing import TYPE_CHECKING, Any

from gisthoming._version import __version__

if TYPE_CHECKING:
    from gisthoming.config import (
        Config,
        ControlConfig,
        GistConfig,
        ImageConfig,
        RepeatConfig,
        TeachConfig,
    )
    from gisthoming.control import Command, steer
    from gisthoming.errors import (
        ConfigError,
        FrameError,
        GisthomingError,
        RouteError,
        RouteFileError,
        SourceError,
    )
    from gisthoming.gist import GistExtractor
    from gisthoming.gistmaps import GistMaps
    from gisthoming.lmgist import lmgist
    from gisthoming.repeat import PathResult, Repeater, RepeatResult
    from gisthoming.route import PathModel, Route, Segment
    from gisthoming.routefile import load_route, route_size_report, save_route
    from gisthoming.sources import Frame, FrameSource, open_source, register_source
    from gisthoming.teach import Teacher, teach

#: Where each public name lives; a name's module is imported when the name is first used, so
#: that ``import gisthoming`` (and ``gisthoming --version``) loads no numerical code.
_EXPORTS: dict[str, str] = {
    "Config": "gisthoming.config",
    "ControlConfig": "gisthoming.config",
    "GistConfig": "gisthoming.config",
    "ImageConfig": "gisthoming.config",
    "RepeatConfig": "gisthoming.config",
    "TeachConfig": "gisthoming.config",
    "Command": "gisthoming.control",
    "steer": "gisthoming.control",
    "ConfigError": "gisthoming.errors",
    "FrameError": "gisthoming.errors",
    "GisthomingError": "gisthoming.errors",
    "RouteError": "gisthoming.errors",
    "RouteFileError": "gisthoming.errors",
    "SourceError": "gisthoming.errors",
    "GistExtractor": "gisthoming.gist",
    "GistMaps": "gisthoming.gistmaps",
    "lmgist": "gisthoming.lmgist",
    "PathResult": "gisthoming.repeat",
    "RepeatResult": "gisthoming.repeat",
    "Repeater": "gisthoming.repeat",
    "PathModel": "gisthoming.route",
    "Route": "gisthoming.route",
    "Segment": "gisthoming.route",
    "load_route": "gisthoming.routefile",
    "route_size_report": "gisthoming.routefile",
    "save_route": "gisthoming.routefile",
    "Frame": "gisthoming.sources",
    "FrameSource": "gisthoming.sources",
    "open_source": "gisthoming.sources",
    "register_source": "gisthoming.sources",
    "Teacher": "gisthoming.teach",
    "teach": "gisthoming.teach",
}

__all__ = [
    "Command",
    "Config",
    "ConfigError",
    "ControlConfig",
    "Frame",
    "FrameError",
    "FrameSource",
    "GistConfig",
    "GistExtractor",
    "GistMaps",
    "GisthomingError",
    "ImageConfig",
    "PathModel",
    "PathResult",
    "RepeatConfig",
    "RepeatResult",
    "Repeater",
    "Route",
    "RouteError",
    "RouteFileError",
    "Segment",
    "SourceError",
    "TeachConfig",
    "Teacher",
    "__version__",
    "lmgist",
    "load_route",
    "open_source",
    "register_source",
    "route_size_report",
    "save_route",
    "steer",
    "teach",
]


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'gisthoming' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package module: ``gisthoming.teach`` and ``gisthoming.lmgist`` stay the functions.

    Importing a submodule sets it as an attribute of its package; two submodules share their
    names with functions of the public API, which keep their place.
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if isinstance(value, types.ModuleType) and _EXPORTS.get(name) == value.__name__:
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
