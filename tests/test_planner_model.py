"""The tabular model: moves, collisions, Alg. 1's directions, Alg. 4's turns and rewards."""

import math

import numpy as np
import pytest
from helpers import grid_world

from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.model import (
    N_HEADINGS,
    NO_HEADING,
    build_model,
    clearance_cells,
    heuristic_actions,
    turn_class,
)


@pytest.mark.parametrize(
    ("goal_offset", "paper_actions"),
    [
        ((0, 1), [8, 1, 2]),  # Alg. 1 line 1: xc == xg and yc < yg
        ((1, 1), [1, 2, 3]),
        ((1, 0), [2, 3, 4]),
        ((1, -1), [3, 4, 5]),
        ((0, -1), [4, 5, 6]),
        ((-1, -1), [5, 6, 7]),
        ((-1, 0), [6, 7, 8]),
        ((-1, 1), [7, 8, 1]),
    ],
)
def test_alg1_direction_table(goal_offset, paper_actions):
    x, y = 10, 10
    goal = (x + 3 * goal_offset[0], y + 5 * goal_offset[1])
    assert [a + 1 for a in heuristic_actions(x, y, goal)] == paper_actions


@pytest.mark.parametrize(
    ("previous", "current", "degrees"),
    [
        (1, 1, 0),
        (1, 2, 45),
        (8, 1, 45),  # |1 - 8| = 7
        (1, 3, 90),
        (2, 8, 90),  # |8 - 2| = 6
        (1, 4, 135),
        (3, 8, 135),  # |8 - 3| = 5
        (1, 5, 180),
        (6, 2, 180),
        (7, 3, 180),
    ],
)
def test_alg4_turn_classification(previous, current, degrees):
    assert 45 * turn_class(previous - 1, current - 1) == degrees


def test_turn_classes_match_geometry():
    angles = [
        math.atan2(dx, dy)
        for dx, dy in [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)]
    ]
    for a in range(8):
        for b in range(8):
            turn = abs(math.degrees(angles[b] - angles[a])) % 360
            turn = min(turn, 360 - turn)
            assert turn_class(a, b) * 45 == pytest.approx(turn)


def test_collisions_stay_and_corners_are_not_cut():
    world = grid_world(
        "..G",
        ".#.",
        "S..",
    )
    model = build_model(world, PlannerConfig())
    start = model.cell_index(0, 0)
    # right-up from (0, 0) would pass the obstacle's corner at (1, 1): a collision.
    assert not model.legal[start, 1]
    assert model.next_cell[start, 1] == start
    # down and left leave the grid.
    assert not model.legal[start, 4] and not model.legal[start, 6]
    assert model.next_cell[start, 0] == model.cell_index(0, 1)
    assert model.next_cell[start, 2] == model.cell_index(1, 0)


def test_rewards_classic_and_iql():
    config = PlannerConfig()
    world = grid_world(
        ".....",
        ".....",
        "S...G",
        ".....",
        "....#",
    )
    model = build_model(world, config)
    start_full = model.start_full
    # Classic: a straight move costs the step cost, a diagonal sqrt 2 times it, a collision is -10.
    assert model.reward_classic[start_full, 2] == -config.step_cost
    assert model.reward_classic[start_full, 1] == pytest.approx(-config.step_cost * math.sqrt(2))
    assert model.reward_classic[start_full, 6] == config.collision_reward
    # IQL, Alg. 4: moving right then up is a 90-degree turn; (1, 3) is 2 from the border: not near.
    moved_right = model.cell_index(1, 2) * N_HEADINGS + 2
    assert model.reward_iql[moved_right, 0] == -config.step_cost - config.turn_cost_90
    # entering (3, 1), clearance 1 from the obstacle at (4, 0): a near-obstacle cost, and a 45-degree turn.
    at_2_2 = model.cell_index(2, 2) * N_HEADINGS + 2
    assert model.reward_iql[at_2_2, 3] == pytest.approx(
        -config.step_cost * math.sqrt(2) - config.turn_cost_45 - config.near_obstacle_cost
    )
    # reaching the goal earns the goal reward on top of the move.
    at_3_2 = model.cell_index(3, 2) * N_HEADINGS + 2
    assert model.reward_classic[at_3_2, 2] == config.goal_reward - config.step_cost
    assert model.is_goal_full[model.next_full[at_3_2, 2]]
    # the first move has no previous move: no turn cost; (1, 2) is 2 cells from the border.
    assert model.reward_iql[start_full, 2] == -config.step_cost
    # up from the start enters (0, 3), next to the border: near an obstacle.
    assert model.reward_iql[start_full, 0] == -config.step_cost - config.near_obstacle_cost


def test_next_full_keeps_heading_on_collision():
    world = grid_world("S.G")
    model = build_model(world, PlannerConfig())
    after_right = model.next_full[model.start_full, 2]
    assert after_right == model.cell_index(1, 0) * N_HEADINGS + 2
    bumped = model.next_full[after_right, 0]  # up: off the grid
    assert bumped == after_right
    assert model.start_full % N_HEADINGS == NO_HEADING


def test_clearance_is_exact_euclidean_with_the_border():
    rng = np.random.default_rng(5)
    obstacles = rng.random((13, 17)) < 0.15
    clearance = clearance_cells(obstacles)
    height, width = obstacles.shape
    points = [(x, y) for y in range(height) for x in range(width) if obstacles[y, x]]
    points += [(x, -1) for x in range(-1, width + 1)] + [(x, height) for x in range(-1, width + 1)]
    points += [(-1, y) for y in range(height)] + [(width, y) for y in range(height)]
    px, py = np.array(points).T
    for y in range(height):
        for x in range(width):
            expected = np.sqrt(((px - x) ** 2 + (py - y) ** 2).min())
            assert clearance[y, x] == expected
