"""``iqlsim sweep SPEC.yaml --out DIR``: a sweep file's runs on a process pool or a Dask cluster,
each committed to the run store as it finishes; ``iqlsim sweep report DIR`` writes the report
from the store (docs/sweeps.md)."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from iqlsim.errors import UsageError

if TYPE_CHECKING:
    from iqlsim.sweep.store import RunStore

REPORT = "report"
MAX_JOBS = 256
EXIT_FAILED_RUNS = 1
"""Exit code of a sweep that finished but recorded failed runs (their errors are in the report)."""
EXIT_INTERRUPTED = 130
REPORT_FILES = ("report.md", "results.csv", "suboptimality.png", "suboptimality.svg")
"""What :func:`write_report` writes: checked before any work (a pipe there is refused at once)."""


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM stops a sweep as Ctrl-C does: what finished is in the store, the workers end."""

    def handler(signum, frame):  # noqa: ARG001 - signal's signature
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if not 1 <= value <= MAX_JOBS:
        raise argparse.ArgumentTypeError(f"expected 1 to {MAX_JOBS}, got {value}")
    return value


def write_report(store: RunStore, out: Path, command: str) -> Path:
    """report.md, results.csv and the figures, from what the store holds now (every row checked
    first: a damaged store is refused in one line, :meth:`RunStore.checked`)."""
    from iqlsim.io import encode_figure, figure_files, write_files_atomic
    from iqlsim.sweep.summary import results_csv, suboptimality, suboptimality_figure, summary_report

    spec = store.meta("spec")
    scan = store.checked()  # one snapshot: the counts, records and failures agree
    records = scan.records
    files: dict[str, bytes] = {}
    if any(suboptimality(r) is not None for r in records):
        files.update(figure_files("suboptimality.png", encode_figure(suboptimality_figure(records))))
    files["results.csv"] = results_csv(records).encode("utf-8")
    figures = [name for name in files if name.endswith(".png")]
    text = summary_report(
        records, scan.counts, scan.failures, spec["name"], command, figures, spec.get("description") or ""
    )
    files["report.md"] = text.encode("utf-8")  # last: a report never names files not yet there
    write_files_atomic(out, files)  # one set: never a new CSV beside an old report
    return out / "report.md"


def run_report(args: argparse.Namespace) -> int:
    from iqlsim.io import check_out_dir, check_outputs
    from iqlsim.sweep.store import RunStore

    if args.target is None:
        raise UsageError("give the sweep's folder: iqlsim sweep report DIR")
    out = check_out_dir(args.out or args.target)
    check_outputs(out, REPORT_FILES)
    store = RunStore.open(args.target, read_only=True)
    try:
        command = store.meta("command")
        path = write_report(
            store, out, command if isinstance(command, str) else f"iqlsim sweep ... --out {args.target}"
        )
        counts = store.counts()
    finally:
        store.close()
    print(
        f"wrote {path}, results.csv ({counts['complete']} complete, {counts['failed']} failed, {counts['pending']} pending)"
    )
    return 0


def run(args: argparse.Namespace) -> int:
    from iqlsim.io import check_out_dir, check_outputs
    from iqlsim.sweep.spec import expand, load_spec

    if args.spec == REPORT:
        return run_report(args)
    if args.target is not None:
        raise UsageError(f"unexpected argument {args.target!r}: the sweep's folder is --out DIR")
    if args.out is None:
        raise UsageError("--out DIR is required: the folder of the sweep's run store and report")
    if args.retry_failed and not args.resume:
        raise UsageError("--retry-failed runs a sweep's failed runs again: add --resume")
    if args.workers is not None and args.scheduler is None:
        raise UsageError(
            "--workers is the size of a local Dask cluster: add --scheduler local (or use --jobs)"
        )
    if args.scheduler is not None and args.jobs is not None:
        raise UsageError(
            "--jobs is the local process pool's size; with --scheduler, the cluster's workers run"
        )
    out = check_out_dir(args.out)
    check_outputs(out, REPORT_FILES)
    spec = load_spec(args.spec)
    tasks = expand(spec)
    canonical = spec.canonical()
    _check_resume(args, out)  # before the lock, which makes the folder
    with _locked(out):
        return _open_and_sweep(args, out, spec, tasks, canonical)


LOCK_FILE = ".sweep.lock"


