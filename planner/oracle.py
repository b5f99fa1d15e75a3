"""The oracle measure of convergence: when did a run's greedy path reach its own exact optimum,
and did it stay there?

After every episode the trainer records the discounted return ``G_e`` of the greedy path from
the start under the learner's own reward and gamma (``TrainResult.greedy_returns``; None where
the path does not reach the goal). With the optimum's return ``V*`` (:mod:`planner.optimum`)
each episode has a relative regret ``r_e = (V* - G_e) / |V*|`` (a path that fails has none: it
is never within any tolerance). Then:

* ``episodes_to_optimal``: the first episode ``e`` such that ``r_e' <= tolerance`` for every
  ``e' >= e`` up to the last episode trained; None if the last episode is not within it. A run
  that touches the optimum and leaves it again is counted from its last arrival, not its first.
* ``episodes_to_exact_optimal``: the same with the exact test (regret at most
  :data:`planner.optimum.OPTIMAL_ATOL`, float rounding only).
* ``moves_to_...``: the moves made up to and including that episode.

The stop rule of a protocol may save time; it is never this measure (the "rliable" practice:
a learner is judged against a known optimum over a fixed budget, and by the share of runs
that reach a target). Pure numpy: no training, no physics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from iqlsim.planner.optimum import OPTIMAL_ATOL

#: At most this many points of a run's regret curve are kept (plan.json, results.json), at
#: episodes spaced evenly on a log scale (the first episodes, where most learning happens, at
#: full resolution; the last episode always).
CURVE_POINTS = 200


def relative_regrets(greedy_returns: Sequence[float | None], optimum_return: float) -> np.ndarray:
    """``(V* - G_e) / |V*|`` per episode; +inf where the greedy path fails (None). ``|V*|`` 0
    (an optimum worth nothing) divides by 1 instead, so the figure is the regret itself."""
    scale = abs(optimum_return) or 1.0
    returns = np.array([np.nan if g is None else g for g in greedy_returns], dtype=float)
    regrets = (optimum_return - returns) / scale
    return np.where(np.isnan(regrets), np.inf, regrets)


def first_episode_staying(within: np.ndarray) -> int | None:
    """The first episode (1-based) from which every entry of ``within`` [episodes] is True to the
    end; None when the last is False (or there are no episodes)."""
    if within.size == 0 or not within[-1]:
        return None
    outside = np.flatnonzero(~within)
    return 1 if outside.size == 0 else int(outside[-1]) + 2


@dataclass(frozen=True)
class Oracle:
    """A run's convergence against its own exact optimum (module docstring)."""

    tolerance: float  # relative
    episodes_to_optimal: int | None
    moves_to_optimal: int | None
    episodes_to_exact_optimal: int | None
    moves_to_exact_optimal: int | None
    final_relative_regret: float | None  # None: the last greedy path fails
    curve_episodes: tuple[int, ...]
    curve_moves: tuple[int, ...]
    curve_relative_regret: tuple[float | None, ...]  # None: the greedy path fails there

    @property
    def reached_optimal(self) -> bool:
        return self.episodes_to_optimal is not None

    @property
    def reached_exact_optimal(self) -> bool:
        return self.episodes_to_exact_optimal is not None

    def to_dict(self) -> dict[str, Any]:
        return {
            "tolerance": self.tolerance,
            "reached_optimal": self.reached_optimal,
            "episodes_to_optimal": self.episodes_to_optimal,
            "moves_to_optimal": self.moves_to_optimal,
            "reached_exact_optimal": self.reached_exact_optimal,
            "episodes_to_exact_optimal": self.episodes_to_exact_optimal,
            "moves_to_exact_optimal": self.moves_to_exact_optimal,
            "final_relative_regret": self.final_relative_regret,
            "curve": {
                "episodes": list(self.curve_episodes),
                "moves": list(self.curve_moves),
                "relative_regret": list(self.curve_relative_regret),
            },
        }


def curve_episodes(n_episodes: int, points: int = CURVE_POINTS) -> np.ndarray:
    """The episodes (1-based) a kept curve samples: log-spaced, the first and the last included."""
    if n_episodes <= 0:
        return np.zeros(0, dtype=np.int64)
    spaced = np.unique(np.rint(np.geomspace(1, n_episodes, min(points, n_episodes))).astype(np.int64))
    return spaced


def oracle(
    greedy_returns: Sequence[float | None],
    steps_per_episode: Sequence[int],
    optimum_return: float,
    tolerance: float,
) -> Oracle:
    """The oracle of one run (module docstring) from its per-episode greedy returns and moves."""
    regrets = relative_regrets(greedy_returns, optimum_return)
    scale = abs(optimum_return) or 1.0
    moves = np.cumsum(np.asarray(steps_per_episode, dtype=np.int64))
    within = regrets <= tolerance
    exact = regrets * scale <= OPTIMAL_ATOL
    to_optimal = first_episode_staying(within)
    to_exact = first_episode_staying(exact)
    sampled = curve_episodes(regrets.size)
    curve = tuple(None if not np.isfinite(r) else round(float(r), 9) for r in regrets[sampled - 1])
    final = None if regrets.size == 0 or not np.isfinite(regrets[-1]) else float(regrets[-1])
    return Oracle(
        tolerance=tolerance,
        episodes_to_optimal=to_optimal,
        moves_to_optimal=None if to_optimal is None else int(moves[to_optimal - 1]),
        episodes_to_exact_optimal=to_exact,
        moves_to_exact_optimal=None if to_exact is None else int(moves[to_exact - 1]),
        final_relative_regret=final,
        curve_episodes=tuple(int(e) for e in sampled),
        curve_moves=tuple(int(m) for m in moves[sampled - 1]),
        curve_relative_regret=curve,
    )
