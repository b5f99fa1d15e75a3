"""The robot in pybullet: it reaches goals, clearance is measured right, collisions are not hidden."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import grid_world

from iqlsim.sim.config import SimConfig
from iqlsim.sim.runner import simulate
from iqlsim.sim.stepper import Stepper

pytestmark = pytest.mark.physics
CONFIG = SimConfig()

EMPTY = grid_world(
    "..........",
    "..........",
    "..........",
    "..........",
    "..........",
    ".S......G.",
    "..........",
    name="empty",
)


def centres(world, cells):
    return np.array([world.cell_centre_m(x, y) for x, y in cells])


def test_straight_path_reaches_the_goal_without_collision():
    cells = [(x, 1) for x in range(1, 9)]
    run = simulate(EMPTY, centres(EMPTY, cells), CONFIG)
    result = run.result
    assert result.reached_goal and result.failure is None
    assert result.metrics.collisions == 0
    assert math.hypot(run.trace.x[-1] - 4.25, run.trace.y[-1] - 0.75) <= CONFIG.goal_tolerance_m
    assert result.metrics.cross_track_max_m < 0.01
    assert result.metrics.distance_m == pytest.approx(3.5, abs=CONFIG.goal_tolerance_m)
    # 3.5 m at 0.22 m/s takes 15.9 s at the very least.
    assert 3.5 / CONFIG.max_speed_mps < result.metrics.time_s < 25.0
    # The walled border is 0.75 m from the row's centre line, less the chassis radius.
    assert result.metrics.min_clearance_m == pytest.approx(0.75 - CONFIG.chassis_radius_m, abs=0.003)


def test_square_path_reaches_the_goal_without_collision_and_turns_four_times():
    cells = [
        (1, 1),
        (2, 1),
        (3, 1),
        (4, 1),
        (4, 2),
        (4, 3),
        (4, 4),
        (3, 4),
        (2, 4),
        (1, 4),
        (1, 3),
        (1, 2),
        (2, 2),
    ]
    world = dataclasses.replace(EMPTY, goal=(2, 2))
    result = simulate(world, centres(world, cells), CONFIG).result
    assert result.reached_goal and result.metrics.collisions == 0
    # Four left turns of 90 degrees; the path ends a quarter-turn beyond: five in all.
    assert result.metrics.heading_change_rad == pytest.approx(5 * math.pi / 2, rel=0.15)
    assert result.metrics.cross_track_max_m < 0.06


@pytest.mark.parametrize("gap_cells", [1, 2, 3])
def test_clearance_to_a_box_at_a_known_distance(gap_cells):
    # A 1-cell column of obstacles at x = 6; the robot stands still facing it, gap_cells away.
    world = grid_world(
        "..........",
        "......#...",
        "..S...#.G.",
        "......#...",
        "..........",
        name="box",
    )
    stepper = Stepper(world, CONFIG)
    try:
        x = (6 - gap_cells) * world.cell_size_m + 0.25
        measured = stepper.reset(x, 1.25, 0.0).clearance_m
        for _ in range(5):  # let it settle on its wheels; it must not move or change the answer
            measured = stepper.step(0.0, 0.0).clearance_m
    finally:
        stepper.close()
    expected = 6 * world.cell_size_m - x - CONFIG.chassis_radius_m
    assert measured == pytest.approx(expected, abs=0.002)


WALL = grid_world(
    "........",
    "....#...",
    ".S..#.G.",
    "....#...",
    "........",
    name="wall",
)


def test_driving_straight_through_a_wall_is_a_collision():
    cells = [(x, 2) for x in range(1, 7)]
    result = simulate(WALL, centres(WALL, cells), CONFIG).result
    assert not result.reached_goal
    assert result.failure == "collision"
    assert result.metrics.collisions == 1
    assert result.metrics.min_clearance_m <= 0.0005
    # It stopped at the wall's face, not beyond it.
    assert result.metrics.distance_m == pytest.approx(4 * 0.5 - 0.75 - CONFIG.chassis_radius_m, abs=0.03)


def test_with_collisions_allowed_the_robot_pushes_on_gets_stuck_and_the_contact_is_counted():
    config = dataclasses.replace(CONFIG, collision_policy="continue")
    cells = [(x, 2) for x in range(1, 7)]
    run = simulate(WALL, centres(WALL, cells), config)
    assert run.result.failure == "stuck"
    assert run.result.metrics.collisions >= 1
    assert run.trace.in_contact.sum() > 10
    assert run.trace.x.max() < 2.0  # never through the wall (its face is at x = 2 m)


def test_time_limit_ends_the_run_as_timeout():
    config = dataclasses.replace(CONFIG, time_limit_s=2.0)
    result = simulate(EMPTY, centres(EMPTY, [(x, 1) for x in range(1, 9)]), config).result
    assert result.failure == "timeout" and not result.reached_goal
    assert result.metrics.time_s == pytest.approx(2.0, abs=config.control_dt_s)


def test_a_plan_that_stops_short_of_the_goal_is_reported():
    result = simulate(EMPTY, centres(EMPTY, [(1, 1), (2, 1), (3, 1)]), CONFIG).result
    assert result.failure == "plan_incomplete" and not result.reached_goal


def test_applied_torque_never_exceeds_the_motor_limit_and_saturates_when_the_limit_is_low():
    config = dataclasses.replace(CONFIG, motor_torque_limit_nm=0.004)
    run = simulate(EMPTY, centres(EMPTY, [(1, 1), (2, 1), (3, 1), (3, 2)]), config)
    torques = np.abs(np.concatenate([run.trace.torque_left, run.trace.torque_right]))
    assert torques.max() == pytest.approx(0.004)
    assert run.result.metrics.torque_peak_nm.left <= 0.004 + 1e-12


def test_same_input_gives_identical_results_and_traces():
    cells = [(1, 1), (2, 1), (3, 2), (4, 3), (5, 3), (6, 2), (7, 1), (8, 1)]
    first = simulate(EMPTY, centres(EMPTY, cells), CONFIG)
    second = simulate(EMPTY, centres(EMPTY, cells), CONFIG)
    assert first.result.to_dict() == second.result.to_dict()
    assert first.trace.to_csv() == second.trace.to_csv()
