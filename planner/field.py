"""Prior knowledge fields that initialise the Q-tables: Eq. 2's potential and the NNQL wave.

Both are arrays indexed [y, x] over the world's cells.
"""

from __future__ import annotations

import numpy as np

from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.model import MOVE_LENGTH, GridModel, obstacle_distance_cells
from iqlsim.worlds import World


def potential_field(world: World, config: PlannerConfig) -> np.ndarray:
    """Eq. 2: U(s) = U_att(s) + U_rep(s).

    U_att is the inverse Euclidean distance to the goal, softened by one cell so that the goal
    itself has a finite value: ``k_att / (d_goal + 1)``. U_rep is minus the inverse Euclidean
    distance to the nearest obstacle, ``-k_rep / d_obstacle`` (at least one cell for a free
    cell; the border counts when ``field_repels_border``). Obstacle cells get the repulsion of
    a cell one step away, so the array stays finite; no learner ever stands on them.
    """
    ys, xs = np.mgrid[0 : world.height, 0 : world.width]
    d_goal = np.hypot(xs - world.goal[0], ys - world.goal[1])
    attraction = config.field_attraction / (d_goal + 1.0)
    d_obstacle = obstacle_distance_cells(world.obstacles, config.field_repels_border)
    repulsion = -config.field_repulsion / np.maximum(d_obstacle, 1.0)
    return attraction + repulsion


def wave_activity(model: GridModel, decay: float, per_move: bool = False) -> np.ndarray:
    """The settled activity [y, x] of a dynamic wave expansion network (Song et al., the paper's [9]).

    One neuron per cell. The goal neuron is clamped to 1 by its external input, obstacle
    neurons to 0 (inhibited). Every other neuron takes, at each synchronous update, the
    largest activity among the lattice neighbours it can move to, attenuated by ``decay`` per
    cell of move length:

        x_i(t+1) = max(0, max_{j in N(i)} decay ** |i - j| * x_j(t))

    A wave of activity thus spreads from the goal and settles, after at most as many updates
    as the longest free path, at ``decay ** (geodesic distance to the goal)``; cells that
    cannot reach the goal stay at 0. The update is iterated until no activity changes.

    With ``per_move`` every synapse attenuates by ``decay`` whatever the move's length, so the
    activity settles at ``decay ** (moves to the goal)``: with decay = gamma, the discounted
    value of the goal reward along the shortest route in moves.
    """
    lengths = np.ones_like(MOVE_LENGTH) if per_move else MOVE_LENGTH
    weight = np.where(model.legal, decay ** lengths[None, :], 0.0)  # [C, A], 0: no synapse
    activity = np.zeros(model.n_cells)
    activity[model.goal_cell] = 1.0
    for _ in range(model.n_cells):
        updated = np.maximum(0.0, (weight * activity[model.next_cell]).max(axis=1))
        updated[model.goal_cell] = 1.0
        if np.array_equal(updated, activity):
            break
        activity = updated
    return activity.reshape(model.world.height, model.world.width)
