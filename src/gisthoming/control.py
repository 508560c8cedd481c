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


def steer(heading_rad: float, cfg: ControlConfig, *, stop: bool = False) -> Command:
    """Velocity command for a heading error (``stop`` gives zero velocity)."""
    if stop:
        return STOP
    angular = -cfg.gain * heading_rad
    angular = max(-cfg.max_angular, min(cfg.max_angular, angular))
    return Command(cfg.forward_speed, angular)
