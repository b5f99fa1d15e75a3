"""The physics check's shortcuts give the answers of the queries they stand for, bit for bit.

The clearance query reuses the footprint index's candidates between nearby points
(``Scene._reused``), the contact check asks pybullet positionally, and the follower's arithmetic
is written out: each is held here against the plain query, and a bare pybullet loop fed the
run's torques repeats the run's motion exactly (measuring changes nothing in the physics).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import grid_world

from iqlsim.sim.bullet import pybullet
from iqlsim.sim.config import SimConfig
from iqlsim.sim.diffdrive_env import start_yaw_rad
from iqlsim.sim.robot import Robot
from iqlsim.sim.robots import resolve_robot
from iqlsim.sim.runner import simulate
from iqlsim.sim.scene import NEAR_SLACK_M, build_scene, connect
from iqlsim.sim.stepper import Stepper
from iqlsim.worlds.generate import random_world

pytestmark = pytest.mark.physics
CONFIG = SimConfig()


@pytest.fixture
def client():
    client = connect()
    yield client
    client.disconnect()


def random_walk(rng, start, steps: int, scale_m: float) -> np.ndarray:
    """Points of a walk: mostly steps below the reuse's slack, now and then a jump beyond it."""
    moves = rng.normal(0.0, scale_m, size=(steps, 2))
    jumps = rng.random(steps) < 0.05
    moves[jumps] *= 20 * NEAR_SLACK_M / scale_m
    return np.asarray(start) + np.cumsum(moves, axis=0)


@pytest.mark.parametrize("robot", ["default", "jackal"])
@pytest.mark.parametrize("seed", [0, 1])
def test_reused_clearance_is_the_fresh_query_bit_for_bit(client, robot, seed):
    config = CONFIG if robot == "default" else resolve_robot(robot).config()
    world = random_world(16, 16, 0.25, np.random.default_rng(seed))
    scene = build_scene(client, world, config)
    robot = Robot(client, config, 1.0, 1.0, 0.0)
    body = robot.body
    reach = config.footprint_radius_m + 1e-6
    rng = np.random.default_rng(seed + 10)
    extent = world.width * world.cell_size_m
    walk = np.clip(random_walk(rng, (extent / 2, extent / 2), 600, 0.008), 0.05, extent - 0.05)
    reused = 0
    lifts = np.where(rng.random(len(walk)) < 0.2, rng.uniform(0.0, 0.4, len(walk)), 0.0)
    for (x, y), yaw, lift in zip(walk, rng.uniform(-math.pi, math.pi, len(walk)), lifts):
        # Anywhere: in the open, against a wall, inside an obstacle (negative clearance), and now
        # and then flung up to over the obstacles' tops, where the base point's footprint
        # distance no longer bounds the chassis' and the reuse must give way to the full query.
        robot.place(x, y, yaw)
        if lift:
            position, orientation = client.getBasePositionAndOrientation(body)
            client.resetBasePositionAndOrientation(
                body, [position[0], position[1], position[2] + lift], orientation
            )
        before = scene._near
        got = scene.clearance_m(body, x, y, reach)
        reused += scene._near is before
        assert got == scene.queried_clearance_m(body, x, y, reach)
    assert reused > len(walk) / 2  # the shortcut is taken, not just its fallback


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_candidates_found_near_a_point_hold_every_candidate_of_the_points_around_it(seed):
    # The reuse's argument: a footprint's distance moves by at most the robot's displacement, so
    # the index's answer at p0, widened by twice the slack, holds the answer at any p within it.
    from iqlsim.sim.footprint_index import FootprintIndex
    from iqlsim.sim.scene import merge_cells

    world = random_world(32, 32, 0.2, np.random.default_rng(seed))
    c = world.cell_size_m
    footprints = np.array(
        [(x0 * c, y0 * c, x1 * c, y1 * c) for x0, y0, x1, y1 in merge_cells(world.obstacles)]
    )
    index = FootprintIndex(footprints, 4 * c)
    rng = np.random.default_rng(seed)
    reach = 0.1
    for x0, y0 in rng.uniform(0.0, 32 * c, size=(300, 2)):
        wide, nearest0 = index.near(x0, y0, reach + 2 * NEAR_SLACK_M + 1e-9)
        for angle, fraction in rng.uniform([0.0, 0.0], [2 * math.pi, 1.0], size=(5, 2)):
            delta = NEAR_SLACK_M * fraction
            x, y = x0 + delta * math.cos(angle), y0 + delta * math.sin(angle)
            listed, nearest = index.near(x, y, reach)
            assert set(listed.tolist()) <= set(wide.tolist())
            assert nearest0 - delta - 1e-9 <= nearest <= nearest0 + delta + 1e-9


