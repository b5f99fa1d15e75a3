"""One run of a sweep, as a pure function of its :class:`~iqlsim.sweep.spec.RunTask`: plan, then
drive the plan with each robot. Whatever process runs it (this one, a pool worker, a Dask
worker on another machine) returns the same record, bit for bit: the task carries its world and
robots, and the record holds nothing about where or when it ran, or on what (the :class:`Outcome`
does)."""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import json
import os
import platform
import socket
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from iqlsim.sweep.spec import RunTask

MAX_ERROR_CHARS = 4000
SOURCES = {
    "iqlsim": ("*.py",),
    "iqlsim.commands": ("*.py",),
    "iqlsim.sweep": ("*.py",),
    "iqlsim.core": ("*.py",),
    "iqlsim.sim": ("*.py", "assets/*.urdf", "robots/*.yaml"),
    "iqlsim.planner": ("*.py",),
    "iqlsim.worlds": ("*.py", "*.yaml"),
}
"""iqlsim's files by package: pyproject.toml's ``packages`` and ``package-data``, what a wheel installs."""
LIBRARIES = ("numpy", "numba", "pybullet")
"""Besides iqlsim and Python, what a run's numbers are computed with."""


@dataclass(frozen=True)
class Outcome:
    """What came back from running a task: its record, or the error it raised."""

    key: str
    record: str | None  # the record as JSON text (:func:`record_json`), made where the run ran
    error: str | None
    seconds: float
    worker: str
    software: tuple[tuple[str, str], ...] = ()  # :func:`software` where it ran, () if it never ran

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
        record["physics"] = {
            robot.robot: simulate_run(drive, result, robot, task.replan, task.config)
            for robot, drive in task.drives
        }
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
        record, error = record_json(runner(task)), None
    except Exception as exc:  # noqa: BLE001 - every failure of a run is recorded, not raised
        record, error = None, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"[-MAX_ERROR_CHARS:]
    seconds = time.perf_counter() - started
    return Outcome(task.key, record, error, seconds, worker, tuple(software().items()))


def software(fresh: bool = False) -> dict[str, str]:
    """What computes a run besides its task, as this process has it: iqlsim's version, a digest
    of its files (a checkout's version stays the same from commit to commit; the digest does not),
    Python's version and the libraries' (:data:`LIBRARIES`). Machines that differ here may store
    results no other machine reproduces, so a Dask sweep refuses a worker that differs from it.

    The files are hashed once a process (the first hash is the closest to the code it imported),
    or again with ``fresh``: the client's reference is what is installed now."""
    import iqlsim

    if fresh:
        _source_digest.cache_clear()
    return {"iqlsim": iqlsim.__version__, "iqlsim source": _source_digest(), **_environment()}


@functools.lru_cache(maxsize=1)
def _source_digest() -> str:
    """SHA-256 of :data:`SOURCES` by package and relative path, so that a wheel and a checkout of
    the same commit agree (the checkout keeps ``sim/``, ``planner/``, ``worlds/`` at its top)."""
    digest = hashlib.sha256()
    for package, patterns in SOURCES.items():
        spec = importlib.util.find_spec(package)
        for folder in map(Path, (spec.submodule_search_locations or []) if spec else []):
            for path in sorted({path for pattern in patterns for path in folder.glob(pattern)}):
                name = f"{package}:{path.relative_to(folder).as_posix()}"
                digest.update(name.encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()[:12]


@functools.lru_cache(maxsize=1)
def _environment() -> dict[str, str]:
    found = {"python": ".".join(platform.python_version_tuple()[:2])}
    for name in LIBRARIES:
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def record_json(record: dict[str, Any]) -> str:
    """A record as the store keeps it: sorted keys, no spaces, and no NaN or infinity (JSON has
    none: a run that produced one fails with this ValueError rather than the sweep)."""
    return json.dumps(record, sort_keys=True, separators=(",", ":"), allow_nan=False)
