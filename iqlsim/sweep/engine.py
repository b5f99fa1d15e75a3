"""Where a sweep's runs go: this process, a local process pool, or a Dask cluster.

Every engine takes the same tasks and calls ``on_outcome(task, outcome, attempts)`` in this
process as each run comes back, in whatever order they finish; the run store commits it there.
Results do not depend on the engine, the number of workers or the order (each run is a pure
function of its task, :mod:`iqlsim.sweep.task`).

* **pool** (``--jobs N``): at most N runs in flight in the worker pool of
  :func:`iqlsim.core.workers.run_in_workers`, the one retry loop of every pool: a worker that
  dies (killed, out of memory, a crash in native code) breaks the pool, the runs that were in
  flight are run again, each alone, and a run whose worker died
  :data:`~iqlsim.core.workers.MAX_DEATHS` times running alone is recorded as failed.
* **dask** (``--scheduler ADDRESS`` or ``--scheduler local --workers N``): ``client.submit`` of
  :func:`~iqlsim.sweep.task.attempt` with a key derived from the run's definition, consumed with
  ``as_completed``; the scheduler moves a lost worker's runs to another, and when more than
  ``distributed.scheduler.allowed-failures`` workers died running it the run is recorded as failed.
  Before any run is sent every worker is asked what it computes with
  (:func:`~iqlsim.sweep.task.software`), and a worker that differs from this machine is refused;
  each run's outcome says the same of the worker that ran it, for workers that join later.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import importlib.metadata
import json
import logging
import shlex
import urllib.parse
from collections.abc import Callable, Iterator
from typing import Any

from iqlsim.core.workers import run_in_workers  # the one retry loop of every pool
from iqlsim.errors import UsageError
from iqlsim.sweep.spec import RunTask
from iqlsim.sweep.task import Outcome, attempt, run_task, software

LOCAL = "local"
_EVENTS = "all"  # the Dask scheduler's topic of workers arriving and leaving
OnOutcome = Callable[[RunTask, Outcome, int], None]
Runner = Callable[[RunTask], dict[str, Any]]


def _died(task: RunTask, deaths: int, why: str) -> Outcome:
    return Outcome(
        task.key,
        None,
        f"WorkerDied: the worker running it died {deaths} times ({why}); the run was given up",
        0.0,
        "",
    )


def run_here(tasks: list[RunTask], on_outcome: OnOutcome, runner: Runner = run_task) -> None:
    for task in tasks:
        on_outcome(task, attempt(task, runner), 1)


def run_in_pool(tasks: list[RunTask], on_outcome: OnOutcome, jobs: int, runner: Runner = run_task) -> None:
    """At most ``jobs`` runs in flight, through :func:`iqlsim.core.workers.run_in_workers`: a run
    that was in flight when a worker died is run again alone, and one whose worker died
    :data:`~iqlsim.core.workers.MAX_DEATHS` times running alone is stored as failed. ``attempts``
    counts every execution."""

    def stored(index: int, outcome: Outcome, attempts: int) -> None:
        on_outcome(tasks[index], outcome, attempts)

    def given_up(index: int, deaths: int, attempts: int) -> None:
        why = "killed, out of memory or crashed, each time running alone"
        on_outcome(tasks[index], _died(tasks[index], deaths, why), attempts)

    run_in_workers(functools.partial(attempt, runner=runner), tasks, jobs, stored, given_up)


def dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def install_hint() -> str:
    """How this installation of iqlsim gets its ``sweep`` extra: a checkout installed with
    ``pip install -e`` (PEP 610's ``direct_url.json`` says editable) from its folder, anything
    else (a wheel, an index) by name. Every iqlsim on the path is asked: the checkout's own
    ``iqlsim.egg-info``, which the editable install leaves there, says nothing."""
    found = list(importlib.metadata.distributions(name="iqlsim"))
    if not found:  # not installed: run from a checkout
        return "pip install -e '.[sweep]' in the checkout, or pip install 'iqlsim[sweep]'"
    for distribution in found:
        with contextlib.suppress(ValueError, AttributeError, KeyError):  # not PEP 610's
            where = json.loads(distribution.read_text("direct_url.json") or "{}")
            if where.get("dir_info", {}).get("editable"):
                folder = urllib.parse.unquote(urllib.parse.urlparse(where["url"]).path)
                return f"pip install -e {shlex.quote(folder + '[sweep]')}"
    return "pip install 'iqlsim[sweep]'"


def _drop(record: logging.LogRecord) -> bool:
    return False


@contextlib.contextmanager
def _distributed_log_off() -> Iterator[None]:
    """Keep distributed's own log off stderr while the sweep uses the cluster: when the scheduler
    dies, the client logs its failed reconnects with their tracebacks (30-odd lines), while the
    sweep says what happened in one line of its own and keeps what finished (:func:`run_on_dask`).
    distributed logs through the handlers it puts on its ``distributed`` logger."""
    handlers = list(logging.getLogger("distributed").handlers)
    for handler in handlers:
        handler.addFilter(_drop)
    try:
        yield
    finally:
        for handler in handlers:
            handler.removeFilter(_drop)


@contextlib.contextmanager
def dask_client(scheduler: str, workers: int | None) -> Iterator[Any]:
    """A client of the cluster at ``scheduler`` (``tcp://HOST:PORT``), or of a new
    ``LocalCluster`` of ``workers`` single-threaded processes on 127.0.0.1 for ``local``;
    distributed's own log stays off stderr while it lives (:func:`_distributed_log_off`)."""
    if not dask_available():
        raise UsageError(
            f"--scheduler needs Dask: install the sweep extra ({install_hint()}), or leave out "
            "--scheduler to use the local process pool"
        )
    from distributed import Client, LocalCluster

    with _distributed_log_off():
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


def _said(exc: BaseException) -> str:
    """What ``exc`` says, on one line and cut to 200 characters: distributed's messages hold newlines."""
    return " ".join(str(exc).split())[:200]


def _difference(theirs: dict[str, str], ours: dict[str, str]) -> str:
    """What differs between two :func:`~iqlsim.sweep.task.software` answers, '' if nothing."""
    names = [name for name in ours if theirs.get(name) != ours[name]]
    if "iqlsim source" not in theirs:  # no iqlsim there, or it could not say: its version tells why
        names = ["iqlsim"]
    return ", ".join(f"{name} {theirs.get(name, 'missing')} there, {ours[name]} here" for name in names)


def _refusal(worker: str, difference: str) -> str:
    return (
        f"Dask worker {worker} computes with other software than this machine ({difference}): install the "
        "same iqlsim and libraries on every worker (docs/sweeps.md, 'Several machines')"
    )


def check_workers(client: Any, ours: dict[str, str]) -> None:
    """Ask every worker of the cluster what it computes with, and refuse before any run is sent
    if one differs from ``ours``, naming the first: its results would not be this machine's.
    Workers that join later are checked by the outcomes they return (:func:`run_on_dask`)."""

    def probe() -> dict[str, str]:  # sent by value: a worker without iqlsim answers too
        try:
            from iqlsim.sweep.task import software
        except ImportError as exc:
            return {"iqlsim": f"not importable ({exc})"}
        return software()

    try:
        answers = client.run(probe, on_error="return")
    except Exception as exc:  # noqa: BLE001 - the cluster's failure, in the user's terms
        raise UsageError(
            f"the Dask workers could not say which iqlsim they run ({type(exc).__name__}: {_said(exc)}); "
            "no run was sent"
        ) from None
    refused = []
    for worker, theirs in sorted(answers.items()):
        if isinstance(theirs, BaseException):
            theirs = {"iqlsim": f"unknown ({type(theirs).__name__})"}
        difference = _difference(theirs, ours)
        if difference:
            refused.append(_refusal(worker, difference))
    if refused:
        more = f" ({len(refused) - 1} other worker(s) differ too)" if len(refused) > 1 else ""
        raise UsageError(f"{refused[0]}{more}; no run was sent ('--resume' starts the sweep once they match)")


def _count_losses(client: Any) -> collections.Counter:
    """How many times each task was lost with a worker, from the scheduler's ``remove-worker``
    events: the runs the worker had been sent (running, or next in line: the scheduler cannot tell)
    and the results it held that the client had not fetched. Dask sends each to another worker."""
    losses: collections.Counter = collections.Counter()

    def on_event(event: tuple[float, Any]) -> None:  # in the client's event loop, in the stream's order
        message = event[1]
        if isinstance(message, dict) and message.get("action") == "remove-worker":
            for kind in ("processing-tasks", "lost-computed-tasks"):  # the latter since Dask 2024.2.1
                losses.update(message.get(kind) or ())

    client.subscribe_topic(_EVENTS, on_event)
    return losses


def run_on_dask(
    tasks: list[RunTask], on_outcome: OnOutcome, client: Any, runner: Runner = run_task, window: int = 0
) -> None:
    """Submit the runs (at most ``window`` in flight; default 8 a worker thread, at least 64) and
    store each as it completes, with its attempts: one, and one more each time a worker lost it.
    A run the scheduler gave up on after its workers died (``KilledWorker``) is recorded as
    failed; any other loss (the scheduler restarted, the connection dropped) stops the sweep with
    the runs left pending, for ``--resume``. So does a run that comes back from a worker that
    differs from this machine (one that joined after :func:`check_workers`): it is not stored.
    The sweep takes the client's subscription to the scheduler's ``all`` events while it runs."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    ours = software(fresh=True)
    check_workers(client, ours)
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

    losses = _count_losses(client)  # before the first submit: the scheduler reads its stream in order
    try:
        pending = as_completed([submit() for _ in range(min(window, len(queue)))])
        for future in pending:
            task = by_key.pop(future.key)
            try:
                outcome = future.result()
            except KilledWorker as exc:
                deaths = exc.allowed_failures + 1  # the scheduler gives up when deaths exceed it
                outcome = _died(task, deaths, f"KilledWorker: {str(exc)[:200]}")
                attempts = max(deaths, losses[future.key])
            except Exception as exc:  # noqa: BLE001 - lost to the cluster, not to the run: stop
                raise UsageError(
                    f"the Dask cluster lost run {task.position} ({task.label}): {type(exc).__name__}: "
                    f"{_said(exc)}; what finished is stored, '--resume' continues"
                ) from None
            else:
                _check_outcome(outcome, ours)
                attempts = 1 + losses[future.key]  # each loss's event came before the result
            on_outcome(task, outcome, attempts)
            del live[future.key]
            future.release()
            if queue:
                pending.add(submit())
    finally:
        if live:
            client.cancel(list(live.values()))
        with contextlib.suppress(Exception):  # a closed client has no subscription left
            client.unsubscribe_topic(_EVENTS)


def _check_outcome(outcome: Outcome, ours: dict[str, str]) -> None:
    """Refuse a run that came back from a worker that differs from this machine: one that joined
    after :func:`check_workers`, or was restarted (a LocalCluster's nanny restarts a dead worker)
    after iqlsim's files changed."""
    difference = _difference(dict(outcome.software), ours)
    if difference:
        raise UsageError(
            f"{_refusal(outcome.worker, difference)}; it started after the sweep did (it joined, or restarted "
            "after a crash with iqlsim's files changed since) and its run was not stored: what finished is "
            "stored, and '--resume' continues once the workers match"
        )
