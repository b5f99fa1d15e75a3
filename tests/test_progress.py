"""Training progress: the trainer's reports change nothing and say how far a run is; the
command line shows them as a bar, as plain lines or not at all; an unconverged run names the
option that would help."""

import io

import numpy as np
import pytest
from helpers import SMALL, TRAP

import iqlsim.progress as progress
from iqlsim import planner
from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.metrics import path_metrics
from iqlsim.planner.model import build_model
from iqlsim.planner.plan import plan
from iqlsim.planner.protocols import protocol_config
from iqlsim.planner.train import (
    RunSpec,
    TrainProgress,
    train_batch,
    train_run_with_q,
)
from iqlsim.planner.train_loop import train_one_with_q
from iqlsim.progress import (
    BatchProgress,
    CountProgress,
    RunProgress,
    progress_mode,
    unconverged_hint,
    unconverged_reason,
)


class Terminal(io.StringIO):
    """A stream that says it is a terminal, as stderr is in an interactive shell."""

    def isatty(self) -> bool:
        return True


class Clock:
    """A clock the test moves by hand."""

    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def every_refill(monkeypatch):
    """Report at every return of the kernel, and let it return every SHORT_PAUSE steps."""
    monkeypatch.setattr(planner.train, "PROGRESS_INTERVAL_S", 0.0)
    monkeypatch.setattr(planner.train, "PAUSE_STEPS", SHORT_PAUSE)


#: Pauses this short make the test runs pause many times (the default is PAUSE_STEPS).
SHORT_PAUSE = 512


#: One configuration per stop rule (the return rule tracks no path in the kernel).
CONFIGS = {
    "settled": PlannerConfig(max_episodes=60, max_steps=200),
    "paper": protocol_config("paper", max_episodes=80),
    "return": PlannerConfig(stop_rule="return", exploring_starts=0.3, max_episodes=40, max_steps=100),
}


@pytest.mark.parametrize("algo", ["cql", "sarsa", "iql"])
@pytest.mark.parametrize("name", list(CONFIGS))
def test_training_with_progress_is_bit_for_bit_training_without(every_refill, name, algo):
    spec = RunSpec(build_model(TRAP, CONFIGS[name]), algo, seed=3)
    reports: list[TrainProgress] = []
    result, q = train_run_with_q(spec, progress=reports.append)
    without, q_without = train_run_with_q(spec)
    expected, expected_q = train_one_with_q(spec)  # the plain loop, the specification
    assert result == without == expected
    assert np.array_equal(q, q_without) and np.array_equal(q, expected_q)
    assert result.total_steps > SHORT_PAUSE  # a report under way, at least
    assert len(reports) >= 2 and [r.done for r in reports] == [False] * (len(reports) - 1) + [True]


@pytest.mark.parametrize("name", list(CONFIGS))
def test_the_reports_say_how_far_the_run_is(every_refill, name):
    model = build_model(SMALL, CONFIGS[name])
    reports: list[TrainProgress] = []
    result = train_run_with_q(RunSpec(model, "cql", seed=1), progress=reports.append)[0]
    steps = [r.total_steps for r in reports]
    episodes = [r.episodes for r in reports]
    assert steps == sorted(steps) and episodes == sorted(episodes)
    if not model.config.exploring_starts:  # (which the kernel also returns for, between episodes)
        assert all(s % SHORT_PAUSE == 0 for s in steps[:-1])  # pauses only
    last = reports[-1]
    assert (last.episodes, last.total_steps) == (result.episodes_trained, result.total_steps)
    assert last.max_episodes == model.config.max_episodes and last.window == model.config.convergence_window
    if result.path_cells is None:
        assert last.greedy_length_cells is None
    else:
        length = path_metrics(SMALL, model.config, result.path_cells)["length_cells"]
        assert last.greedy_length_cells == pytest.approx(length)
    if result.converged:
        assert last.stable_episodes >= last.window


def test_reports_are_rate_limited_by_the_clock():
    spec = RunSpec(build_model(TRAP, CONFIGS["settled"]), "cql", seed=3)
    reports: list[TrainProgress] = []
    train_run_with_q(spec, progress=reports.append)  # 0.2 s between reports: a quick run has one
    assert len(reports) <= 2 and reports[-1].done


def test_a_batch_reports_each_run_by_its_index_here_and_nothing_from_workers(every_refill):
    model = build_model(TRAP, CONFIGS["paper"])
    specs = [RunSpec(model, algo, seed) for algo in ("cql", "iql") for seed in (0, 1)]
    seen: list[int] = []
    done: list[int] = []
    results = train_batch(
        specs, on_run_done=lambda i, _r: done.append(i), progress=lambda i, _p: seen.append(i)
    )
    assert sorted(set(seen)) == [0, 1, 2, 3] and seen == sorted(seen) and done == [0, 1, 2, 3]
    seen.clear()
    done.clear()
    assert (
        train_batch(specs, lambda i, _r: done.append(i), jobs=2, progress=lambda i, _p: seen.append(i))
        == results
    )
    assert seen == [] and sorted(done) == [0, 1, 2, 3]


