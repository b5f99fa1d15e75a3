"""Action selection: Eq. 4 (Boltzmann), Alg. 2 (improved random exploration), Alg. 3, schedules."""

import math

import numpy as np
import pytest

from iqlsim.planner.selection import (
    U_EXPLOIT,
    U_EXPLORE,
    U_TRIES,
    U_UNIFORM,
    anneal_phases,
    boltzmann_probabilities,
    epsilon_at,
    greedy_random_ties,
    improved_random_exploration,
    sample_boltzmann,
    select_actions,
    temperature_at,
)


def test_boltzmann_probabilities_match_eq4():
    q = np.array([[1.0, 2.0, 0.0, -1.0, 0.5, 0.5, 3.0, 1.0]])
    tau = np.array([0.7])
    expected = np.exp(q[0] / 0.7) / np.exp(q[0] / 0.7).sum()
    np.testing.assert_allclose(boltzmann_probabilities(q, tau)[0], expected, rtol=1e-12)


def test_boltzmann_temperature_spreads_and_sharpens():
    q = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    hot = boltzmann_probabilities(q, np.array([1e6]))[0]
    cold = boltzmann_probabilities(q, np.array([1e-3]))[0]
    np.testing.assert_allclose(hot, np.full(8, 1 / 8), atol=1e-6)
    assert cold[1] == pytest.approx(1.0)


def test_boltzmann_sampling_follows_the_probabilities():
    q = np.tile(np.array([[0.0, 1.0, 2.0, 0.0, -5.0, 0.0, 1.0, 0.0]]), (200_000, 1))
    tau = np.full(q.shape[0], 1.3)
    u = np.random.default_rng(0).random(q.shape[0])
    counts = np.bincount(sample_boltzmann(q, tau, u), minlength=8) / q.shape[0]
    np.testing.assert_allclose(counts, boltzmann_probabilities(q[:1], tau[:1])[0], atol=0.005)


def test_boltzmann_sample_inverts_the_cumulative():
    # weights 1 1 2 0 0 0 0 4 (of 8): exp(-1e9) is exactly 0
    q = np.array([[0.0, 0.0, np.log(2.0), -1e9, -1e9, -1e9, -1e9, np.log(4.0)]])
    tau = np.array([1.0])
    for u, action in [(0.0, 0), (0.124, 0), (0.126, 1), (0.26, 2), (0.49, 2), (0.51, 7), (0.999, 7)]:
        assert sample_boltzmann(q, tau, np.array([u]))[0] == action


def test_greedy_breaks_ties_uniformly():
    q = np.zeros((80_000, 8))
    q[:, [2, 5]] = 1.0
    choices = greedy_random_ties(q, np.random.default_rng(1).random(q.shape[0]))
    assert set(np.unique(choices)) == {2, 5}
    assert abs((choices == 2).mean() - 0.5) < 0.01


HEURISTIC = np.array([[7, 0, 1]])  # Alg. 1 for the goal straight up: left-up, up, right-up


def _explore(legal_actions, tries, fallback=0.0):
    legal = np.zeros((1, 8), dtype=bool)
    legal[0, list(legal_actions)] = True
    return improved_random_exploration(HEURISTIC, legal, np.array([tries]), np.array([fallback]))[0]


def test_alg2_takes_the_first_heuristic_try_that_moves():
    # tries pick index 0 (left-up: blocked), then 2 (right-up: free), then 1 (up: free)
    assert _explore({1, 0, 4}, [0.1, 0.9, 0.5]) == 1


def test_alg2_retries_at_most_three_times_then_draws_uniformly_among_moves():
    # three tries, all left-up (blocked): fall back to a uniform draw among the moves 3, 4, 6
    for fallback, expected in [(0.0, 3), (0.4, 4), (0.99, 6)]:
        assert _explore({3, 4, 6}, [0.1, 0.2, 0.3], fallback) == expected


def test_alg2_heuristic_tries_come_before_any_uniform_draw():
    assert _explore({0, 3, 4, 6}, [0.1, 0.2, 0.5], 0.0) == 0  # third try (up) moves


def test_alg2_fallback_is_uniform_over_legal_moves():
    n = 40_000
    rng = np.random.default_rng(2)
    legal = np.zeros((n, 8), dtype=bool)
    legal[:, [3, 4, 6]] = True  # no heuristic action moves
    chosen = improved_random_exploration(np.repeat(HEURISTIC, n, 0), legal, rng.random((n, 3)), rng.random(n))
    assert set(np.unique(chosen)) == {3, 4, 6}
    np.testing.assert_allclose(np.bincount(chosen, minlength=8)[[3, 4, 6]] / n, 1 / 3, atol=0.01)


def _u(explore, exploit=0.5, uniform=0.5, tries=(0.5, 0.5, 0.5)):
    u = np.zeros((1, U_TRIES + 3))
    u[0, U_EXPLORE], u[0, U_EXPLOIT], u[0, U_UNIFORM] = explore, exploit, uniform
    u[0, U_TRIES:] = tries
    return u


