"""Where a sweep's runs go: this process, a local process pool, or a Dask cluster.

Every engine takes the same tasks and calls ``on_outcome(task, outcome, attempts)`` in this
process as each run comes back, in whatever order they finish; the run store commits it there.
Results do not depend on the engine, the number of workers or the order (each run is a pure
function of its task, :mod:`iqlsim.sweep.task`).

* **pool** (``--jobs N``): a ``ProcessPoolExecutor`` with at most N runs in flight. A worker
  that dies (killed, out of memory, a crash in native code) breaks the pool: the runs that were
  in flight are tried again in a new pool, and a run whose worker died ``MAX_ATTEMPTS`` times is
  recorded as failed.
* **dask** (``--scheduler ADDRESS`` or ``--scheduler local --workers N``): ``client.submit`` of
  :func:`~iqlsim.sweep.task.attempt` with a key derived from the run's definition, consumed with
  ``as_completed``; the scheduler moves a lost worker's runs to another, and after
  ``distributed.scheduler.allowed-failures`` deaths the run is recorded as failed.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from iqlsim.errors import UsageError
from iqlsim.sweep.spec import RunTask
from iqlsim.sweep.task import Outcome, attempt, run_task
from iqlsim.workers import shutdown as _shutdown  # one mechanism for every pool (iqlsim.workers)
from iqlsim.workers import worker_signals as _worker_signals

MAX_ATTEMPTS = 3
LOCAL = "local"
OnOutcome = Callable[[RunTask, Outcome, int], None]
Runner = Callable[[RunTask], dict[str, Any]]


def _died(task: RunTask, attempts: int, why: str) -> Outcome:
    return Outcome(
        task.key,
        None,
        f"WorkerDied: the worker running it died {attempts} times ({why}); the run was given up",
        0.0,
        "",
    )


def run_here(tasks: list[RunTask], on_outcome: OnOutcome, runner: Runner = run_task) -> None:
    for task in tasks:
        on_outcome(task, attempt(task, runner), 1)


def run_in_pool(tasks: list[RunTask], on_outcome: OnOutcome, jobs: int, runner: Runner = run_task) -> None:
    """At most ``jobs`` runs in flight. When a worker dies the pool breaks and the runs in
    flight become suspects: each is run again alone, so that a death is counted only against
    the run that was alone when it happened, and a run that did nothing wrong is not failed
    for dying beside one that kills its worker."""
    queue = list(reversed(tasks))
    suspects: list[RunTask] = []
    executions: dict[str, int] = {}
    deaths: dict[str, int] = {}
    while queue or suspects:
        alone = bool(suspects)
        width = 1 if alone else jobs
        source = suspects if alone else queue
        pool = ProcessPoolExecutor(max_workers=width, initializer=_worker_signals)
        running: dict[Any, RunTask] = {}
        try:
            while source or running:
                while source and len(running) < width:
                    future = pool.submit(
                        attempt, source[-1], runner
                    )  # raises if the pool broke: keep the task
                    task = source.pop()
                    executions[task.key] = executions.get(task.key, 0) + 1
                    running[future] = task
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    task = running[future]
                    outcome = future.result()  # BrokenProcessPool: handled below, the task still running
                    del running[future]
                    on_outcome(task, outcome, executions[task.key])
                if alone and not running:
                    break  # one suspect done: the next gets a pool of its own
        except BrokenProcessPool:
            for future, task in running.items():
                if future.done() and not future.cancelled() and future.exception() is None:
                    on_outcome(task, future.result(), executions[task.key])  # finished before the break
                    continue
                if not alone:
                    suspects.insert(0, task)
                    continue
                deaths[task.key] = deaths.get(task.key, 0) + 1
                if deaths[task.key] >= MAX_ATTEMPTS:
                    why = "killed, out of memory or crashed, each time running alone"
                    on_outcome(task, _died(task, deaths[task.key], why), executions[task.key])
                else:
                    suspects.append(task)
        finally:
            _shutdown(pool)


def dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


@contextlib.contextmanager
def dask_client(scheduler: str, workers: int | None) -> Iterator[Any]:
    """A client of the cluster at ``scheduler`` (``tcp://HOST:PORT``), or of a new
    ``LocalCluster`` of ``workers`` single-threaded processes on 127.0.0.1 for ``local``."""
    if not dask_available():
        raise UsageError(
            "--scheduler needs Dask: install the sweep extra (pip install -e '.[sweep]'), or leave out "
            "--scheduler to use the local process pool"
        )
    from distributed import Client, LocalCluster

    if scheduler == LOCAL:
        cluster = LocalCluster(
            n_workers=workers or 1,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            # The scheduler serves HTTP (health, and the dashboard if bokeh is installed) even when
            # asked for no dashboard, on :8787 of every interface: keep it on this machine, any port.
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.ERROR,
        )
        try:
            with Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    if workers is not None:
        raise UsageError(
            "--workers starts a local cluster: use it with --scheduler local, not with an address"
        )
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise UsageError(
            f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({exc}): start one with 'dask "
            "scheduler' (docs/sweeps.md), or use --scheduler local"
        ) from None
    try:
        yield client
    finally:
        client.close()


def run_on_dask(
    tasks: list[RunTask], on_outcome: OnOutcome, client: Any, runner: Runner = run_task, window: int = 0
) -> None:
    """Submit the runs (at most ``window`` in flight; default 8 a worker thread, at least 64) and
    store each as it completes. A run the scheduler gave up on after its workers died
    (``KilledWorker``) is recorded as failed; any other loss (the scheduler restarted, the
    connection dropped) stops the sweep with the runs left pending, for ``--resume``."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    if window <= 0:
        threads = sum((client.nthreads() or {}).values()) or 1
        window = max(64, 8 * threads)
    queue = list(reversed(tasks))
    by_key: dict[str, RunTask] = {}
    live: dict[str, Any] = {}  # the submitted futures not yet stored

    def submit() -> Any:
        task = queue.pop()
        future = client.submit(attempt, task, runner, key=f"iqlsim-run-{task.key}", pure=False)
        by_key[future.key] = task
        live[future.key] = future
        return future

    pending = as_completed([submit() for _ in range(min(window, len(queue)))])
    try:
        for future in pending:
            task = by_key.pop(future.key)
            try:
                outcome = future.result()
            except KilledWorker as exc:
                outcome = _died(task, MAX_ATTEMPTS, f"KilledWorker: {str(exc)[:200]}")
            except Exception as exc:  # noqa: BLE001 - lost to the cluster, not to the run: stop
                raise UsageError(
                    f"the Dask cluster lost run {task.position} ({task.label}): {type(exc).__name__}: "
                    f"{str(exc)[:200]}; what finished is stored, '--resume' continues"
                ) from None
            on_outcome(task, outcome, 1)
            del live[future.key]
            future.release()
            if queue:
                pending.add(submit())
    finally:
        if live:
            client.cancel(list(live.values()))
