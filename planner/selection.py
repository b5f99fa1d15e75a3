"""Action selection: epsilon-greedy (CQL, SARSA, NNQL) and the paper's improved strategy (IQL).

Every function works on a batch of rows (one per run) and takes its uniform random numbers as
arguments, so that the plain loop and the compiled kernel (:mod:`planner.kernel`) draw from the
same per-run streams and choose bit for bit the same actions. Eq. 4's exponential is therefore
not libm's or numpy's (which differ in the last bit) but :mod:`planner.fastexp`'s, an exactly
specified algorithm that both sides compute operation for operation.
"""

from __future__ import annotations

import numpy as np

from iqlsim.planner import fastexp
from iqlsim.worlds import N_ACTIONS

# Columns of the per-step uniform draws of one run; the heuristic tries follow.
U_EXPLORE, U_EXPLOIT, U_UNIFORM, U_TRIES = 0, 1, 2, 3


def n_uniforms(heuristic_tries: int) -> int:
    """How many uniforms one step of one run consumes."""
    return U_TRIES + heuristic_tries


def anneal_phases(n_episodes: int, start_fraction: float, end_fraction: float) -> tuple[int, int]:
    """The ``anneal`` schedules' phases in episodes: epsilon (and tau) hold their first value
    through episode ``start``, fall to their floor by episode ``end``, and hold it after (the
    greedy tail). ``start <= end <= n_episodes``."""
    start = round(start_fraction * n_episodes)
    end = max(start, round(end_fraction * n_episodes))
    return start, min(end, n_episodes)


def _anneal_fraction(episode: int, phases: tuple[int, int]) -> float:
    """How far into the anneal phase ``episode`` is: 0 up to its start, 1 from its end."""
    start, end = phases
    if episode <= start:
        return 0.0
    if episode >= end:
        return 1.0
    return (episode - start) / (end - start)


def epsilon_at(
    episode: int,
    epsilon: float,
    schedule: str,
    floor: float = 0.0,
    decay: float = 1.0,
    phases: tuple[int, int] = (0, 0),
) -> float:
    """Alg. 3's ``eps = eps / i`` for episode ``i`` (1-based) under the chosen reading, never
    below ``floor`` (an exploration floor keeps exploring after the schedule has decayed).
    ``anneal``: ``epsilon`` through ``phases[0]``, linear to ``floor`` by ``phases[1]``
    (:func:`anneal_phases`), then ``floor``."""
    if schedule == "anneal":
        return max(floor, epsilon + (floor - epsilon) * _anneal_fraction(episode, phases))
    return max(floor, _scheduled_epsilon(episode, epsilon, schedule, decay))


def _scheduled_epsilon(episode: int, epsilon: float, schedule: str, decay: float) -> float:
    if schedule == "exponential":
        return epsilon * decay ** (episode - 1)
    if schedule == "constant":
        return epsilon
    if schedule == "harmonic":
        return epsilon / episode
    value = epsilon
    for i in range(2, episode + 1):  # eps_i = eps_{i-1} / i, i.e. eps / i!
        value /= i
        if value == 0.0:
            break
    return value


def temperature_at(
    episode: int,
    temperature: float,
    decay: float,
    minimum: float,
    schedule: str = "episode",
    phases: tuple[int, int] = (0, 0),
) -> float:
    """Eq. 4's tau. ``episode``: annealed geometrically per episode (x ``decay``) and floored.
    ``anneal``: ``temperature`` through ``phases[0]``, geometric to ``minimum`` by ``phases[1]``,
    then ``minimum`` (the same phases as epsilon's ``anneal``)."""
    if schedule == "anneal":
        if temperature <= minimum:
            return minimum
        return max(minimum, temperature * (minimum / temperature) ** _anneal_fraction(episode, phases))
    return max(minimum, temperature * decay ** (episode - 1))


