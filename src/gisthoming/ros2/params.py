"""gisthoming's :class:`~gisthoming.config.Config` as flat ROS parameters, without ROS.

Every configuration value becomes one parameter named ``section.key`` (``teach.threshold_rad``,
``control.gain``, ``gist.grid``, ...) with its :class:`Config` default. Tuples are integer
arrays (``gist.grid:=[6,4]``). Values are checked by :meth:`Config.from_dict`, so a bad one
gives the same one-line :class:`~gisthoming.errors.ConfigError` as the command line does.

The node parameters (not part of :class:`Config`) are listed in :data:`NODE_PARAMETERS`. The
robot loop's safety rules are ``safety.min_confidence`` (below it the robot is lost and stops)
and ``safety.frame_timeout_s`` (seconds without a fresh image before a zero Twist; older frames,
by header stamp against the node clock, are dropped).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from gisthoming.config import REPEAT_SECTIONS, ROUTE_SECTIONS, Config
from gisthoming.errors import ConfigError

__all__ = [
    "NODE_PARAMETERS",
    "REPEAT_SECTIONS",
    "ROUTE_SECTIONS",
    "changed_route_parameters",
    "config_from_parameters",
    "config_parameters",
]

#: Node parameters: name -> (default, description).
NODE_PARAMETERS: dict[str, tuple[Any, str]] = {
    "mode": ("repeat", "teach or repeat"),
    "route": ("", "route file: written in teach mode (~/save and shutdown), read in repeat mode"),
    "image_topic": ("/camera/image_raw", "camera topic (remappable); compressed adds /compressed"),
    "image_transport": ("raw", "raw (sensor_msgs/Image) or compressed (CompressedImage)"),
    "image_reliability": ("best_effort", "camera QoS: best_effort (sensor data, connects to "
                                         "any publisher) or reliable"),
    "motion_topic": ("/cmd_vel", "teach mode: the geometry_msgs/Twist the robot is driven by "
                                 "(teleop); linear.x and angular.z are recorded with each frame "
                                 "as the taught motion ('' = none: a camera-only route)"),
    "start": ("start", "repeat mode: start (at the route's start, or start_segment) or anywhere "
                       "(the robot creeps on at relocalize.start_speed where its views fit "
                       "the route, or stands with 0, until the whole-route search finds its "
                       "place)"),
    "start_segment": (0, "repeat mode: the segment the robot starts in (with start 'start')"),
}  # fmt: skip


def config_parameters(config: Config) -> dict[str, Any]:
    """Flat ``{"section.key": value}`` of a configuration (tuples as lists, None kept)."""
    out: dict[str, Any] = {}
    for section, values in config.to_dict().items():
        for key, value in values.items():
            out[f"{section}.{key}"] = list(value) if isinstance(value, tuple | list) else value
    return out


def config_from_parameters(values: Mapping[str, Any], base: Config | None = None) -> Config:
    """A validated :class:`Config` from flat parameter values over ``base`` (default Config()).

    Raises
    ------
    ConfigError
        Unknown name or invalid value (the message names the parameter).
    """
    data = (base or Config()).to_dict()
    for name, value in values.items():
        section, _, key = name.partition(".")
        if section not in data or key not in data[section]:
            raise ConfigError(f"unknown configuration parameter {name!r}")
        data[section][key] = list(value) if isinstance(value, tuple | list) else value
    return Config.from_dict(data)


def changed_route_parameters(values: Mapping[str, Any], route_config: Config) -> list[str]:
    """Names of route-fixed parameters (image, gist, teach) whose value differs from the route."""
    fixed = config_parameters(route_config)
    return sorted(
        name for name, value in values.items()
        if name.partition(".")[0] in ROUTE_SECTIONS and name in fixed
        and _plain(value) != _plain(fixed[name])
    )  # fmt: skip


def _plain(value: Any) -> Any:
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    return value
