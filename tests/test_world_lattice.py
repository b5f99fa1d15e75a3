"""The lattice helpers agree with the move rule every planner uses (paper Fig. 1, no corner cutting)."""

from __future__ import annotations

from collections import deque

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from iqlsim.worlds.lattice import N_ACTIONS, free_regions, legal_moves, move_target, reachable, step_distances

GRIDS = arrays(bool, st.tuples(st.integers(1, 9), st.integers(1, 9)))


def _bfs(obstacles, start):
    """Reference: breadth-first search through move_target, one move at a time."""
    distance = np.full(obstacles.shape, -1)
    if obstacles[start[1], start[0]]:
        return distance
    distance[start[1], start[0]] = 0
    queue = deque([start])
    while queue:
        x, y = queue.popleft()
        for action in range(N_ACTIONS):
            target = move_target(obstacles, x, y, action)
            if target is not None and distance[target[1], target[0]] < 0:
                distance[target[1], target[0]] = distance[y, x] + 1
                queue.append(target)
    return distance


@settings(max_examples=200, deadline=None)
@given(GRIDS, st.data())
def test_reachable_and_step_distances_match_a_plain_search(obstacles, data):
    height, width = obstacles.shape
    start = (data.draw(st.integers(0, width - 1)), data.draw(st.integers(0, height - 1)))
    expected = _bfs(obstacles, start)
    assert (reachable(obstacles, start) == (expected >= 0)).all()
    assert (step_distances(obstacles, start) == expected).all()


@settings(max_examples=100, deadline=None)
@given(GRIDS)
def test_legal_moves_match_move_target(obstacles):
    legal = legal_moves(obstacles)
    height, width = obstacles.shape
    for y in range(height):
        for x in range(width):
            for action in range(N_ACTIONS):
                allowed = not obstacles[y, x] and move_target(obstacles, x, y, action) is not None
                assert legal[action, y, x] == allowed


def test_a_diagonal_past_an_obstacle_corner_is_not_legal():
    obstacles = np.array([[False, True], [False, False]])  # [y, x]: (1, 0) is an obstacle
    legal = legal_moves(obstacles)
    assert not legal[1, 0, 0]  # right-up from (0, 0) would cut the corner of (1, 0)
    assert legal[0, 0, 0]  # up from (0, 0) is fine


def test_free_regions_count_diagonal_neighbours_as_separate():
    # Two free cells touching only at a corner cannot reach each other without corner cutting.
    obstacles = np.array([[False, True], [True, False]])
    count, labels = free_regions(obstacles)
    assert count == 2
    assert labels[0, 0] != labels[1, 1]
