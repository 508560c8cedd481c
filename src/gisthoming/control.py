"""Proportional steering (thesis eq. 3.2: ``P_out = K_p x``).

Convention: ``heading_rad > 0`` means the route lies to the right, so the command turns right,
which in ROS REP 103 is a *negative* angular velocity: ``angular = -gain * heading_rad``,
clipped to ``+-max_angular``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gisthoming.config import ControlConfig


@dataclass(frozen=True)
class Command:
    """A velocity command: ``linear`` in m/s (forward > 0), ``angular`` in rad/s (left > 0)."""

    linear: float
    angular: float


STOP = Command(0.0, 0.0)


def heading_angle(heading_px: float, image_width: int, cfg: ControlConfig) -> float:
    """Heading error in radians from pixels, with the configured field of view.

    Small-angle pinhole approximation: ``heading_px / image_width * hfov``.
    """
    return heading_px / image_width * math.radians(cfg.hfov_deg)


def steer(
    heading_rad: float, cfg: ControlConfig, *, stop: bool = False, curvature: float = 0.0
) -> Command:
    """Velocity command for a heading error (``stop`` gives zero velocity).

    ``curvature`` (1/m, positive = left) is the taught path's, used when ``cfg.feedforward``:
    ``angular = curvature * forward_speed - gain * heading_rad``, clipped to ``max_angular``.
    """
    if stop:
        return STOP
    angular = -cfg.gain * heading_rad
    if cfg.feedforward and math.isfinite(curvature):
        angular += curvature * cfg.forward_speed
    angular = max(-cfg.max_angular, min(cfg.max_angular, angular))
    return Command(cfg.forward_speed, angular)
