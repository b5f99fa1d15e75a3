"""The exact optimum of each learner's own problem, and how far a learned greedy path is from it.

A learner trains on a tabular MDP fixed by its world, its reward (classic or Alg. 4's), gamma,
the collision rule and its state model (:mod:`planner.model`). Value iteration on exactly those
tables gives ``Q*``; the optimum's return is ``V*(start)``. A run's greedy path is then judged by
its discounted return ``G`` under the same reward and gamma: ``regret = V*(start) - G`` (>= 0),
and the path is *optimal* when the regret is zero up to float rounding.

Where the learner's state hides part of what its reward depends on (IQL's turn costs on cell
states: the cost depends on the previous move, the cell does not show it), the learner's MDP is
not Markov and has no ``Q*`` of its own. The reference is then the (cell, heading) optimum of the
same reward, which no cell-state policy can beat: its ``markov`` flag says so.

SARSA is held to the same ``Q*`` as Q-learning: the path that is driven is the greedy path,
executed without exploration, so the deterministic optimum is what it should be judged by. The
fixed point of SARSA with a constant exploration floor (the optimum among epsilon-soft policies)
is available as :func:`value_iteration` with ``epsilon_soft`` for the docs' comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from iqlsim.planner.algorithms import get_algorithm
from iqlsim.planner.metrics import path_actions
from iqlsim.planner.model import N_HEADINGS, GridModel
from iqlsim.planner.train import discounted_return, greedy_full_path

#: Value iteration stops when no Q entry moves by more than this (the rewards are O(1..100)).
VI_TOLERANCE = 1e-11
#: A greedy path is optimal when its return is within this of V*(start) (float rounding only).
OPTIMAL_ATOL = 1e-6


@dataclass(frozen=True)
class Optimum:
    """The exact optimum of one learner's problem on one world."""

    q: np.ndarray  # [F, 8] Q* over full (cell, heading) states
    value_start: float  # V*(start)
    markov: bool  # False when the learner's own state cannot express the reward (IQL on cells)
    #: The optimum's own greedy path (ties to the lowest action); None when the optimum does not
    #: go to the goal at all (below).
    path_cells: tuple[int, ...] | None
    gamma: float
    reward: np.ndarray  # [F, 8] the reward it optimises


def value_iteration(
    next_full: np.ndarray,
    reward: np.ndarray,
    is_goal: np.ndarray,
    gamma: float,
    start: int,
    epsilon_soft: float = 0.0,
    max_iterations: int = 1_000_000,
) -> np.ndarray:
    """Q* of a deterministic tabular MDP: Q(s, a) = r(s, a) + gamma * V(s'), V(goal) = 0.

    Jacobi sweeps until no entry moves by more than :data:`VI_TOLERANCE`, compiled (numba) for
    the optimum itself, over the states reachable from ``start`` only (a free cell's values
    never depend on a state it cannot reach; a ROS map is mostly walls and unknown space, and
    the other rows stay 0); the same sums in the same order as numpy's whole-array form, which
    a test holds it to, bit for bit. ``epsilon_soft`` > 0 gives instead the fixed point of SARSA
    under an epsilon-greedy policy with that exploration (V = (1 - eps) max Q + eps mean Q),
    the optimum among such policies (numpy; used by the docs' comparison only).
    """
    terminal = np.ascontiguousarray(is_goal, dtype=np.bool_)
    if not epsilon_soft:
        next_full = np.ascontiguousarray(next_full, dtype=np.int64)
        q = _jacobi(
            next_full,
            np.ascontiguousarray(reward, dtype=np.float64),
            terminal,
            reachable_states(next_full, start),
            float(gamma),
            VI_TOLERANCE,
            max_iterations,
        )
        if q is None:
            raise RuntimeError("value iteration did not settle")  # gamma < 1 rules this out
        return q
    q = np.zeros(reward.shape)
    for _ in range(max_iterations):
        value = (1.0 - epsilon_soft) * q.max(axis=1) + epsilon_soft * q.mean(axis=1)
        value[terminal] = 0.0
        updated = reward + gamma * value[next_full]
        change = np.abs(updated - q).max()
        q = updated
        if change <= VI_TOLERANCE:
            return q
    raise RuntimeError("value iteration did not settle")