def test_plan_passes_progress_through_and_not_for_a_reference(every_refill):
    reports: list[TrainProgress] = []
    config = CONFIGS["paper"]
    assert plan(TRAP, "iql", 2, config, progress=reports.append) == plan(TRAP, "iql", 2, config)
    assert reports and reports[-1].done
    reports.clear()
    plan(TRAP, "shortest", 0, config, progress=reports.append)
    assert reports == []


@pytest.mark.parametrize(
    ("quiet", "stream", "mode"),
    [
        (True, Terminal(), "off"),
        (True, io.StringIO(), "off"),
        (False, Terminal(), "bar"),
        (False, io.StringIO(), "lines"),
    ],
)
def test_a_terminal_gets_a_bar_anything_else_lines(quiet, stream, mode):
    assert progress_mode(quiet, stream) == mode


def _state(episodes, steps, length=17.49, done=False):
    return TrainProgress(episodes, 5000, steps, length, 3, 30, done)


def test_plain_lines_come_every_interval_and_end_with_the_last_report():
    stream, clock = io.StringIO(), Clock()
    with RunProgress("iqlsim plan", "training cql on w", stream=stream, clock=clock) as report:
        report(_state(10, 1024))
        clock.now += progress.LINE_INTERVAL_S
        report(_state(1200, 1_234_567))
        clock.now += 1.0
        report(_state(1300, 1_300_000, length=None))  # too soon: no line
        clock.now += 1.0
        report(_state(1400, 1_400_000, done=True))
    assert stream.getvalue().splitlines() == [
        "iqlsim plan: training cql on w: episode 1,200/5,000, 1,234,567 steps, greedy path 17.49 cells, "
        "unchanged 3 episodes (window 30), 5 s",
        "iqlsim plan: training cql on w: episode 1,400/5,000, 1,400,000 steps, greedy path 17.49 cells, "
        "unchanged 3 episodes (window 30), done, 7 s",
    ]


def test_a_quick_run_prints_no_lines_and_quiet_prints_nothing():
    for quiet, clock_step in ((False, 0.5), (True, 60.0)):
        stream, clock = io.StringIO(), Clock()
        with RunProgress("iqlsim plan", "x", quiet=quiet, stream=stream, clock=clock) as report:
            for i in range(3):
                clock.now += clock_step
                report(_state(i, i * 1024, done=i == 2))
        assert stream.getvalue() == ""
    terminal = Terminal()
    with RunProgress("iqlsim plan", "x", quiet=True, stream=terminal) as report:
        report(_state(1, 1024, done=True))
    assert terminal.getvalue() == ""


def test_a_terminal_gets_a_tqdm_bar_of_episodes():
    terminal = Terminal()
    with RunProgress("iqlsim plan", "training cql on w", stream=terminal) as report:
        report(_state(1200, 1_234_567))
        report(_state(1400, 1_400_000, length=None, done=True))
    text = terminal.getvalue()
    assert "\r" in text and "training cql on w" in text and "1400/5000" in text
    assert "1,400,000 steps, greedy: no path" in text and text.endswith("\n")


def test_a_batch_counts_runs_and_steps_also_without_reports_under_way():
    stream, clock = io.StringIO(), Clock()
    result = train_run_with_q(RunSpec(build_model(SMALL, CONFIGS["paper"]), "cql", 0))[0]
    with BatchProgress("iqlsim compare", 3, lambda i: f"run {i}", stream=stream, clock=clock) as batch:
        batch.run_done(0, result)
        clock.now += progress.LINE_INTERVAL_S
        batch.progress(1, _state(40, 5000))
        batch.run_done(1, result)
        clock.now += progress.LINE_INTERVAL_S
        batch.run_done(2, result)  # from a worker: no report under way
    steps = result.total_steps
    assert stream.getvalue().splitlines() == [
        f"iqlsim compare: training: 1/3 runs done, {steps + 5000:,} steps; run 1: episode 40/5,000, 5,000 "
        "steps, greedy path 17.49 cells, unchanged 3 episodes (window 30), 5 s",
        f"iqlsim compare: training: 3/3 runs done, {3 * steps:,} steps, 10 s",
    ]


def _record(algo="cql", protocol="settled", converged=False, steps=(10, 20, 200), **config):
    return {
        "algo": algo,
        "protocol": protocol,
        "converged": converged,
        "episodes_trained": len(steps),
        "steps_per_episode": list(steps),
        "config": {"max_steps": 200, "max_episodes": len(steps), "episodes_per_move": 200.0, **config},
    }


def test_no_hint_for_a_converged_run_or_a_reference():
    assert unconverged_hint(_record(converged=True)) is None
    assert unconverged_hint(_record(algo="shortest", converged=True)) is None


