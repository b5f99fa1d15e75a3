"""Issue 8: training budgets follow the map (planner/budget.py)."""

import dataclasses

import numpy as np
import pytest
from helpers import SMALL, TRAP

from iqlsim.planner.budget import MIN_EPISODE_STEPS, map_budget, route_moves
from iqlsim.planner.config import ConfigError, PlannerConfig
from iqlsim.planner.model import build_model
from iqlsim.planner.plan import plan
from iqlsim.planner.protocols import protocol_config
from iqlsim.planner.reference import reference_path
from iqlsim.worlds import resolve_world
from iqlsim.worlds.generate import random_world


@pytest.mark.parametrize("world", [SMALL, TRAP, resolve_world("corridors"), resolve_world("u_trap")])
def test_the_route_is_the_shortest_references_move_count(world):
    model = build_model(world, PlannerConfig())
    assert route_moves(world) == len(reference_path(model, "shortest")) - 1


def test_a_large_map_is_not_cut_at_a_thousand_moves():
    world = random_world(200, 100, 0.1, np.random.default_rng(4))
    budget = map_budget(world, PlannerConfig())
    free = int((~world.obstacles).sum())
    assert budget.max_steps == 8 * free > 100_000
    config = PlannerConfig()
    assert budget.max_episodes == min(
        config.episodes_per_move * budget.route_moves, config.max_derived_episodes
    )
    uncapped = map_budget(world, dataclasses.replace(config, max_derived_episodes=0))
    assert uncapped.max_episodes == config.episodes_per_move * budget.route_moves > 20_000
    assert budget.derived == ("max_steps", "max_episodes")
    assert build_model(world, PlannerConfig()).config.max_steps == budget.max_steps


def test_small_maps_keep_the_floors():
    budget = map_budget(SMALL, protocol_config("paper"))  # 36 cells, a route of 8 moves
    assert (budget.max_steps, budget.max_episodes) == (MIN_EPISODE_STEPS, 40 * 25)


def test_given_budgets_are_kept_and_recorded():
    config = PlannerConfig(max_steps=77, max_episodes=9, steps_per_free_cell=1.0)
    budget = map_budget(SMALL, config)
    assert (budget.max_steps, budget.max_episodes, budget.derived) == (77, 9, ())
    result = plan(SMALL, "cql", 0, config)
    assert (result.config["max_steps"], result.config["max_episodes"]) == (77, 9)
    assert result.episodes_trained <= 9 and max(result.steps_per_episode) <= 77


def test_the_plan_records_the_budget_it_trained_with():
    result = plan(TRAP, "cql", 0, protocol_config("paper"))
    budget = map_budget(TRAP, protocol_config("paper"))
    assert (result.config["max_steps"], result.config["max_episodes"]) == (
        budget.max_steps,
        budget.max_episodes,
    )
    assert result.budget == budget.to_dict()


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("max_steps", -1),
        ("max_episodes", -3),
        ("steps_per_free_cell", 0.0),
        ("episodes_per_move", float("nan")),
    ],
)
def test_bad_budgets_are_refused_by_name(name, value):
    with pytest.raises(ConfigError, match=f"--{name.replace('_', '-')}"):
        PlannerConfig(**{name: value}).validate()
