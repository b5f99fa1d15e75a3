"""The tabular model of a world, precomputed once as numpy arrays (the toy_text ``P[s][a]`` idea).

The environment's true state is the pair (cell, heading): the heading is the previous move
(0..7) or :data:`NO_HEADING` before the first move, because Alg. 4's turn cost depends on it.
Full states are numbered ``cell * 9 + heading`` and cells ``y * width + x``. What a learner sees
(``obs_of_full``) is either the cell alone, the paper's state, or the full state.

Everything a learner, the gymnasium env or the reference needs is a table lookup here:
``next_full[f, a]``, ``reward[kind][f, a]``, ``is_goal_full[f]``, ``legal[c, a]``, ...
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from iqlsim.planner.budget import Budget, map_budget
from iqlsim.planner.config import PlannerConfig
from iqlsim.worlds import MOVES, N_ACTIONS, World
from iqlsim.worlds.lattice import legal_moves

N_HEADINGS = N_ACTIONS + 1
NO_HEADING = N_ACTIONS
MOVE_LENGTH = np.array([math.hypot(dx, dy) for dx, dy in MOVES])

# Alg. 4: Turning = |action - preaction| on the 1..8 numbering; 1|7 -> 45, 2|6 -> 90,
# 3|5 -> 135, 4 -> 180 degrees. Class k means a turn of 45k degrees (0 straight).
_TURN_CLASS_BY_DIFF = (0, 1, 2, 3, 4, 3, 2, 1)


def turn_class(previous_action: int, action: int) -> int:
    """Alg. 4's turn classification of ``action`` after ``previous_action`` (both 0..7)."""
    return _TURN_CLASS_BY_DIFF[abs(action - previous_action)]


#: TURN_CLASS[h, a] for heading h in 0..8 (8 = no previous move: no turn).
TURN_CLASS = np.array(
    [[turn_class(h, a) for a in range(N_ACTIONS)] for h in range(N_ACTIONS)] + [[0] * N_ACTIONS],
    dtype=np.int64,
)


def clearance_cells(obstacles: np.ndarray) -> np.ndarray:
    """Euclidean distance [y, x] from each cell centre to the nearest obstacle cell centre.

    The cells just outside the grid count as obstacles (the simulator walls the border), so a
    free cell has clearance >= 1 and an obstacle cell 0.
    """
    padded = np.zeros((obstacles.shape[0] + 2, obstacles.shape[1] + 2), dtype=np.uint8)
    padded[1:-1, 1:-1] = ~obstacles
    # DIST_MASK_PRECISE is the exact Euclidean transform; squared lattice distances are integers,
    # so rounding the float32 square and taking a float64 root gives the exact value.
    import cv2  # here, not at the top: building the parser never needs opencv

    distance = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    return np.sqrt(np.rint(distance.astype(np.float64) ** 2))


def obstacle_distance_cells(obstacles: np.ndarray, border: bool) -> np.ndarray:
    """Distance to the nearest obstacle, the border counting as one only if ``border``."""
    if border:
        return clearance_cells(obstacles)
    if not obstacles.any():
        return np.full(obstacles.shape, np.inf)
    free = (~obstacles).astype(np.uint8)
    import cv2

    distance = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.sqrt(np.rint(distance.astype(np.float64) ** 2))


@dataclass(frozen=True, eq=False)
class GridModel:
    """A world's transitions and rewards under one configuration, as flat numpy tables."""

    world: World
    config: PlannerConfig
    next_cell: np.ndarray  # [C, A] the cell reached, or the same cell for a collision
    legal: np.ndarray  # [C, A] False for collisions
    next_full: np.ndarray  # [F, A]
    is_goal_full: np.ndarray  # [F]
    reward_classic: np.ndarray  # [F, A] steps, collisions and the goal only (paper §2.3)
    reward_iql: np.ndarray  # [F, A] plus Alg. 4's turn and near-obstacle costs
    clearance: np.ndarray  # [C] distance to the nearest obstacle cell, border included
    heuristic_actions: np.ndarray  # [C, 3] Alg. 1's three actions towards the goal
    start_full: int
    goal_cell: int
    budget: Budget  # the training budget in ``config``, and what it was derived from

    @property
    def n_cells(self) -> int:
        return self.next_cell.shape[0]

    @property
    def n_full(self) -> int:
        return self.next_full.shape[0]

    def n_obs(self, state: str) -> int:
        return self.n_cells if state == "cell" else self.n_full

    def obs_of_full(self, state: str) -> np.ndarray:
        """[F] the learner's state index for each full state under ``state``."""
        full = np.arange(self.n_full)
        return full // N_HEADINGS if state == "cell" else full

    def reward(self, kind: str) -> np.ndarray:
        return self.reward_iql if kind == "iql" else self.reward_classic

    def cell_xy(self, cell: int) -> tuple[int, int]:
        return cell % self.world.width, cell // self.world.width

    def cell_index(self, x: int, y: int) -> int:
        return y * self.world.width + x