def test_the_positional_contact_query_is_the_chassis_query(client):
    world = grid_world("......", "......", ".S..G.", "......", name="side")
    scene = build_scene(client, world, CONFIG)
    robot = Robot(client, CONFIG, 1.25, CONFIG.chassis_radius_m - 0.005, 0.0)  # into the south wall
    client.stepSimulation()
    by_keyword = client.getContactPoints(bodyA=robot.body, linkIndexA=-1)
    assert by_keyword  # the chassis touches the wall
    assert pybullet.getContactPoints(robot.body, -1, -1, -2, client._client) == by_keyword
    assert scene.touching_obstacle(robot.body)


@pytest.mark.parametrize(
    "robot, rows",
    [
        ("default", ("........G", "...###...", ".....#...", "S....#...")),
        ("burger", ("......G", "..#....", "..#....", "S.#....")),
        ("jackal", ("....G", ".....", "S....")),
    ],
)
def test_a_bare_pybullet_loop_fed_the_runs_torques_repeats_the_run_exactly(robot, rows):
    config = CONFIG if robot == "default" else resolve_robot(robot).config()
    world = grid_world(*rows, name="bare")
    cells = [world.start, world.goal]
    waypoints = np.array([world.cell_centre_m(*cell) for cell in cells])
    config = dataclasses.replace(config, collision_policy="continue", stuck_time_s=3.0)
    run = simulate(world, waypoints, config)
    stepper = Stepper(world, config)
    try:
        stepper.reset(float(waypoints[0][0]), float(waypoints[0][1]), start_yaw_rad(waypoints))
        client, body, joints = stepper.client, stepper.robot.body, stepper.robot.wheel_joints
        for left, right in zip(run.trace.torque_left[1:], run.trace.torque_right[1:]):
            for _ in range(config.control_decimation):
                client.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL, forces=[left, right])
                client.stepSimulation()
        state = stepper.robot.state()
    finally:
        stepper.close()
    assert (state.x_m, state.y_m, state.yaw_rad) == (run.trace.x[-1], run.trace.y[-1], run.trace.yaw[-1])


def test_a_snapshot_without_the_segmentation_mask_is_the_same_picture():
    from iqlsim.sim import render
    from iqlsim.worlds import resolve_world

    world = resolve_world("two_walls")
    studio = render.SnapshotStudio(world, CONFIG)
    try:
        studio.robot.place(2.0, 2.0, 0.5)
        camera = render.top_camera(studio.client, world, 160)
        _, _, rgba, depth, _ = studio.client.getCameraImage(
            camera.width_px,
            camera.height_px,
            viewMatrix=camera.view,
            projectionMatrix=camera.projection,
            renderer=pybullet.ER_TINY_RENDERER,
            shadow=0,
            lightDirection=[0.4, -0.6, 1.0],
        )
        rgb, got_depth = camera.render(studio.client)
    finally:
        studio.close()
    np.testing.assert_array_equal(rgb, np.asarray(rgba, dtype=np.uint8)[..., :3])
    np.testing.assert_array_equal(got_depth, np.asarray(depth, dtype=np.float64))


def _env_trace(world, waypoints, config):
    """The trace of PDPolicy driving DiffDriveEnv.step, recorded from the unclipped observation
    and the info, as sim.runner.simulate recorded it before it drove the env's advance."""
    from iqlsim.sim.diffdrive_env import OBS, DiffDriveEnv, PDPolicy

    state = slice(OBS["x_m"], OBS["wheel_right_radps"] + 1)
    env, policy = DiffDriveEnv(world, waypoints, config), PDPolicy(config)
    try:
        _, info = env.reset()
        rows, contacts, terminated, truncated = [], [], False, False
        while True:
            rows.append(
                (
                    info["time_s"],
                    *env.unclipped_observation[state].tolist(),
                    info["torque_left_nm"],
                    info["torque_right_nm"],
                    info["clearance_m"],
                )
            )
            contacts.append(info["in_contact"])
            if terminated or truncated:
                return np.array(rows), np.array(contacts), info["failure"], info["reached_goal"]
            _, _, terminated, truncated, info = env.step(policy(env.unclipped_observation))
    finally:
        env.close()


