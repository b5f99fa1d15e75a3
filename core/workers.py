"""Worker processes that never outlive the command, and a lost one that loses no work.

Every process pool of iqlsim (``compare``'s training and physics, ``sweep``'s pool engine) starts
its workers with :func:`worker_signals`: a worker leaves Ctrl-C and SIGTERM to the command
(which ends the workers itself, :func:`shutdown`), and dies with it even when the command is
killed outright (Linux's PR_SET_PDEATHSIG, else a thread watching the parent), so a worker never
runs on as an orphan holding the caller's pipes.

:func:`run_in_workers` is the one loop that runs a pure function over items in such a pool, for
``compare`` (through :func:`map_in_workers`) and for the sweep (``iqlsim.sweep.engine``). A
worker that dies (``kill -9``, the out-of-memory killer, a crash in native code) breaks the pool;
what finished is kept, and the items that were in flight become suspects: each is run again
alone, in a pool of its own, so that a death counts only against the item that was alone when it
happened, and an item that did nothing wrong is not given up for dying beside one that kills its
worker. An item whose worker died :data:`MAX_DEATHS` times running alone is given up. Each
item's attempts are counted: every time it was sent to a worker.
"""

from __future__ import annotations

import ctypes
import os
import signal
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")

MAX_DEATHS = 2
"""An item is given up when its worker died this many times running it alone. The first death,
in the shared pool, counts against no one, so an item that always kills its worker is given up
at its third attempt. Two, because runs are deterministic: one that killed its worker twice by
itself does so again; each retry holds the whole pool to one worker; and a sweep's given-up run
is run again by ``--resume --retry-failed`` (docs/sweeps.md, docs/planner.md)."""
EXIT_WORKER_LOST = 1
"""Exit code of a command that gave up an item whose worker kept dying (docs/planner.md)."""
_PR_SET_PDEATHSIG = 1


class WorkerLost(Exception):
    """Item ``index`` (``what``) killed its worker process ``deaths`` times, each time running
    alone; ``finished`` of ``total`` items had finished. The command line reports it in one
    line, with exit code :data:`EXIT_WORKER_LOST`."""

    def __init__(self, index: int, deaths: int, finished: int, total: int, what: str = ""):
        self.index, self.deaths, self.finished, self.total = index, deaths, finished, total
        self.what = what
        # ``what`` says what the worker was doing, in runs ("training cql seed 1"); without it
        # only map_in_workers' own terms are known: the item's place in its list, and items.
        doing, unit = (what, "runs") if what else (f"of item {index} (counting from 0)", "items")
        super().__init__(
            f"the worker process {doing} died {deaths} times running alone (killed, out of memory or "
            f"crashed), after {finished} of {total} {unit} had finished; nothing was written: free memory "
            "or lower --jobs and run it again"
        )


def worker_signals() -> None:
    """A pool worker's initializer: it leaves Ctrl-C and SIGTERM to the command, which ends the
    workers itself (a terminal's Ctrl-C reaches every process of its group, and the command's own
    SIGTERM handler would otherwise be inherited), and it dies with the command."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent()


def die_with_parent() -> None:
    """End this worker when the command's process dies, even by ``kill -9`` (which leaves it no
    chance to end its workers): Linux's PR_SET_PDEATHSIG, else a thread watching the parent."""
    parent = os.getppid()
    try:
        # The symbols already loaded into this process, libc's among them: no search for the
        # library (ctypes.util.find_library runs ldconfig, in every worker as it starts).
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0 and os.getppid() == parent:
            return
    except (OSError, AttributeError):
        pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def worker_pool(max_workers: int) -> ProcessPoolExecutor:
    """A process pool whose workers start with :func:`worker_signals`; end it with :func:`shutdown`."""
    return ProcessPoolExecutor(max_workers=max_workers, initializer=worker_signals)


def shutdown(pool: ProcessPoolExecutor) -> None:
    """Stop the pool now: cancel what waits and end the workers (a Ctrl-C or SIGTERM must not
    leave them running on, nor wait for their runs to finish)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5)
        if process.is_alive():
            process.kill()


def run_in_workers(
    function: Callable[[T], R],
    items: Sequence[T],
    jobs: int,
    on_result: Callable[[int, R, int], None],
    on_lost: Callable[[int, int, int], None],
) -> None:
    """Run ``function(item)`` for every item in at most ``jobs`` worker processes and pass each
    result here, as it arrives (in any order), to ``on_result(index, result, attempts)``. An item
    given up (its worker died :data:`MAX_DEATHS` times running alone, see the module) goes to
    ``on_lost(index, deaths, attempts)`` instead, which may raise to stop the loop. ``attempts``
    counts every time the item was sent to a worker: 1 unless a worker died while it was in
    flight. ``function`` must be a pure function of its picklable item; an exception it raises is
    raised here."""
    queue = list(reversed(range(len(items))))  # popped from the end: in order
    suspects: list[int] = []
    attempts: dict[int, int] = {}
    deaths: dict[int, int] = {}
    while queue or suspects:
        alone = bool(suspects)
        width = 1 if alone else max(1, min(jobs, len(queue)))
        source = suspects if alone else queue
        pool = worker_pool(width)
        running: dict[Any, int] = {}
        try:
            while source or running:
                while source and len(running) < width:
                    future = pool.submit(function, items[source[-1]])  # raises if the pool broke: kept
                    index = source.pop()
                    attempts[index] = attempts.get(index, 0) + 1
                    running[future] = index
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in finished:
                    result = future.result()  # BrokenProcessPool: handled below, the item still running
                    index = running.pop(future)
                    on_result(index, result, attempts[index])
                if alone and not running:
                    break  # one suspect done: the next gets a pool of its own
        except BrokenProcessPool:
            for future, index in running.items():
                if future.done() and not future.cancelled() and future.exception() is None:
                    on_result(index, future.result(), attempts[index])  # it finished before the break
                elif not alone:
                    suspects.insert(0, index)
                else:
                    deaths[index] = deaths.get(index, 0) + 1
                    if deaths[index] < MAX_DEATHS:
                        suspects.append(index)  # popped next: it runs again alone at once
                    else:
                        on_lost(index, deaths[index], attempts[index])
        finally:
            shutdown(pool)


def map_in_workers(
    function: Callable[[T], R],
    items: Sequence[T],
    jobs: int,
    on_result: Callable[[int, R], None] | None = None,
    on_lost: Callable[[int], R] | None = None,
) -> list[R]:
    """``[function(item) for item in items]`` by :func:`run_in_workers`, each result also passed
    to ``on_result(index, result)`` here as it arrives (in any order). An item given up raises
    :class:`WorkerLost`, unless ``on_lost(index)`` gives its result instead."""
    results: dict[int, R] = {}

    def done(index: int, result: R, attempts: int = 1) -> None:  # attempts: not kept
        results[index] = result
        if on_result is not None:
            on_result(index, result)

    def lost(index: int, deaths: int, attempts: int) -> None:
        if on_lost is None:
            raise WorkerLost(index, deaths, len(results), len(items)) from None
        done(index, on_lost(index))

    run_in_workers(function, items, jobs, done, lost)
    return [results[index] for index in range(len(items))]
