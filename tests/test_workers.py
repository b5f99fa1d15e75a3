"""``iqlsim.core.workers``: the one retry loop of every pool (compare's training and physics, the
sweep's pool engine). A worker that dies loses nothing that finished, a run in flight beside it
is run again alone and not blamed, a run is given up after MAX_DEATHS deaths running alone, and
its attempts count every execution."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from iqlsim.core.workers import MAX_DEATHS, WorkerLost, map_in_workers, run_in_workers


def _run(item: tuple[int, str, str]) -> int:
    """``value * value``, after doing to its worker what ``how`` says; each execution is one line in
    ``folder/runs-<value>``, so the test can count them apart from the loop."""
    value, how, folder = item
    executions = Path(folder) / f"runs-{value}"
    with executions.open("a") as log:
        log.write("run\n")
    first = len(executions.read_text().splitlines()) == 1
    if how == "always" or (how == "once" and first):
        os.kill(os.getpid(), signal.SIGKILL)  # as the out-of-memory killer would
    if how == "blocks first" and first:
        time.sleep(30)  # still running when its partner kills the pool (which ends this worker)
    if how == "raises":
        raise ValueError(f"item {value} raised")
    return value * value


def _executions(folder: Path, value: int) -> int:
    return len((folder / f"runs-{value}").read_text().splitlines())


def _counted(folder: Path, results: dict[int, tuple[int, int]]) -> bool:
    """Every attempt reported is one sending to a worker: each ran at least once and at most as
    often (one sent to a worker that died before it started counts, unrun)."""
    return all(1 <= _executions(folder, index) <= attempts for index, (_, attempts) in results.items())


def _loop(items, jobs):
    """Run ``items`` by run_in_workers; what came back, and what was given up."""
    results: dict[int, tuple[int, int]] = {}
    lost: list[tuple[int, int, int]] = []

    def on_result(index, result, attempts):
        assert index not in results, f"item {index} reported twice"
        results[index] = (result, attempts)

    run_in_workers(_run, items, jobs, on_result, lambda *given_up: lost.append(given_up))
    return results, lost


def test_a_run_that_always_kills_its_worker_is_given_up_after_max_deaths_alone(tmp_path):
    folder = str(tmp_path)
    items = [(0, "blocks first", folder), (1, "always", folder), (2, "ok", folder), (3, "ok", folder)]
    results, lost = _loop(items, jobs=2)
    # Its first death, beside item 0, counts against no one; then MAX_DEATHS alone.
    assert lost == [(1, MAX_DEATHS, 1 + MAX_DEATHS)]
    assert _executions(tmp_path, 1) == 1 + MAX_DEATHS
    # Item 0 was in flight when the pool broke: run again alone, and its result kept, not blamed.
    assert results == {0: (0, 2), 2: (4, 1), 3: (9, 1)}
    assert _counted(tmp_path, results)


def test_a_run_killed_once_is_run_again_and_each_attempt_counted(tmp_path):
    folder = str(tmp_path)
    items = [(0, "once", folder), (1, "ok", folder), (2, "ok", folder)]
    results, lost = _loop(items, jobs=2)
    assert lost == []
    assert {index: result for index, (result, _) in results.items()} == {0: 0, 1: 1, 2: 4}
    assert results[0][1] == _executions(tmp_path, 0) == 2
    # Item 1 may have finished before the pool broke (1 attempt) or not (2): either way, counted.
    assert _counted(tmp_path, results)


def test_map_in_workers_raises_worker_lost_for_a_given_up_item_or_records_it(tmp_path):
    items = [(0, "ok", str(tmp_path)), (5, "always", str(tmp_path))]
    with pytest.raises(WorkerLost) as caught:
        map_in_workers(_run, items, 1)
    lost = caught.value
    assert (lost.index, lost.deaths, lost.finished, lost.total) == (1, MAX_DEATHS, 1, 2)
    assert f"died {MAX_DEATHS} times running alone" in str(lost)
    arrived = []
    recorded = map_in_workers(
        _run, items, 2, on_result=lambda i, r: arrived.append(i), on_lost=lambda i: f"lost {i}"
    )
    assert recorded == [0, "lost 1"] and sorted(arrived) == [0, 1]


def test_an_exception_of_the_function_is_raised_here_and_not_retried(tmp_path):
    with pytest.raises(ValueError, match="item 7 raised"):
        map_in_workers(_run, [(7, "raises", str(tmp_path))], 2)
    assert _executions(tmp_path, 7) == 1
