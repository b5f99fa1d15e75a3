"""The scene at map scale: a few tile bodies, an exact clearance index, contacts in every tile."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest
from helpers import grid_world

from iqlsim import sim
from iqlsim.sim.config import SimConfig
from iqlsim.sim.footprint_index import FootprintIndex, point_rectangle_distances
from iqlsim.sim.robot import Robot
from iqlsim.sim.runner import simulate
from iqlsim.sim.scene import TILE_CELLS, build_scene, connect, merge_cells, tiles
from iqlsim.sim.stepper import Stepper
from iqlsim.worlds.generate import random_world

CONFIG = SimConfig()


def random_footprints(seed: int, size: int, density: float) -> np.ndarray:
    world = random_world(size, size, density, np.random.default_rng(seed))
    c = world.cell_size_m
    return np.array([(x0 * c, y0 * c, x1 * c, y1 * c) for x0, y0, x1, y1 in merge_cells(world.obstacles)])


@pytest.mark.parametrize("seed, size, density", [(0, 20, 0.1), (1, 48, 0.05), (2, 48, 0.3), (3, 30, 0.01)])
def test_the_footprint_index_gives_exactly_what_scanning_every_footprint_gives(seed, size, density):
    footprints = random_footprints(seed, size, density)
    index = FootprintIndex(footprints, 2.0)
    rng = np.random.default_rng(seed)
    # Points over the grid and a little beyond it, where the index has to fall back to the scan.
    points = rng.uniform(-3.0, size * 0.5 + 3.0, size=(400, 2))
    for (x, y), reach in zip(points, rng.choice([0.0, 0.1, 0.5, 3.0], size=len(points))):
        distances = point_rectangle_distances(footprints, x, y)
        nearest = float(distances.min())
        listed, found = index.near(x, y, reach)
        assert found == nearest  # bit for bit: the clearance query's cap is built on it
        np.testing.assert_array_equal(listed, np.flatnonzero(distances <= nearest + reach))


def test_the_footprint_index_answers_without_a_scan_where_obstacles_are_near(monkeypatch):
    footprints = random_footprints(0, 64, 0.1)
    index = FootprintIndex(footprints, 2.0)
    sizes = []

    def counting(f, x, y):
        sizes.append(len(f))
        return point_rectangle_distances(f, x, y)

    monkeypatch.setattr(sim.footprint_index, "point_rectangle_distances", counting)
    for x, y in np.random.default_rng(0).uniform(2.0, 30.0, size=(50, 2)):
        index.near(x, y, 0.1)
    # A random 10 % world has an obstacle within 2 m of nearly everywhere: a handful of the
    # ~360 rectangles are looked at, not all of them.
    assert len(sizes) == 50 and np.median(sizes) < len(footprints) / 10


@pytest.fixture
def client():
    """A physics client of the test's own, disconnected after it."""
    client = connect()
    yield client
    client.disconnect()


def test_rectangles_are_grouped_into_tiles_by_their_centre_cell():
    rectangles = [(0, 0, 1, 1), (31, 0, 33, 1), (33, 0, 34, 1), (0, 40, 70, 41), (5, 70, 6, 71)]
    groups = tiles(rectangles, tile_cells=32)
    # (31, 0, 33, 1) has its centre in cell 32: the second tile of the bottom row.
    assert groups == [[0], [1, 2], [3], [4]]
    assert sorted(i for g in groups for i in g) == list(range(len(rectangles)))


