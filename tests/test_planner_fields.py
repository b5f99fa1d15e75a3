"""Eq. 2-3 (the potential field and IQL's Q-table) and the NNQL wave-expansion network."""

import math

import numpy as np
import pytest
from helpers import grid_world

from iqlsim.planner.algorithms import get_algorithm, initial_q_table
from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.field import potential_field, wave_activity
from iqlsim.planner.metrics import path_metrics
from iqlsim.planner.model import build_model
from iqlsim.planner.reference import reference_path

# 3 x 3, obstacle in the middle of the top row; start bottom-left, goal top-right.
TINY = ("..G", "...", "S#.")


def test_potential_field_eq2_on_a_hand_checked_grid():
    world = grid_world(".#G", "...", "S..")
    config = PlannerConfig(field_attraction=2.0, field_repulsion=1.0, field_repels_border=False)
    field = potential_field(world, config)
    # cell (0, 0): d_goal = hypot(2, 2), nearest obstacle (1, 2) at hypot(1, 2)
    assert field[0, 0] == pytest.approx(2.0 / (math.hypot(2, 2) + 1) - 1.0 / math.hypot(1, 2))
    # cell (1, 1): d_goal = hypot(1, 1), obstacle straight above at 1
    assert field[1, 1] == pytest.approx(2.0 / (math.sqrt(2) + 1) - 1.0)
    # the goal: attraction 2 / (0 + 1), obstacle at 1 to its left
    assert field[2, 2] == pytest.approx(2.0 - 1.0)


def test_potential_field_border_option():
    world = grid_world("...", ".S.", "..G")
    with_border = potential_field(world, PlannerConfig(field_repulsion=1.0, field_attraction=0.0))
    without = potential_field(
        world, PlannerConfig(field_repulsion=1.0, field_attraction=0.0, field_repels_border=False)
    )
    assert with_border[1, 1] == pytest.approx(-1.0 / 2.0)  # the border is two cells from the centre
    assert np.all(without == 0.0)  # no obstacles at all: no repulsion


def test_eq3_q_table_is_reward_plus_discounted_potential():
    world = grid_world(".#G", "...", "S..")
    config = PlannerConfig(gamma=0.9)
    model = build_model(world, config)
    field = potential_field(world, config)
    q0 = initial_q_table(model, get_algorithm("iql"))
    start = model.cell_index(0, 0)
    # right: to (1, 0), a straight move next to the border (near an obstacle)
    assert q0[start, 2] == pytest.approx(-1.0 - config.near_obstacle_cost + 0.9 * field[0, 1])
    # left: off the grid, a collision; the robot stays, so U(s') = U(s)
    assert q0[start, 6] == pytest.approx(config.collision_reward + 0.9 * field[0, 0])
    assert q0.shape == (9, 8)


def test_eq3_on_cell_heading_states_includes_the_turn_cost():
    world = grid_world("....G", ".....", "S....")
    config = PlannerConfig(state="cell_heading", gamma=0.9)
    model = build_model(world, config)
    q0 = initial_q_table(model, get_algorithm("iql"))
    field = potential_field(world, config)
    after_right = model.cell_index(1, 0) * 9 + 2  # at (1, 0) having moved right
    up = q0[after_right, 0]
    expected = -1.0 - config.turn_cost_90 + 0.9 * field[1, 1]
    assert up == pytest.approx(expected)
    assert q0.shape == (15 * 9, 8)


def test_wave_activity_settles_at_decay_to_the_geodesic_distance():
    world = grid_world(
        "S.#...",
        "..#.#.",
        "..#.#.",
        "....#G",
    )
    model = build_model(world, PlannerConfig())
    activity = wave_activity(model, 0.8)
    length = path_metrics(world, model.config, reference_path(model, "shortest"))["length_cells"]
    sx, sy = world.start
    assert activity[sy, sx] == pytest.approx(0.8**length)
    assert activity[world.goal[1], world.goal[0]] == 1.0
    assert np.all(activity[world.obstacles] == 0.0)


def test_wave_activity_is_zero_where_the_goal_cannot_be_reached():
    world = grid_world("S....", "....G", "###..", ".#...")
    activity = wave_activity(build_model(world, PlannerConfig()), 0.9)
    assert activity[0, 0] == 0.0  # the pocket at the bottom-left, walled in
    assert activity[0, 2] > 0.0


def test_nnql_initial_q_table_uses_the_scaled_activity():
    world = grid_world(*TINY)
    config = PlannerConfig(gamma=0.9, nn_prior="free", nn_scale=10.0, nn_decay=0.5)
    model = build_model(world, config)
    q0 = initial_q_table(model, get_algorithm("nnql"))
    activity = wave_activity(model, 0.5)
    start = model.cell_index(0, 0)
    assert q0[start, 0] == pytest.approx(-1.0 + 0.9 * 10.0 * activity[1, 0])


def test_nnqls_reward_prior_is_the_discounted_goal_reward_along_the_shortest_route():
    # S . . G in a row: the move into G earns the goal reward and nothing after it (terminal);
    # from a cell m moves away only the goal pays, gamma^(m-1) later.
    model = build_model(grid_world("S..G", name="row"), PlannerConfig(gamma=0.9, goal_reward=100.0))
    q0 = initial_q_table(model, get_algorithm("nnql"))
    right = 2
    for x, moves_after in ((2, 0), (1, 1), (0, 2)):
        cell = model.cell_index(x, 0)
        prior_next = 0.0 if moves_after == 0 else 100.0 * 0.9 ** (moves_after - 1)
        reward = -1.0 + (100.0 if moves_after == 0 else 0.0)
        assert q0[cell, right] == pytest.approx(reward + 0.9 * prior_next)


@pytest.mark.parametrize("algo", ["cql", "sarsa"])
def test_classical_q_tables_start_at_zero(algo):
    model = build_model(grid_world(*TINY), PlannerConfig())
    assert not initial_q_table(model, get_algorithm(algo)).any()
