"""The compiled references and value iteration equal the plain Python searches they replaced."""

import heapq

import numpy as np
import pytest
from helpers import SMALL, TRAP

from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.model import MOVE_LENGTH, N_HEADINGS, NO_HEADING, TURN_CLASS, build_model
from iqlsim.planner.optimum import value_iteration
from iqlsim.planner.reference import reference_path
from iqlsim.worlds import resolve_world
from iqlsim.worlds.generate import random_world


def plain_reference(model, kind):
    """The Python Dijkstra that planner.reference compiled (dicts and heapq)."""
    config = model.config
    turn_costs = config.turn_costs if kind == "optimal" else (0.0,) * 5
    near_cost = config.near_obstacle_cost if kind == "optimal" else 0.0
    step_cost = config.step_cost if kind == "optimal" else 1.0
    near = model.clearance < config.near_obstacle_cells
    start = model.start_full
    best, parent, heap = {start: 0.0}, {}, [(0.0, start)]
    while heap:
        cost, full = heapq.heappop(heap)
        if cost > best[full]:
            continue
        cell, heading = divmod(full, N_HEADINGS)
        if cell == model.goal_cell:
            cells = [full // N_HEADINGS]
            while full in parent:
                full = parent[full]
                cells.append(full // N_HEADINGS)
            return tuple(model.cell_xy(c) for c in reversed(cells))
        for action in range(MOVE_LENGTH.size):
            if not model.legal[cell, action]:
                continue
            nxt_cell = int(model.next_cell[cell, action])
            step = step_cost * MOVE_LENGTH[action] + near_cost * near[nxt_cell]
            if heading != NO_HEADING:
                step += turn_costs[TURN_CLASS[heading, action]]
            nxt = nxt_cell * N_HEADINGS + action
            if cost + step < best.get(nxt, float("inf")):
                best[nxt] = cost + step
                parent[nxt] = full
                heapq.heappush(heap, (cost + step, nxt))
    raise AssertionError("unreachable goal")


def plain_value_iteration(next_full, reward, is_goal, gamma, start, tolerance=1e-11):
    """numpy's whole-array Jacobi sweeps over the states reachable from ``start``."""
    reached = {start}
    frontier = [start]
    while frontier:
        frontier = sorted({int(t) for s in frontier for t in next_full[s]} - reached)
        reached.update(frontier)
    states = np.array(sorted(reached))
    q = np.zeros(reward.shape)
    while True:
        value = q.max(axis=1)
        value[is_goal] = 0.0
        updated = reward[states] + gamma * value[next_full[states]]
        change = np.abs(updated - q[states]).max()
        q[states] = updated
        if change <= tolerance:
            return q


WORLDS = [
    SMALL,
    TRAP,
    resolve_world("two_walls"),
    resolve_world("corridors"),
    random_world(48, 40, 0.2, np.random.default_rng(9)),
]


@pytest.mark.parametrize("world", WORLDS, ids=lambda w: w.name)
@pytest.mark.parametrize("kind", ["shortest", "optimal"])
def test_the_compiled_reference_is_the_plain_search(world, kind):
    model = build_model(world, PlannerConfig(turn_cost_45=0.7))
    assert reference_path(model, kind) == plain_reference(model, kind)


@pytest.mark.parametrize("world", WORLDS, ids=lambda w: w.name)
@pytest.mark.parametrize("reward", ["classic", "iql"])
def test_the_compiled_value_iteration_is_the_numpy_one_bit_for_bit(world, reward):
    model = build_model(world, PlannerConfig(gamma=0.9))
    args = (model.next_full, model.reward(reward), model.is_goal_full, 0.9, model.start_full)
    q = value_iteration(*args)
    assert np.array_equal(q, plain_value_iteration(*args))
    assert q[model.start_full].max() != 0.0
