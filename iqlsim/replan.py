"""The planners a run replans with (sim.replan.Sensing asks them for a path on its belief):
the exact references solved again, and the learners warm-started from their own Q-table
(docs/replanning.md). Here rather than in sim/, which does not import the planner."""

from __future__ import annotations

import dataclasses

import numpy as np

from iqlsim.sim.replan import Replanned
from iqlsim.worlds import World


class ReferencePlanner:
    """An exact reference, solved again from scratch on every belief."""

    def __init__(self, algo: str, planner_config):
        self.algo, self.config = algo, planner_config.validate()

    def plan(self, world: World) -> Replanned:
        from iqlsim.planner.model import build_model
        from iqlsim.planner.reference import reference_path

        cells = reference_path(build_model(world, self.config), self.algo)
        return Replanned(tuple(cells) or None)


class LearnerPlanner:
    """A learner that keeps its Q-table between plans: the first trains as ``iqlsim plan`` does,
    each later one trains on the new map from the table it has, within ``episodes``."""

    def __init__(self, algo: str, seed: int, planner_config, episodes: int):
        self.algo, self.seed, self.config = algo, seed, planner_config.validate()
        self.episodes = episodes
        self.q: np.ndarray | None = None

    def plan(self, world: World) -> Replanned:
        from iqlsim.planner.model import build_model
        from iqlsim.planner.train import RunSpec, train_run_with_q

        config = self.config
        if self.q is not None:
            config = dataclasses.replace(config, max_episodes=self.episodes)
        result, self.q = train_run_with_q(
            RunSpec(build_model(world, config), self.algo, self.seed), initial_q=self.q
        )
        return Replanned(result.path_cells, result.episodes_trained, result.total_steps)


def online_planner(algo: str, seed: int, planner_config, episodes: int):
    from iqlsim.planner.config import REFERENCES
    from iqlsim.planner.plan import check_algorithm

    check_algorithm(algo)
    if algo in REFERENCES:
        return ReferencePlanner(algo, planner_config)
    return LearnerPlanner(algo, seed, planner_config, episodes)