def _open_lock(path: Path) -> int:
    """The lock file's descriptor, locked: never through a symbolic link (O_NOFOLLOW), never a
    pipe or a device (opened without waiting, then refused), and the file that is at ``path``
    once it is locked (a sweep that just ended removes its lock: lock the new one)."""
    import errno
    import fcntl
    import stat

    from iqlsim.worlds.inputs import file_kind

    flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC | getattr(os, "O_NOCTTY", 0)
    fix = "remove it; a sweep takes its lock only in a regular file of its own in --out"
    for _ in range(100):
        try:
            fd = os.open(path, flags, 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise UsageError(f"{path}: is a symbolic link, not a sweep's lock file ({fix})") from None
            raise UsageError(
                f"{path}: cannot be opened ({exc.strerror or exc}): check --out's permissions"
            ) from None
        try:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode):
                raise UsageError(f"{path}: is {file_kind(info.st_mode)}, not a sweep's lock file ({fix})")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise UsageError(
                    f"--out {path.parent}: another sweep is running in this folder (wait for it, or stop it)"
                ) from None
            with contextlib.suppress(FileNotFoundError):
                now = os.lstat(path)
                if (now.st_dev, now.st_ino) == (info.st_dev, info.st_ino):
                    return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)  # removed or replaced while we locked it: lock what is there now
    raise UsageError(f"--out {path.parent}: its lock file keeps changing: is another sweep starting there?")