def reachable_states(next_full: np.ndarray, start: int) -> np.ndarray:
    """The states reachable from ``start`` through ``next_full`` [F, 8], in increasing order."""
    reached = np.zeros(next_full.shape[0], dtype=bool)
    reached[start] = True
    frontier = np.array([start])
    while frontier.size:
        targets = np.unique(next_full[frontier])
        frontier = targets[~reached[targets]]
        reached[frontier] = True
    return np.flatnonzero(reached)


@njit(cache=True)
def _jacobi(next_full, reward, terminal, states, gamma, tolerance, max_iterations):
    n_actions = reward.shape[1]
    q = np.zeros(reward.shape)
    updated = np.zeros(reward.shape)
    value = np.zeros(reward.shape[0])
    for _ in range(max_iterations):
        for s in states:
            best = q[s, 0]
            for a in range(1, n_actions):
                best = max(best, q[s, a])
            value[s] = 0.0 if terminal[s] else best
        change = 0.0
        for s in states:
            for a in range(n_actions):
                updated[s, a] = reward[s, a] + gamma * value[next_full[s, a]]
                change = max(change, abs(updated[s, a] - q[s, a]))
        q, updated = updated, q
        if change <= tolerance:
            return q
    return None


def learner_optimum(model: GridModel, algo: str, q_star: np.ndarray | None = None) -> Optimum:
    """The exact optimum of ``algo``'s own problem on ``model`` (its reward and gamma; the full
    (cell, heading) state, which on cell states equals the cell MDP when the reward ignores the
    heading and is the non-Markov case's reference when it does not). ``q_star``: that problem's
    Q* when already solved (it depends on the world, the reward and gamma only, not on the
    learner's state model or protocol)."""
    algorithm = get_algorithm(algo)
    reward = model.reward(algorithm.reward)
    gamma = model.config.gamma
    if q_star is None:
        q_star = value_iteration(model.next_full, reward, model.is_goal_full, gamma, model.start_full)
    q = q_star
    identity = np.arange(model.n_full)
    # The goal is reachable (the loader checks), but the optimum need not go there: on a long
    # route the discounted goal reward (goal_reward * gamma^moves) can be worth less than the
    # turn and near-obstacle costs that circling in open space avoids (IQL's reward, gamma
    # 0.95, routes of about 110 moves and more). Its greedy path then circles: None.
    path = greedy_full_path(model, q, identity)
    by_heading = reward.reshape(model.n_cells, N_HEADINGS, -1)
    reward_ignores_heading = bool(np.all(by_heading == by_heading[:, :1, :]))
    markov = model.config.state == "cell_heading" or reward_ignores_heading
    value_start = float(q[model.start_full].max())
    cells = None if path is None else tuple(p // N_HEADINGS for p in path)
    return Optimum(q, value_start, markov, cells, gamma, reward)


@dataclass(frozen=True)
class Regret:
    """How a greedy path compares with the optimum of its learner's problem."""

    optimum_return: float
    path_return: float | None  # None when the greedy path does not reach the goal
    regret: float | None
    relative_regret: float | None  # regret / |V*(start)|
    optimal: bool
    markov: bool
    optimum_reaches_goal: bool  # False: the exact optimum circles rather than reach the goal

    def to_dict(self) -> dict[str, float | bool | None]:
        return {
            "optimum_return": self.optimum_return,
            "optimum_reaches_goal": self.optimum_reaches_goal,
            "path_return": self.path_return,
            "regret": self.regret,
            "relative_regret": self.relative_regret,
            "optimal": self.optimal,
            "markov": self.markov,
        }


def path_regret(optimum: Optimum, model: GridModel, path_cells: tuple[tuple[int, int], ...] | None) -> Regret:
    """The regret of a path given as cells (the greedy path a run reports), replayed in the full
    model from the start with no heading, under the optimum's reward and gamma."""
    if not path_cells:
        return Regret(
            optimum.value_start, None, None, None, False, optimum.markov, optimum.path_cells is not None
        )
    states = [model.start_full]
    for (x, y), action in zip(path_cells, path_actions(path_cells)):
        if not model.legal[model.cell_index(x, y), action]:
            raise ValueError(f"path step from {(x, y)} is not a legal move")
        states.append(int(model.next_full[states[-1], action]))
    value = discounted_return(optimum.reward, model.next_full, tuple(states), optimum.gamma)
    regret = optimum.value_start - value
    scale = abs(optimum.value_start) or 1.0
    return Regret(
        optimum.value_start,
        value,
        regret,
        regret / scale,
        bool(regret <= OPTIMAL_ATOL),
        optimum.markov,
        optimum.path_cells is not None,
    )
