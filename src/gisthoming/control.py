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
    heading_rad: float, cfg: ControlConfig, *, stop: bool = False, curvature: float = 0.0,
    remaining_m: float | None = None, integral_rad: float = 0.0,
) -> Command:
    """Velocity command for a heading error (``stop`` gives zero velocity).

    ``curvature`` (1/m, positive = left) is the taught path's, used when ``cfg.feedforward``:
    ``angular = curvature * v - gain * heading_rad``, clipped to ``max_angular``, ``v`` the
    forward speed sent. ``remaining_m``, the distance left to the route's end: within
    ``cfg.approach_m`` of it ``v`` falls linearly from ``forward_speed`` to
    :data:`APPROACH_SPEED` of it (the final approach, so that the stop lands where the route
    ends); None: full speed. ``integral_rad``: the summed heading error of the integral term
    (:func:`integrate`), steered on as heading error.
    """
    if stop:
        return STOP
    speed = cfg.forward_speed * approach_factor(remaining_m, cfg.approach_m)
    angular = -cfg.gain * (heading_rad + integral_rad)
    if cfg.feedforward and math.isfinite(curvature):
        angular += curvature * speed
    angular = max(-cfg.max_angular, min(cfg.max_angular, angular))
    return Command(speed, angular)


#: Largest summed heading error of the integral term (rad): at the default gain 0.1 rad/s of
#: turn, several times what one wheel slipping a few percent more than the other makes.
MAX_INTEGRAL_RAD = 0.1


def integrate(integral_rad: float, heading_rad: float, dt: float, cfg: ControlConfig) -> float:
    """The steering's integral term after ``dt`` seconds at ``heading_rad``.

    ``integral_rad + heading_rad * dt / integral_s``, within +-:data:`MAX_INTEGRAL_RAD`;
    unchanged when ``cfg.integral_s`` is 0.
    """
    if cfg.integral_s <= 0 or not (math.isfinite(heading_rad) and math.isfinite(dt)) or dt <= 0:
        return integral_rad
    total = integral_rad + heading_rad * dt / cfg.integral_s
    return max(-MAX_INTEGRAL_RAD, min(MAX_INTEGRAL_RAD, total))


#: The share of ``forward_speed`` the final approach slows down to at the route's end.
APPROACH_SPEED = 0.25


def approach_factor(remaining_m: float | None, approach_m: float) -> float:
    """Share of the forward speed to drive at ``remaining_m`` from the route's end.

    1 outside the final approach, :data:`APPROACH_SPEED` at the end.
    """
    if remaining_m is None or approach_m <= 0 or not math.isfinite(remaining_m):
        return 1.0
    u = min(1.0, max(0.0, remaining_m / approach_m))
    return APPROACH_SPEED + (1.0 - APPROACH_SPEED) * u
