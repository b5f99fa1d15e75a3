"""The oracle measure (planner/oracle.py): when a run's greedy path reached its own exact optimum
and stayed, on synthetic return sequences whose answer is known, and on real runs."""

import dataclasses

import numpy as np
import pytest
from helpers import CORNER, SMALL

from iqlsim.planner.oracle import CURVE_POINTS, curve_episodes, first_episode_staying, oracle
from iqlsim.planner.plan import plan
from iqlsim.planner.protocols import protocol_config

OPTIMUM = 50.0  # V*(start) of the synthetic runs; 1% of it is 0.5


def _oracle(returns, steps=None):
    steps = [10] * len(returns) if steps is None else steps
    return oracle(returns, steps, OPTIMUM, 0.01)


def test_reached_then_lost_counts_from_the_last_arrival():
    # within 1% at episode 2, lost at 4 (a path 2% short), back from 5 to the end
    result = _oracle([40.0, 49.9, 50.0, 49.0, 49.8, 50.0])
    assert result.episodes_to_optimal == 5 and result.moves_to_optimal == 50
    assert result.episodes_to_exact_optimal == 6  # exactly the optimum only at the last
    assert result.reached_optimal and result.reached_exact_optimal


def test_reached_at_the_last_episode_counts():
    result = _oracle([10.0, 20.0, None, 49.6])
    assert result.episodes_to_optimal == 4 and result.moves_to_optimal == 40
    assert result.episodes_to_exact_optimal is None and not result.reached_exact_optimal


def test_reached_and_lost_at_the_end_is_never():
    result = _oracle([50.0, 50.0, 50.0, 48.0])
    assert result.episodes_to_optimal is None and result.moves_to_optimal is None
    assert not result.reached_optimal and result.final_relative_regret == pytest.approx(0.04)


def test_never_reached_and_a_failing_path_has_no_regret():
    result = _oracle([None, 30.0, None])
    assert result.episodes_to_optimal is None and result.episodes_to_exact_optimal is None
    assert result.final_relative_regret is None and result.curve_relative_regret[-1] is None


def test_optimal_from_the_first_episode():
    result = _oracle([50.0] * 7, steps=[3, 1, 4, 1, 5, 9, 2])
    assert result.episodes_to_optimal == result.episodes_to_exact_optimal == 1
    assert result.moves_to_optimal == 3 and result.final_relative_regret == 0.0


def test_the_tolerance_is_a_share_of_the_optimum_and_inclusive():
    assert _oracle([49.5]).reached_optimal  # exactly 1% short
    assert not _oracle([49.49]).reached_optimal
    assert oracle([-10.1], [1], -10.0, 0.01).reached_optimal  # a negative optimum: |V*| scales


@pytest.mark.parametrize(
    ("within", "expected"),
    [([], None), ([True], 1), ([False], None), ([False, True, True], 2), ([True, False, True], 3)],
)
def test_first_episode_staying(within, expected):
    assert first_episode_staying(np.array(within, dtype=bool)) == expected


@pytest.mark.parametrize("n", [1, 5, 199, 200, 201, 10_000, 80_000])
def test_the_kept_curve_has_the_first_and_last_episode_and_at_most_its_points(n):
    episodes = curve_episodes(n)
    assert episodes[0] == 1 and episodes[-1] == n and len(episodes) <= CURVE_POINTS
    assert np.all(np.diff(episodes) > 0)


def test_a_real_run_records_its_oracle_consistently():
    config = protocol_config("anneal", max_episodes=300)
    result = plan(SMALL, "cql", 0, config)
    judged = result.oracle
    assert judged["reached_optimal"] and result.converged
    first = judged["episodes_to_optimal"]
    assert result.episodes == first
    assert judged["moves_to_optimal"] == sum(result.steps_per_episode[:first])
    # after that episode every kept point of the curve is within 1%; the final path is optimal
    curve = judged["curve"]
    after = [r for e, r in zip(curve["episodes"], curve["relative_regret"]) if e >= first]
    assert after and all(r is not None and r <= 0.01 for r in after)
    assert result.regret["optimal"] and judged["final_relative_regret"] == pytest.approx(
        result.regret["relative_regret"], abs=1e-12
    )


def test_the_kernel_and_the_plain_loop_record_the_same_greedy_returns():
    from iqlsim.planner.model import build_model
    from iqlsim.planner.train import RunSpec, train_batch
    from iqlsim.planner.train_loop import train_one

    for protocol, algo in (("anneal", "iql"), ("paper", "sarsa"), ("settled", "cql")):
        config = dataclasses.replace(protocol_config(protocol), max_episodes=60, state="cell_heading")
        spec = RunSpec(build_model(CORNER, config), algo, 2)
        kernel = train_batch([spec])[0]
        assert kernel == train_one(spec)  # greedy_returns included, bit for bit
        assert len(kernel.greedy_returns) == kernel.episodes_trained
