"""The exact optimum of each learner's own MDP (value iteration) and the regret of a path."""

import math

import numpy as np
import pytest
from helpers import grid_world

from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.model import N_HEADINGS, build_model
from iqlsim.planner.optimum import learner_optimum, path_regret, reachable_states, value_iteration

OPEN_3X3 = grid_world("..G", "...", "S..", name="open3")
GAMMA = 0.9
ROOT2 = math.sqrt(2)


def _model(state="cell", **changes):
    return build_model(OPEN_3X3, PlannerConfig(state=state, gamma=GAMMA, **changes))


def test_value_iteration_matches_the_hand_solved_3x3_world():
    # From (0,0) the goal (2,2) is two diagonals away: -sqrt2 + 0.9 (-sqrt2 + 100).
    model = _model()
    optimum = learner_optimum(model, "cql")
    assert optimum.value_start == pytest.approx(90 - 1.9 * ROOT2, abs=1e-9)
    start = model.start_full
    up, down = 0, 4
    # Up to (0,1), then right and the last diagonal: V(0,1) = -1 + 0.9 (-sqrt2 + 100).
    v01 = -1 + 0.9 * (-ROOT2 + 100)
    assert optimum.q[start, up] == pytest.approx(-1 + GAMMA * v01, abs=1e-9)
    # Down is off the grid: a collision, the robot stays (same full state).
    assert optimum.q[start, down] == pytest.approx(-10 + GAMMA * optimum.value_start, abs=1e-9)
    cells = [model.cell_xy(c) for c in optimum.path_cells]
    assert cells == [(0, 0), (1, 1), (2, 2)]


def test_the_optimums_own_path_has_zero_regret_and_a_detour_the_hand_computed_one():
    model = _model()
    optimum = learner_optimum(model, "cql")
    own = path_regret(optimum, model, tuple(model.cell_xy(c) for c in optimum.path_cells))
    assert own.regret == pytest.approx(0.0, abs=1e-9) and own.optimal
    detour = path_regret(optimum, model, ((0, 0), (0, 1), (1, 2), (2, 2)))
    detour_return = -1 + GAMMA * (-ROOT2) + GAMMA**2 * (-1 + 100)
    assert detour.path_return == pytest.approx(detour_return, abs=1e-9)
    assert detour.regret == pytest.approx(optimum.value_start - detour_return, abs=1e-9)
    assert not detour.optimal and detour.relative_regret > 0.01
    failed = path_regret(optimum, model, None)
    assert failed.regret is None and not failed.optimal


@pytest.mark.parametrize(
    ("algo", "state", "markov"),
    [
        ("cql", "cell", True),
        ("sarsa", "cell", True),
        ("nnql", "cell", True),
        ("iql", "cell", False),
        ("iql", "cell_heading", True),
        ("cql", "cell_heading", True),
    ],
)
def test_only_iql_on_cell_states_is_not_markov(algo, state, markov):
    assert learner_optimum(_model(state), algo).markov is markov


def test_iqls_optimum_pays_its_turn_costs():
    # (0,0) to (2,1) needs one 45-degree turn whichever way: IQL's optimum pays it at t = 1.
    world = grid_world("...", "..G", "S..", name="turn3")
    model = build_model(world, PlannerConfig(gamma=GAMMA, turn_cost_45=5.0, near_obstacle_cost=0.0))
    classic, iql = learner_optimum(model, "cql"), learner_optimum(model, "iql")
    assert iql.value_start == pytest.approx(classic.value_start - GAMMA * 5.0, abs=1e-9)


def test_an_epsilon_soft_fixed_point_is_worth_less_than_the_optimum():
    model = _model()
    reward = model.reward_classic
    q_star = value_iteration(model.next_full, reward, model.is_goal_full, GAMMA, model.start_full)
    q_soft = value_iteration(
        model.next_full, reward, model.is_goal_full, GAMMA, model.start_full, epsilon_soft=0.2
    )
    start = model.start_full
    assert q_soft[start].max() < q_star[start].max()
    reachable = reachable_states(model.next_full, start)  # q_star leaves the other rows 0
    assert reachable.size < model.n_full
    assert np.all(q_soft[reachable] <= q_star[reachable] + 1e-9)
    assert model.n_full == model.n_cells * N_HEADINGS


def test_an_optimum_that_circles_rather_than_reach_a_distant_goal():
    """Issue 8: with gamma 0.95 the goal's reward 100 moves away is worth 0.6; IQL's costs for
    cells near obstacles make a corridor to it dearer than circling in the open room."""
    room = ["." * 12] * 12
    corridor = ["#" * 11 + "." for _ in range(3)]
    rows = ["G" + "." * 11] + corridor * 30 + room[:-1] + ["S" + "." * 11]
    world = grid_world(*rows, name="far_goal")
    model = build_model(world, PlannerConfig(near_obstacle_cost=3.0))
    iql, cql = learner_optimum(model, "iql"), learner_optimum(model, "cql")
    assert iql.path_cells is None and cql.path_cells is not None  # CQL's costs stop at the goal
    regret = path_regret(iql, model, None)
    assert not regret.optimum_reaches_goal and regret.path_return is None
    assert path_regret(cql, model, None).optimum_reaches_goal
