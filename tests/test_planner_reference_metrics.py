"""The exact Dijkstra references and the path metrics, on maps checked by hand."""

import math

import pytest
from helpers import grid_world

from iqlsim.planner.config import ConfigError, PlannerConfig
from iqlsim.planner.metrics import path_actions, path_cost, path_metrics
from iqlsim.planner.model import build_model
from iqlsim.planner.reference import reference_path


def test_shortest_on_an_empty_grid_is_the_diagonal():
    world = grid_world("....G", ".....", ".....", ".....", "S....")
    model = build_model(world, PlannerConfig())
    path = reference_path(model, "shortest")
    assert path == ((0, 0), (1, 1), (2, 2), (3, 3), (4, 4))
    assert path_metrics(world, model.config, path)["length_cells"] == pytest.approx(4 * math.sqrt(2))


def test_shortest_goes_around_a_wall_without_cutting_corners():
    world = grid_world(
        "S.#.G",
        "..#..",
        ".....",
    )
    model = build_model(world, PlannerConfig())
    path = reference_path(model, "shortest")
    metrics = path_metrics(world, model.config, path)
    # under the wall through (2, 0); a diagonal into or out of (2, 0) would cut the wall's
    # corner at (2, 1), so the best is two diagonals and four straight moves
    assert metrics["length_cells"] == pytest.approx(4 + 2 * math.sqrt(2))
    assert (2, 0) in path
    for (x0, y0), (x1, y1) in zip(path, path[1:]):
        assert max(abs(x1 - x0), abs(y1 - y0)) == 1


def test_optimal_trades_length_for_fewer_turns_and_more_clearance():
    # the shortest path hugs the block; the optimal one for IQL's cost keeps away and turns less
    world = grid_world(
        ".........",
        ".........",
        "S...#...G",
        "....#....",
        ".........",
        ".........",
    )
    config = PlannerConfig()
    model = build_model(world, config)
    shortest = path_metrics(world, config, reference_path(model, "shortest"))
    optimal = path_metrics(world, config, reference_path(model, "optimal"))
    assert optimal["cost"] < shortest["cost"]
    assert optimal["length_cells"] >= shortest["length_cells"]
    assert optimal["cost"] == pytest.approx(path_cost(world, config, reference_path(model, "optimal")))


def test_optimal_cost_by_hand():
    # a 1-wide corridor with one bend: the only path, its cost is computable by hand
    world = grid_world(
        "####G",
        "S....",
    )
    config = PlannerConfig(step_cost=1.0, turn_cost_90=2.0, near_obstacle_cost=0.5)
    model = build_model(world, config)
    path = reference_path(model, "optimal")
    # right x3 to (3, 0), then right-up is blocked by the corner rule? (3,1) obstacle: yes,
    # so: right to (4, 0), then up to (4, 1): 5 moves, one 90-degree turn, every cell near
    assert path == ((0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (4, 1))
    assert path_cost(world, config, path) == pytest.approx(5 * 1.0 + 2.0 + 5 * 0.5)


def test_unknown_reference_is_a_config_error():
    model = build_model(grid_world("S.G"), PlannerConfig())
    with pytest.raises(ConfigError, match="shortest or optimal"):
        reference_path(model, "fastest")


def test_turn_counts_and_length_of_a_hand_path():
    world = grid_world(".......", ".......", ".......", "S.....G")
    path = [(0, 0), (1, 0), (2, 1), (2, 2), (3, 2), (4, 1), (5, 0), (6, 0)]
    # moves: right, right-up (45), up (45), right (90), right-down (45), right-down (0), right (45)
    metrics = path_metrics(world, PlannerConfig(), path)
    assert metrics["turns_45"] == 4
    assert metrics["turns_90"] == 1
    assert metrics["turns_135"] == 0 and metrics["turns_180"] == 0
    assert metrics["steps"] == 7
    assert metrics["length_cells"] == pytest.approx(4 + 3 * math.sqrt(2))
    assert metrics["min_clearance_cells"] == 1.0  # (0, 0) is next to the border
    assert path_actions(path)[:3] == [2, 1, 0]


def test_path_actions_rejects_a_jump():
    with pytest.raises(ValueError, match="not lattice neighbours"):
        path_actions([(0, 0), (2, 0)])