@pytest.mark.physics
def test_a_big_world_is_a_few_static_bodies_whose_boxes_are_exactly_the_obstacle_cells(client):
    world = random_world(96, 96, 0.1, np.random.default_rng(0))
    scene = build_scene(client, world, CONFIG)
    rectangles = merge_cells(world.obstacles)
    assert len(scene.obstacle_bodies) == len(tiles(rectangles)) + 1 <= math.ceil(96 / TILE_CELLS) ** 2 + 1
    assert len(scene.footprints_m) == len(scene.box_shapes) == len(rectangles) + 4
    # A ray straight down through every cell centre meets an obstacle's top exactly where
    # the grid has an obstacle, and the floor elsewhere (createCollisionShapeArray, which
    # keeps only 16 shapes, would fail this).
    ys, xs = np.mgrid[0 : world.height, 0 : world.width]
    centres = (np.column_stack([xs.ravel(), ys.ravel()]) + 0.5) * world.cell_size_m
    hits = []
    for chunk in np.array_split(centres, 16):
        hits += client.rayTestBatch([(x, y, 1.0) for x, y in chunk], [(x, y, -0.1) for x, y in chunk])
    hit_obstacle = np.array([hit[0] in scene.obstacle_bodies for hit in hits])
    np.testing.assert_array_equal(hit_obstacle, world.obstacles.ravel())
    tops = np.array([hit[3][2] for hit in hits])[hit_obstacle]
    np.testing.assert_allclose(tops, CONFIG.obstacle_height_m, atol=1e-6)
    assert all(hit[0] == scene.floor for hit, obstacle in zip(hits, hit_obstacle) if not obstacle)


@pytest.mark.physics
def test_clearance_is_what_pybullet_reports_against_every_rectangle_as_a_body(client):
    # The old construction, one static body per rectangle, asked one by one, is the reference.
    world = random_world(24, 24, 0.2, np.random.default_rng(5))
    scene = build_scene(client, world, CONFIG)
    reference = []
    for x0, y0, x1, y1 in scene.footprints_m:
        half = [(x1 - x0) / 2, (y1 - y0) / 2, CONFIG.obstacle_height_m / 2]
        body = client.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half),
            basePosition=[(x0 + x1) / 2, (y0 + y1) / 2, CONFIG.obstacle_height_m / 2],
        )
        reference.append(body)
    robot = Robot(client, CONFIG, 1.0, 1.0, 0.0)
    rng = np.random.default_rng(6)
    reach = CONFIG.chassis_radius_m + 1e-6
    far = 50.0
    for x, y, yaw in zip(*rng.uniform([0, 0, -math.pi], [12, 12, math.pi], size=(150, 3)).T):
        robot.place(x, y, yaw)
        expected = min(
            point[8]
            for body in reference
            for point in client.getClosestPoints(robot.body, body, far, linkIndexA=-1)
        )
        assert scene.clearance_m(robot.body, x, y, reach) == expected


@pytest.mark.physics
def test_a_wheel_beside_a_wall_is_not_a_contact_the_chassis_is():
    # The wheel spheres stick out 13 mm past the chassis at the sides; they meet only the floor.
    world = grid_world("......", "......", ".S..G.", "......", name="side")
    stepper = Stepper(world, CONFIG)
    try:
        # Facing +x along the south border wall (its face at y = 0), the chassis 5 mm from it,
        # the right wheel's sphere 8 mm into it.
        stepper.reset(1.25, CONFIG.chassis_radius_m + 0.005, 0.0)
        beside = [stepper.step(0.0, 0.0) for _ in range(3)]
        assert not any(m.in_contact for m in beside)
        assert beside[-1].clearance_m == pytest.approx(0.005, abs=0.002)
        stepper.reset(1.25, CONFIG.chassis_radius_m - 0.005, 0.0)
        touching = stepper.step(0.0, 0.0)
        assert stepper.scene.touching_obstacle(stepper.robot.body)
        assert touching.in_contact and touching.clearance_m < 0
    finally:
        stepper.close()


@pytest.mark.physics
@pytest.mark.parametrize("column", [4, TILE_CELLS, TILE_CELLS + 4])
def test_driving_into_an_obstacle_in_any_tile_is_a_collision(column):
    width = TILE_CELLS + 8
    rows = []
    for y in reversed(range(5)):
        row = ["."] * width
        row[column] = "#" if y in (1, 2, 3) else "."
        if y == 2:
            row[column - 3], row[column + 2] = "S", "G"
        rows.append("".join(row))
    world = grid_world(*rows, name="tiles")
    waypoints = np.array([world.cell_centre_m(x, 2) for x in range(column - 3, column + 3)])
    result = simulate(world, waypoints, CONFIG).result
    assert result.failure == "collision" and result.metrics.collisions == 1
    # It stopped at the obstacle's face.
    face_m = column * world.cell_size_m
    start_m = (column - 3 + 0.5) * world.cell_size_m
    assert result.metrics.distance_m == pytest.approx(face_m - start_m - CONFIG.chassis_radius_m, abs=0.03)
