"""Issue 21, classes 2, 4 and 5: the sweep's files opened through a link or a pipe, damaged rows in
a run store, and right stores given the wrong diagnosis. Each case gets one line naming the file,
the place and the fix, exit code 2, no traceback, nothing written outside --out; a damaged run is
run again by ``--resume``."""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from iqlsim.cli import main

SWEEP = """\
maps: [tiny.yaml]
planners: [cql, iql]
protocols: [paper]
seeds: 3
"""
TINY = """\
name: tiny
grid: |
  ########
  #S.....#
  #..##..#
  #.....G#
  ########
"""
RUNS = 8  # 2 planners x 3 seeds + 2 references
STORE_FILES = ("runs.sqlite", "runs.sqlite-wal", "runs.sqlite-shm", "runs.sqlite-journal")


@pytest.fixture(scope="module")
def healthy(tmp_path_factory) -> Path:
    """A finished 8-run sweep: its folder (sweep.yaml and tiny.yaml beside it)."""
    root = tmp_path_factory.mktemp("healthy")
    (root / "tiny.yaml").write_text(TINY)
    (root / "sweep.yaml").write_text(SWEEP)
    assert (
        main(["sweep", str(root / "sweep.yaml"), "--out", str(root / "out"), "--jobs", "1", "--quiet"]) == 0
    )
    return root


@pytest.fixture
def sweep(healthy, tmp_path) -> Path:
    """A copy of the healthy sweep: its sweep file; the store is in ``out`` beside it."""
    shutil.copytree(healthy, tmp_path / "s")
    return tmp_path / "s" / "sweep.yaml"


def _records(out: Path) -> list:
    with sqlite3.connect(f"file:{out / 'runs.sqlite'}?mode=ro", uri=True) as db:
        return [(state, r) for state, r in db.execute("SELECT state, record FROM runs ORDER BY position")]


def _same_run(row: tuple) -> tuple:
    """A stored run without the one field that names where the sweep file was (its world file)."""
    state, text = row
    record = json.loads(text)
    record.pop("world_file")
    return state, record


