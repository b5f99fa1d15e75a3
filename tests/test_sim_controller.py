"""The PD follower, the waypoint rules and the kinematics, without physics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from iqlsim.sim.config import SimConfig
from iqlsim.sim.controller import PDFollower, advance_waypoint, path_left_m, suffix_lengths_m
from iqlsim.sim.errors import SimError
from iqlsim.sim.kinematics import twist_from_wheel_speeds, unicycle_step, wheel_speeds_from_twist, wrap_angle

CONFIG = SimConfig()


@pytest.mark.parametrize(
    ("v", "omega", "left", "right"),
    [
        (0.33, 0.0, 10.0, 10.0),
        (0.0, 1.0, -0.08 / 0.033, 0.08 / 0.033),
        (0.1, -0.5, (0.1 + 0.04) / 0.033, (0.1 - 0.04) / 0.033),
    ],
)
def test_wheel_speeds_and_twist_are_inverse(v, omega, left, right):
    got = wheel_speeds_from_twist(v, omega, 0.033, 0.16)
    assert got == pytest.approx((left, right))
    assert twist_from_wheel_speeds(*got, 0.033, 0.16) == pytest.approx((v, omega))


@pytest.mark.parametrize(
    ("angle", "wrapped"),
    [(0.0, 0.0), (3 * math.pi / 2, -math.pi / 2), (-3 * math.pi / 2, math.pi / 2), (math.pi, -math.pi)],
)
def test_wrap_angle(angle, wrapped):
    assert wrap_angle(angle) == pytest.approx(wrapped)


def test_unicycle_quarter_circle_ends_where_geometry_says():
    # v = 1 m/s, omega = pi/2 rad/s for 1 s: a quarter of a circle of radius 2/pi, turning left.
    x, y, yaw = unicycle_step(0.0, 0.0, 0.0, 1.0, math.pi / 2, 1.0)
    radius = 2 / math.pi
    assert (x, y, yaw) == pytest.approx((radius, radius, math.pi / 2))


def test_suffix_lengths_and_path_left():
    waypoints = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    assert suffix_lengths_m(waypoints) == pytest.approx([3.0, 2.0, 0.0])
    assert path_left_m(1, 0.25, 0.0, waypoints, suffix_lengths_m(waypoints)) == pytest.approx(2.75)


@pytest.mark.parametrize(
    ("position", "expected"),
    [
        ((0.5, 0.0), 1),  # on the way to waypoint 1, not yet near it
        ((0.95, 0.0), 2),  # within the 0.1 m acceptance radius of waypoint 1
        ((1.3, 0.3), 2),  # missed the circle but passed waypoint 1's perpendicular line
        ((1.2, 3.0), 2),  # far past everything: stops at the last waypoint, never beyond
    ],
)
def test_advance_waypoint(position, expected):
    waypoints = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    assert advance_waypoint(1, *position, waypoints, 0.1) == expected


def command(follower, x=0.0, y=0.0, yaw=0.0, wl=0.0, wr=0.0, target=(2.0, 0.0), left=None, goal=False):
    left = math.hypot(target[0] - x, target[1] - y) if left is None else left
    return follower.command(x, y, yaw, wl, wr, target[0], target[1], left, goal)


def test_straight_ahead_drives_both_wheels_forward_equally_within_the_acceleration_limit():
    follower = PDFollower(CONFIG)
    cmd = command(follower)
    assert cmd.omega_radps == pytest.approx(0.0)
    assert cmd.v_mps == pytest.approx(CONFIG.max_accel_mps2 * CONFIG.control_dt_s)
    assert cmd.torque_left_nm == pytest.approx(cmd.torque_right_nm) and cmd.torque_left_nm > 0


def test_target_ninety_degrees_left_turns_on_the_spot():
    follower = PDFollower(CONFIG)
    cmd = command(follower, target=(0.0, 2.0))
    assert cmd.v_mps == pytest.approx(0.0, abs=1e-12)
    assert cmd.omega_radps > 0
    assert cmd.wheel_target_left_radps < 0 < cmd.wheel_target_right_radps


def test_speed_command_respects_the_top_speed_after_many_steps():
    follower = PDFollower(CONFIG)
    for _ in range(200):
        cmd = command(follower, left=100.0)
    assert cmd.v_mps == pytest.approx(CONFIG.max_speed_mps)
    wheel_limit = CONFIG.max_speed_mps / CONFIG.wheel_radius_m
    assert max(abs(cmd.wheel_target_left_radps), abs(cmd.wheel_target_right_radps)) <= wheel_limit + 1e-9


def test_torque_saturates_at_the_motor_limit():
    config = dataclasses.replace(CONFIG, wheel_speed_kp=100.0)
    cmd = command(PDFollower(config), wl=-50.0, wr=50.0)
    assert cmd.torque_left_nm == pytest.approx(config.motor_torque_limit_nm)
    assert cmd.torque_right_nm == pytest.approx(-config.motor_torque_limit_nm)


def test_within_goal_tolerance_commands_a_stop():
    follower = PDFollower(CONFIG)
    cmd = command(follower, target=(0.03, 0.0), goal=True)
    assert (cmd.v_mps, cmd.omega_radps) == (0.0, 0.0)
    assert cmd.torque_left_nm == 0.0 and cmd.torque_right_nm == 0.0


def test_gains_come_from_the_config():
    slow = dataclasses.replace(CONFIG, heading_kp=0.5, max_angular_accel_radps2=100.0)
    fast = dataclasses.replace(CONFIG, heading_kp=2.0, max_angular_accel_radps2=100.0)
    omega_slow = command(PDFollower(slow), target=(1.0, 0.2)).omega_radps
    omega_fast = command(PDFollower(fast), target=(1.0, 0.2)).omega_radps
    assert omega_fast == pytest.approx(4 * omega_slow)


def test_closed_loop_on_the_unicycle_follows_an_l_path_to_the_goal():
    """The follower with ideal wheels (the twist it commands is the twist it gets)."""
    waypoints = np.array([[0.25, 0.25], [0.75, 0.25], [1.25, 0.25], [1.25, 0.75], [1.25, 1.25]])
    suffix = suffix_lengths_m(waypoints)
    follower = PDFollower(CONFIG)
    x, y, yaw, index = 0.25, 0.25, 0.0, 1
    worst_cross_track = 0.0
    for _ in range(int(60 / CONFIG.control_dt_s)):
        index = advance_waypoint(index, x, y, waypoints, CONFIG.acceptance_radius_m)
        target = waypoints[index]
        cmd = follower.command(
            x, y, yaw, 0.0, 0.0, *target, path_left_m(index, x, y, waypoints, suffix), index == 4
        )
        x, y, yaw = unicycle_step(x, y, yaw, cmd.v_mps, cmd.omega_radps, CONFIG.control_dt_s)
        worst_cross_track = max(
            worst_cross_track, min(abs(y - 0.25) if x <= 1.25 else 9, abs(x - 1.25) if y >= 0.25 else 9)
        )
        if index == 4 and math.hypot(x - 1.25, y - 1.25) <= CONFIG.goal_tolerance_m and cmd.v_mps == 0.0:
            break
    assert math.hypot(x - 1.25, y - 1.25) <= CONFIG.goal_tolerance_m
    assert worst_cross_track < 0.1


@pytest.mark.parametrize(
    ("change", "option"),
    [
        ({"max_speed_mps": -1.0}, "--max-speed-mps"),
        ({"physics_hz": 0}, "--physics-hz"),
        ({"robot_mass_kg": 0.05}, "--robot-mass-kg"),
        ({"track_width_m": 0.3}, "--track-width-m"),
        ({"heading_kp": float("nan")}, "--heading-kp"),
    ],
)
def test_config_validation_names_the_option(change, option):
    with pytest.raises(SimError, match=option):
        dataclasses.replace(CONFIG, **change).validate()


def test_the_clearance_a_plan_keeps_is_the_footprint_plus_the_margin():
    # (Whether a robot fits a world is sim.fit's business, tests/test_cspace.py.)
    wide = dataclasses.replace(CONFIG, chassis_radius_m=0.3, clearance_margin_m=0.07)
    assert wide.clearance_needed_m == pytest.approx(0.37)
    box = dataclasses.replace(CONFIG, chassis_shape="box", chassis_length_m=0.6, chassis_width_m=0.8)
    assert box.clearance_needed_m == pytest.approx(0.5 + CONFIG.clearance_margin_m)
