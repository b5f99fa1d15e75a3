"""Planning for the robot's size (worlds/cspace.py, sim/fit.py): clearances, the inflated grid's
guarantee, the narrowest passage, and the refusal that names it and what would pass."""

import dataclasses
import math

import numpy as np
import pytest
from helpers import grid_world

from iqlsim.cli import main
from iqlsim.sim.config import SimConfig
from iqlsim.sim.errors import SimError
from iqlsim.sim.fit import FIT, check_plan_fits, fit_cell_size_m, robot_world, scaled
from iqlsim.sim.robots import resolve_robot
from iqlsim.worlds import resolve_world
from iqlsim.worlds.cspace import bottleneck, clearance_cells, inflate
from iqlsim.worlds.lattice import MOVES, legal_moves


def _square_distance(points: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """Brute force: distance (cells) from each point to the nearest occupied unit square, the
    grid's outside (a one-cell ring) included."""
    height, width = obstacles.shape
    ring = np.ones((height + 2, width + 2), dtype=bool)
    ring[1:-1, 1:-1] = obstacles
    ys, xs = np.nonzero(ring)
    low_x, low_y = xs - 1.0, ys - 1.0  # the squares' lower-left corners in grid coordinates
    px, py = points[:, 0:1], points[:, 1:2]
    dx = np.maximum(np.maximum(low_x - px, px - (low_x + 1)), 0)
    dy = np.maximum(np.maximum(low_y - py, py - (low_y + 1)), 0)
    return np.hypot(dx, dy).min(axis=1)


@pytest.mark.parametrize("seed", range(6))
def test_clearance_is_the_exact_distance_to_the_nearest_occupied_square(seed):
    rng = np.random.default_rng(seed)
    obstacles = rng.random(tuple(rng.integers(3, 16, 2))) < 0.25
    height, width = obstacles.shape
    ys, xs = np.mgrid[0:height, 0:width]
    centres = np.column_stack([xs.ravel() + 0.5, ys.ravel() + 0.5])
    expected = _square_distance(centres, obstacles).reshape(height, width)
    assert np.allclose(clearance_cells(obstacles), expected, atol=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_every_legal_move_of_the_inflated_grid_keeps_the_radius(seed):
    # The module's claim, checked densely: sample every legal move's segment on the inflated
    # grid and measure the distance to the original obstacles.
    rng = np.random.default_rng(100 + seed)
    obstacles = rng.random((14, 14)) < 0.12
    radius = float(rng.uniform(0.3, 1.6))
    space = inflate(obstacles, 1.0, radius)
    legal = legal_moves(space)
    t = np.linspace(0.0, 1.0, 41)[:, None]
    worst = math.inf
    for action, (dx, dy) in enumerate(MOVES):
        for y, x in zip(*np.nonzero(legal[action])):
            start = np.array([x + 0.5, y + 0.5])
            points = start + t * np.array([dx, dy])
            worst = min(worst, float(_square_distance(points, obstacles).min()))
    assert worst >= radius - 1e-9


def test_without_corner_cutting_the_guarantee_needs_the_cells_beside_a_diagonal():
    # The corner the four cells of a diagonal move share is nearer an obstacle than any of the
    # move's two ends only through the cells beside it: one blocked, the move is not legal.
    obstacles = np.zeros((4, 4), dtype=bool)
    obstacles[1, 2] = True
    space = inflate(obstacles, 1.0, 0.5)
    assert not legal_moves(space)[1, 1, 1]  # right-up from (1, 1) passes beside (2, 1)


def test_the_narrowest_passage_is_named_where_the_way_must_squeeze():
    world = grid_world(
        "..........",
        "....G.....",
        "..........",
        "#####.####",
        "..........",
        "....S.....",
        "..........",
        name="door",
    )
    way = bottleneck(clearance_cells(world.obstacles), world.start, world.goal)
    # The open rooms leave 1.5 cells around start and goal; the door, half a cell.
    assert way.clearance_cells == pytest.approx(0.5) and way.cell == (5, 3)
    config = _needing(0.3)  # 0.5 m cells: the door leaves 0.25 m
    with pytest.raises(SimError) as caught:
        robot_world(world, config)
    message = str(caught.value)
    assert "narrows to 0.25 m at cell [5, 3] (2.75, 1.75 m in frame 'grid')" in message, message
    assert "--cell-size 0.6" in message
    assert robot_world(scaled(world, 0.6, config), config).start == world.start


def _needing(clearance_m: float) -> SimConfig:
    return dataclasses.replace(SimConfig(), clearance_margin_m=clearance_m - SimConfig().footprint_radius_m)


def test_a_robot_that_cannot_pass_is_refused_with_the_passage_and_a_cell_size_that_works():
    world = resolve_world("corridors")
    config = resolve_robot("husky").config()
    with pytest.raises(SimError) as caught:
        robot_world(world, config)
    message = str(caught.value)
    assert "narrows to 0.25 m at cell [10, 16]" in message and "--cell-size 1.7" in message
    # The fix the message gives works.
    assert robot_world(scaled(world, 1.7, config), config).obstacles.sum() == world.obstacles.sum()


def test_fit_scales_a_native_world_so_that_nothing_is_inflated():
    world = resolve_world("two_walls")
    for name in ("burger", "waffle_pi", "jackal", "husky"):
        config = resolve_robot(name).config()
        fitted = scaled(world, FIT, config)
        assert fitted.cell_size_m == fit_cell_size_m(world, config) >= world.cell_size_m
        assert robot_world(fitted, config).metadata["configuration_space"]["inflated_cells"] == 0
        smaller = dataclasses.replace(world, cell_size_m=fitted.cell_size_m - 0.01)
        if smaller.cell_size_m >= world.cell_size_m:
            assert (robot_world(smaller, config).obstacles != world.obstacles).any()


def test_a_plan_for_a_smaller_robot_is_refused_naming_the_waypoint(tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(["plan", "--world", "two_walls", "--algo", "shortest", "--out", str(out), "--quiet"]) == 0
    code = main(
        [
            "simulate",
            "--world",
            "two_walls",
            "--plan",
            str(out / "plan.json"),
            "--robot",
            "waffle_pi",
            "--out",
            str(tmp_path / "sim"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "waffle_pi needs 0.37 m" in err, err
    assert "plan again with --robot waffle_pi" in err and not (tmp_path / "sim").exists()
    with pytest.raises(SimError, match="waypoint 0"):
        check_plan_fits(resolve_world("two_walls"), _needing(0.8), [(1, 1), (2, 2)], "p.json")


def test_a_map_imported_in_metres_cannot_be_rescaled(tmp_path):
    world = resolve_world("two_walls")
    metric = dataclasses.replace(world, metadata={"format": "ros_map_server", "origin": [0, 0, 0]})
    with pytest.raises(SimError, match="import the map again"):
        scaled(metric, 1.0, SimConfig())


def test_plan_json_records_the_robot_and_the_cells_it_closed(tmp_path):
    import json

    out = tmp_path / "plan"
    args = ["plan", "--world", "two_walls", "--algo", "shortest", "--robot", "waffle_pi", "--out", str(out)]
    assert main([*args, "--quiet"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    assert plan["robot"]["name"] == "waffle_pi" and plan["robot"]["clearance_needed_m"] == pytest.approx(0.37)
    assert plan["robot"]["inflated_cells"] > 0 and plan["cell_size_m"] == 0.5
    clearance = clearance_cells(resolve_world("two_walls").obstacles) * 0.5
    assert all(clearance[y, x] >= 0.37 for x, y in plan["waypoints"])
