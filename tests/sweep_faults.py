"""Runners that fail on purpose, for the sweep tests: they wrap the real run and are shipped to
pool and Dask workers (by value, with cloudpickle, for Dask's separately started workers)."""

from __future__ import annotations

import os
import signal
from pathlib import Path

from iqlsim.sweep.task import run_task


def raise_on_seed(seed, task):
    """The real run, except that every run of ``seed`` raises."""
    if task.seed == seed and task.algo != "shortest" and task.algo != "optimal":
        raise RuntimeError(f"injected failure of seed {seed}")
    return run_task(task)


def die_once(marker_dir, seed, task):
    """Kill this worker process the first time a run of ``seed`` starts (as the OOM killer
    would), then run normally: the run must be retried elsewhere and stored once."""
    marker = Path(marker_dir) / f"died-{task.key}"
    if task.seed == seed and task.algo not in ("shortest", "optimal") and not marker.exists():
        marker.write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)


def die_always(seed, task):
    """Kill this worker every time IQL's run of ``seed`` starts: a run that can never finish."""
    if task.seed == seed and task.algo == "iql":
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task)


def not_a_number(task):
    """A run whose record holds NaN (JSON has none)."""
    return {**run_task(task), "bad": float("nan")} if task.algo == "cql" else run_task(task)


def turn_into_another_iqlsim(task):
    """The real run, after which this worker reports another iqlsim version, as a worker that
    joined the sweep late with another installation would."""
    import iqlsim

    record = run_task(task)
    iqlsim.__version__ = "0.0.0+other"
    return record
