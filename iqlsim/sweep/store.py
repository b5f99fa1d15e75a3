"""The run store: a sweep's runs in an embedded SQLite database, ``DIR/runs.sqlite``.

One row per run, keyed by the digest of what defines it (:func:`iqlsim.sweep.spec.definition`),
created ``pending`` when the sweep starts and committed ``complete`` (with its record) or
``failed`` (with its error) in a transaction of its own as the run comes back, as Optuna's RDB
storage keeps a study's trials. WAL mode with ``synchronous=FULL``: a finished run survives
Ctrl-C, SIGTERM, ``kill -9`` and a power cut, and readers (``iqlsim sweep report``) read while
the sweep writes. A complete row is never written again, so a run delivered twice (a retried
Dask task) is stored once.

What is read back is checked, never trusted (docs/sweeps.md, "A damaged store"):

- the store's files (``runs.sqlite`` and its ``-wal``, ``-shm`` and ``-journal``) must be regular
  files: a symbolic link or a pipe planted in ``--out`` is refused before SQLite opens anything
  (SQLite would write through a link to the store, and block on a pipe);
- another process's lock is waited for :data:`OPEN_TIMEOUT_S`, then named as the cause;
- a store on a read-only mount is read as it is (``immutable``) or, when it has a log to replay,
  from a private copy;
- a write-ahead log that does not belong to the store (the store reads whole without it) is
  named, with the fix;
- every row is checked before a report or a resume uses it (:meth:`RunStore.scan`): its
  columns, its record (JSON within :mod:`worlds.inputs`' bounds, finite numbers, the fields a
  report reads: :func:`iqlsim.records.record_problem`), and that no run of the sweep is missing.
  ``--resume`` runs a damaged or missing run again; a report refuses a store with one.
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import shutil
import sqlite3
import stat
import tempfile
import time
import urllib.parse
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from iqlsim.errors import UsageError
from iqlsim.records import first_non_finite, record_problem
from iqlsim.sweep.spec import RunTask, definition
from iqlsim.sweep.task import Outcome
from iqlsim.worlds.inputs import InputError, file_kind, load_json, shown

STORE_FILE = "runs.sqlite"
SCHEMA_VERSION = 1
COMPANIONS = ("-wal", "-shm", "-journal")
"""The files SQLite keeps beside a store (its log, the log's index, a rollback journal)."""
OPEN_TIMEOUT_S = 2.0
"""How long opening a store waits for another process's lock before naming it: the sweep's own
writes hold the store for milliseconds, and a report (a reader of a WAL store) never waits."""
WRITE_TIMEOUT_S = 30.0
"""How long storing a finished run waits for another process's lock."""
STATES = ("pending", "complete", "failed")
_SCHEMA = """
CREATE TABLE meta (name TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs (
    key TEXT PRIMARY KEY,
    position INTEGER NOT NULL UNIQUE,
    label TEXT NOT NULL,
    definition TEXT NOT NULL,
    state TEXT NOT NULL CHECK (state IN ('pending', 'complete', 'failed')),
    record TEXT,
    error TEXT,
    attempts INTEGER NOT NULL DEFAULT 0,
    seconds REAL,
    worker TEXT,
    finished REAL
);
"""
_COLUMNS = "key, position, label, definition, state, record, error, attempts, seconds, worker, finished"


class StoreError(UsageError):
    """A run store that cannot be used as asked (missing, from another spec, unreadable)."""


def store_path(out: str | Path) -> Path:
    return Path(out) / STORE_FILE


def store_files(path: Path) -> list[Path]:
    """The store's file and the files SQLite keeps beside it."""
    return [path, *(Path(f"{path}{suffix}") for suffix in COMPANIONS)]


def check_store_files(path: Path) -> None:
    """Refuse a store file (:func:`store_files`) that is there but is not a regular file: a
    symbolic link (SQLite would open, and write, what it points to), a pipe (opening it waits
    for a writer forever), a device, a folder; and a log with other hard links."""
    for name in store_files(path):
        try:
            info = os.lstat(name)
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise StoreError(
                f"{name}: cannot be looked at ({exc.strerror}): check the folder's permissions"
            ) from None
        if stat.S_ISREG(info.st_mode) and (name == path or info.st_nlink == 1):
            continue
        kind = (
            "a symbolic link"
            if stat.S_ISLNK(info.st_mode)
            else "a file with other hard links"
            if stat.S_ISREG(info.st_mode)
            else file_kind(info.st_mode)
        )
        fix = (
            "remove it, or put the store itself there"
            if name == path and stat.S_ISLNK(info.st_mode)
            else "remove it"
        )
        raise StoreError(
            f"{name}: is {kind}, not a file of a run store: {fix} (a sweep opens only regular files in its "
            "folder, never through a link, never a pipe)"
        )


def _uri(path: Path, **options: str) -> str:
    """``path`` as an SQLite URI (``?`` and ``#`` in a folder's name are quoted)."""
    return f"file:{urllib.parse.quote(os.fspath(path))}?{urllib.parse.urlencode(options)}"


def _connect(path: Path, mode: str = "rw", timeout_s: float = OPEN_TIMEOUT_S) -> sqlite3.Connection:
    """A connection to an existing store: ``rw`` (WAL, synchronous=FULL), ``ro``, or
    ``immutable`` (read as a file that cannot change: no locks, no -shm, the log ignored)."""
    options = {"immutable": "1"} if mode == "immutable" else {"mode": mode}
    connection = sqlite3.connect(_uri(path, **options), uri=True, isolation_level=None, timeout=timeout_s)
    try:
        connection.execute(f"PRAGMA busy_timeout={int(timeout_s * 1000)}")
        if mode == "rw":
            connection.execute("PRAGMA journal_mode=WAL")
            connection.execute("PRAGMA synchronous=FULL")
    except BaseException:
        connection.close()
        raise
    return connection


def _dumps(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


class _Damaged(Exception):
    """A value read from the store that is not what iqlsim wrote (the message says how)."""


def _parse(text: Any, what: str) -> Any:
    """JSON text from the store, within the bounds of every input (:func:`worlds.inputs.load_json`:
    depth, integer digits) and with finite numbers only; :class:`_Damaged` otherwise."""
    if not isinstance(text, str):
        raise _Damaged(f"{what} is {'missing' if text is None else type(text).__name__}, not JSON text")
    try:
        value = load_json(text.encode("utf-8", "surrogatepass"), what, "run store", "")
    except InputError as exc:  # "not valid JSON: ...", "nested more than ...", "holds an integer of ..."
        raise _Damaged(f"{what} {'' if exc.message.startswith('holds') else 'is '}{exc.message}") from None
    except UnicodeError:
        raise _Damaged(f"{what} is not UTF-8 text") from None
    where = first_non_finite(value)
    if where is not None:
        raise _Damaged(f"{what} holds {where[1]} at {where[0] or 'its top'} (JSON has no such number)")
    return value


def _first_difference(stored: Any, wanted: Any, path: str = "") -> str | None:
    """The first place where two JSON values differ, as ``path: stored -> wanted``."""
    if isinstance(stored, dict) and isinstance(wanted, dict):
        for key in sorted(set(stored) | set(wanted)):
            where = f"{path}.{key}" if path else key
            if key not in stored or key not in wanted:
                return f"{where}: {'absent' if key not in stored else _short(stored[key])} -> " + (
                    "absent" if key not in wanted else _short(wanted[key])
                )
            found = _first_difference(stored[key], wanted[key], where)
            if found:
                return found
        return None
    if isinstance(stored, list) and isinstance(wanted, list) and len(stored) == len(wanted):
        for index, (a, b) in enumerate(zip(stored, wanted)):
            found = _first_difference(a, b, f"{path}[{index}]")
            if found:
                return found
        return None
    return None if stored == wanted else f"{path}: {_short(stored)} -> {_short(wanted)}"


def _short(value: Any) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= 80 else text[:77] + "..."


def _code(exc: sqlite3.Error) -> int:
    """SQLite's primary result code of ``exc`` (0 if it carries none)."""
    return (getattr(exc, "sqlite_errorcode", 0) or 0) & 0xFF


def _locked(exc: sqlite3.Error) -> bool:
    return _code(exc) in (sqlite3.SQLITE_BUSY, sqlite3.SQLITE_LOCKED) or "locked" in str(exc)


def _in_use(path: Path, exc: sqlite3.Error, waited_s: float) -> StoreError:
    return StoreError(
        f"{path}: in use by another process ({exc}, for {waited_s:g} s): wait for it to finish, or stop it "
        f"('fuser {path}' names it)"
    )


def _folder_writable(folder: Path) -> bool:
    return os.access(folder, os.W_OK | os.X_OK)


def _log_size(path: Path) -> int:
    try:
        return os.lstat(f"{path}-wal").st_size
    except OSError:
        return 0


@dataclass
class Scan:
    """Every row of a store, checked (:meth:`RunStore.scan`)."""

    runs: int
    """How many runs the sweep has (the store's ``meta``)."""
    counts: dict[str, int] = field(default_factory=dict)
    records: list[dict[str, Any]] = field(default_factory=list)
    """The complete runs' records, in the sweep's order."""
    failures: list[dict[str, Any]] = field(default_factory=list)
    damaged: list[tuple[int, str, str]] = field(default_factory=list)
    """(position, label, what is wrong) of each row that cannot be used as it is."""
    missing: list[int] = field(default_factory=list)
    """The positions of the sweep's runs that have no row (deleted outside iqlsim)."""

    def problem(self) -> str | None:
        """The store's damage in a few words (None if there is none)."""
        parts = []
        if self.missing:
            shown_positions = ", ".join(str(p) for p in self.missing[:5]) + (
                ", ..." if len(self.missing) > 5 else ""
            )
            parts.append(
                f"{len(self.missing)} of the sweep's {self.runs} runs have no row (runs {shown_positions}: deleted "
                "outside iqlsim)"
            )
        if self.damaged:
            position, label, why = self.damaged[0]
            more = f" ({len(self.damaged) - 1} more damaged row(s))" if len(self.damaged) > 1 else ""
            parts.append(f"run {position} ({_label(label)}) is damaged: {why}{more}")
        return "; ".join(parts) or None


class RunStore:
    """An open run store (see the module docstring)."""

    def __init__(self, path: Path, connection: sqlite3.Connection, copy: Path | None = None):
        self.path = path
        self._db = connection
        self._copy = copy  # a private copy read in its place (a read-only mount with a log), removed on close

    # -- making and opening ----------------------------------------------------------------
    @classmethod
    def create(cls, out: str | Path, spec: dict[str, Any], tasks: list[RunTask]) -> RunStore:
        """A new store for ``tasks``, every run pending; it appears whole or not at all (built in
        a private temporary folder, then renamed into place: nothing planted in ``--out`` is
        opened, and a link or a pipe where the store's files go is refused)."""
        path = store_path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        check_store_files(path)
        building = Path(tempfile.mkdtemp(prefix=f".{STORE_FILE}.", suffix=".tmp", dir=path.parent))
        try:
            temporary = building / STORE_FILE
            connection = sqlite3.connect(temporary, isolation_level=None)
            try:
                connection.executescript(_SCHEMA)
                connection.execute("BEGIN")
                meta = {"schema": SCHEMA_VERSION, "spec": spec, "runs": len(tasks), "created": time.time()}
                connection.executemany(
                    "INSERT INTO meta (name, value) VALUES (?, ?)", [(k, _dumps(v)) for k, v in meta.items()]
                )
                connection.executemany(
                    "INSERT INTO runs (key, position, label, definition, state) VALUES (?, ?, ?, ?, 'pending')",
                    [(t.key, t.position, t.label, _dumps(definition(t))) for t in tasks],
                )
                connection.execute("COMMIT")
            finally:
                connection.close()
            # A deleted store's log must not replay (they are regular files: checked above).
            for leftover in store_files(path)[1:]:
                leftover.unlink(missing_ok=True)
            os.replace(temporary, path)
        finally:
            shutil.rmtree(building, ignore_errors=True)
        store = cls(path, cls._open_connection(path, "rw"))
        return store

    @staticmethod
    def _open_connection(path: Path, mode: str) -> sqlite3.Connection:
        """:func:`_connect`, its failures in words, and the store's files checked again once SQLite
        has made its log (a link or a pipe put there meanwhile is refused all the same)."""
        started = time.monotonic()
        try:
            connection = _connect(path, mode)
            if mode == "rw":
                connection.execute("BEGIN IMMEDIATE")  # can it be written (permissions, a lock)?
                connection.execute("ROLLBACK")
                connection.execute(f"PRAGMA busy_timeout={int(WRITE_TIMEOUT_S * 1000)}")
        except sqlite3.Error as exc:
            if _locked(exc):
                raise _in_use(path, exc, round(time.monotonic() - started, 1)) from None
            raise StoreError(
                f"{path}: cannot be written ({exc}): "
                + (
                    f"{path.parent} is read-only here; copy the sweep's folder somewhere writable to continue it "
                    "('iqlsim sweep report' reads it where it is)"
                    if not _folder_writable(path.parent)
                    else "check the permissions of the store and its folder"
                )
            ) from None
        try:
            check_store_files(path)
        except BaseException:
            connection.close()
            raise
        return connection

    @classmethod
    def open(cls, out: str | Path, read_only: bool = False) -> RunStore:
        path = store_path(out)
        if not os.path.lexists(path):
            raise StoreError(
                f"{out}: no sweep here ({STORE_FILE} is missing): start one with 'iqlsim sweep SPEC --out {out}'"
            )
        check_store_files(path)
        copy = None
        try:  # read-only first: a file that is not a store is left as it was
            probe = _connect(path, "ro")
            try:
                # A store to be written with a log beside it is read whole first: a log that is
                # not its own would be copied into it when the writer closes (SQLite's checkpoint).
                meta = _probe(probe, whole=not read_only and _log_size(path) > 0)
            finally:
                probe.close()
        except sqlite3.Error as exc:
            if read_only and _code(exc) in (sqlite3.SQLITE_CANTOPEN, sqlite3.SQLITE_READONLY):
                if not _folder_writable(path.parent) or not os.access(path, os.W_OK):
                    # WAL mode needs its -shm file beside the store, which a read-only mount cannot
                    # give: read the store as a file that cannot change, or a copy with its log.
                    connection, copy = cls._read_only(path)
                    return cls(path, connection, copy)
            raise cls._diagnosis(path, exc) from None
        except _Damaged as exc:
            raise cls._damaged_meta(path, str(exc)) from None
        if meta["schema"] != SCHEMA_VERSION:
            raise StoreError(
                f"{path}: a run store of version {shown(meta['schema'], 20)}, this iqlsim reads {SCHEMA_VERSION} "
                "(use the iqlsim that made it, or start the sweep in another --out)"
            )
        cls._check_log_belongs(path, meta)
        connection = cls._open_connection(path, "ro" if read_only else "rw")
        return cls(path, connection)

    @classmethod
    def _read_only(cls, path: Path) -> tuple[sqlite3.Connection, Path | None]:
        """The store on a folder that cannot be written: opened ``immutable`` when it has no log
        to replay, else a private copy of it and its log (removed on close)."""
        copy = connection = None
        try:
            if _log_size(path) == 0:
                connection = _connect(path, "immutable")
            else:
                copy = Path(tempfile.mkdtemp(prefix="iqlsim-store-"))
                for source in store_files(path)[:2]:
                    if os.path.lexists(source):
                        shutil.copyfile(source, copy / f"{STORE_FILE}{source.name[len(STORE_FILE) :]}")
                connection = _connect(copy / STORE_FILE, "rw")
            meta = _probe(connection)
            if meta["schema"] != SCHEMA_VERSION:
                raise StoreError(
                    f"{path}: a run store of version {shown(meta['schema'], 20)}, this iqlsim reads "
                    f"{SCHEMA_VERSION} (use the iqlsim that made it)"
                )
            return connection, copy
        except BaseException as exc:
            if connection is not None:
                connection.close()
            if copy is not None:
                shutil.rmtree(copy, ignore_errors=True)
            if isinstance(exc, sqlite3.Error):
                raise cls._diagnosis(path, exc) from None
            if isinstance(exc, _Damaged):
                raise cls._damaged_meta(path, str(exc)) from None
            if isinstance(exc, OSError):
                raise StoreError(
                    f"{path}: cannot be read ({exc.strerror or exc}): check its permissions"
                ) from None
            raise

    @staticmethod
    def _main_file_meta(path: Path) -> dict[str, Any] | None:
        """The store's meta as its main file alone holds it (its log ignored), None if it does
        not read whole."""
        try:
            connection = _connect(path, "immutable")
            try:
                return _probe(connection, whole=True)
            finally:
                connection.close()
        except (sqlite3.Error, _Damaged):
            return None

    @classmethod
    def _stray_log(cls, path: Path, why: str) -> StoreError:
        log = shlex.quote(f"{path}-wal")
        return StoreError(
            f"{path}-wal: a write-ahead log that does not belong to this store ({why}); the store reads whole "
            f"without it: move the log aside (mv {log} {shlex.quote(f'{path}-wal.stray')}) and run the command "
            "again ('--resume' runs again any run it may have held)"
        )

    @classmethod
    def _check_log_belongs(cls, path: Path, meta: dict[str, Any]) -> None:
        """A log that turns the store into another one (its meta differs from the main file's)
        is another store's: refused, naming it."""
        if _log_size(path) == 0:
            return
        alone = cls._main_file_meta(path)
        if alone is not None and (alone["created"], alone["spec"]) != (meta["created"], meta["spec"]):
            raise cls._stray_log(path, "it holds another sweep's store")

    @classmethod
    def _diagnosis(cls, path: Path, exc: sqlite3.Error) -> StoreError:
        """What a store that SQLite could not read is, in words, with the fix."""
        if _locked(exc):
            return _in_use(path, exc, OPEN_TIMEOUT_S)
        access = (sqlite3.SQLITE_CANTOPEN, sqlite3.SQLITE_PERM, sqlite3.SQLITE_READONLY, sqlite3.SQLITE_AUTH)
        if _code(exc) in access:
            if not _folder_writable(path.parent) or not os.access(path, os.W_OK):
                return StoreError(
                    f"{path}: cannot be written ({exc}): {path.parent} is read-only here; copy the sweep's folder "
                    "somewhere writable to continue it ('iqlsim sweep report' reads it where it is)"
                )
            return StoreError(
                f"{path}: cannot be opened ({exc}): check the permissions of the store and its folder"
            )
        if _log_size(path) and cls._main_file_meta(path) is not None:
            return cls._stray_log(path, str(exc))
        return StoreError(f"{path}: not a run store ({exc}): start the sweep in another --out")

    @staticmethod
    def _damaged_meta(path: Path, why: str) -> StoreError:
        return StoreError(
            f"{path}: the store's description of its sweep is damaged ({why}): start the sweep in another --out"
        )

    def close(self) -> None:
        self._db.close()
        if self._copy is not None:
            shutil.rmtree(self._copy, ignore_errors=True)
            self._copy = None

    def _query(self, sql: str, parameters: tuple = ()) -> list[tuple]:
        """Rows of ``sql``; a store SQLite cannot read is one line (:meth:`_diagnosis`)."""
        try:
            return self._db.execute(sql, parameters).fetchall()
        except sqlite3.Error as exc:
            raise self._diagnosis(self.path, exc) from None

    def meta(self, name: str) -> Any:
        rows = self._query("SELECT value FROM meta WHERE name = ?", (name,))
        if not rows:
            return None
        try:
            return _parse(rows[0][0], f"meta '{name}'")
        except _Damaged as exc:
            raise self._damaged_meta(self.path, str(exc)) from None

    def check_same(self, spec: dict[str, Any], tasks: list[RunTask]) -> list[int]:
        """Refuse to resume with a spec, or runs, other than the ones the store was made for,
        naming the first difference. The positions of the rows whose definition is damaged (not
        JSON as iqlsim writes it), for :meth:`repair`."""
        stored = self.meta("spec")
        difference = _first_difference(stored, spec)
        if difference:
            alone = self._main_file_meta(self.path) if _log_size(self.path) else None
            if alone is not None and not _first_difference(alone["spec"], spec):
                raise self._stray_log(self.path, "it holds another sweep's store")
            raise StoreError(
                f"{self.path}: the sweep file changed since this sweep started ({difference}): restore it, "
                "or start the changed sweep in another --out"
            )
        runs = self.meta("runs")
        if runs != len(tasks):
            raise StoreError(
                f"{self.path}: the store holds {shown(runs, 20)} runs, the sweep file now defines {len(tasks)}: "
                "start it in another --out"
            )
        by_position = {task.position: task for task in tasks}
        damaged = []
        for key, position, label, text in self._query(
            "SELECT key, position, label, definition FROM runs ORDER BY position"
        ):
            task = by_position.get(position)
            if task is None:
                raise StoreError(
                    f"{self.path}: a row at position {shown(position, 20)} ({_label(label)}) is not a run of this "
                    "sweep: the store is damaged; start the sweep in another --out"
                )
            if key != task.key:
                try:
                    stored_definition = _parse(text, "its definition")
                except _Damaged:
                    damaged.append(position)  # the row is damaged, not the sweep changed: run it again
                    continue
                what = _first_difference(stored_definition, definition(task))
                if what is None:
                    raise StoreError(
                        f"{self.path}: run {position} ({_label(label)}) has a key that is not its definition's: the "
                        "row is damaged, or iqlsim's keys changed since the sweep started; start it in another --out"
                    )
                raise StoreError(
                    f"{self.path}: run {position} ({_label(label)}) is defined differently now ({what}): a map, "
                    "robot file or iqlsim's defaults changed since the sweep started; start it in another --out"
                )
        return damaged

    # -- checking ----------------------------------------------------------------------------
    def scan(self) -> Scan:
        """Every row read once (one snapshot, for a report made while the sweep writes) and
        checked: the columns are of their types, a complete run's record is one iqlsim could
        have written (:func:`_parse`, :func:`iqlsim.records.record_problem`), and every run of
        the sweep has its row."""
        runs = self.meta("runs")
        if isinstance(runs, bool) or not isinstance(runs, int) or runs < 0:
            raise self._damaged_meta(self.path, f"meta 'runs' is {shown(runs, 20)}, not a count of runs")
        scan = Scan(runs, counts=dict.fromkeys(STATES, 0))
        seen: set[int] = set()
        rows = self._query(
            "SELECT position, key, label, state, record, error, attempts, worker FROM runs ORDER BY position"
        )
        for position, key, label, state, record, error, attempts, worker in rows:
            label_text = label if isinstance(label, str) else shown(label, 40)
            if isinstance(position, int) and 0 <= position < runs:
                seen.add(position)
            why = _row_problem(position, key, label, state, error, attempts, runs)
            if why is None and state == "complete":
                try:
                    parsed = _parse(record, "its record")
                except _Damaged as exc:
                    why = str(exc)
                else:
                    found = record_problem(parsed, sweep=True)
                    if found is not None:
                        why = f"its record {found}" if found.startswith("is ") else f"its record's {found}"
                    elif parsed["key"] != key:
                        why = "its record is another run's (its key is not the row's)"
                    else:
                        scan.records.append(parsed)
            if why is not None:
                scan.damaged.append((position if isinstance(position, int) else -1, label_text, why))
                continue
            scan.counts[state] += 1
            if state == "failed":
                scan.failures.append(
                    {
                        "position": position,
                        "label": label,
                        "error": error,
                        "attempts": attempts,
                        "worker": worker,
                    }
                )
        scan.missing = sorted(set(range(runs)) - seen)
        return scan

    def repair(self, scan: Scan, tasks: list[RunTask], rows: Sequence[int] = ()) -> int:
        """Make the damaged and the missing runs of ``scan`` (and the damaged ``rows`` of
        :meth:`check_same`) pending again, so that ``--resume`` runs them: a damaged row is made
        anew from its task (its attempts kept), a missing one added. The number of runs made
        pending."""
        by_position = {task.position: task for task in tasks}
        positions = list(dict.fromkeys([*(position for position, _, _ in scan.damaged), *rows]))
        try:
            self._db.execute("BEGIN IMMEDIATE")
            for position in positions:
                task = by_position.get(position)
                if task is None:
                    raise StoreError(
                        f"{self.path}: a damaged row at position {position} is not a run of this sweep: start the "
                        "sweep in another --out"
                    )
                self._db.execute(
                    "UPDATE runs SET key = ?, label = ?, definition = ?, state = 'pending', record = NULL, "
                    "error = NULL, attempts = CASE WHEN typeof(attempts) = 'integer' AND attempts >= 0 "
                    "THEN attempts ELSE 0 END WHERE position = ?",
                    (task.key, task.label, _dumps(definition(task)), position),
                )
            for position in scan.missing:
                task = by_position[position]
                self._db.execute(
                    "INSERT INTO runs (key, position, label, definition, state) VALUES (?, ?, ?, ?, 'pending')",
                    (task.key, task.position, task.label, _dumps(definition(task))),
                )
            self._db.execute("COMMIT")
        except BaseException as exc:
            with contextlib.suppress(sqlite3.Error):
                self._db.execute("ROLLBACK")
            if isinstance(exc, sqlite3.Error):
                raise StoreError(
                    f"{self.path}: cannot mark its damaged runs pending ({exc}): start the sweep in another --out"
                ) from None
            raise
        return len(positions) + len(scan.missing)

    # -- writing ---------------------------------------------------------------------------
    def set_meta(self, name: str, value: Any) -> None:
        self._db.execute("INSERT OR REPLACE INTO meta (name, value) VALUES (?, ?)", (name, _dumps(value)))

    def record(self, outcome: Outcome, attempts: int = 1) -> bool:
        """Commit one run's outcome in its own transaction; False if it was already complete
        (a run is stored once)."""
        record = outcome.record
        state = "complete" if outcome.ok else "failed"
        try:
            cursor = self._db.execute(
                "UPDATE runs SET state = ?, record = ?, error = ?, attempts = attempts + ?, seconds = ?, worker = ?, "
                "finished = ? WHERE key = ? AND state != 'complete'",
                (
                    state,
                    record,
                    outcome.error,
                    attempts,
                    outcome.seconds,
                    outcome.worker,
                    time.time(),
                    outcome.key,
                ),
            )
        except sqlite3.Error as exc:
            cause = "another process holds it locked; " if _locked(exc) else ""
            raise StoreError(
                f"{self.path}: cannot store a finished run ({exc}); {cause}the runs stored so far are kept and "
                "'--resume' continues"
            ) from None
        return cursor.rowcount == 1

    # -- reading ---------------------------------------------------------------------------
    def keys(self, *states: str) -> set[str]:
        marks = ",".join("?" * len(states))
        return {k for (k,) in self._query(f"SELECT key FROM runs WHERE state IN ({marks})", states)}

    def counts(self) -> dict[str, int]:
        counts = dict.fromkeys(STATES, 0)
        for state, number in self._query("SELECT state, COUNT(*) FROM runs GROUP BY state"):
            if state in counts:
                counts[state] = number
        return counts

    def records(self) -> Iterator[dict[str, Any]]:
        """The complete runs' records, in the sweep's order; a damaged store is refused."""
        scan = self.checked()
        yield from scan.records

    def checked(self) -> Scan:
        """:meth:`scan`, refusing a store with damaged or missing runs in one line (the fix:
        ``--resume`` runs them again)."""
        scan = self.scan()
        problem = scan.problem()
        if problem:
            them = "it" if len(scan.damaged) + len(scan.missing) == 1 else "them"
            raise StoreError(
                f"{self.path}: {problem}: '--resume' runs {them} again (the other runs are kept)"
            )
        return scan

    def failures(self) -> list[dict[str, Any]]:
        return self.checked().failures

    def rows(self) -> list[dict[str, Any]]:
        """Every run's bookkeeping (no records), in the sweep's order: for tests and the report."""
        rows = self._query(
            "SELECT key, position, label, state, attempts, seconds, worker, finished FROM runs ORDER BY position"
        )
        names = ("key", "position", "label", "state", "attempts", "seconds", "worker", "finished")
        return [dict(zip(names, row)) for row in rows]


def _probe(connection: sqlite3.Connection, whole: bool = False) -> dict[str, Any]:
    """The store's meta (schema, spec, runs, created), read and checked; raises sqlite3.Error if
    the file is not a store (or, with ``whole``, if SQLite's quick check finds a page that does
    not fit), :class:`_Damaged` if its meta is not what iqlsim wrote."""
    if whole:
        found = connection.execute("PRAGMA quick_check").fetchall()
        if found != [("ok",)]:
            raise sqlite3.DatabaseError(
                f"database disk image is malformed: SQLite's quick check found {len(found)} problem(s)"
            )
    rows = dict(
        connection.execute(
            "SELECT name, value FROM meta WHERE name IN ('schema', 'spec', 'runs', 'created')"
        ).fetchall()
    )
    connection.execute(f"SELECT {_COLUMNS} FROM runs LIMIT 0").fetchall()  # the columns are there
    connection.execute("SELECT COUNT(*) FROM runs WHERE state = 'pending'").fetchone()
    meta = {}
    for name in ("schema", "spec", "runs", "created"):
        if name not in rows:
            raise _Damaged(f"meta '{name}' is missing")
        meta[name] = _parse(rows[name], f"meta '{name}'")
    spec = meta["spec"]
    if not isinstance(spec, dict) or not isinstance(spec.get("name"), str):
        raise _Damaged("meta 'spec' is not a sweep's description")
    runs = meta["runs"]
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 0:
        raise _Damaged(f"meta 'runs' is {shown(runs, 20)}, not a count of runs")
    return meta


def _label(label: Any) -> str:
    """A row's label as a message shows it: on one line, at most 60 characters."""
    text = label if isinstance(label, str) else shown(label, 40)
    text = " ".join(text.split())
    return text if len(text) <= 60 else text[:57] + "..."


def _row_problem(position, key, label, state, error, attempts, runs: int) -> str | None:
    """What is wrong with a row's bookkeeping columns (None if nothing)."""
    if isinstance(position, bool) or not isinstance(position, int) or not 0 <= position < runs:
        return f"its position is {shown(position, 20)}, not one of the sweep's 0 to {runs - 1}"
    if not isinstance(key, str) or not isinstance(label, str):
        return "its key or label is not text"
    if state not in STATES:
        return f"its state is {shown(state, 20)}, not one of {', '.join(STATES)}"
    if isinstance(attempts, bool) or not isinstance(attempts, int) or attempts < 0:
        return f"its attempts are {shown(attempts, 20)}, not a count"
    if state == "failed" and not isinstance(error, str):
        return "it failed, with no error text"
    return None
