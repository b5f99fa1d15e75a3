"""The training loop: the compiled trainer equals the plain loop, determinism, convergence,
SARSA versus Q-learning."""

import dataclasses

import numpy as np
import pytest
from helpers import SMALL, TRAP, grid_world

from iqlsim import planner
from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.model import build_model
from iqlsim.planner.plan import PlanRequest, plan, plan_many
from iqlsim.planner.protocols import protocol_config
from iqlsim.planner.train import (
    DRAW_BLOCK_STEPS,
    START_CHUNK_EPISODES,
    ConvergenceTracker,
    RunSpec,
    train_batch,
    train_run_with_q,
)
from iqlsim.planner.train_loop import train_one_with_q
from iqlsim.planner.updates import q_learning_target, sarsa_target, td_step
from iqlsim.worlds import resolve_world


def test_q_learning_and_sarsa_targets_differ_as_the_definitions_say():
    q_next = np.array([1.0, 4.0, -2.0])
    taken = 2  # an exploratory action at s'
    assert q_learning_target(-1.0, 0.9, q_next.max(), False) == pytest.approx(-1.0 + 0.9 * 4.0)
    assert sarsa_target(-1.0, 0.9, q_next[taken]) == pytest.approx(-1.0 + 0.9 * -2.0)
    assert q_learning_target(100.0, 0.9, q_next.max(), True) == 100.0  # no bootstrap from the goal
    assert td_step(2.0, 10.0, 0.25) == 4.0  # (1 - alpha) Q + alpha target


ALGOS = ["cql", "sarsa", "nnql", "iql"]
STATES = ["cell", "cell_heading"]

#: Configurations the compiled trainer must follow bit for bit: every stop rule, epsilon
#: schedule and option that changes a step. Episodes are kept short so that the plain loop
#: (about 5000 steps/s) stays quick.
OPTIONS = {
    "paper": dict(protocol="paper", max_episodes=40),
    "settled": dict(max_episodes=30, max_steps=80),
    "return_decay_starts": dict(
        stop_rule="return", alpha_decay=0.7, exploring_starts=0.4, max_episodes=30, max_steps=60
    ),
    "cut_factorial_one_try": dict(
        epsilon_schedule="factorial", heuristic_tries=1, max_episodes=40, max_steps=12
    ),
    "constant_path_two_tries": dict(
        epsilon_schedule="constant",
        epsilon=0.3,
        stop_rule="path",
        convergence_window=5,
        heuristic_tries=2,
        alpha=0.3,
        max_episodes=40,
        max_steps=60,
    ),
    # A window of one episode: a run whose last episode completes the window but not the
    # re-test of its path's moves has not converged (the plain loop once said it had).
    "window_one": dict(convergence_window=1, max_episodes=20, max_steps=80),
    # The most heuristic tries the configuration allows: rows of 103 uniforms.
    "most_tries": dict(heuristic_tries=100, epsilon=0.8, max_episodes=12, max_steps=60),
}


def _config(option: str, state: str) -> PlannerConfig:
    values = dict(OPTIONS[option])
    protocol = values.pop("protocol", None)
    if protocol is not None:
        return protocol_config(protocol, state=state, **values)
    return PlannerConfig(state=state, **values)


def _case(option: str, algo: str, state: str) -> RunSpec:
    """One run per case; the world and seed vary with the case, so both worlds meet every
    algorithm, state model and option."""
    i = list(OPTIONS).index(option) + ALGOS.index(algo) + STATES.index(state)
    world = (SMALL, TRAP)[i % 2]
    return RunSpec(build_model(world, _config(option, state)), algo, seed=i + 1)


@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("option", list(OPTIONS))
def test_compiled_trainer_equals_the_plain_loop(option, algo, state):
    spec = _case(option, algo, state)
    expected, expected_q = train_one_with_q(spec)
    result, q = train_run_with_q(spec)
    assert result == expected  # TrainResult compares every field, steps_per_episode included
    assert result.steps_per_episode == expected.steps_per_episode
    assert np.array_equal(q, expected_q)
    # In a batch with other worlds, algorithms and configurations, the run is the same.
    other = build_model(TRAP, dataclasses.replace(_config("settled", state), alpha=0.3, heuristic_tries=2))
    batch = train_batch([RunSpec(other, "iql", 4), spec, RunSpec(other, algo, 1)])
    assert batch[1] == expected