def _one_line(capsys, *says: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for text in says:
        assert text in err, err
    return err


def _run(args: list[str], timeout_s: float = 120) -> subprocess.CompletedProcess:
    """The command in a process of its own: a pipe opened for writing would hang this one."""
    try:
        return subprocess.run(
            [sys.executable, "-m", "iqlsim", *args], capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"iqlsim {' '.join(args)} hung for {timeout_s:.0f} s")


# -- class 2: no file of a sweep is opened through a link, or is a pipe -------------------------
COMMANDS = {
    "sweep": lambda spec, out: ["sweep", str(spec), "--out", str(out), "--jobs", "1", "--quiet"],
    "resume": lambda spec, out: ["sweep", str(spec), "--out", str(out), "--resume", "--jobs", "1", "--quiet"],
    "report": lambda spec, out: ["sweep", "report", str(out)],
}
PLANTED = [
    (command, name)
    for command, names in (
        ("sweep", (".sweep.lock", *STORE_FILES, "report.md", "results.csv")),
        ("resume", (".sweep.lock", *STORE_FILES, "report.md", "results.csv")),
        ("report", (*STORE_FILES, "report.md", "results.csv")),
    )
    for name in names
]


def _plant_folder(sweep: Path, command: str) -> Path:
    """``--out`` as the command meets it: a new folder, or the healthy sweep's; a store file to
    be planted is moved away first (``runs.sqlite`` itself: resume and report then meet the link
    or the pipe in its place)."""
    out = sweep.parent / "out"
    if command == "sweep":
        shutil.rmtree(out)
        out.mkdir()
    return out


@pytest.mark.parametrize("command, name", PLANTED)
def test_a_symlink_planted_in_out_is_never_followed(sweep, tmp_path, command, name):
    out = _plant_folder(sweep, command)
    outside = tmp_path / "outside"
    outside.mkdir()
    target = outside / "target"
    keep = None
    if name == "runs.sqlite" and command != "sweep":  # a link to the store itself, moved away
        os.replace(out / name, target)
        keep = target.read_bytes()
    elif name in ("report.md", "results.csv"):
        target.write_text("the user's file")
        keep = target.read_bytes()
    (out / name).unlink(missing_ok=True)
    (out / name).symlink_to(target)
    done = _run(COMMANDS[command](sweep, out))
    assert "Traceback" not in done.stderr, done.stderr
    if keep is None:
        assert not target.exists(), f"{name}: the link was followed"
    else:
        assert target.read_bytes() == keep, f"{name}: written through the link"
    assert sorted(os.listdir(outside)) == (["target"] if keep is not None else []), os.listdir(outside)
    if name in ("report.md", "results.csv"):  # an output: the link is replaced, its target kept
        assert done.returncode in (0, 1), done.stderr
        assert not (out / name).is_symlink() and (out / name).is_file()
    else:
        assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert f"{out / name}: is a symbolic link" in done.stderr, done.stderr


@pytest.mark.parametrize("command, name", PLANTED)
def test_a_fifo_planted_in_out_is_refused_without_hanging(sweep, command, name):
    out = _plant_folder(sweep, command)
    (out / name).unlink(missing_ok=True)
    os.mkfifo(out / name)
    started = time.monotonic()
    done = _run(COMMANDS[command](sweep, out), timeout_s=60)
    assert time.monotonic() - started < 60
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert f"{out / name}: is a pipe" in done.stderr, done.stderr
    if name in ("report.md", "results.csv") and command == "sweep":
        assert not (out / "runs.sqlite").exists()  # refused before any run: nothing half-written


def test_the_lock_file_is_gone_when_the_sweep_ends(sweep):
    out = sweep.parent / "again"
    assert main(["sweep", str(sweep), "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    assert sorted(os.listdir(out)) == ["report.md", "results.csv", "runs.sqlite"]


# -- class 4: damaged rows -----------------------------------------------------------------------
DEEP = "[" * 1000 + "]" * 1000


def _sql(out: Path, *statements, ignore_checks: bool = False) -> None:
    db = sqlite3.connect(out / "runs.sqlite", isolation_level=None)
    if ignore_checks:
        db.execute("PRAGMA ignore_check_constraints=1")
    for statement in statements:
        db.execute(*statement) if isinstance(statement, tuple) else db.execute(statement)
    db.close()


def _edit_record(change):
    def damage(out: Path) -> None:
        record = json.loads(_records(out)[0][1])
        change(record)
        _sql(out, ("UPDATE runs SET record = ? WHERE position = 0", (json.dumps(record),)))

    return damage


DAMAGED_ROWS = {
    "not JSON": (
        lambda out: _sql(out, "UPDATE runs SET record = '{not json' WHERE position = 0"),
        "not valid JSON",
    ),
    "an empty object": (
        lambda out: _sql(out, "UPDATE runs SET record = '{}' WHERE position = 0"),
        "its record's world is missing",
    ),
    "null": (lambda out: _sql(out, "UPDATE runs SET record = 'null' WHERE position = 0"), "is null"),
    "a key missing": (
        _edit_record(lambda r: r.pop("family")),
        "its record's family is missing",
    ),
    "a nested key missing": (
        _edit_record(lambda r: r["metrics"].pop("turns_90")),
        "its record's metrics.turns_90 is missing",
    ),
    "NaN": (
        _edit_record(lambda r: r["metrics"].update(min_clearance_cells=float("nan"))),
        "NaN at metrics.min_clearance_cells",
    ),
    "Infinity": (
        _edit_record(lambda r: r["metrics"].update(length_cells=float("inf"))),
        "Infinity at metrics.length_cells",
    ),
    "nested 1000 deep": (
        lambda out: _sql(out, f"UPDATE runs SET record = '{DEEP}' WHERE position = 0"),
        "nested more than 50 levels deep",
    ),
    "a 5000-digit integer": (
        lambda out: _sql(
            out, ("UPDATE runs SET record = ? WHERE position = 0", ('{"a":' + "9" * 5000 + "}",))
        ),
        "an integer of 5000 digits",
    ),
    "bytes": (
        lambda out: _sql(out, ("UPDATE runs SET record = ? WHERE position = 0", (b"\xff\xfe{",))),
        "its record is bytes, not JSON text",
    ),
    "missing": (
        lambda out: _sql(out, "UPDATE runs SET record = NULL WHERE position = 0"),
        "its record is missing",
    ),
    "a state that is none": (
        lambda out: _sql(out, "UPDATE runs SET state = 'bogus' WHERE position = 0", ignore_checks=True),
        "its state is 'bogus'",
    ),
    "failed without an error": (
        lambda out: _sql(
            out, "UPDATE runs SET state = 'failed', record = NULL, error = NULL WHERE position = 0"
        ),
        "it failed, with no error text",
    ),
    "two rows deleted": (
        lambda out: _sql(out, "DELETE FROM runs WHERE position IN (3, 5)"),
        f"2 of the sweep's {RUNS} runs have no row (runs 3, 5",
    ),
    "its definition nested 1000 deep": (
        lambda out: _sql(out, f"UPDATE runs SET definition = '{DEEP}', key = 'x' WHERE position = 0"),
        "",
    ),
}


@pytest.mark.parametrize("case", DAMAGED_ROWS)
def test_a_damaged_row_is_one_line_in_the_report_and_run_again_on_resume(sweep, capsys, case):
    out = sweep.parent / "out"
    healthy = _records(out)
    damage, says = DAMAGED_ROWS[case]
    damage(out)
    report = sweep.parent / "report"
    capsys.readouterr()
    assert main(["sweep", "report", str(out), "--out", str(report)]) == 2
    _one_line(capsys, str(out / "runs.sqlite"), says, "'--resume' runs")
    assert not report.exists()  # nothing written
    assert main(["sweep", str(sweep), "--out", str(out), "--resume", "--jobs", "1", "--quiet"]) == 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "again" in err and "Traceback" not in err, err
    again = _records(out)
    assert again[1:] == healthy[1:] or case == "two rows deleted"  # the others untouched
    assert [_same_run(r) for r in again] == [_same_run(r) for r in healthy]  # made again, the same
    assert f"{RUNS} of {RUNS} runs complete" in (out / "report.md").read_text()


@pytest.mark.parametrize(
    "damage, says",
    [
        (
            f"UPDATE meta SET value = '{DEEP}' WHERE name = 'spec'",
            "meta 'spec' is nested more than 50 levels",
        ),
        ("UPDATE meta SET value = '{x' WHERE name = 'spec'", "meta 'spec' is not valid JSON"),
        ("UPDATE meta SET value = '\"eight\"' WHERE name = 'runs'", "meta 'runs' is 'eight', not a count"),
        ("DELETE FROM meta WHERE name = 'schema'", "meta 'schema' is missing"),
    ],
)
def test_a_damaged_description_of_the_sweep_is_one_line(sweep, capsys, damage, says):
    out = sweep.parent / "out"
    _sql(out, damage)
    capsys.readouterr()
    assert main(["sweep", "report", str(out), "--out", str(sweep.parent / "report")]) == 2
    _one_line(capsys, "the store's description of its sweep is damaged", says, "another --out")
    assert main(["sweep", str(sweep), "--out", str(out), "--resume", "--quiet"]) == 2
    _one_line(capsys, says)


# -- class 5: the right store, the right diagnosis -----------------------------------------------
def _with_log(out: Path) -> None:
    """Run 7 complete only in the store's write-ahead log, as a sweep killed with -9 leaves it."""
    db = out / "runs.sqlite"
    record = _records(out)[7][1]
    _sql(out, "UPDATE runs SET state = 'pending', record = NULL WHERE position = 7")
    writer = sqlite3.connect(db, isolation_level=None)
    writer.execute("PRAGMA journal_mode=WAL")
    writer.execute("PRAGMA wal_autocheckpoint=0")
    writer.execute("UPDATE runs SET state = 'complete', record = ? WHERE position = 7", (record,))
    saved = {suffix: Path(f"{db}{suffix}").read_bytes() for suffix in ("", "-wal")}
    writer.close()  # (checkpoints): put back the files as they were before it
    for suffix, data in saved.items():
        Path(f"{db}{suffix}").write_bytes(data)
    Path(f"{db}-shm").unlink(missing_ok=True)


def _read_only(folder: Path, args: list[str]) -> subprocess.CompletedProcess:
    """``iqlsim ARGS`` with ``folder`` mounted read-only (a mount namespace of its own)."""
    script = (
        f"mount --bind {folder} {folder} && mount -o remount,ro,bind {folder} && "
        f"exec {sys.executable} -m iqlsim " + " ".join(args)
    )
    return subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=120)


def _can_mount_read_only(tmp_path: Path) -> bool:
    if shutil.which("unshare") is None:
        return False
    script = (
        f"mount --bind {tmp_path} {tmp_path} && mount -o remount,ro,bind {tmp_path} && ! touch {tmp_path}/x"
    )
    done = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True)
    return done.returncode == 0


@pytest.mark.parametrize("logged", [False, True], ids=["checkpointed", "with-a-log-to-replay"])
def test_a_healthy_store_on_a_read_only_mount_is_reported(sweep, tmp_path, logged):
    if not _can_mount_read_only(tmp_path):
        pytest.skip("needs a mount namespace (unshare -m, as root) to mount a folder read-only")
    out = sweep.parent / "out"
    if logged:
        _with_log(out)
    before = {name: (out / name).read_bytes() for name in os.listdir(out)}
    report = tmp_path / "report"
    done = _read_only(out, ["sweep", "report", str(out), "--out", str(report)])
    assert done.returncode == 0, done.stderr
    assert f"({RUNS} complete, 0 failed, 0 pending)" in done.stdout
    assert f"{RUNS} of {RUNS} runs complete" in (report / "report.md").read_text()
    assert {name: (out / name).read_bytes() for name in os.listdir(out)} == before


def _stray_log(out: Path, whole: bool) -> bytes:
    """Put another store's write-ahead log beside the store: one that does not fit its pages, or
    (``whole``) one that holds the whole other store. Returns the store's bytes."""
    other = out.parent / "other"
    shutil.copytree(out, other)
    writer = sqlite3.connect(other / "runs.sqlite", isolation_level=None)
    writer.execute("PRAGMA journal_mode=WAL")
    writer.execute("PRAGMA wal_autocheckpoint=0")
    writer.execute("UPDATE meta SET value = '1.5' WHERE name = 'created'")
    writer.execute("UPDATE runs SET state = 'pending', record = NULL WHERE position > 0")
    if whole:
        writer.execute("VACUUM")  # every page of the other store into its log
    shutil.copy(other / "runs.sqlite-wal", out / "runs.sqlite-wal")
    writer.close()
    return (out / "runs.sqlite").read_bytes()


@pytest.mark.parametrize("whole", [False, True], ids=["pages-that-do-not-fit", "another-whole-store"])
def test_a_stray_log_beside_a_healthy_store_is_named_and_moving_it_recovers_every_run(sweep, capsys, whole):
    out = sweep.parent / "out"
    store = _stray_log(out, whole)
    log = out / "runs.sqlite-wal"
    for args in (
        ["sweep", "report", str(out), "--out", str(sweep.parent / "r")],
        COMMANDS["resume"](sweep, out),
    ):
        capsys.readouterr()
        assert main(args) == 2
        _one_line(capsys, f"{log}: a write-ahead log that does not belong to this store", f"mv {log} ")
        assert (out / "runs.sqlite").read_bytes() == store  # nothing of the log copied into the store
    log.rename(out / "runs.sqlite-wal.stray")  # the fix the line gives
    (out / "runs.sqlite-shm").unlink(missing_ok=True)
    assert main(["sweep", "report", str(out), "--out", str(sweep.parent / "r")]) == 0
    assert f"({RUNS} complete, 0 failed, 0 pending)" in capsys.readouterr().out


HOLD = """
import sqlite3, sys, time
db = sqlite3.connect(sys.argv[1], isolation_level=None)
if sys.argv[2] == "exclusive":  # every other connection is kept out, readers too
    db.execute("PRAGMA locking_mode=EXCLUSIVE")
    db.execute("BEGIN EXCLUSIVE")
    db.execute("UPDATE meta SET value = value WHERE name = 'runs'")
    db.execute("COMMIT")
else:  # a writer in the middle of a transaction
    db.execute("BEGIN IMMEDIATE")
    db.execute("UPDATE meta SET value = value WHERE name = 'runs'")
print("held", flush=True)
time.sleep(300)
"""


@pytest.mark.parametrize(
    "how, commands",
    [("writer", ["resume"]), ("exclusive", ["resume", "report"])],
    ids=["a-writer", "exclusive"],
)
def test_a_store_locked_by_another_process_is_named_so_within_seconds(sweep, capsys, how, commands):
    out = sweep.parent / "out"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(out / "runs.sqlite"), how], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        for command in commands:
            capsys.readouterr()
            started = time.monotonic()
            assert main(COMMANDS[command](sweep, out)) == 2
            assert time.monotonic() - started < 10
            _one_line(capsys, f"{out / 'runs.sqlite'}: in use by another process", "wait for it to finish")
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.parametrize("exists", [False, True], ids=["new-out", "empty-out"])
def test_an_unreachable_scheduler_leaves_nothing_behind(sweep, capsys, exists):
    import socket

    pytest.importorskip("distributed")
    with socket.socket() as free:  # a port nothing listens on
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    out = sweep.parent / "new"
    if exists:
        out.mkdir()
    args = ["sweep", str(sweep), "--out", str(out), "--quiet"]
    capsys.readouterr()
    assert main([*args, "--scheduler", f"tcp://127.0.0.1:{port}"]) == 2
    _one_line(capsys, f"--scheduler tcp://127.0.0.1:{port}: cannot reach a Dask scheduler there")
    assert (os.listdir(out) == []) if exists else not out.exists()
    assert main([*args, "--jobs", "1"]) == 0  # the same command, no --resume


