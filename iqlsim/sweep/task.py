"""One run of a sweep, as a pure function of its :class:`~iqlsim.sweep.spec.RunTask`: plan, then
drive the plan with each robot. Whatever process runs it (this one, a pool worker, a Dask
worker on another machine) returns the same record, bit for bit: the task carries its world and
robots, and the record holds nothing about where or when it ran (the :class:`Outcome` does)."""

from __future__ import annotations

import json
import os
import socket
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from iqlsim.sweep.spec import RunTask

MAX_ERROR_CHARS = 4000


@dataclass(frozen=True)
class Outcome:
    """What came back from running a task: its record, or the error it raised."""

    key: str
    record: str | None  # the record as JSON text (:func:`record_json`), made where the run ran
    error: str | None
    seconds: float
    worker: str

    @property
    def ok(self) -> bool:
        return self.error is None


def run_task(task: RunTask) -> dict[str, Any]:
    """The run's record: the plan (``results.json``'s run: a :class:`planner.plan.PlanResult`
    dict), what the sweep knows of its problem, and with robots ``physics`` by robot name."""
    from iqlsim.physics import simulate_run
    from iqlsim.planner.plan import PlanRequest, plan_many

    result = plan_many([PlanRequest(task.world, task.algo, task.seed, task.config)])[0].to_dict()
    record = {"key": task.key, "family": task.family, "problem": task.problem, **task.extra, **result}
    if task.drives:
        record["physics"] = {robot.robot: simulate_run(drive, result, robot) for robot, drive in task.drives}
        slow = [name for name, physics in record["physics"].items() if physics.get("failure") == "wall_clock"]
        if slow:
            # A machine limit, not a result: the run is stored as failed, so that '--resume
            # --retry-failed' runs it again (its key leaves the limit out).
            raise WallClockExceeded(
                f"the physics run for {', '.join(slow)} hit the wall-clock limit "
                f"({task.drives[0][0].wall_clock_limit_s:g} s of real time): a limit of the machine, not a "
                "result ('--resume --retry-failed' runs it again, on a machine less loaded)"
            )
    return record


class WallClockExceeded(RuntimeError):
    """A run's physics hit ``wall_clock_limit_s``: the run failed, it has no result."""


def attempt(task: RunTask, runner: Callable[[RunTask], dict[str, Any]] = run_task) -> Outcome:
    """Run ``task`` and catch what it raises: a failing run is recorded with its error, and
    the sweep goes on."""
    worker = f"{socket.gethostname()}:{os.getpid()}"
    started = time.perf_counter()
    try:
        record = record_json(runner(task))
    except Exception as exc:  # noqa: BLE001 - every failure of a run is recorded, not raised
        text = f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"
        return Outcome(task.key, None, text[-MAX_ERROR_CHARS:], time.perf_counter() - started, worker)
    return Outcome(task.key, record, None, time.perf_counter() - started, worker)


def record_json(record: dict[str, Any]) -> str:
    """A record as the store keeps it: sorted keys, no spaces, and no NaN or infinity (JSON has
    none: a run that produced one fails with this ValueError rather than the sweep)."""
    return json.dumps(record, sort_keys=True, separators=(",", ":"), allow_nan=False)