@pytest.mark.parametrize(
    "robot, rows, policy",
    [
        ("default", ("........G", "...###...", ".....#...", "S....#..."), "stop"),
        ("burger", ("......G", "..#....", "..#....", "S.#...."), "continue"),
        ("jackal", ("....G", ".##..", "S....", "....."), "stop"),
        ("default", (".....", "S.#.G", "....."), "continue"),
    ],
)
def test_simulate_is_pdpolicy_driving_the_env_step_bit_for_bit(robot, rows, policy):
    # simulate() drives the follower through DiffDriveEnv.advance without the observation,
    # reward and info a learning policy reads; the trace and the outcome are the env's.
    from iqlsim.sim.trace import TRACE_COLUMNS

    config = CONFIG if robot == "default" else resolve_robot(robot).config()
    config = dataclasses.replace(config, collision_policy=policy, stuck_time_s=3.0)
    world = grid_world(*rows, name="lean")
    waypoints = np.array([world.cell_centre_m(*world.start), world.cell_centre_m(*world.goal)])
    run = simulate(world, waypoints, config)
    table, contacts, failure, reached = _env_trace(world, waypoints, config)
    got = np.column_stack([getattr(run.trace, name) for name in TRACE_COLUMNS])
    assert got.shape == table.shape and got.tobytes() == table.tobytes()
    assert run.trace.in_contact.tolist() == contacts.tolist()
    assert (run.result.failure, run.result.reached_goal) == (failure, reached)


def test_a_run_on_a_leased_client_is_the_run_on_a_fresh_one():
    # simulate() leases its pybullet client (sim.scene.lease_client); a client that drove other
    # worlds and robots before gives the same run, bit for bit, as a new connection.
    from iqlsim.sim import scene

    world = grid_world("......G", "..#....", "..#....", "S.#....", name="leased")
    waypoints = np.array([world.cell_centre_m(*world.start), world.cell_centre_m(*world.goal)])
    config = dataclasses.replace(CONFIG, collision_policy="continue", stuck_time_s=3.0)
    with scene._idle_lock:
        scene._idle.clear()  # nothing idle: the run connects afresh
    fresh = simulate(world, waypoints, config)
    simulate(random_world(12, 12, 0.2, np.random.default_rng(3)), waypoints, resolve_robot("jackal").config())
    assert scene._idle  # handed back
    leased = simulate(world, waypoints, config)
    for name in ("t", "x", "y", "yaw", "v", "torque_left", "clearance", "in_contact"):
        assert getattr(leased.trace, name).tobytes() == getattr(fresh.trace, name).tobytes()
    assert leased.result == fresh.result


def test_a_released_client_is_empty_and_a_disconnected_one_is_dropped():
    from iqlsim.sim.scene import lease_client, release_client

    client = lease_client()
    client.createMultiBody(baseMass=1.0)
    release_client(client)
    again = lease_client()
    assert again is client and again.getNumBodies() == 0
    again.disconnect()
    release_client(again)  # nothing to keep
    assert lease_client() is not again


def test_a_leased_client_loads_what_a_file_holds_now_not_a_cached_copy(tmp_path):
    # pybullet caches loaded files by name for the client's life, through resetSimulation;
    # build_scene turns that off, so a client that lives on between runs holds no old URDFs.
    from iqlsim.sim.scene import compound_urdf, lease_client, release_client

    world = grid_world("S...G", name="cache")
    path = tmp_path / "boxes.urdf"
    client = lease_client()
    try:
        counts = []
        for boxes in (3, 5):
            build_scene(client, world, CONFIG)
            path.write_text(compound_urdf("boxes", [(0.0, 0.0, 1.0, 1.0)] * boxes, 0.5, (1, 1, 1, 1)))
            body = client.loadURDF(str(path), useFixedBase=True, useMaximalCoordinates=True)
            counts.append(len(client.getVisualShapeData(body)))
    finally:
        release_client(client)
    assert counts == [3, 5]
