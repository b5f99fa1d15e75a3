"""Exact references for the learners: Dijkstra over (cell, heading) on the same lattice.

``shortest`` minimises the path length (a diagonal is sqrt 2); ``optimal`` minimises IQL's own
cost, the length times the step cost plus Alg. 4's turn and near-obstacle costs, which no
learner can beat on its own reward (up to discounting). Ties are broken deterministically: the
queue orders equal costs by state number. The search is compiled (numba): on a 200x100 map it
visits about 170,000 (cell, heading) states.
"""

from __future__ import annotations

import heapq

import numpy as np
from numba import njit

from iqlsim.planner.config import ConfigError
from iqlsim.planner.model import MOVE_LENGTH, N_HEADINGS, NO_HEADING, TURN_CLASS, GridModel

REFERENCE_ALGOS = ("shortest", "optimal")


def reference_path(model: GridModel, kind: str) -> tuple[tuple[int, int], ...]:
    """The exact best path from start to goal under ``kind`` ('shortest' or 'optimal')."""
    if kind not in REFERENCE_ALGOS:
        raise ConfigError(f"unknown reference {kind!r}: choose shortest or optimal")
    config = model.config
    turn_costs = config.turn_costs if kind == "optimal" else (0.0,) * 5
    near_cost = config.near_obstacle_cost if kind == "optimal" else 0.0
    step_cost = config.step_cost if kind == "optimal" else 1.0
    near = model.clearance < config.near_obstacle_cells
    # What a move costs: the step, entering a cell near an obstacle, and (added per heading)
    # the turn; the same sums, in the same order, as the search adds them.
    move_cost = step_cost * MOVE_LENGTH[None, :] + near_cost * near[model.next_cell]
    parent = _dijkstra(
        np.ascontiguousarray(model.legal),
        np.ascontiguousarray(model.next_cell, dtype=np.int64),
        np.ascontiguousarray(move_cost, dtype=np.float64),
        np.asarray(turn_costs, dtype=np.float64)[TURN_CLASS],
        int(model.start_full),
        int(model.goal_cell),
        model.n_full,
    )
    if parent[0] < 0:
        raise ConfigError("the goal cannot be reached from the start")  # the loader rules this out
    full, cells = int(parent[1]), []
    while full >= 0:
        cells.append(full // N_HEADINGS)
        full = int(parent[2 + full])
    return tuple(model.cell_xy(c) for c in reversed(cells))


@njit(cache=True)
def _dijkstra(legal, next_cell, move_cost, turn_cost, start, goal_cell, n_full):
    """Dijkstra from ``start``; returns [found, the goal state reached, parent of each state
    (-1 for none)]. ``turn_cost`` [9, 8] is the turn's cost by heading and action (row 8, no
    heading yet, is all zeros)."""
    out = np.full(2 + n_full, -1, dtype=np.int64)
    best = np.full(n_full, np.inf)
    best[start] = 0.0
    heap = [(0.0, start)]
    while len(heap) > 0:
        cost, full = heapq.heappop(heap)
        if cost > best[full]:
            continue
        cell, heading = full // N_HEADINGS, full % N_HEADINGS
        if cell == goal_cell:
            out[0], out[1] = 1, full
            return out
        for action in range(move_cost.shape[1]):
            if not legal[cell, action]:
                continue
            step = move_cost[cell, action]
            if heading != NO_HEADING:
                step += turn_cost[heading, action]
            nxt = next_cell[cell, action] * N_HEADINGS + action
            if cost + step < best[nxt]:
                best[nxt] = cost + step
                out[2 + nxt] = full
                heapq.heappush(heap, (cost + step, nxt))
    return out
