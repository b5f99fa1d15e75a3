"""Training protocols: named presets, the settled stop rule, and what each measures."""

import dataclasses

import numpy as np
import pytest
from helpers import CORNER, SMALL

from iqlsim.planner.budget import map_budget
from iqlsim.planner.config import ConfigError, PlannerConfig
from iqlsim.planner.plan import plan
from iqlsim.planner.protocols import PROTOCOL_FIELDS, PROTOCOLS, parse_protocol, protocol_config
from iqlsim.planner.train import ConvergenceTracker
from iqlsim.worlds import resolve_world


def test_the_default_configuration_is_the_anneal_protocol_as_documented():
    config = PlannerConfig()
    assert config == protocol_config("anneal") and config.protocol == "anneal"
    # docs/planner.md's table: epsilon 1, then linear to 0 between 40% and 80% of the budget,
    # IQL's temperature annealed over the same phase, no stop rule (the oracle judges).
    assert (config.epsilon, config.epsilon_schedule, config.epsilon_min) == (1.0, "anneal", 0.0)
    assert (config.anneal_start, config.anneal_end, config.temperature_schedule) == (0.4, 0.8, "anneal")
    assert config.stop_rule == "none" and config.optimum_tolerance == 0.01
    # The budget follows the map: 400 episodes per route move, 10,000 on routes under 25 moves.
    assert (config.max_episodes, config.episodes_per_move, config.max_steps) == (0, 400.0, 0)
    assert map_budget(resolve_world("two_walls"), config).max_episodes == 10_000


def test_the_settled_protocol_is_the_early_stop_as_documented():
    config = protocol_config("settled")
    # epsilon 1 in every episode, path_values, K = 30, tolerance 0.05, 200 episodes per move
    assert (config.epsilon, config.epsilon_schedule, config.stop_rule) == (1.0, "constant", "path_values")
    assert (config.convergence_window, config.value_tolerance) == (30, 0.05)
    assert config.episodes_per_move == 200.0
    assert map_budget(resolve_world("two_walls"), config).max_episodes == 5000


def test_the_paper_protocol_is_alg_3_as_printed():
    config = protocol_config("paper")
    assert (config.epsilon, config.epsilon_schedule, config.epsilon_min) == (0.5, "harmonic", 0.0)
    assert (config.convergence_window, config.stop_rule, config.episodes_per_move) == (10, "path", 40.0)
    assert map_budget(resolve_world("two_walls"), config).max_episodes == 1000


@pytest.mark.parametrize("name", sorted(PROTOCOLS))
def test_every_protocol_sets_only_exploration_and_stopping(name):
    config = protocol_config(name)
    default = PlannerConfig()
    changed = {
        f.name for f in dataclasses.fields(config) if getattr(config, f.name) != getattr(default, f.name)
    }
    assert changed <= set(PROTOCOL_FIELDS) | {"protocol"}
    assert config.protocol == name


def test_a_window_suffix_and_explicit_overrides():
    config = protocol_config("paper@50", alpha=0.3)
    assert config.convergence_window == 50 and config.alpha == 0.3 and config.protocol == "paper@50"
    assert parse_protocol("settled") == ("settled", None)
    assert parse_protocol("anneal@5") == ("anneal", 5)


def test_the_anneal_protocol_never_stops_a_run_early():
    # A fixed budget: the run trains every episode even where its greedy path settled at once.
    result = plan(SMALL, "nnql", 0, protocol_config("anneal", max_episodes=40))
    assert result.episodes_trained == 40 and len(result.steps_per_episode) == 40
    # converged is the oracle's verdict, and episodes its episode
    assert result.converged == result.oracle["reached_optimal"]
    assert result.episodes == (result.oracle["episodes_to_optimal"] if result.converged else 40)


@pytest.mark.parametrize("spec", ["greedy", "paper@", "paper@x", "paper@0", ""])
def test_bad_protocols_are_refused_with_the_choices(spec):
    with pytest.raises(ConfigError, match="protocol"):
        protocol_config(spec)