@contextlib.contextmanager
def _locked(out: Path):
    """One sweep at a time in a folder: a second one (a second --resume, say) would run the
    same pending runs again. The lock file is removed as the sweep ends, and a folder this call
    made is removed too if nothing was put in it (a sweep refused before its store was made)."""
    made = not os.path.lexists(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(
            f"--out {out}: cannot be made ({exc.strerror or exc}): choose another --out"
        ) from None
    path = out / LOCK_FILE
    try:
        fd = _open_lock(path)
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                now, mine = os.lstat(path), os.fstat(fd)
                if (now.st_dev, now.st_ino) == (mine.st_dev, mine.st_ino):
                    path.unlink()  # while it is held: whoever opens the path next makes a new one
            os.close(fd)  # (closing unlocks)
    finally:
        if made:
            with contextlib.suppress(OSError):
                out.rmdir()  # only if empty


def _check_resume(args, out: Path) -> bool:
    from iqlsim.sweep.store import STORE_FILE, check_store_files, store_path

    exists = os.path.lexists(store_path(out))
    if exists:
        check_store_files(store_path(out))  # a link or a pipe named runs.sqlite is no sweep
    if exists and not args.resume:
        raise UsageError(
            f"--out {out} already holds a sweep ({STORE_FILE}): add --resume to continue it, or choose another --out"
        )
    if args.resume and not exists:
        raise UsageError(
            f"--resume: there is no sweep in {out} to continue (leave out --resume to start one)"
        )
    return exists


def _open_and_sweep(args, out: Path, spec, tasks, canonical) -> int:
    from iqlsim.sweep import engine
    from iqlsim.sweep.store import RunStore

    exists = _check_resume(args, out)  # again, now that no other sweep can start here
    with contextlib.ExitStack() as stack:
        store = None
        if exists:
            store = RunStore.open(out)
            stack.callback(store.close)
            _repair(store, tasks, store.check_same(canonical, tasks))
        client = None
        wanted = ("pending", "failed") if args.retry_failed else ("pending",)
        if args.scheduler is not None and (store is None or store.keys(*wanted)):
            # Before a new store is made: a scheduler that cannot be reached leaves nothing behind,
            # and the same command runs once it can be.
            client = stack.enter_context(engine.dask_client(args.scheduler, args.workers))
        if store is None:
            store = RunStore.create(out, canonical, tasks)
            stack.callback(store.close)
            store.set_meta("command", _command(args))
        return _sweep(args, out, store, tasks, client)


def _repair(store: RunStore, tasks, rows: list[int]) -> None:
    """A resumed store's damaged and missing runs (``rows``: those whose definition is damaged)
    made pending, to be run again, and said in one line."""
    scan = store.scan()
    problem = "; ".join(
        filter(
            None,
            [scan.problem(), rows and f"run(s) {', '.join(map(str, rows[:5]))} have a damaged definition"],
        )
    )
    if problem:
        made = store.repair(scan, tasks, rows)
        print(f"iqlsim sweep: {store.path}: {problem}: running {made} run(s) again", file=sys.stderr)


def _command(args: argparse.Namespace) -> str:
    import shlex

    return "iqlsim " + " ".join(shlex.quote(a) for a in args.argv if a != "--resume")


def _sweep(args: argparse.Namespace, out: Path, store: RunStore, tasks, client=None) -> int:
    from tqdm import tqdm

    from iqlsim.progress import LINE_INTERVAL_S, progress_mode
    from iqlsim.sweep import engine

    wanted = {"pending", "failed"} if args.retry_failed else {"pending"}
    todo_keys = store.keys(*wanted)
    todo = [t for t in tasks if t.key in todo_keys]
    counts = store.counts()
    mode = progress_mode(args.quiet, sys.stderr)
    bar = tqdm(
        total=len(tasks),
        initial=len(tasks) - len(todo),
        desc="iqlsim sweep",
        unit="run",
        disable=mode != "bar",
        dynamic_ncols=True,
    )
    failed = counts["failed"] if not args.retry_failed else 0
    done = len(tasks) - len(todo)
    started = last_line = time.monotonic()

    def on_outcome(task, outcome, attempts):
        nonlocal failed, done, last_line
        if store.record(outcome, attempts):
            done += 1
            failed += not outcome.ok
        bar.update()
        bar.set_postfix(failed=failed, left=len(tasks) - done, refresh=False)
        if mode == "lines" and (time.monotonic() - last_line >= LINE_INTERVAL_S or done == len(tasks)):
            last_line = time.monotonic()
            ran, elapsed = done - (len(tasks) - len(todo)), time.monotonic() - started
            rate = ran / elapsed if elapsed > 0 else 0.0
            eta = f", about {(len(tasks) - done) / rate:.0f} s left" if rate > 0 and done < len(tasks) else ""
            print(
                f"iqlsim sweep: {done}/{len(tasks)} runs, {failed} failed, {len(tasks) - done} left, "
                f"{rate:.2f} runs/s{eta}",
                file=sys.stderr,
                flush=True,
            )

    try:
        with _sigterm_as_interrupt():
            if not todo:
                pass
            elif client is not None:
                link = client.dashboard_link  # '' where the scheduler serves no HTTP
                if link and not args.quiet:
                    tqdm.write(f"iqlsim sweep: Dask dashboard at {link}", file=sys.stderr)
                engine.run_on_dask(todo, on_outcome, client)
            else:
                # Always worker processes, one even: a run that crashes its process is retried, not fatal.
                engine.run_in_pool(todo, on_outcome, min(args.jobs or os.cpu_count() or 1, len(todo)))
    except KeyboardInterrupt:
        bar.close()
        counts = store.counts()
        print(
            f"iqlsim sweep: stopped; {counts['complete']} of {len(tasks)} runs are in {store.path} "
            f"('iqlsim sweep {args.spec} --out {out} --resume' continues)",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    bar.close()
    report = write_report(store, out, store.meta("command") or _command(args))
    counts = store.counts()
    elapsed = time.monotonic() - started
    print(
        f"wrote {report}, results.csv: {counts['complete']} of {len(tasks)} runs complete, {counts['failed']} failed "
        f"({len(todo)} {'run' if len(todo) == 1 else 'runs'} made by this call in {elapsed:.0f} s)"
    )
    if counts["failed"]:
        print(
            f"iqlsim sweep: {counts['failed']} run(s) failed; their errors are in {report} ('--resume "
            "--retry-failed' runs them again)",
            file=sys.stderr,
        )
        return EXIT_FAILED_RUNS
    return 0


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "sweep",
        help="run a sweep file's maps x planners x protocols x seeds x robots on a process pool or a Dask "
        "cluster into a run store that loses nothing; 'sweep report DIR' writes its report",
        description="iqlsim sweep SPEC.yaml --out DIR [--resume] [--scheduler ADDRESS|local [--workers N]]\n"
        "iqlsim sweep report DIR [--out DIR2]\n\nThe sweep file's format: docs/sweeps.md.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "spec", metavar="SPEC.yaml|report", help="the sweep file, or 'report' to write a report"
    )
    parser.add_argument("target", nargs="?", metavar="DIR", help="with 'report': the sweep's folder")
    parser.add_argument(
        "--out", help="the sweep's folder: its run store (runs.sqlite), report.md, results.csv"
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue the sweep in --out: run only what is missing"
    )
    parser.add_argument(
        "--retry-failed", action="store_true", help="with --resume: run the failed runs again as well"
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS|local",
        help="send the runs to the Dask scheduler at ADDRESS (tcp://host:8786), or start a LocalCluster on "
        "127.0.0.1 with 'local'; without it, a local process pool (needs the 'sweep' extra)",
    )
    parser.add_argument(
        "--workers", type=_positive, help="with --scheduler local: worker processes (default 1)"
    )
    parser.add_argument(
        "--jobs",
        type=_positive,
        help="without --scheduler: worker processes of the local pool (default: all cores)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.set_defaults(func=run)
