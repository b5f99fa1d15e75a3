"""The planners a run replans with (sim.replan.Sensing asks them for a path on its belief):
the exact references solved again, and the learners warm-started from their own Q-table
(docs/replanning.md). Here rather than in sim/, which does not import the planner."""

from __future__ import annotations

import dataclasses

import numpy as np

from iqlsim.sim.replan import Replanned
from iqlsim.worlds import World


def _reaches(world: World) -> bool:
    from iqlsim.worlds.lattice import reachable

    return bool(reachable(world.obstacles, world.start)[world.goal[1], world.goal[0]])


class ReferencePlanner:
    """An exact reference, solved again from scratch on every belief."""

    def __init__(self, algo: str, planner_config):
        self.algo, self.config = algo, planner_config.validate()

    def plan(self, world: World) -> Replanned:
        from iqlsim.planner.model import build_model
        from iqlsim.planner.reference import reference_path

        if not _reaches(world):  # the belief closed every way: no path (the robot holds)
            return Replanned(None)
        cells = reference_path(build_model(world, self.config), self.algo)
        return Replanned(tuple(cells) or None)


class LearnerPlanner:
    """A learner that keeps its Q-table between plans: the first trains as ``iqlsim plan`` does;
    each later one trains on the new map from the table it has, within ``episodes``, exploring
    at a constant ``epsilon`` (IQL's Boltzmann choice at its floor ``temperature_min``): the
    exploration a learner ends its first plan with, not its schedule from the start again (an
    ``anneal`` protocol's first 40 % of episodes at epsilon 1 would wipe the table it starts
    from: docs/replanning.md)."""

    def __init__(self, algo: str, seed: int, planner_config, episodes: int, epsilon: float = 0.1):
        self.algo, self.seed, self.config = algo, seed, planner_config.validate()
        self.episodes, self.epsilon = episodes, epsilon
        self.q: np.ndarray | None = None

    def replan_config(self):
        """The planner options of a replan (the first plan's, with the budget and exploration)."""
        return dataclasses.replace(
            self.config,
            max_episodes=self.episodes,
            epsilon=self.epsilon,
            epsilon_schedule="constant",
            epsilon_min=0.0,
            temperature=self.config.temperature_min,
            temperature_schedule="episode",
            temperature_decay=1.0,
        ).validate()

    def plan(self, world: World) -> Replanned:
        from iqlsim.planner.model import build_model
        from iqlsim.planner.train import RunSpec, train_run_with_q

        if self.q is not None and not _reaches(world):
            return Replanned(None)
        config = self.config if self.q is None else self.replan_config()
        result, self.q = train_run_with_q(
            RunSpec(build_model(world, config), self.algo, self.seed), initial_q=self.q
        )
        return Replanned(result.path_cells, result.episodes_trained, result.total_steps)


def online_planner(algo: str, seed: int, planner_config, episodes: int, epsilon: float = 0.1):
    """The planner a run with ``--replan replan`` replans with: an exact reference, or a learner
    warm-started from its table (``episodes`` and ``epsilon`` a replan's budget and exploration)."""
    from iqlsim.planner.config import REFERENCES
    from iqlsim.planner.plan import check_algorithm

    check_algorithm(algo)
    if algo in REFERENCES:
        return ReferencePlanner(algo, planner_config)
    return LearnerPlanner(algo, seed, planner_config, episodes, epsilon)
