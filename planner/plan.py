"""Planning as a value: a world, an algorithm and a seed in, a :class:`PlanResult` out.

:func:`plan_many` trains any mix of worlds, algorithms and seeds in one batch (the learners)
and solves the references exactly; :func:`plan` is the one-run case. Both give the same result
for the same (world, algorithm, seed, configuration), bit for bit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from iqlsim.planner.algorithms import get_algorithm
from iqlsim.planner.config import REFERENCES, PlannerConfig
from iqlsim.planner.metrics import path_metrics
from iqlsim.planner.model import GridModel, build_model
from iqlsim.planner.optimum import Optimum, learner_optimum, path_regret
from iqlsim.planner.oracle import oracle
from iqlsim.planner.protocols import PROTOCOL_FIELDS
from iqlsim.planner.reference import reference_path
from iqlsim.planner.train import RunSpec, TrainProgress, TrainResult, train_batch
from iqlsim.worlds import World
from iqlsim.worlds.frames import world_frame
from iqlsim.worlds.world import portable_source


@dataclass(frozen=True)
class PlanResult:
    """One planning run; :meth:`to_dict` is the ``plan.json`` object (stable keys)."""

    world: str
    world_file: str
    algo: str
    seed: int
    protocol: str
    state: str
    converged: bool
    episodes: int
    episodes_trained: int
    total_steps: int
    waypoints: tuple[tuple[int, int], ...]
    waypoints_m: tuple[tuple[float, float], ...]  # cell centres in ``frame`` (worlds/frames.py)
    cell_size_m: float  # the cells waypoints_m's centres are of
    frame: dict[str, Any]
    metrics: dict[str, float | int] | None
    gaps: dict[str, float] | None
    regret: dict[str, Any] | None  # against the exact optimum of the learner's own MDP
    oracle: dict[str, Any] | None  # when it reached that optimum, and its regret curve (planner.oracle)
    config: dict[str, Any]  # the budget filled in (planner.budget)
    budget: dict[str, Any]  # the budget and what it was derived from
    steps_per_episode: tuple[int, ...] = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "world": self.world,
            "world_file": self.world_file,
            "algo": self.algo,
            "seed": self.seed,
            "protocol": self.protocol,
            "state": self.state,
            "plan_found": bool(self.waypoints),
            "converged": self.converged,
            "episodes": self.episodes,
            "episodes_trained": self.episodes_trained,
            "total_steps": self.total_steps,
            "waypoints": [list(c) for c in self.waypoints],
            "waypoints_m": [list(p) for p in self.waypoints_m],
            "cell_size_m": self.cell_size_m,
            "frame": self.frame,
            "metrics": self.metrics,
            "gaps": self.gaps,
            "regret": self.regret,
            "oracle": self.oracle,
            "config": self.config,
            "budget": self.budget,
            "steps_per_episode": list(self.steps_per_episode),
        }


def _centres_in_frame(world, path) -> tuple[tuple[float, float], ...]:
    """The cells' centres in the world's output frame (the grid's corner, or a ROS map's frame)."""
    if not path:
        return ()
    centres = world_frame(world).points_out([world.cell_centre_m(x, y) for x, y in path])
    return tuple((float(x), float(y)) for x, y in centres)


def check_algorithm(algo: str) -> str:
    if algo in REFERENCES:
        return algo
    return get_algorithm(algo).name


@dataclass(frozen=True)
class _References:
    shortest: dict[str, float | int]
    optimal: dict[str, float | int]
    paths: dict[str, tuple[tuple[int, int], ...]]


def _references(model: GridModel) -> _References:
    paths = {kind: reference_path(model, kind) for kind in REFERENCES}
    metrics = {kind: path_metrics(model.world, model.config, path) for kind, path in paths.items()}
    return _References(metrics["shortest"], metrics["optimal"], paths)


def _result(
    model: GridModel,
    refs: _References,
    algo: str,
    seed: int,
    trained: TrainResult | None,
    optimum: Optimum | None = None,
) -> PlanResult:
    world, config = model.world, model.config
    if trained is None:  # a reference: solved exactly, no learning
        path, converged, episodes, episodes_trained, total_steps, curve = refs.paths[algo], True, 0, 0, 0, ()
    else:
        path = trained.path_cells or ()
        converged, episodes = trained.converged, trained.episodes
        episodes_trained, total_steps, curve = (
            trained.episodes_trained,
            trained.total_steps,
            trained.steps_per_episode,
        )
    metrics = path_metrics(world, config, path) if path else None
    gaps = None
    if metrics is not None:
        gaps = {
            "length_over_shortest_cells": metrics["length_cells"] - refs.shortest["length_cells"],
            "cost_over_optimal": metrics["cost"] - refs.optimal["cost"],
        }
    regret = judged = None
    if optimum is not None:
        regret = path_regret(optimum, model, tuple(path) or None).to_dict()
    if optimum is not None and trained is not None:
        judged = oracle(
            trained.greedy_returns, trained.steps_per_episode, optimum.value_start, config.optimum_tolerance
        )
        if config.stop_rule == "none":  # a fixed budget: converged is the oracle's verdict
            converged = judged.reached_optimal
            episodes = judged.episodes_to_optimal if converged else episodes_trained
    return PlanResult(
        world=world.name,
        world_file=portable_source(world.source),
        algo=algo,
        seed=seed,
        protocol=config.protocol,
        state=config.state,
        converged=converged,
        episodes=episodes,
        episodes_trained=episodes_trained,
        total_steps=total_steps,
        waypoints=tuple(path),
        waypoints_m=_centres_in_frame(world, path),
        cell_size_m=world.cell_size_m,
        frame=world_frame(world).to_dict(),
        metrics=metrics,
        gaps=gaps,
        regret=regret,
        oracle=None if judged is None else judged.to_dict(),
        config=config.to_dict(),
        budget=model.budget.to_dict(),
        steps_per_episode=curve,
    )


def _problem(key: tuple[int, PlannerConfig]) -> tuple[int, PlannerConfig]:
    """The part of a (world, configuration) key that the exact solutions depend on: the
    references and value iteration search (cell, heading) states whatever the learners' state
    model, and the protocol changes only how the learners explore and stop."""
    world_id, config = key
    default = PlannerConfig()
    protocol = {name: getattr(default, name) for name in PROTOCOL_FIELDS}
    return world_id, dataclasses.replace(config, state="cell", protocol=default.protocol, **protocol)


@dataclass(frozen=True)
class PlanRequest:
    world: World
    algo: str
    seed: int
    config: PlannerConfig


def plan_many(
    requests: Sequence[PlanRequest],
    on_run_done: Callable[[int, TrainResult], None] | None = None,
    jobs: int = 1,
    progress: Callable[[int, TrainProgress], None] | None = None,
) -> list[PlanResult]:
    """Plan every request; the learners' runs are spread over ``jobs`` processes (the results do
    not depend on it). ``on_run_done`` and ``progress`` are :func:`planner.train.train_batch`'s,
    their index counting the learners' requests only (references are not trained)."""
    models: dict[tuple[int, PlannerConfig], GridModel] = {}
    refs: dict[tuple[int, PlannerConfig], _References] = {}  # by problem
    keys = []
    for request in requests:
        check_algorithm(request.algo)
        key = (id(request.world), request.config)
        if key not in models:
            models[key] = build_model(request.world, request.config.validate())
        if _problem(key) not in refs:
            refs[_problem(key)] = _references(models[key])
        keys.append(key)
    learner_index = [i for i, r in enumerate(requests) if r.algo not in REFERENCES]
    specs = [RunSpec(models[keys[i]], requests[i].algo, requests[i].seed) for i in learner_index]
    trained = dict(zip(learner_index, train_batch(specs, on_run_done, jobs=jobs, progress=progress)))
    optima: dict[tuple[tuple[int, PlannerConfig], str], Optimum] = {}
    q_stars: dict[tuple[tuple[int, PlannerConfig], str], np.ndarray] = {}  # by problem and reward
    for i in learner_index:
        okey = (keys[i], requests[i].algo)
        if okey not in optima:
            qkey = (_problem(keys[i]), get_algorithm(requests[i].algo).reward)
            optima[okey] = learner_optimum(models[keys[i]], requests[i].algo, q_stars.get(qkey))
            q_stars[qkey] = optima[okey].q
    return [
        _result(
            models[key],
            refs[_problem(key)],
            request.algo,
            request.seed,
            trained.get(i),
            optima.get((key, request.algo)),
        )
        for i, (request, key) in enumerate(zip(requests, keys))
    ]


def plan(
    world: World,
    algo: str,
    seed: int,
    config: PlannerConfig,
    progress: Callable[[TrainProgress], None] | None = None,
) -> PlanResult:
    """Plan one run of ``algo`` on ``world``; ``progress`` reports on its training
    (:func:`planner.train.train_run_with_q`; never called for a reference)."""
    report = None if progress is None else (lambda _index, state: progress(state))
    return plan_many([PlanRequest(world, algo, seed, config)], progress=report)[0]