@pytest.mark.parametrize("algo", ["sarsa", "iql"])
def test_sarsa_and_iql_under_settled_are_told_about_the_paper_protocol(algo):
    hint = unconverged_hint(_record(algo=algo, protocol="settled+max_episodes=50"))
    assert unconverged_reason(_record(algo=algo)) == "unsettled"
    assert f"{algo.upper()} does not settle" in hint and "docs/planner.md" in hint
    assert "--protocol paper" in hint
    assert "--protocols paper" in unconverged_hint(_record(algo=algo), protocol_option="--protocols")
    # Under another protocol, the budget is what to raise.
    assert unconverged_reason(_record(algo=algo, protocol="paper")) == "limit"


def test_mostly_cut_episodes_point_at_the_step_budget():
    hint = unconverged_hint(_record(steps=(200, 200, 31), max_steps=200))
    assert hint.startswith("2 of its 3 episodes were cut at 200 moves")
    assert "--max-steps" in hint and "--steps-per-free-cell" in hint and "--max-episodes" not in hint


def test_the_episode_limit_points_at_the_episode_budget_with_the_resolved_numbers():
    hint = unconverged_hint(_record(steps=(12,) * 1000, episodes_per_move=40.0))
    assert hint.startswith("it stopped at its limit of 1,000 episodes")
    assert "--max-episodes" in hint and "0 (the default, derived from the map)" in hint
    assert "--episodes-per-move (now 40 per move of the route)" in hint


def test_a_capped_budget_points_at_the_cap_not_the_per_move_budget():
    record = _record(steps=(12,) * 1000, episodes_per_move=400.0)
    record["budget"] = {"derived": ["max_steps", "max_episodes"], "capped": True}
    record["config"]["max_derived_episodes"] = 1000
    hint = unconverged_hint(record)
    assert "--max-derived-episodes, now 1,000" in hint and "--episodes-per-move" not in hint


@pytest.mark.parametrize(
    ("algo", "kind"), [("cql+alg3", "unsettled"), ("nnql+alg3+alg4", "unsettled"), ("cql+alg4", "limit")]
)
def test_the_hints_follow_the_learner_table_not_the_name(algo, kind):
    # the ablation's variants with Alg. 3 do not settle under settled, as IQL does not
    record = _record(algo=algo, protocol="settled+max_episodes=50")
    assert unconverged_reason(record) == kind
    if kind == "unsettled":
        assert "Alg. 2 never re-tests the moves away from the goal" in unconverged_hint(record)


def test_a_fixed_budget_run_short_of_its_optimum_says_by_how_much():
    record = _record(algo="iql", protocol="anneal", stop_rule="none", optimum_tolerance=0.005)
    record["oracle"] = {"final_relative_regret": 0.183}
    hint = unconverged_hint(record)
    assert unconverged_reason(record) == "short"
    assert "is 18.3% below its own exact optimum (within 0.5% counts)" in hint and "Alg. 2" in hint


def test_a_counted_phase_prints_a_line_every_interval_and_a_last_one():
    stream, clock = io.StringIO(), Clock()
    with CountProgress(
        "iqlsim compare", "driving (burger)", None, "paths", stream=stream, clock=clock
    ) as phase:
        phase.set(3, 84)
        clock.now += progress.LINE_INTERVAL_S
        phase.update()
        clock.now += 1.0
        phase.update()  # too soon: no line
    assert stream.getvalue().splitlines() == [
        "iqlsim compare: driving (burger): 4/84 paths, 5 s",
        "iqlsim compare: driving (burger): 5/84 paths, done, 6 s",
    ]


def test_a_counted_phase_is_silent_when_quick_or_quiet_and_a_bar_on_a_terminal():
    for quiet, clock_step in ((False, 0.5), (True, 60.0)):
        stream, clock = io.StringIO(), Clock()
        with CountProgress("iqlsim simulate", "driving", None, "s simulated", quiet, stream, clock) as phase:
            for seconds in range(3):
                clock.now += clock_step
                phase.set(seconds)
        assert stream.getvalue() == ""
    terminal = Terminal()
    with CountProgress("iqlsim simulate", "drawing video.mp4", None, "frames", stream=terminal) as phase:
        phase.set(7, 30)
    assert "drawing video.mp4" in terminal.getvalue() and "7/30" in terminal.getvalue()


def test_a_shortfall_is_a_share_of_the_optimum_only_where_that_share_means_something():
    from iqlsim.progress import shortfall

    assert shortfall({"regret": 3.9, "relative_regret": 0.1, "optimum_return": 39.0}) == "10.0%"
    assert shortfall({"regret": 0.02, "relative_regret": 0.0005, "optimum_return": 40.0}) == "0.05%"
    near_zero = shortfall({"regret": 0.4381, "relative_regret": 14.605, "optimum_return": 0.03})
    assert "%" not in near_zero and near_zero.startswith("0.44 (in reward") and "0.03" in near_zero