# Alg. 1, in 0-based actions: for the sign of (goal - current) in x and y, the three actions
# pointing towards the goal (for example the goal straight up: left-up, up, right-up = 8 1 2).
_HEURISTIC_BY_SIGN = {
    (0, 1): (7, 0, 1),
    (1, 1): (0, 1, 2),
    (1, 0): (1, 2, 3),
    (1, -1): (2, 3, 4),
    (0, -1): (3, 4, 5),
    (-1, -1): (4, 5, 6),
    (-1, 0): (5, 6, 7),
    (-1, 1): (6, 7, 0),
}


def heuristic_actions(x: int, y: int, goal: tuple[int, int]) -> tuple[int, int, int]:
    """Alg. 1: the actions 'randSelection' draws from at (x, y); at the goal, Alg. 1 has no rule
    and we return the goal-up row (never used: episodes end on reaching the goal)."""
    sign = (int(np.sign(goal[0] - x)), int(np.sign(goal[1] - y)))
    return _HEURISTIC_BY_SIGN.get(sign, _HEURISTIC_BY_SIGN[(0, 1)])


def build_model(world: World, config: PlannerConfig) -> GridModel:
    """Precompute every table of ``world`` once. The model's configuration has the training
    budget filled in (:func:`planner.budget.map_budget`: 0 means "from the map")."""
    budget = map_budget(world, config)
    config = dataclasses.replace(config, max_steps=budget.max_steps, max_episodes=budget.max_episodes)
    width, height = world.width, world.height
    n_cells = width * height
    cells = np.arange(n_cells)
    xs, ys = cells % width, cells // width
    legal = legal_moves(world.obstacles).reshape(N_ACTIONS, n_cells).T.copy()  # [C, A]
    dx = np.array([move[0] for move in MOVES])
    dy = np.array([move[1] for move in MOVES])
    # A collision leaves the robot where it is; np.where keeps off-grid targets out.
    next_cell = np.where(legal, (ys[:, None] + dy) * width + xs[:, None] + dx, cells[:, None])
    sign_table = np.array(
        [heuristic_actions(0, 0, (sx, sy)) for sx in (-1, 0, 1) for sy in (-1, 0, 1)], dtype=np.int64
    )
    heuristic = sign_table[(np.sign(world.goal[0] - xs) + 1) * 3 + np.sign(world.goal[1] - ys) + 1]
    clearance = clearance_cells(world.obstacles).reshape(-1)
    goal_cell = world.goal[1] * width + world.goal[0]

    # Full-state tables: rows cell * 9 + heading.
    headings = np.tile(np.arange(N_HEADINGS), n_cells)
    cells = np.repeat(np.arange(n_cells), N_HEADINGS)
    actions = np.arange(N_ACTIONS)[None, :]
    legal_full = legal[cells]
    next_cell_full = next_cell[cells]
    next_heading = np.where(legal_full, actions, headings[:, None])
    next_full = next_cell_full * N_HEADINGS + next_heading
    is_goal_full = cells == goal_cell

    move_reward = -config.step_cost * MOVE_LENGTH[None, :] + config.goal_reward * (
        next_cell_full == goal_cell
    )
    reward_classic = np.where(legal_full, move_reward, config.collision_reward)
    # Alg. 4: turn costs against the previous move, and a cost for entering a cell near an
    # obstacle (dist < 2). A collision is not a move: it earns the collision reward alone.
    turn_cost = np.asarray(config.turn_costs)[TURN_CLASS[headings]]
    near_cost = config.near_obstacle_cost * (clearance[next_cell_full] < config.near_obstacle_cells)
    reward_iql = np.where(legal_full, move_reward - turn_cost - near_cost, config.collision_reward)

    return GridModel(
        world=world,
        config=config,
        next_cell=next_cell,
        legal=legal,
        next_full=next_full,
        is_goal_full=is_goal_full,
        reward_classic=reward_classic,
        reward_iql=reward_iql,
        clearance=clearance,
        heuristic_actions=heuristic,
        start_full=(world.start[1] * width + world.start[0]) * N_HEADINGS + NO_HEADING,
        goal_cell=goal_cell,
        budget=budget,
    )