def test_the_equality_cases_cover_convergence_cut_episodes_and_long_runs():
    results = {
        (option, algo, state): train_run_with_q(_case(option, algo, state))[0]
        for option in OPTIONS
        for algo in ALGOS
        for state in STATES
    }
    assert {r.converged for r in results.values()} == {True, False}
    assert any(r.path_cells is None for r in results.values())
    assert any(r.total_steps > 2 * DRAW_BLOCK_STEPS for r in results.values())  # the spec's refills
    cut = [r for (option, _, _), r in results.items() if option == "cut_factorial_one_try"]
    assert any(12 in r.steps_per_episode for r in cut)


@pytest.mark.parametrize("algo", ALGOS)
def test_a_run_paused_every_few_steps_is_the_run_made_in_one_call(monkeypatch, algo):
    # The kernel returns every PAUSE_STEPS moves (for progress reports) and is called again:
    # the stream's position, the episode under way and the tracker must carry over exactly.
    spec = _case("paper", algo, "cell_heading")
    expected, expected_q = train_run_with_q(spec)
    monkeypatch.setattr(planner.train, "PAUSE_STEPS", 37)  # odd: pauses fall everywhere
    paused, paused_q = train_run_with_q(spec)
    assert expected.total_steps > 10 * 37
    assert paused == expected
    assert np.array_equal(paused_q, expected_q)


@pytest.mark.parametrize(("algo", "state"), [("iql", "cell"), ("sarsa", "cell_heading")])
def test_exploring_starts_over_many_episodes_equal_the_plain_loop(algo, state):
    # More episodes than one chunk of pre-drawn starts; short episodes keep the plain loop quick.
    config = PlannerConfig(
        state=state,
        exploring_starts=0.5,
        max_episodes=START_CHUNK_EPISODES * 2 + 5,
        max_steps=8,
        convergence_window=10**6,
    )
    spec = RunSpec(build_model(TRAP, config), algo, 9)
    expected, expected_q = train_one_with_q(spec)
    result, q = train_run_with_q(spec)
    assert result == expected
    assert result.episodes_trained > START_CHUNK_EPISODES
    assert np.array_equal(q, expected_q)
    without = train_run_with_q(
        RunSpec(build_model(TRAP, dataclasses.replace(config, exploring_starts=0.0)), algo, 9)
    )[0]
    assert without.steps_per_episode != result.steps_per_episode


def test_worker_processes_give_the_same_results_in_order():
    model = build_model(SMALL, PlannerConfig(max_episodes=50))
    other = build_model(TRAP, PlannerConfig(state="cell_heading", max_episodes=30))
    specs = [RunSpec(m, a, s) for m in (model, other) for a in ALGOS for s in (0, 1)]
    done = []
    parallel = train_batch(specs, on_run_done=lambda i, r: done.append((i, r)), jobs=2)
    assert parallel == train_batch(specs)
    assert sorted(i for i, _ in done) == list(range(len(specs)))  # called here, once per run
    assert all(parallel[i] == r for i, r in done)


def test_a_run_does_not_depend_on_its_batch():
    model = build_model(SMALL, PlannerConfig())
    alone = train_batch([RunSpec(model, "iql", 3)])[0]
    crowded = train_batch(
        [RunSpec(model, a, s) for a in ("cql", "sarsa") for s in range(4)] + [RunSpec(model, "iql", 3)]
    )
    assert crowded[-1] == alone


def test_same_seed_same_result_and_seeds_differ():
    world = resolve_world("two_walls")
    config = PlannerConfig()
    first = plan(world, "iql", 5, config)
    assert plan(world, "iql", 5, config) == first
    assert {plan(world, "iql", s, config).total_steps for s in range(1, 3)} != {first.total_steps}


def test_sarsa_and_q_learning_learn_differently():
    model = build_model(SMALL, PlannerConfig())
    q_run = train_run_with_q(RunSpec(model, "cql", 2))[0]
    s_run = train_run_with_q(RunSpec(model, "sarsa", 2))[0]
    assert q_run.steps_per_episode != s_run.steps_per_episode


