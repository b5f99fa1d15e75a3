"""The learners: the paper's four, and IQL taken apart, as rows of one table of parts.

They share one training loop (:mod:`planner.train`); each is only a choice of Q-table
initialisation, action selection, reward and update target:

================ ============================ ======================== ======= ==========
learner          initial Q-table              action selection         reward  update
================ ============================ ======================== ======= ==========
cql              zeros (paper §2.3)           epsilon-greedy           classic Q-learning
sarsa            zeros                        epsilon-greedy           classic SARSA
nnql             wave-expansion network       epsilon-greedy           classic Q-learning
iql              Eq. 2-3 potential field      Alg. 3 (Boltzmann/Alg.2) Alg. 4  Q-learning
================ ============================ ======================== ======= ==========

IQL is three changes to CQL: the Eq. 2-3 prior (``eq3``), the Alg. 1-3 action selection
(``alg3``) and the Alg. 4 reward (``alg4``). The ablation's variants are CQL with any of them
(``cql+eq3``, ``cql+alg3+alg4``, ...: the eight combinations, ``cql`` none and ``iql`` all
three) and IQL with NNQL's wave prior in place of Eq. 2-3 (``nnql+alg3+alg4``). Each differs from
CQL in exactly the parts its name lists (a test holds it).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from typing import TYPE_CHECKING, Literal

from iqlsim.planner.config import ALGORITHMS, REFERENCES, ConfigError

if TYPE_CHECKING:  # the table of learners is names only: the command line reads it without numpy
    import numpy as np

    from iqlsim.planner.model import GridModel


@dataclass(frozen=True)
class Algorithm:
    name: str
    init: Literal["zeros", "potential", "wave"]
    selection: Literal["epsilon_greedy", "improved"]
    reward: Literal["classic", "iql"]
    update: Literal["q_learning", "sarsa"]
    label: str  # how reports name it
    role: Literal["baseline", "proposed", "variant"]  # the paper's baselines, IQL, the ablation's rows


#: IQL's three parts, as the ablation names them: (suffix, field of Algorithm, IQL's value, label).
PARTS = (
    ("eq3", "init", "potential", "Eq. 3"),
    ("alg3", "selection", "improved", "Alg. 3"),
    ("alg4", "reward", "iql", "Alg. 4"),
)
_CQL = Algorithm("cql", "zeros", "epsilon_greedy", "classic", "q_learning", "CQL", "baseline")


def _variant(base: Algorithm, parts: tuple[str, ...], name: str | None = None) -> Algorithm:
    """``base`` with IQL's ``parts`` (suffixes of :data:`PARTS`) added."""
    changes = {field: value for suffix, field, value, _ in PARTS if suffix in parts}
    label = " + ".join([base.label, *(text for suffix, _, _, text in PARTS if suffix in parts)])
    name = name or "+".join([base.name, *parts])
    return Algorithm(
        name,
        changes.get("init", base.init),
        changes.get("selection", base.selection),
        changes.get("reward", base.reward),
        base.update,
        label,
        "variant",
    )


_PAPER_LEARNERS = (
    _CQL,
    Algorithm("sarsa", "zeros", "epsilon_greedy", "classic", "sarsa", "SARSA", "baseline"),
    Algorithm("nnql", "wave", "epsilon_greedy", "classic", "q_learning", "NNQL", "baseline"),
    Algorithm("iql", "potential", "improved", "iql", "q_learning", "IQL", "proposed"),
)
_SUFFIXES = tuple(suffix for suffix, *_ in PARTS)
#: CQL with one or two of IQL's parts (none is CQL, all three IQL), then IQL on NNQL's prior.
VARIANT_TABLE = tuple(_variant(_CQL, parts) for size in (1, 2) for parts in combinations(_SUFFIXES, size)) + (
    _variant(_PAPER_LEARNERS[2], ("alg3", "alg4")),
)

_TABLE = {algorithm.name: algorithm for algorithm in (*_PAPER_LEARNERS, *VARIANT_TABLE)}
assert tuple(_TABLE)[: len(ALGORITHMS)] == ALGORITHMS
VARIANTS = tuple(algorithm.name for algorithm in VARIANT_TABLE)
#: Every learner a run may name: the paper's four, then the ablation's variants.
LEARNERS = ALGORITHMS + VARIANTS
#: Every name ``--algo`` takes: the learners, then the exact references.
ALL_ALGOS = LEARNERS + REFERENCES
#: The ablation's rows in order: the 2^3 combinations of IQL's parts on CQL, then the wave prior.
ABLATION = ("cql", *VARIANTS[:-1], "iql", VARIANTS[-1])


def get_algorithm(name: str) -> Algorithm:
    try:
        return _TABLE[name]
    except KeyError:
        raise ConfigError(
            f"unknown algorithm {name!r}: choose one of {', '.join(ALGORITHMS)}, an ablation variant "
            f"({', '.join(VARIANTS)}) or a reference ({', '.join(REFERENCES)})"
        ) from None


def algo_label(name: str) -> str:
    """How reports name a learner or a reference (``CQL + Eq. 3``, ``shortest``)."""
    algorithm = _TABLE.get(name)
    return name if algorithm is None else algorithm.label


def parts_of(name: str) -> tuple[str, ...]:
    """The parts (:data:`PARTS` suffixes, or ``wave``) in which learner ``name`` differs from CQL,
    read from its row of the table (not its name)."""
    algorithm = get_algorithm(name)
    parts = tuple(suffix for suffix, field, value, _ in PARTS if getattr(algorithm, field) == value)
    wave = ("wave",) if algorithm.init == "wave" else ()
    sarsa = ("sarsa",) if algorithm.update == "sarsa" else ()
    return wave + parts + sarsa


def nnql_reward_prior(model: GridModel) -> np.ndarray:
    """Song et al.'s settled activity on the reward's own scale: the most a cell can earn
    following the optimal policy when only the goal pays, goal_reward * gamma^(m - 1) for a cell
    m moves from the goal (the reward is paid on the move into it), 0 at the goal itself
    (terminal) and where the goal cannot be reached. It is the wave of
    :func:`planner.field.wave_activity` with one gamma per move, scaled by the goal reward."""
    from iqlsim.planner.field import wave_activity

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
    import numpy as np

    from iqlsim.planner.field import potential_field, wave_activity
    from iqlsim.planner.model import N_HEADINGS, NO_HEADING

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