def _select(u, improved, q=None, epsilon=0.3):
    q = np.array([[0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 0.0]]) if q is None else q
    legal = np.ones((1, 8), dtype=bool)
    return select_actions(
        q, u, np.array([epsilon]), np.array([0.01]), np.array([improved]), HEURISTIC, legal, np.array([3])
    )[0]


def test_alg3_exploits_with_boltzmann_when_p_exceeds_epsilon():
    assert _select(_u(explore=0.9), improved=True) == 3  # cold Boltzmann: the best action


def test_alg3_explores_with_alg2_when_p_is_below_epsilon():
    assert _select(_u(explore=0.1, tries=(0.5, 0.5, 0.5)), improved=True) == 0  # heuristic middle: up


def test_epsilon_greedy_explores_uniformly_over_all_eight():
    assert _select(_u(explore=0.1, uniform=0.99), improved=False) == 7
    assert _select(_u(explore=0.9), improved=False) == 3


@pytest.mark.parametrize(
    ("schedule", "episode", "expected"),
    [
        ("harmonic", 1, 0.6),
        ("harmonic", 4, 0.15),
        ("factorial", 1, 0.6),
        ("factorial", 4, 0.6 / 24),
        ("constant", 9, 0.6),
    ],
)
def test_epsilon_schedules(schedule, episode, expected):
    assert epsilon_at(episode, 0.6, schedule) == pytest.approx(expected)


def test_temperature_anneals_geometrically_to_its_floor():
    assert temperature_at(1, 2.0, 0.5, 0.1) == 2.0
    assert temperature_at(3, 2.0, 0.5, 0.1) == 0.5
    assert temperature_at(50, 2.0, 0.5, 0.1) == 0.1
    assert math.isclose(temperature_at(2, 2.0, 0.9, 0.1), 1.8)


# -- the anneal schedules (the default protocol): their corners ----------------------------


@pytest.mark.parametrize(
    ("n", "start", "end", "expected"),
    [(10_000, 0.4, 0.8, (4000, 8000)), (10, 0.0, 1.0, (0, 10)), (7, 0.5, 0.5, (4, 4)), (3, 1.0, 1.0, (3, 3))],
)
def test_anneal_phases_in_episodes(n, start, end, expected):
    assert anneal_phases(n, start, end) == expected


@pytest.mark.parametrize(
    ("episode", "expected"),
    [
        (1, 1.0),  # the first episode explores fully
        (4000, 1.0),  # the last of the explore phase
        (4001, 1.0 - 1 / 4000),  # the first step down
        (6000, 0.5),  # halfway through the anneal phase
        (8000, 0.0),  # the anneal phase ends at the floor
        (8001, 0.0),  # the greedy tail
        (10_000, 0.0),  # the last episode
    ],
)
def test_anneal_epsilon_at_its_corners(episode, expected):
    phases = anneal_phases(10_000, 0.4, 0.8)
    assert epsilon_at(episode, 1.0, "anneal", 0.0, phases=phases) == pytest.approx(expected, abs=1e-15)


def test_anneal_epsilon_falls_to_its_floor_not_below():
    phases = anneal_phases(100, 0.2, 0.6)
    values = [epsilon_at(i, 0.8, "anneal", 0.1, phases=phases) for i in range(1, 101)]
    assert values[0] == 0.8 and values[-1] == 0.1 and min(values) == 0.1
    assert all(a >= b for a, b in zip(values, values[1:]))  # never rises


def test_an_anneal_phase_of_no_length_steps_straight_to_the_floor():
    phases = anneal_phases(10, 0.5, 0.5)
    assert [epsilon_at(i, 1.0, "anneal", 0.0, phases=phases) for i in (5, 6)] == [1.0, 0.0]


def test_anneal_temperature_is_geometric_over_the_same_phase():
    phases = anneal_phases(100, 0.4, 0.8)
    assert temperature_at(40, 2.0, 0.9, 0.05, "anneal", phases) == 2.0
    assert temperature_at(60, 2.0, 0.9, 0.05, "anneal", phases) == pytest.approx(math.sqrt(2.0 * 0.05))
    assert temperature_at(80, 2.0, 0.9, 0.05, "anneal", phases) == pytest.approx(0.05)
    assert temperature_at(100, 2.0, 0.9, 0.05, "anneal", phases) == 0.05
    assert temperature_at(50, 0.01, 0.9, 0.05, "anneal", phases) == 0.05  # a start below the floor


def test_the_schedules_arrays_follow_the_configuration():
    from iqlsim.planner.config import PlannerConfig
    from iqlsim.planner.selection import schedules

    config = PlannerConfig(max_episodes=10)
    epsilon, tau = schedules(config)
    assert epsilon.tolist() == [epsilon_at(i, 1.0, "anneal", 0.0, phases=(4, 8)) for i in range(1, 11)]
    assert tau[0] == 2.0 and tau[-1] == 0.05 and epsilon.shape == tau.shape == (10,)