def test_path_values_restarts_the_window_when_a_value_at_the_path_moves():
    tracker = ConvergenceTracker(3, "path_values", tolerance=0.1)
    rows = np.zeros((2, 8))
    assert not tracker.update(1, (1, 2), rows)
    assert not tracker.update(2, (1, 2), rows + 0.05)  # within the tolerance of the window's first
    moved = rows.copy()
    moved[0, 5] = 0.5  # an alternative action at a path state still being learned
    assert not tracker.update(3, (1, 2), moved)
    assert tracker.since_episode == 3
    assert not tracker.update(4, (1, 2), moved)
    assert tracker.update(5, (1, 2), moved)


def test_the_return_rule_treats_equally_good_paths_as_one_result():
    tracker = ConvergenceTracker(2, "return", tolerance=0.05)
    assert not tracker.update(1, (1, 2, 3), path_return=10.0)
    assert tracker.update(2, (1, 4, 3), path_return=10.02)
    tracker = ConvergenceTracker(2, "return", tolerance=0.05)
    assert not tracker.update(1, (1, 2, 3), path_return=10.0)
    assert not tracker.update(2, (1, 4, 3), path_return=9.0)


@pytest.mark.parametrize("algo", ["cql", "nnql"])
def test_a_run_under_the_settled_protocol_reaches_its_own_optimum(algo):
    result = plan(SMALL, algo, 0, PlannerConfig())
    assert result.converged
    assert result.regret["optimal"], result.regret


def test_a_protocol_whose_exploration_dies_stops_without_reaching_the_optimum():
    # Factorial epsilon ends exploration within five episodes: the path freezes, "converged"
    # fires, and the frozen path is not the optimum (the finding behind the settled protocol).
    results = [plan(SMALL, "cql", seed, protocol_config("factorial")) for seed in range(5)]
    assert all(r.converged for r in results)
    assert not all(r.regret["optimal"] for r in results)


def test_a_window_completes_only_once_every_legal_move_at_the_path_was_retested():
    tracker = ConvergenceTracker(2, "path_values", tolerance=0.1)
    rows = np.zeros((2, 8))
    legal = np.ones((2, 8), dtype=bool)
    counts = np.zeros((2, 8), dtype=np.int64)
    assert not tracker.update(1, (1, 2), rows, tested=(counts, legal))
    counts = counts.copy()
    counts[0, :7] += 1  # one legal move at the first state was never tried again
    assert not tracker.update(2, (1, 2), rows, tested=(counts, legal))
    legal_without_it = legal.copy()
    legal_without_it[0, 7] = False  # ... unless it is a collision: collisions need no re-test
    assert tracker.update(3, (1, 2), rows, tested=(counts, legal_without_it))
    counts[0, 7] += 1
    assert tracker.update(4, (1, 2), rows, tested=(counts, legal))
    assert tracker.since_episode == 1


def test_iql_under_the_settled_protocol_is_not_declared_converged_on_untried_moves():
    # Alg. 2 only tries the moves towards the goal, so the others are never re-tested: without
    # the guard the window filled within a few dozen episodes on an unvalued path.
    result = plan(SMALL, "iql", 0, protocol_config("settled", max_episodes=300))
    assert not result.converged


@pytest.mark.parametrize("state", ["cell", "cell_heading"])
@pytest.mark.parametrize("algo", ["cql", "nnql"])
def test_the_kernel_and_the_loop_agree_on_runs_that_converge_under_path_values(algo, state):
    # The settled stop rule's converge branch (values settled and every legal move re-tested),
    # exercised: a short window so that the runs converge.
    from iqlsim.planner.model import build_model
    from iqlsim.planner.train import RunSpec, train_batch
    from iqlsim.planner.train_loop import train_one

    # On CORNER: the plain loop is the slow side, and the branch is the same on any map.
    config = protocol_config("settled@4", state=state, value_tolerance=0.5)
    model = build_model(CORNER, config)
    specs = [RunSpec(model, algo, seed) for seed in (0, 3)]
    for spec, result in zip(specs, train_batch(specs)):
        assert result.converged
        assert result == train_one(spec)


def test_explicit_protocol_options_are_recorded_in_the_label():
    from iqlsim.planner.protocols import protocol_label

    config = protocol_config("paper", convergence_window=20)
    assert protocol_label("paper", config) == "paper+convergence_window=20"
    assert protocol_label("paper", protocol_config("paper")) == "paper"
    assert parse_protocol("paper+convergence_window=20") == ("paper", None)
