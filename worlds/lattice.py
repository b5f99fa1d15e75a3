"""The 8-connected lattice every planner and check moves on (paper Fig. 1).

Actions are indexed 0..7 here and are the paper's actions 1..8: up, right-up, right,
right-down, down, left-down, left, left-up. ``x`` grows to the right and ``y`` up.
"""

from __future__ import annotations

from collections import deque

import numpy as np

#: (dx, dy) of the paper's actions 1..8, stored at indices 0..7.
MOVES: tuple[tuple[int, int], ...] = (
    (0, 1),
    (1, 1),
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
    (-1, 0),
    (-1, 1),
)
ACTION_NAMES: tuple[str, ...] = (
    "up",
    "right-up",
    "right",
    "right-down",
    "down",
    "left-down",
    "left",
    "left-up",
)
N_ACTIONS = len(MOVES)


def is_free(obstacles: np.ndarray, x: int, y: int) -> bool:
    """True where (x, y) is on the grid and not an obstacle; ``obstacles`` is indexed [y, x]."""
    height, width = obstacles.shape
    return 0 <= x < width and 0 <= y < height and not obstacles[y, x]


def move_target(obstacles: np.ndarray, x: int, y: int, action: int) -> tuple[int, int] | None:
    """The cell that ``action`` reaches from (x, y), or None for a collision.

    A move is a collision when it leaves the grid, enters an obstacle, or is a diagonal that
    cuts an obstacle's corner (either orthogonal neighbour it passes is blocked).
    """
    dx, dy = MOVES[action]
    nx, ny = x + dx, y + dy
    if not is_free(obstacles, nx, ny):
        return None
    if dx and dy and not (is_free(obstacles, x + dx, y) and is_free(obstacles, x, y + dy)):
        return None
    return nx, ny


def legal_moves(obstacles: np.ndarray) -> np.ndarray:
    """Boolean [action, y, x]: True where ``action`` from (x, y) is a legal move (see move_target)."""
    height, width = obstacles.shape
    # A one-cell obstacle border makes "off the grid" the same test as "into an obstacle".
    free = np.zeros((height + 2, width + 2), dtype=bool)
    free[1:-1, 1:-1] = ~obstacles

    def shifted(dx: int, dy: int) -> np.ndarray:
        return free[1 + dy : 1 + dy + height, 1 + dx : 1 + dx + width]

    legal = np.zeros((N_ACTIONS, height, width), dtype=bool)
    for action, (dx, dy) in enumerate(MOVES):
        ok = shifted(0, 0) & shifted(dx, dy)
        if dx and dy:
            ok &= shifted(dx, 0) & shifted(0, dy)
        legal[action] = ok
    return legal


def reachable(obstacles: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Boolean [y, x] mask of the cells reachable from ``start`` by legal moves.

    Without corner cutting a diagonal move is legal only when both orthogonal cells it passes
    are free, so it can always be replaced by two orthogonal moves: the reachable set is the
    4-connected free component of ``start``, which opencv labels in one pass.
    """
    if not is_free(obstacles, *start):
        return np.zeros(obstacles.shape, dtype=bool)
    import cv2  # here, not at the top: ``iqlsim --help`` never needs opencv

    _, labels = cv2.connectedComponents((~obstacles).astype(np.uint8), connectivity=4)
    return labels == labels[start[1], start[0]]


def free_regions(obstacles: np.ndarray) -> tuple[int, np.ndarray]:
    """The connected free regions: (count, int32 labels [y, x], 0 on obstacles, 1..count)."""
    import cv2

    count, labels = cv2.connectedComponents((~obstacles).astype(np.uint8), connectivity=4)
    return count - 1, labels


def step_distances(obstacles: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Fewest legal moves from ``start`` to each cell, int [y, x], -1 where unreachable."""
    height, width = obstacles.shape
    distance = np.full(obstacles.shape, -1, dtype=np.int64)
    if not is_free(obstacles, *start):
        return distance
    legal = legal_moves(obstacles).reshape(N_ACTIONS, -1).T.tolist()
    offsets = [dx + dy * width for dx, dy in MOVES]
    flat = distance.reshape(-1)
    origin = start[1] * width + start[0]
    flat[origin] = 0
    queue = deque([origin])
    while queue:
        cell = queue.popleft()
        next_distance = flat[cell] + 1
        for action, allowed in enumerate(legal[cell]):
            if allowed:
                target = cell + offsets[action]
                if flat[target] < 0:
                    flat[target] = next_distance
                    queue.append(target)
    return distance
