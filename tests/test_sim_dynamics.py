"""Moving and unknown obstacles in the physics (sim.scene.MovingBodies): placed from the sim
clock, collisions and clearance counted apart from the walls', static worlds untouched."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from iqlsim.io import dumps_json
from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.plan import plan
from iqlsim.sim.robots import resolve_robot
from iqlsim.sim.runner import simulate
from iqlsim.sim.scene import FAULT_SPEED_MPS, MovingHit
from iqlsim.sim.trace import MOVING_COLUMNS, TRACE_COLUMNS
from iqlsim.worlds import parse_world, resolve_world
from iqlsim.worlds.dynamics import NO_DYNAMICS

pytestmark = pytest.mark.physics

BURGER = resolve_robot("burger").config()

#: A corridor driven straight from S to G, and a standing box (an ``unknown:`` body) across it.
CORRIDOR = """\
name: box_on_the_path
cell_size: 0.5
grid: |
  ............
  ............
  .S........G.
  ............
  ............
"""


def shortest_waypoints(world) -> np.ndarray:
    result = plan(world, "shortest", 0, PlannerConfig())
    return np.array([world.cell_centre_m(int(x), int(y)) for x, y in result.waypoints], dtype=float)


def straight(world) -> np.ndarray:
    return np.array([world.cell_centre_m(*world.start), world.cell_centre_m(*world.goal)])


def outputs(run) -> tuple[str, str]:
    return run.trace.to_csv(), dumps_json(run.result.to_dict())


def test_the_burger_on_two_walls_crossing_runs_the_same_twice_and_passes_behind_the_person():
    world = resolve_world("two_walls_crossing")
    waypoints = shortest_waypoints(world)
    first, second = simulate(world, waypoints, BURGER), simulate(world, waypoints, BURGER)
    assert outputs(first) == outputs(second)
    csv, _ = outputs(first)
    assert csv.splitlines()[0] == ",".join((*TRACE_COLUMNS, *MOVING_COLUMNS, "frame_id"))
    figures = first.result.to_dict()
    # What the physics says happens: the person crosses the corridor ahead of the robot and
    # is gone by the time it drives through, so it reaches the goal with room to spare.
    assert figures["reached_goal"] and figures["collisions"] == 0
    assert figures["collisions_moving"] == 0 and figures["moving_collisions"] == []
    assert 0.3 < figures["min_clearance_moving_m"] < figures["mean_clearance_moving_m"]


@pytest.mark.parametrize("policy", ["stop", "continue"])
def test_a_standing_box_on_the_path_is_a_moving_collision_and_the_robots_fault(policy):
    world = parse_world(CORRIDOR + "unknown:\n  - {name: crate, shape: box, at: [6, 2], size: [0.5, 1.0]}\n")
    config = dataclasses.replace(BURGER, collision_policy=policy, stuck_time_s=3.0)
    run = simulate(world, straight(world), config)
    figures = run.result.to_dict()
    assert figures["collisions"] == 0  # the walls' count: the box is not one of them
    assert figures["collisions_moving"] == 1
    assert figures["collisions_moving_robot_fault"] == 1 and figures["collisions_moving_body_fault"] == 0
    (collision,) = figures["moving_collisions"]
    assert collision["body"] == "crate" and collision["kind"] == "unknown" and collision["fault"] == "robot"
    assert collision["approach_mps"] > FAULT_SPEED_MPS and collision["body_speed_mps"] == 0.0
    assert figures["min_clearance_moving_m"] <= 0.0
    if policy == "stop":  # the static rule: the run ends at the contact
        assert figures["failure"] == "collision"
        assert math.isclose(run.trace.t[-1], collision["time_s"], abs_tol=config.control_dt_s)
    else:  # it goes on pushing against a body that does not give way, until stuck
        assert figures["failure"] == "stuck" and run.trace.t[-1] > collision["time_s"] + 2.0


def test_a_body_catching_the_robot_from_behind_is_the_bodys_fault():
    # A cart on the robot's line at 0.6 m/s, three times the Burger's top speed, sets off behind
    # it: the robot moves away from it when it is hit.
    world = parse_world(
        CORRIDOR + "moving:\n  - {name: cart, shape: box, path: [[0, 2], [11, 2]], size: [0.4, 0.4], "
        "speed: 0.6, start_time: 2}\n"
    )
    run = simulate(world, straight(world), BURGER)
    figures = run.result.to_dict()
    assert figures["failure"] == "collision" and figures["collisions"] == 0
    (collision,) = figures["moving_collisions"]
    assert collision["body"] == "cart" and collision["kind"] == "moving" and collision["fault"] == "body"
    assert collision["approach_mps"] < 0.0 and collision["body_speed_mps"] == pytest.approx(0.6, abs=0.01)
    assert figures["collisions_moving_body_fault"] == 1 and figures["collisions_moving_robot_fault"] == 0


@pytest.mark.parametrize("speed", [0.06, 0.08, 0.15])
def test_a_robot_running_into_the_back_of_a_slower_walker_is_at_fault(speed):
    # The fault is read from how the chassis moved as it went to meet the body: after the
    # contact's physics step the solver has already stopped it (a massless body has no velocity),
    # which made the 0.08 m/s case "the body's fault" at -0.003 m/s.
    world = parse_world(
        CORRIDOR + f"moving:\n  - {{name: slow, path: [[3, 2], [11, 2]], speed: {speed}, mode: once}}\n"
    )
    run = simulate(world, straight(world), BURGER)
    (collision,) = run.result.to_dict()["moving_collisions"]
    assert collision["fault"] == "robot" and collision["approach_mps"] > 0.1, collision


@pytest.mark.parametrize(
    "robot_mps, body_mps, fault",
    [
        (0.2, 0.0, "robot"),  # into a standing body
        (0.0, 0.0, "robot"),  # a standing body touched by a turning robot is never at fault
        (0.0, FAULT_SPEED_MPS, "robot"),  # nor one that barely moves
        (0.0, 1.0, "body"),  # a walker into a standing robot, or clipping it as it passes
        (-0.2, 0.6, "body"),  # caught from behind
        (0.2, 1.0, "robot"),  # both coming at each other: the robot could have stopped
        (FAULT_SPEED_MPS, 1.0, "body"),  # the threshold: not moving into it
    ],
)
def test_the_fault_rule(robot_mps, body_mps, fault):
    assert MovingHit(0.0, 0, robot_mps, body_mps).fault == fault


def test_the_clearance_to_the_person_is_the_distance_between_the_two_cylinders():
    world = resolve_world("two_walls_crossing")
    run = simulate(world, shortest_waypoints(world), BURGER)
    (person,) = world.dynamics.bodies
    trace = run.trace
    rows = np.linspace(0, len(trace) - 1, 7).astype(int)
    for row in rows:
        pose = person.pose_at(float(trace.t[row]))
        centres_m = math.hypot(trace.x[row] - pose.x_m, trace.y[row] - pose.y_m)
        expected = centres_m - BURGER.chassis_radius_m - person.shape.radius_m
        # pybullet's cylinders are convex hulls within a collision margin: a millimetre or two.
        assert trace.clearance_moving[row] == pytest.approx(expected, abs=3e-3), row


@pytest.mark.parametrize("robot", ["burger", "jackal"])
def test_a_world_with_its_dynamics_taken_out_is_the_static_world_bit_for_bit(robot):
    config = resolve_robot(robot).config()
    static = resolve_world("two_walls")
    crossing = dataclasses.replace(resolve_world("two_walls_crossing"), dynamics=NO_DYNAMICS)
    waypoints = shortest_waypoints(static)
    assert outputs(simulate(crossing, waypoints, config)) == outputs(simulate(static, waypoints, config))


def test_a_body_that_never_appears_leaves_the_robots_run_as_it_was():
    # The scene has the body (parked far away), the stepper its moving path: the robot's own
    # columns and the static figures are the static run's, bit for bit.
    static = parse_world(CORRIDOR)
    late = parse_world(
        CORRIDOR + "unknown:\n  - {name: crate, shape: box, at: [6, 2], size: [0.5, 1.0], appears_at: 1000}\n"
    )
    waypoints = straight(static)
    a, b = simulate(static, waypoints, BURGER), simulate(late, waypoints, BURGER)
    for name in TRACE_COLUMNS:
        assert np.array_equal(getattr(a.trace, name), getattr(b.trace, name)), name
    assert np.all(np.isinf(b.trace.clearance_moving))
    figures = b.result.to_dict()
    assert {key: figures[key] for key in a.result.to_dict()} == a.result.to_dict()
    assert figures["min_clearance_moving_m"] is None and figures["collisions_moving"] == 0


def test_a_snapshots_caption_counts_the_collisions_with_moving_bodies_apart():
    from iqlsim.sim.render import outcome_text

    static = {"reached_goal": False, "failure": "collision", "time_s": 14.3, "collisions": 0}
    assert outcome_text(static) == "did not reach the goal (collision after 14.3 s), 0 collisions"
    moving = {**static, "collisions_moving": 1}  # the door of two_walls_door: the caption said 0
    assert outcome_text(moving).endswith("0 collisions with obstacles, 1 with moving bodies")