def schedules(config, n_episodes: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """epsilon and tau of episodes 1..n (``config.max_episodes`` unless given), as the
    configuration's schedules give them (the plain loop and the kernel read the same arrays)."""
    n = config.max_episodes if n_episodes is None else n_episodes
    phases = anneal_phases(config.max_episodes, config.anneal_start, config.anneal_end)
    episodes = range(1, n + 1)
    epsilon = [
        epsilon_at(
            i, config.epsilon, config.epsilon_schedule, config.epsilon_min, config.epsilon_decay, phases
        )
        for i in episodes
    ]
    tau = [
        temperature_at(
            i,
            config.temperature,
            config.temperature_decay,
            config.temperature_min,
            config.temperature_schedule,
            phases,
        )
        for i in episodes
    ]
    return np.array(epsilon, dtype=np.float64), np.array(tau, dtype=np.float64)


def boltzmann_weights(q: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Eq. 4's unnormalised exp((Q(s,a) - max_a Q(s,a)) / tau), rows of ``q`` [R, 8], by
    :func:`planner.fastexp.weights` (see the module docstring)."""
    scale = fastexp.temperature_scale(tau)
    return fastexp.weights(q - q.max(axis=1, keepdims=True), scale[:, None])


def boltzmann_probabilities(q: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Eq. 4: P(a) = exp(Q(s,a)/tau) / sum_i exp(Q(s,a_i)/tau), rows of ``q`` [R, 8]."""
    weights = boltzmann_weights(q, tau)
    return weights / weights.sum(axis=1, keepdims=True)


def sample_boltzmann(q: np.ndarray, tau: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Draw one action per row from Eq. 4 by inverting the cumulative weights with ``u``."""
    weights = boltzmann_weights(q, tau)
    cumulative = np.cumsum(weights, axis=1)
    threshold = u * cumulative[:, -1]
    return np.minimum((cumulative <= threshold[:, None]).sum(axis=1), N_ACTIONS - 1)


def greedy_random_ties(q: np.ndarray, u: np.ndarray) -> np.ndarray:
    """argmax per row, a tie broken uniformly with ``u`` (a zero Q-table is all ties)."""
    best = q == q.max(axis=1, keepdims=True)
    return nth_true(best, u)


def nth_true(mask: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Per row, the index of a uniformly chosen True entry of ``mask`` (rows not all False)."""
    rank = np.floor(u * mask.sum(axis=1)).astype(np.int64)
    return (np.cumsum(mask, axis=1) > rank[:, None]).argmax(axis=1)


def improved_random_exploration(
    heuristic: np.ndarray,
    legal: np.ndarray,
    u_tries: np.ndarray,
    u_fallback: np.ndarray,
    try_allowed: np.ndarray | None = None,
) -> np.ndarray:
    """Alg. 2 for each row.

    ``heuristic`` [R, 3] holds Alg. 1's actions towards the goal and ``legal`` [R, 8] which moves
    do not collide. The heuristic draws ``u_tries`` [R, T] (T = 3 in the paper) are tried in
    order and the first that moves the robot is taken; if none does, Alg. 2 draws uniformly
    from all eight until the robot moves, which is a uniform choice among the legal moves.
    ``try_allowed`` [R, T] masks out tries beyond a run's own count.
    """
    index = np.minimum(np.floor(u_tries * heuristic.shape[1]).astype(np.int64), heuristic.shape[1] - 1)
    tries = np.take_along_axis(heuristic, index, axis=1)
    moves = np.take_along_axis(legal, tries, axis=1)
    if try_allowed is not None:
        moves &= try_allowed
    chosen = np.take_along_axis(tries, moves.argmax(axis=1)[:, None], axis=1)[:, 0]
    return np.where(moves.any(axis=1), chosen, nth_true(legal, u_fallback))


def select_actions(
    q: np.ndarray,
    u: np.ndarray,
    epsilon: np.ndarray,
    tau: np.ndarray,
    improved: np.ndarray,
    heuristic: np.ndarray,
    legal: np.ndarray,
    tries: np.ndarray,
) -> np.ndarray:
    """One action per run: epsilon-greedy rows, and Alg. 3 rows where ``improved``.

    Alg. 3: if p > eps, Boltzmann exploitation (Eq. 4), else improved random exploration
    (Alg. 2). Epsilon-greedy: if p > eps, greedy with random tie-breaking, else one of the eight
    actions uniformly (a collision is something the classical learner must learn about).
    ``tries`` [R] is each run's heuristic try count; the draws beyond it are not used.
    """
    explore = u[:, U_EXPLORE] < epsilon
    exploit = np.where(
        improved, sample_boltzmann(q, tau, u[:, U_EXPLOIT]), greedy_random_ties(q, u[:, U_EXPLOIT])
    )
    u_tries = u[:, U_TRIES:]
    allowed = np.arange(u_tries.shape[1])[None, :] < tries[:, None]
    heuristic_moves = improved_random_exploration(heuristic, legal, u_tries, u[:, U_UNIFORM], allowed)
    uniform = np.minimum(np.floor(u[:, U_UNIFORM] * N_ACTIONS).astype(np.int64), N_ACTIONS - 1)
    return np.where(explore, np.where(improved, heuristic_moves, uniform), exploit)