def test_the_backup_of_an_old_output_is_a_new_file_never_a_planted_one(tmp_path, monkeypatch):
    """write_files_atomic copies an old output beside it where hard links fail (vfat, SMB): the
    copy must not go through a link already at its name (its name is random: here it is known)."""
    import errno

    import iqlsim.io as output

    def no_links(*args, **kwargs):
        raise OSError(errno.EPERM, "Operation not permitted")

    (tmp_path / "report.md").write_text("old report")
    outside = tmp_path / "outside"
    monkeypatch.setattr(output.os, "urandom", lambda n: b"\x01" * n)
    monkeypatch.setattr(output.os, "getpid", lambda: 7)
    planted = [tmp_path / f".report.md.7.{'01' * n}.old" for n in (4, 8)]  # (random bytes then and now)
    for name in planted:
        name.symlink_to(outside)
    monkeypatch.setattr(output.os, "link", no_links)
    output.write_files_atomic(tmp_path, {"report.md": b"new report"})
    assert (tmp_path / "report.md").read_text() == "new report"
    assert not outside.exists() and all(name.is_symlink() for name in planted)  # neither followed nor removed


def test_every_field_of_a_stored_record_damaged_is_refused_or_read_never_a_traceback(sweep, quick_figures):
    """One field of one record at a time (and of its mappings): deleted, null, text, a list, NaN."""
    out = sweep.parent / "out"
    record = json.loads(_records(out)[3][1])
    fields = [[key] for key in record]
    fields += [[key, inner] for key in record if isinstance(record[key], dict) for inner in record[key]]
    pristine = (out / "runs.sqlite").read_bytes()
    outcomes = []
    for field in fields:
        for value in ("delete", None, "x", [], float("nan")):
            changed = json.loads(json.dumps(record))
            parent = changed
            for key in field[:-1]:
                parent = parent[key]
            if value == "delete":
                del parent[field[-1]]
            else:
                parent[field[-1]] = value
            (out / "runs.sqlite").write_bytes(pristine)
            _sql(out, ("UPDATE runs SET record = ? WHERE position = 3", (json.dumps(changed),)))
            with contextlib.redirect_stderr(io.StringIO()) as err:
                code = main(["sweep", "report", str(out), "--out", str(sweep.parent / "r")])
            lines = err.getvalue().strip().splitlines()
            assert code == 0 or (code == 2 and len(lines) == 1), (field, value, lines)
            if value != value:  # NaN: never a number in a report
                assert code == 2 and "NaN at" in lines[0], (field, lines)
            outcomes.append(code)
    assert len(outcomes) > 250 and outcomes.count(2) > 150


@pytest.fixture
def quick_figures(monkeypatch):
    """Figures built from the records but not encoded: fast."""
    import matplotlib.pyplot as plt

    import iqlsim.io

    monkeypatch.setattr(iqlsim.io, "encode_figure", lambda figure: (plt.close(figure), (b"png", b"svg"))[1])
