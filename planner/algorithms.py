"""The four learners of the paper, as the four parts in which they differ.

They share one training loop (:mod:`planner.train`); each is only a choice of Q-table
initialisation, action selection, reward and update target:

===== ================================ ======================= ======= ==========
algo  initial Q-table                  action selection        reward  update
===== ================================ ======================= ======= ==========
cql   zeros (paper §2.3)               epsilon-greedy          classic Q-learning
sarsa zeros                            epsilon-greedy          classic SARSA
nnql  wave-expansion network (Song)    epsilon-greedy          classic Q-learning
iql   Eq. 2-3 potential field          Alg. 3 (Boltzmann/Alg.2) Alg. 4  Q-learning
===== ================================ ======================= ======= ==========
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from iqlsim.planner.config import ALGORITHMS, ConfigError
from iqlsim.planner.field import potential_field, wave_activity
from iqlsim.planner.model import N_HEADINGS, NO_HEADING, GridModel


@dataclass(frozen=True)
class Algorithm:
    name: str
    init: Literal["zeros", "potential", "wave"]
    selection: Literal["epsilon_greedy", "improved"]
    reward: Literal["classic", "iql"]
    update: Literal["q_learning", "sarsa"]


_TABLE = {
    "cql": Algorithm("cql", "zeros", "epsilon_greedy", "classic", "q_learning"),
    "sarsa": Algorithm("sarsa", "zeros", "epsilon_greedy", "classic", "sarsa"),
    "nnql": Algorithm("nnql", "wave", "epsilon_greedy", "classic", "q_learning"),
    "iql": Algorithm("iql", "potential", "improved", "iql", "q_learning"),
}
assert tuple(_TABLE) == ALGORITHMS


def get_algorithm(name: str) -> Algorithm:
    try:
        return _TABLE[name]
    except KeyError:
        raise ConfigError(
            f"unknown algorithm {name!r}: choose one of {', '.join(ALGORITHMS)} (or shortest, optimal)"
        ) from None


def nnql_reward_prior(model: GridModel) -> np.ndarray:
    """Song et al.'s settled activity on the reward's own scale: the most a cell can earn
    following the optimal policy when only the goal pays, goal_reward * gamma^(m - 1) for a cell
    m moves from the goal (the reward is paid on the move into it), 0 at the goal itself
    (terminal) and where the goal cannot be reached. It is the wave of
    :func:`planner.field.wave_activity` with one gamma per move, scaled by the goal reward."""
    config = model.config
    activity = wave_activity(model, config.gamma, per_move=True)  # gamma^m, 1 at the goal
    value = config.goal_reward * activity / config.gamma
    value.reshape(-1)[model.goal_cell] = 0.0
    return value


def initial_q_table(model: GridModel, algorithm: Algorithm) -> np.ndarray:
    """The Q-table a run starts from, shaped [n_obs, 8] for the configured state model.

    Eq. 3 (IQL) and the NNQL rule both read Q0(s, a) = r(s, a) + gamma * V(s'), with V the
    potential field U (Eq. 2) or the scaled settled wave activity x. On cell states the
    reward's turn term has no previous move to refer to, so the row of "no heading yet" is used.
    """
    config = model.config
    n_obs = model.n_obs(config.state)
    if algorithm.init == "zeros":
        return np.zeros((n_obs, model.next_cell.shape[1]))
    if algorithm.init == "potential":
        value = potential_field(model.world, config).reshape(-1)
    elif config.nn_prior == "reward":
        value = nnql_reward_prior(model).reshape(-1)
    else:
        value = config.nn_scale * wave_activity(model, config.nn_decay).reshape(-1)
    next_cell_full = model.next_full // N_HEADINGS
    q_full = model.reward(algorithm.reward) + config.gamma * value[next_cell_full]
    if config.state == "cell":
        return q_full[NO_HEADING::N_HEADINGS].copy()
    return q_full
