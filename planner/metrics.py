"""Grid-path metrics of Table 1 and beyond: length, turns by angle, clearance, reward cost."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.model import TURN_CLASS, clearance_cells
from iqlsim.worlds import MOVES, World

_ACTION_OF_MOVE = {move: action for action, move in enumerate(MOVES)}


def path_actions(cells: Sequence[tuple[int, int]]) -> list[int]:
    """The action (0..7) of each move of a path of adjacent cells."""
    actions = []
    for (x0, y0), (x1, y1) in zip(cells, cells[1:]):
        move = (x1 - x0, y1 - y0)
        if move not in _ACTION_OF_MOVE:
            raise ValueError(f"cells {(x0, y0)} and {(x1, y1)} are not lattice neighbours")
        actions.append(_ACTION_OF_MOVE[move])
    return actions


def path_cost(world: World, config: PlannerConfig, cells: Sequence[tuple[int, int]], clearance=None) -> float:
    """IQL's cost of a path (the negated Alg. 4 reward without the goal bonus): length times the
    step cost, plus each turn's cost and each entry into a cell near an obstacle."""
    if clearance is None:
        clearance = clearance_cells(world.obstacles)
    actions = path_actions(cells)
    cost = 0.0
    for i, action in enumerate(actions):
        dx, dy = MOVES[action]
        cost += config.step_cost * math.hypot(dx, dy)
        if i:
            cost += config.turn_costs[TURN_CLASS[actions[i - 1], action]]
        x, y = cells[i + 1]
        if clearance[y, x] < config.near_obstacle_cells:
            cost += config.near_obstacle_cost
    return cost


def path_metrics(
    world: World, config: PlannerConfig, cells: Sequence[tuple[int, int]]
) -> dict[str, float | int]:
    """Table 1's metrics of a path (cells start to goal), plus clearance and cost.

    Turns are counted at each interior waypoint by the angle between the moves into and out
    of it, classified as in Alg. 4. Clearance is the Euclidean distance in cells from each path
    cell to the nearest obstacle cell, the cells just outside the grid counting as obstacles.
    """
    clearance = clearance_cells(world.obstacles)
    actions = path_actions(cells)
    turns = [0] * 5
    for previous, action in zip(actions, actions[1:]):
        turns[TURN_CLASS[previous, action]] += 1
    along = np.array([clearance[y, x] for x, y in cells])
    return {
        "steps": len(actions),
        "length_cells": float(sum(math.hypot(*MOVES[a]) for a in actions)),
        "turns_45": turns[1],
        "turns_90": turns[2],
        "turns_135": turns[3],
        "turns_180": turns[4],
        "min_clearance_cells": float(along.min()),
        "mean_clearance_cells": float(along.mean()),
        "near_obstacle_cells": int((along[1:] < config.near_obstacle_cells).sum()),
        "cost": path_cost(world, config, cells, clearance),
    }
