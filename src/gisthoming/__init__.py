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
from gisthoming.gist import GistExtractor, GistMaps
from gisthoming.lmgist import lmgist
from gisthoming.repeat import PathResult, Repeater, RepeatResult
from gisthoming.route import PathModel, Route, Segment
from gisthoming.routefile import load_route, route_size_report, save_route
from gisthoming.sources import Frame, FrameSource, open_source, register_source
from gisthoming.teach import Teacher, teach

__version__ = "0.1.0"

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

from gisthoming import bag as _bag  # noqa: F401  (registers the bag: frame source)
from gisthoming.sim import source as _sim_source  # noqa: F401  (registers the sim: frame source)