@pytest.mark.parametrize("algo", ["cql", "sarsa", "nnql", "iql"])
def test_every_learner_converges_to_a_goal_reaching_path_under_the_paper_protocol(algo):
    # Under the settled protocol SARSA and IQL do not converge (tests/test_planner_protocols.py).
    result = plan(SMALL, algo, 0, protocol_config("paper"))
    assert result.converged
    assert result.waypoints[0] == SMALL.start and result.waypoints[-1] == SMALL.goal
    assert result.episodes <= result.episodes_trained == len(result.steps_per_episode)
    assert result.total_steps == sum(result.steps_per_episode)
    # convergence means the last K episodes ended with this same greedy path
    assert result.episodes_trained - result.episodes + 1 == result.config["convergence_window"]


def test_convergence_tracker_needs_k_identical_goal_paths():
    tracker = ConvergenceTracker(3)
    assert not tracker.update(1, None)
    assert not tracker.update(2, (1, 2))
    assert not tracker.update(3, (1, 2))
    assert not tracker.update(4, (1, 3))
    assert not tracker.update(5, (1, 3))
    assert tracker.update(6, (1, 3))
    assert tracker.since_episode == 4


def test_an_episode_limit_reports_unconverged():
    result = plan(SMALL, "cql", 0, PlannerConfig(max_episodes=3))
    assert not result.converged
    assert result.episodes == result.episodes_trained == 3


def test_a_step_limit_truncates_episodes():
    result = plan(SMALL, "cql", 0, PlannerConfig(max_steps=7, max_episodes=20))
    assert max(result.steps_per_episode) <= 7


def test_plan_many_matches_single_plans():
    config = PlannerConfig()
    requests = [PlanRequest(SMALL, a, s, config) for a in ("iql", "cql", "optimal") for s in (0, 1)]
    many = plan_many(requests)
    for request, result in zip(requests, many):
        assert result == plan(request.world, request.algo, request.seed, request.config)


def test_references_carry_exact_gaps_of_zero():
    result = plan(SMALL, "optimal", 0, PlannerConfig())
    assert result.gaps["cost_over_optimal"] == 0.0
    shortest = plan(SMALL, "shortest", 0, PlannerConfig())
    assert shortest.gaps["length_over_shortest_cells"] == 0.0
    assert result.metrics["cost"] <= shortest.metrics["cost"]


def _exact_q(model, gamma, policy_weights=None):
    """Q* (``policy_weights`` None) or Q of a fixed policy, by iterating the Bellman equation
    on the cell model with the classic reward (the corridor has no turns to remember)."""
    n_cells = model.n_cells
    reward = model.reward_classic[8::9]  # rows of "no heading": the classic reward ignores it
    next_cell = model.next_cell
    terminal = np.zeros(n_cells, dtype=bool)
    terminal[model.goal_cell] = True
    q = np.zeros((n_cells, 8))
    for _ in range(5000):
        value = q.max(axis=1) if policy_weights is None else q @ policy_weights
        value = np.where(terminal, 0.0, value)
        q = reward + gamma * value[next_cell]
    return q


def test_q_learning_finds_q_star_and_sarsa_the_value_of_its_own_exploring_policy():
    # A corridor S . G under pure exploration (epsilon 1, uniform over the 8 actions, most of
    # them collisions): the off-policy target learns the optimal values, the on-policy one the
    # random policy's, which are far lower. SARSA's estimate is noisy at a constant alpha, so
    # three seeds are averaged.
    world = grid_world("S.G", name="corridor")
    config = PlannerConfig(
        alpha=0.1,
        gamma=0.9,
        epsilon=1.0,
        epsilon_schedule="constant",
        max_episodes=400,
        convergence_window=10**6,
    )
    model = build_model(world, config)
    start, right = model.cell_index(0, 0), 2
    q_star = _exact_q(model, 0.9)
    q_random = _exact_q(model, 0.9, np.full(8, 1 / 8))
    assert q_star[start, right] == pytest.approx(-1 + 0.9 * 99)
    assert q_random[start, right] < q_star[start, right] - 80
    for seed in (1, 2, 3):
        _, q_learning = train_run_with_q(RunSpec(model, "cql", seed))
        assert q_learning[start, right] == pytest.approx(q_star[start, right], rel=1e-3)
    sarsa = np.mean([train_run_with_q(RunSpec(model, "sarsa", seed))[1][start, right] for seed in (1, 2, 3)])
    assert abs(sarsa - q_random[start, right]) < 15
