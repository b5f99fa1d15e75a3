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

from planner.algorithms import get_algorithm
from planner.metrics import path_actions
from planner.model import N_HEADINGS, GridModel
from planner.train import discounted_return, greedy_full_path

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
    path_cells: tuple[int, ...]  # the optimum's own greedy path (ties to the lowest action)
    gamma: float
    reward: np.ndarray  # [F, 8] the reward it optimises


def value_iteration(
    next_full: np.ndarray,
    reward: np.ndarray,
    is_goal: np.ndarray,
    gamma: float,
    epsilon_soft: float = 0.0,
    max_iterations: int = 1_000_000,
) -> np.ndarray:
    """Q* of a deterministic tabular MDP: Q(s, a) = r(s, a) + gamma * V(s'), V(goal) = 0.

    ``epsilon_soft`` > 0 gives instead the fixed point of SARSA under an epsilon-greedy policy
    with that exploration (V = (1 - eps) max Q + eps mean Q), the optimum among such policies.
    """
    q = np.zeros(reward.shape)
    terminal = is_goal.astype(bool)
    for _ in range(max_iterations):
        value = q.max(axis=1)
        if epsilon_soft:
            value = (1.0 - epsilon_soft) * value + epsilon_soft * q.mean(axis=1)
        value[terminal] = 0.0
        updated = reward + gamma * value[next_full]
        change = np.abs(updated - q).max()
        q = updated
        if change <= VI_TOLERANCE:
            return q
    raise RuntimeError("value iteration did not settle")  # gamma < 1 rules this out


def learner_optimum(model: GridModel, algo: str, q_star: np.ndarray | None = None) -> Optimum:
    """The exact optimum of ``algo``'s own problem on ``model`` (its reward and gamma; the full
    (cell, heading) state, which on cell states equals the cell MDP when the reward ignores the
    heading and is the non-Markov case's reference when it does not). ``q_star``: that problem's
    Q* when already solved (it depends on the world, the reward and gamma only, not on the
    learner's state model or protocol)."""
    algorithm = get_algorithm(algo)
    reward = model.reward(algorithm.reward)
    gamma = model.config.gamma
    q = value_iteration(model.next_full, reward, model.is_goal_full, gamma) if q_star is None else q_star
    identity = np.arange(model.n_full)
    path = greedy_full_path(model, q, identity)
    assert path is not None  # the loader guarantees a reachable goal; Q* reaches it
    by_heading = reward.reshape(model.n_cells, N_HEADINGS, -1)
    reward_ignores_heading = bool(np.all(by_heading == by_heading[:, :1, :]))
    markov = model.config.state == "cell_heading" or reward_ignores_heading
    value_start = float(q[model.start_full].max())
    return Optimum(q, value_start, markov, tuple(p // N_HEADINGS for p in path), gamma, reward)


@dataclass(frozen=True)
class Regret:
    """How a greedy path compares with the optimum of its learner's problem."""

    optimum_return: float
    path_return: float | None  # None when the greedy path does not reach the goal
    regret: float | None
    relative_regret: float | None  # regret / |V*(start)|
    optimal: bool
    markov: bool

    def to_dict(self) -> dict[str, float | bool | None]:
        return {
            "optimum_return": self.optimum_return,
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
        return Regret(optimum.value_start, None, None, None, False, optimum.markov)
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
    )
