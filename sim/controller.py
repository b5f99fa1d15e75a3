"""The PD waypoint follower: a pure function of the robot's state, no physics inside.

Each control step: a PD law on the heading error to the next waypoint gives the yaw rate, a PD
law on the distance still to drive along the plan gives the forward speed; both are clipped to
the speed limits and ramped at the acceleration limits, turned into wheel speed targets, and a
per-wheel PI speed loop gives the wheel torques, saturated at the motor limit.

Why "distance along the plan" rather than "distance to the next waypoint": the waypoints are
every cell centre, half a metre apart, so a distance law on the next waypoint alone would brake
the robot to a crawl at every cell. On the remaining plan length the robot slows only where it
must: at the goal, and in turns through the ``cos(heading error)`` factor, which makes it turn
on the spot when the next waypoint is 90 degrees or more off its heading. That is where a
grid path's turns cost torque, which is what the physics check measures.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from iqlsim.sim.config import SimConfig
from iqlsim.sim.kinematics import wheel_speeds_from_twist

_PI, _TWO_PI = math.pi, 2 * math.pi  # as sim.kinematics.wrap_angle has them


def suffix_lengths_m(waypoints_m: np.ndarray) -> np.ndarray:
    """``suffix[i]``: length of the polyline from waypoint ``i`` to the last one."""
    points = np.asarray(waypoints_m, dtype=float)
    segments = np.hypot(*np.diff(points, axis=0).T) if len(points) > 1 else np.zeros(0)
    return np.concatenate([np.cumsum(segments[::-1])[::-1], [0.0]])


def advance_waypoint(
    index: int, x_m: float, y_m: float, waypoints_m: np.ndarray, acceptance_radius_m: float
) -> int:
    """The index of the waypoint to head for next, moving on from ``index`` as far as allowed
    (``waypoints_m`` an (N, 2) array or a list of (x, y) pairs).

    A waypoint other than the last is done once the robot is within the acceptance radius of
    it, or once the robot has passed it (is beyond the line through it perpendicular to the
    segment that leads to it): without the second rule a robot that misses the small circle
    by a few centimetres would turn round to hit it. The last waypoint is never passed.
    """
    # Asked at every control step: the rows as Python floats (the same doubles), since
    # unpacking a numpy row and computing on its scalars cost three times as much. A list of
    # (x, y) pairs (the env keeps one) is read as it is.
    rows = waypoints_m if isinstance(waypoints_m, list) else None
    if rows is None:
        waypoints_m = np.asarray(waypoints_m, dtype=float)
    last = len(waypoints_m) - 1
    while index < last:
        wx, wy = rows[index] if rows is not None else waypoints_m[index].tolist()
        if math.hypot(x_m - wx, y_m - wy) <= acceptance_radius_m:
            index += 1
            continue
        previous = index - 1 if index > 0 else index
        px, py = rows[previous] if rows is not None else waypoints_m[previous].tolist()
        if (x_m - wx) * (wx - px) + (y_m - wy) * (wy - py) > 0:
            index += 1
            continue
        break
    return index


def path_left_m(index: int, x_m: float, y_m: float, waypoints_m: np.ndarray, suffix_m: np.ndarray) -> float:
    """Distance to drive: straight to waypoint ``index``, then along the plan to its end
    (``waypoints_m`` an (N, 2) array or a list of (x, y) pairs, ``suffix_m`` an array or list)."""
    if isinstance(waypoints_m, list):
        wx, wy = waypoints_m[index]
    else:
        wx, wy = np.asarray(waypoints_m, dtype=float)[index].tolist()
    return math.hypot(wx - x_m, wy - y_m) + float(suffix_m[index])


class Command(NamedTuple):
    """One control step's output: the ramped twist, the wheel speed targets and the torques (a
    named tuple, not a frozen dataclass: one is made at every control step, in a third of the time)."""

    v_mps: float
    omega_radps: float
    wheel_target_left_radps: float
    wheel_target_right_radps: float
    torque_left_nm: float
    torque_right_nm: float


class PDFollower:
    """Follows a target point; keeps the memory a PD and a PI loop need between steps.

    The gains and limits all come from :class:`SimConfig`. Call :meth:`reset` before a new run.
    """

    def __init__(self, config: SimConfig):
        self.config = config
        self.dt_s = config.control_dt_s
        # Read at every control step: the gains and limits once, as they are (the same floats).
        self._limit_nm, self._wheel_kp, self._wheel_ki = (
            config.motor_torque_limit_nm,
            config.wheel_speed_kp,
            config.wheel_speed_ki,
        )
        self.reset()

    def reset(self) -> None:
        #: The share of the top speed the robot may drive at (1; a safety layer lowers it).
        self.speed_scale = 1.0
        self._previous_target: tuple[float, float] | None = None
        self._previous_heading_error = 0.0
        self._previous_distance_error = 0.0
        self._approaching_goal = False
        self._v_mps = 0.0
        self._omega_radps = 0.0
        self._integral_nm = [0.0, 0.0]

    def command(
        self,
        x_m: float,
        y_m: float,
        yaw_rad: float,
        wheel_left_radps: float,
        wheel_right_radps: float,
        target_x_m: float,
        target_y_m: float,
        path_left_m: float,
        target_is_goal: bool,
    ) -> Command:
        """Torques for this step, given the measured state and the waypoint to head for."""
        # Run at every control step: ``clip`` and ``wrap_angle`` are written out (the same
        # operations in the same order, so the same doubles), and the gains read once.
        cfg, dt = self.config, self.dt_s
        # A safety layer (sim.replan) may hold the forward speed below the top speed: 0 stops.
        acceptance_m, max_speed, max_omega = (
            cfg.acceptance_radius_m,
            cfg.max_speed_mps * self.speed_scale,
            cfg.max_omega_radps,
        )
        dx, dy = target_x_m - x_m, target_y_m - y_m
        distance_m = math.hypot(dx, dy)
        approaching = target_is_goal and distance_m <= acceptance_m
        # A new target or a change of mode would make the error jump; its derivative would be
        # a kick, not a rate, so the derivative terms sit out that one step.
        fresh = (target_x_m, target_y_m) != self._previous_target or approaching != self._approaching_goal
        if approaching:
            # Within the acceptance radius of the goal the bearing to it swings wildly as the
            # robot closes in (it flips as the robot passes), so stop steering and close the
            # distance along the heading, backing up a little if it overshot.
            heading_error = 0.0
            distance_error = dx * math.cos(yaw_rad) + dy * math.sin(yaw_rad)
            if distance_m <= cfg.goal_tolerance_m:
                distance_error = 0.0
        else:
            heading_error = float((math.atan2(dy, dx) - yaw_rad + _PI) % _TWO_PI - _PI)  # wrap_angle
            distance_error = path_left_m
        if fresh:
            heading_rate = distance_rate = 0.0
        else:
            heading_rate = float((heading_error - self._previous_heading_error + _PI) % _TWO_PI - _PI) / dt
            distance_rate = (distance_error - self._previous_distance_error) / dt

        omega = cfg.heading_kp * heading_error + cfg.heading_kd * heading_rate
        v = cfg.distance_kp * distance_error + cfg.distance_kd * distance_rate
        if approaching:
            omega = 0.0
            v = 0.0 if distance_error == 0.0 else min(max(float(v), -max_speed), max_speed)
        else:
            # Drive only as fast as the heading allows: turn on the spot at 90 degrees or more.
            v = min(max(float(v), 0.0), max_speed) * max(0.0, math.cos(heading_error))
        omega = min(max(float(omega), -max_omega), max_omega)

        step_v, step_omega = cfg.max_accel_mps2 * dt, cfg.max_angular_accel_radps2 * dt
        v = self._v_mps + min(max(float(v - self._v_mps), -step_v), step_v)
        omega = self._omega_radps + min(max(float(omega - self._omega_radps), -step_omega), step_omega)
        left, right = wheel_speeds_from_twist(v, omega, cfg.wheel_radius_m, cfg.track_width_m)
        # The wheels cannot spin faster than the top speed allows; scaling both keeps the
        # curvature, so the robot slows down along the same arc instead of leaving it.
        wheel_limit = cfg.max_speed_mps / cfg.wheel_radius_m
        fastest = max(abs(left), abs(right))
        if fastest > wheel_limit:
            scale = wheel_limit / fastest
            v, omega, left, right = v * scale, omega * scale, left * scale, right * scale

        torque_left = self._speed_loop(0, left, wheel_left_radps)
        torque_right = self._speed_loop(1, right, wheel_right_radps)

        self._previous_target = (target_x_m, target_y_m)
        self._previous_heading_error = heading_error
        self._previous_distance_error = distance_error
        self._approaching_goal = approaching
        self._v_mps, self._omega_radps = v, omega
        return Command(v, omega, left, right, torque_left, torque_right)

    def _speed_loop(self, wheel: int, target_radps: float, measured_radps: float) -> float:
        """PI wheel speed loop, torque saturated at the motor limit, integral held when saturated."""
        limit, kp = self._limit_nm, self._wheel_kp
        error = target_radps - measured_radps
        held = self._integral_nm[wheel]
        integral = held + self._wheel_ki * error * self.dt_s
        unsaturated = kp * error + integral
        # Anti-windup: while the motor is saturated, integrating further in the same direction
        # only stores torque the motor cannot give, to be paid back later as overshoot.
        if abs(unsaturated) > limit and math.copysign(1.0, error) == math.copysign(1.0, unsaturated):
            integral = held
        integral = min(max(float(integral), -limit), limit)
        self._integral_nm[wheel] = integral
        return min(max(float(kp * error + integral), -limit), limit)
