"""Differential-drive kinematics: wheel speeds to body twist and back, and the unicycle model.

Pure numpy, no physics: the controller uses it to turn (v, omega) into wheel speed targets, and
the tests use :func:`unicycle_step` to drive the controller in closed loop without pybullet.
Wheel speeds are in rad/s, positive rolling forward; the left wheel sits at +track/2 on the
body's y axis.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np


def clip(value: float, low: float, high: float) -> float:
    """``float(np.clip(value, low, high))`` for one number, the same result (NaN and the sign of
    zero included), without numpy's per-call cost, which showed at 30 calls per control step."""
    return min(max(float(value), low), high)


def wrap_angle(angle_rad: float | np.ndarray) -> float | np.ndarray:
    """The angle in [-pi, pi); works on floats and numpy arrays alike."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


def wheel_speeds_from_twist(
    v_mps: float, omega_radps: float, wheel_radius_m: float, track_width_m: float
) -> tuple[float, float]:
    """(left, right) wheel speeds in rad/s that give forward speed ``v`` and yaw rate ``omega``."""
    half_track = track_width_m / 2
    return (
        (v_mps - omega_radps * half_track) / wheel_radius_m,
        (v_mps + omega_radps * half_track) / wheel_radius_m,
    )


def twist_from_wheel_speeds(
    left_radps: float, right_radps: float, wheel_radius_m: float, track_width_m: float
) -> tuple[float, float]:
    """(v, omega) of the body when its wheels roll without slip at the given speeds."""
    return (
        wheel_radius_m * (left_radps + right_radps) / 2,
        wheel_radius_m * (right_radps - left_radps) / track_width_m,
    )


def unicycle_step(
    x_m: float, y_m: float, yaw_rad: float, v_mps: float, omega_radps: float, dt_s: float
) -> tuple[float, float, float]:
    """Exact pose after ``dt_s`` at constant (v, omega): an arc, or a line when omega is 0."""
    if abs(omega_radps) < 1e-12:
        return x_m + v_mps * dt_s * math.cos(yaw_rad), y_m + v_mps * dt_s * math.sin(yaw_rad), yaw_rad
    new_yaw = yaw_rad + omega_radps * dt_s
    radius = v_mps / omega_radps
    return (
        x_m + radius * (math.sin(new_yaw) - math.sin(yaw_rad)),
        y_m - radius * (math.cos(new_yaw) - math.cos(yaw_rad)),
        float(wrap_angle(new_yaw)),
    )
