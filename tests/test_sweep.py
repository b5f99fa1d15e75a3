"""``iqlsim sweep``: the sweep file, the run store, the engines (a local pool and a Dask
LocalCluster on 127.0.0.1) and the report."""

from __future__ import annotations

import collections
import contextlib
import functools
import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from iqlsim.cli import main
from iqlsim.core import workers
from iqlsim.errors import UsageError
from iqlsim.sweep import engine
from iqlsim.sweep.spec import expand
from iqlsim.sweep.store import RunStore
from iqlsim.sweep.sweep_file import load_spec

ROOT = Path(__file__).parents[1]
ARENA = ROOT / "tests" / "fixtures" / "maps" / "movingai" / "arena.map"

TINY_WORLD = """\
name: tiny
grid: |
  ########
  #S.....#
  #..##..#
  #.....G#
  ########
"""


def _spec(tmp_path, text: str) -> Path:
    (tmp_path / "tiny.yaml").write_text(TINY_WORLD)
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    return path


PLAN_ONLY = """\
maps: [tiny.yaml]
planners: [cql, iql]
protocols: [paper]
seeds: 3
"""

WITH_PHYSICS = """\
maps:
  - world: tiny.yaml
planners: [cql]
protocols: [paper]
seeds: 2
simulate: true
robots: [burger]
"""


def _records(out: Path) -> list[str]:
    with sqlite3.connect(out / "runs.sqlite") as db:
        return [r for (r,) in db.execute("SELECT record FROM runs ORDER BY position")]


def _rows(out: Path) -> list[tuple]:
    with sqlite3.connect(out / "runs.sqlite") as db:
        return db.execute("SELECT key, state, attempts, finished FROM runs ORDER BY position").fetchall()


# -- the sweep file ------------------------------------------------------------------------
def test_a_spec_expands_to_every_run_with_the_references_once(tmp_path):
    spec = load_spec(_spec(tmp_path, PLAN_ONLY))
    tasks = expand(spec)
    assert [t.algo for t in tasks].count("cql") == 3 and [t.algo for t in tasks].count("shortest") == 1
    assert len(tasks) == 2 * 3 + 2 and len({t.key for t in tasks}) == len(tasks)
    assert [t.position for t in tasks] == list(range(len(tasks)))
    assert [t.key for t in expand(load_spec(_spec(tmp_path, PLAN_ONLY)))] == [t.key for t in tasks]


def test_movingai_problems_become_one_world_each(tmp_path):
    scen = tmp_path / "arena.scen"
    assert main(["world", "scenarios", str(ARENA), "--count", "4", "--out", str(scen)]) == 0
    text = (
        f"maps:\n  - movingai: {ARENA}\n    scen: arena.scen\n    problems: 1-3\nplanners: [cql]\nseeds: 1\n"
    )
    tasks = expand(load_spec(_spec(tmp_path, text)))
    assert sorted({t.problem for t in tasks}) == ["arena-001", "arena-002", "arena-003"]
    assert {t.family for t in tasks} == {"arena"}
    assert all(t.extra["scen_optimal_length"] > 0 for t in tasks)


@pytest.mark.parametrize(
    "text, says",
    [
        ("planners: [cql]\n", "sweep.yaml:1:1: 'maps' is missing"),
        ("maps: [tiny.yaml]\nplaners: [cql]\n", "sweep.yaml:2:1: unknown key 'planers'"),
        ("maps: [tiny.yaml]\nplanners: [cql, dqn]\n", "sweep.yaml:2:17: unknown planner 'dqn'"),
        (
            "maps: [tiny.yaml]\nseeds: 1e23\n",
            "sweep.yaml:2:8: 'seeds' must be a whole number from 1 to 10000",
        ),
        ("maps: [tiny.yaml]\nprotocols: [papr]\n", "sweep.yaml:2:13: unknown protocol 'papr'"),
        ("maps: [tiny.yaml]\nrobots: [r2d2]\n", "sweep.yaml:2:10: r2d2: no such robot"),
        ("maps:\n  - ros: nowhere.yaml\n", "sweep.yaml:2:10: no such ros file 'nowhere.yaml'"),
        ("maps: [tiny.yaml]\nplanner: {alpha: fast}\n", "sweep.yaml:2:18: 'alpha' must be float"),
        ("maps: [tiny.yaml]\nsim: {wheel_radius_m: -1}\n", "wheel_radius_m"),
        ("maps: &a [tiny.yaml]\nplanners: *a\n", "anchors and aliases are not allowed"),
        ("maps: [tiny.yaml]\nseeds: {count: 2, last: 3}\n", "unknown key 'last' in 'seeds'"),
        ("maps:\n  - movingai: tiny.yaml\n    problems: 0-3\n", "'problems' needs a 'scen' file"),
        ("maps: [tiny.yaml, tiny.yaml]\n", "a second problem named 'tiny'"),
        ("maps: [tiny.yaml\n", "YAML syntax error"),
    ],
)
def test_a_bad_sweep_file_gets_one_line_exit_2_and_nothing_written(tmp_path, capsys, text, says):
    out = tmp_path / "out"
    assert main(["sweep", str(_spec(tmp_path, text)), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err, err
    assert "Traceback" not in err and not out.exists()


# -- engines and the store ------------------------------------------------------------------
def test_the_pool_and_a_local_dask_cluster_give_the_same_runs_bit_for_bit(tmp_path):
    spec = _spec(tmp_path, WITH_PHYSICS)
    here, pool, dask = tmp_path / "here", tmp_path / "pool", tmp_path / "dask"
    assert main(["sweep", str(spec), "--out", str(here), "--jobs", "1", "--quiet"]) == 0
    assert main(["sweep", str(spec), "--out", str(pool), "--jobs", "2", "--quiet"]) == 0
    args = ["sweep", str(spec), "--out", str(dask), "--scheduler", "local", "--workers", "2", "--quiet"]
    assert main(args) == 0
    records = _records(here)
    assert len(records) == 4 and all(records)
    assert _records(pool) == records and _records(dask) == records
    assert (pool / "results.csv").read_bytes() == (dask / "results.csv").read_bytes()
    physics = json.loads(records[0])["physics"]["burger"]
    assert physics["reached_goal"] and physics["collisions"] == 0


def _wait_for_complete(store: Path, at_least: int, process: subprocess.Popen, timeout_s: float = 240) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            said = process.stderr.read() if process.stderr is not None else ""
            raise AssertionError(
                f"the sweep ended (exit {process.returncode}) before it could be killed: {said}"
            )
        if store.exists():
            try:
                with sqlite3.connect(f"file:{store}?mode=ro", uri=True) as db:
                    done = db.execute("SELECT COUNT(*) FROM runs WHERE state = 'complete'").fetchone()[0]
            except sqlite3.OperationalError:
                done = 0
            if done >= at_least:
                return done
        time.sleep(0.2)
    raise AssertionError("no run finished in time")


@pytest.mark.parametrize("where", [["--jobs", "2"], ["--scheduler", "local", "--workers", "2"]])
def test_a_sweep_killed_with_sigkill_and_resumed_has_every_run_exactly_once(tmp_path, where, capsys):
    spec = _spec(tmp_path, WITH_PHYSICS.replace("seeds: 2", "seeds: 8"))  # physics: a second or so a run
    out = tmp_path / "out"
    command = [sys.executable, "-m", "iqlsim", "sweep", str(spec), "--out", str(out), "--quiet"]
    process = subprocess.Popen([*command, *where], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        _wait_for_complete(out / "runs.sqlite", 3, process)
        workers = psutil.Process(process.pid).children(recursive=True)
    finally:
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
    _, alive = psutil.wait_procs(workers, timeout=20)
    assert not alive, f"workers left running after kill -9: {alive}"
    before = {
        key: (attempts, finished) for key, state, attempts, finished in _rows(out) if state == "complete"
    }
    total = len(_rows(out))
    assert 3 <= len(before) < total  # killed mid-way
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(out), "--resume", "--quiet", *where]) == 0
    missing = total - len(before)
    made = f"({missing} {'run' if missing == 1 else 'runs'} made by this call in"
    assert made in capsys.readouterr().out  # only the missing ones ran
    rows = _rows(out)
    assert len(rows) == total and {state for _, state, _, _ in rows} == {"complete"}
    assert all(attempts == 1 for _, _, attempts, _ in rows)  # each run ran once: none again on resume
    assert {key: (a, f) for key, _, a, f in rows if key in before} == before
    again = tmp_path / "again"
    assert main(["sweep", str(spec), "--out", str(again), "--quiet", "--jobs", "2"]) == 0
    assert _records(again) == _records(out)


def _tasks_and_store(tmp_path, text=PLAN_ONLY):
    spec = load_spec(_spec(tmp_path, text))
    tasks = expand(spec)
    store = RunStore.create(tmp_path / "out", spec.canonical(), tasks)
    return tasks, store


def _on_outcome(store):
    return lambda task, outcome, attempts: store.record(outcome, attempts)


@pytest.mark.parametrize("where", ["pool", "dask"])
def test_a_failing_run_is_recorded_with_its_error_and_the_sweep_goes_on(tmp_path, where):
    import cloudpickle
    import sweep_faults

    cloudpickle.register_pickle_by_value(sweep_faults)  # Dask's workers do not import tests/
    tasks, store = _tasks_and_store(tmp_path)
    runner = functools.partial(sweep_faults.raise_on_seed, 1)
    if where == "pool":
        engine.run_in_pool(tasks, _on_outcome(store), 2, runner)
    else:
        with engine.dask_client("local", 2) as client:
            engine.run_on_dask(tasks, _on_outcome(store), client, runner)
    failures = store.failures()
    assert [f["label"].split(" on ")[0] for f in failures] == ["cql seed 1", "iql seed 1"]
    assert all("RuntimeError: injected failure of seed 1" in f["error"] for f in failures)
    assert store.counts() == {"pending": 0, "complete": len(tasks) - 2, "failed": 2}


@pytest.mark.parametrize("where", ["pool", "dask"])
def test_a_lost_workers_run_is_retried_elsewhere_and_stored_once(tmp_path, where, monkeypatch):
    import cloudpickle
    import sweep_faults

    cloudpickle.register_pickle_by_value(sweep_faults)
    # A restarted worker hashes iqlsim's files anew, and a checkout may be edited while the tests
    # run: the check of what it returns is another test's subject.
    monkeypatch.setattr(engine, "_check_outcome", lambda outcome, ours: None)
    tasks, store = _tasks_and_store(tmp_path)
    runner = functools.partial(sweep_faults.die_once, str(tmp_path), 2)
    stored_at: dict[str, float] = {}  # the scheduler's clock is this machine's: events carry time()

    def on_outcome(task, outcome, attempts):
        stored_at[task.key] = time.time()
        store.record(outcome, attempts)

    before, ever = collections.Counter(), collections.Counter()
    if where == "pool":
        engine.run_in_pool(tasks, on_outcome, 2, runner)
    else:
        with engine.dask_client("local", 2) as client:
            engine.run_on_dask(tasks, on_outcome, client, runner)
            for stamp, event in client.get_events("all"):  # the scheduler's own log of the lost workers
                if event.get("action") != "remove-worker":
                    continue
                for key in (*event.get("processing-tasks", ()), *event.get("lost-computed-tasks", ())):
                    key = key.removeprefix("iqlsim-run-")
                    ever[key] += 1
                    # A result already fetched and stored can still be "lost" before the scheduler
                    # hears of its release (CI, stop 26): that loss cost the stored run nothing.
                    before[key] += stamp < stored_at.get(key, float("inf"))
    rows = [(r["label"], r["state"], r["attempts"]) for r in store.rows()]
    killers = {path.name.removeprefix("died-") for path in tmp_path.glob("died-*")}
    assert len(killers) == 2, rows  # cql and iql seed 2 each killed a worker
    assert store.counts() == {"pending": 0, "complete": len(tasks), "failed": 0}, rows
    attempts = {row["key"]: row["attempts"] for row in store.rows()}
    assert all(attempts[key] >= 2 for key in killers), rows  # docs/sweeps.md: a lost run counts again
    if where == "dask":  # one more for each worker lost holding it (running it, or next in line)
        assert ever.total() >= 2
        for key, count in attempts.items():
            assert 1 + before[key] <= count <= 1 + ever[key], (key, rows, before, ever)


def test_a_dying_scheduler_ends_the_sweep_in_one_line_keeping_what_finished(tmp_path):
    """Issue 21, class 8: distributed logs the client's failed reconnects with their tracebacks (35
    lines on stderr) when the scheduler dies; the sweep's own line is all that should be there."""
    spec = _spec(tmp_path, WITH_PHYSICS.replace("seeds: 2", "seeds: 8"))  # physics: a second or so a run
    out, address_file = tmp_path / "out", tmp_path / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    started: list[subprocess.Popen] = []
    try:
        scheduler_args = ["--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file"]
        scheduler = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", *scheduler_args, str(address_file)],
            **quiet,
        )
        started.append(scheduler)
        deadline = time.monotonic() + 60
        while (
            not (address_file.exists() and address_file.read_text().strip()) and time.monotonic() < deadline
        ):
            time.sleep(0.1)
        address = json.loads(address_file.read_text())["address"]
        worker_args = [
            "--scheduler-file",
            str(address_file),
            "--nworkers",
            "1",
            "--nthreads",
            "1",
            "--no-dashboard",
        ]
        started.append(
            subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", *worker_args], **quiet)
        )
        command = [sys.executable, "-m", "iqlsim", "sweep", str(spec), "--out", str(out), "--quiet"]
        sweep = subprocess.Popen(
            [*command, "--scheduler", address], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        started.append(sweep)
        _wait_for_complete(out / "runs.sqlite", 2, sweep)
        scheduler.kill()  # mid-sweep: runs are still pending
        _, err = sweep.communicate(timeout=120)
    finally:
        for process in reversed(started):  # (after a failure too: a test leaves no orphans)
            with contextlib.suppress(psutil.NoSuchProcess):
                for child in psutil.Process(process.pid).children(recursive=True):
                    child.kill()
            process.kill()
            process.wait()
    assert sweep.returncode == 2, err
    assert err.count("\n") == 1 and err.startswith("iqlsim sweep: error: the Dask cluster lost run "), err
    assert err.rstrip().endswith("what finished is stored, '--resume' continues"), err
    states = [state for _, state, _, _ in _rows(out)]
    assert states.count("complete") >= 2 and "pending" in states and set(states) <= {"complete", "pending"}


def _with_client(monkeypatch, before):
    """Run ``before(client)`` inside the CLI's Dask sweep, just before its runs are sent."""
    real = engine.run_on_dask

    def run_on_dask(tasks, on_outcome, client, *args, **kwargs):
        before(client)
        return real(tasks, on_outcome, client, *args, **kwargs)

    monkeypatch.setattr(engine, "run_on_dask", run_on_dask)


def test_a_dask_sweep_prints_its_dashboard_link_and_bokeh_serves_it(tmp_path, capsys, monkeypatch):
    import urllib.request

    pages = {}
    direct = urllib.request.build_opener(urllib.request.ProxyHandler({}))  # 127.0.0.1, never a proxy

    def fetch(client):
        pages[client.dashboard_link] = direct.open(client.dashboard_link, timeout=60).read().decode()

    _with_client(monkeypatch, fetch)
    spec = _spec(tmp_path, PLAN_ONLY.replace("seeds: 3", "seeds: 1"))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--scheduler", "local"]) == 0
    said = [line for line in capsys.readouterr().err.splitlines() if "dashboard" in line]
    assert len(said) == 1 and said[0].startswith("iqlsim sweep: Dask dashboard at http://127.0.0.1:"), said
    link = said[0].split()[-1]
    assert link in pages, pages.keys()
    assert "Dask Diagnostic UI" in pages[link] and "Dask needs bokeh" not in pages[link]  # the extra's bokeh


def test_a_worker_with_another_iqlsim_is_refused_before_any_run(tmp_path, capsys, monkeypatch):
    sent = []

    def two_other_workers(client):
        def other_version():
            import iqlsim

            iqlsim.__version__ = "0.0.9"

        def other_source():
            import iqlsim.sweep.task

            iqlsim.sweep.task._source_digest = lambda: "0123456789ab"

        first, second = sorted(client.scheduler_info()["workers"])
        client.run(other_version, workers=[first])
        client.run(other_source, workers=[second])
        real_submit = client.submit
        monkeypatch.setattr(client, "submit", lambda *a, **k: sent.append(a) or real_submit(*a, **k))

    _with_client(monkeypatch, two_other_workers)
    spec, out = _spec(tmp_path, PLAN_ONLY), tmp_path / "out"
    args = ["sweep", str(spec), "--out", str(out), "--scheduler", "local", "--workers", "2", "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("iqlsim sweep: error: Dask worker tcp://127.0.0.1:"), err
    assert "(iqlsim 0.0.9 there, 0.1.0 here)" in err and "(1 other worker(s) differ too)" in err, err
    assert "no run was sent" in err and not sent
    assert {state for _, state, _, _ in _rows(out)} == {"pending"}  # nothing stored


def test_a_run_from_a_worker_that_changed_its_iqlsim_is_not_stored(tmp_path):
    import cloudpickle
    import sweep_faults

    cloudpickle.register_pickle_by_value(sweep_faults)
    tasks, store = _tasks_and_store(tmp_path)
    with engine.dask_client("local", 1) as client, pytest.raises(UsageError) as refused:
        engine.run_on_dask(tasks, _on_outcome(store), client, sweep_faults.turn_into_another_iqlsim)
    assert "iqlsim 0.0.0+other there, 0.1.0 here" in str(refused.value)
    assert "started after the sweep did" in str(refused.value)
    assert store.counts()["complete"] == 0


def test_a_run_that_always_kills_its_dask_worker_is_failed_with_its_deaths_counted(tmp_path):
    import cloudpickle
    import dask
    import sweep_faults

    cloudpickle.register_pickle_by_value(sweep_faults)
    tasks, store = _tasks_and_store(tmp_path, PLAN_ONLY.replace("seeds: 3", "seeds: 1"))
    killer = [task for task in tasks if task.algo == "iql"]  # alone: no run queued behind it is lost too
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):  # give up after 2 deaths
        with engine.dask_client("local", 1) as client:
            engine.run_on_dask(
                killer, _on_outcome(store), client, functools.partial(sweep_faults.die_always, 0)
            )
    failures = store.failures()
    assert [f["label"].split(" on ")[0] for f in failures] == ["iql seed 0"], failures
    assert "KilledWorker" in failures[0]["error"] and "died 2 times" in failures[0]["error"]
    assert failures[0]["attempts"] == 2


def test_what_a_run_is_computed_with_covers_every_file_a_wheel_installs():
    import tomllib

    from iqlsim.sweep.task import SOURCES, software

    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert list(SOURCES) == setuptools["packages"]
    for package, patterns in SOURCES.items():
        assert set(patterns) == {"*.py", *setuptools["package-data"].get(package, [])}
    found = software(fresh=True)
    assert set(found) == {"iqlsim", "iqlsim source", "python", "numpy", "numba", "pybullet"}
    assert len(found["iqlsim source"]) == 12 and software() == found


def test_a_changed_sweep_file_is_refused_naming_the_difference(tmp_path, capsys):
    spec = _spec(tmp_path, PLAN_ONLY)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--jobs", "1"]) == 0
    spec.write_text(PLAN_ONLY.replace("seeds: 3", "seeds: 4"))
    assert main(["sweep", str(spec), "--out", str(out), "--resume", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "seeds.count: 3 -> 4" in err, err
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 2
    assert "add --resume" in capsys.readouterr().err


def test_the_report_can_be_written_while_runs_are_missing(tmp_path, capsys):
    tasks, store = _tasks_and_store(tmp_path)
    engine.run_here(tasks[:3], _on_outcome(store))
    assert main(["sweep", "report", str(tmp_path / "out")]) == 0
    text = (tmp_path / "out" / "report.md").read_text()
    assert f"3 of {len(tasks)} runs complete, 0 failed, {len(tasks) - 3} not yet run" in text
    assert "--resume" in text


def test_the_report_counts_claims_across_problems(tmp_path):
    tasks, store = _tasks_and_store(tmp_path)
    engine.run_here(tasks, _on_outcome(store))
    assert main(["sweep", "report", str(tmp_path / "out")]) == 0
    text = (tmp_path / "out" / "report.md").read_text()
    assert "| tiny | cell / paper | CQL | 1 | 3/3 (100%)" in text
    assert "## The paper's claims across the set" in text and "/1** held" in text
    sections = [line for line in text.splitlines() if line.startswith("## ")]
    assert sections[0] == "## The paper's claims across the set", sections  # the verdicts first
    claim_rows = [line for line in text.splitlines() if line.startswith("|") and "** held" in line]
    without = [row for row in claim_rows if not re.search(r"; median [+-]\d+%", row)]
    # every claim with its median effect, as a share of CQL's mean: not 45-degree turns, of which
    # CQL's paths on this map have none (a share of 0 is no share)
    assert len(claim_rows) == 8 and [row.split(" | ")[2] for row in without] == ["more 45° turns"], without
    header = (tmp_path / "out" / "results.csv").read_text().splitlines()[0]
    assert header.startswith("family,problem,scen_optimal_length,world,algo")


def test_sweep_needs_dask_only_with_a_scheduler(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(engine, "dask_available", lambda: False)
    spec = _spec(tmp_path, PLAN_ONLY)
    args = ["sweep", str(spec), "--out", str(tmp_path / "o"), "--scheduler", "local", "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"install the sweep extra ({engine.install_hint()})" in err
    assert f"pip install -e '{ROOT}[sweep]'" in err  # this checkout is installed editable


class _Installed:
    """An iqlsim distribution as importlib.metadata finds it, with PEP 610's direct_url.json."""

    def __init__(self, direct_url):
        self.direct_url = direct_url

    def read_text(self, name):
        assert name == "direct_url.json"
        return None if self.direct_url is None else json.dumps(self.direct_url)


EDITABLE = {"url": "file:///home/me/iql%20sim", "dir_info": {"editable": True}}


@pytest.mark.parametrize(
    "direct_urls, hint",
    [
        ([None], "pip install 'iqlsim[sweep]'"),  # a wheel from a package index
        (
            [{"url": "file:///tmp/iqlsim-0.1.0-py3-none-any.whl", "archive_info": {}}],
            "pip install 'iqlsim[sweep]'",
        ),
        ([{"url": "file:///home/me/iqlsim", "dir_info": {}}], "pip install 'iqlsim[sweep]'"),  # pip install .
        ([EDITABLE], "pip install -e '/home/me/iql sim[sweep]'"),
        (
            [None, EDITABLE],
            "pip install -e '/home/me/iql sim[sweep]'",
        ),  # run in the checkout: its egg-info first
        ([], "pip install -e '.[sweep]' in the checkout, or pip install 'iqlsim[sweep]'"),  # not installed
    ],
)
def test_the_install_hint_fits_how_iqlsim_was_installed(monkeypatch, direct_urls, hint):
    import importlib.metadata

    def distributions(name):
        assert name == "iqlsim"
        return [_Installed(direct_url) for direct_url in direct_urls]

    monkeypatch.setattr(importlib.metadata, "distributions", distributions)
    assert engine.install_hint() == hint


def test_a_ros_map_is_imported_for_each_robot_and_robots_on_one_grid_share_a_plan(tmp_path):
    ros = ROOT / "tests" / "fixtures" / "maps" / "ros"
    text = f"maps:\n  - ros: {ros / 'TenByTen.yaml'}\nplanners: [cql]\nseeds: 1\nsimulate: true\n"
    text += "robots: [burger, waffle_pi]\n"
    tasks = expand(load_spec(_spec(tmp_path, text)))
    assert len(tasks) == 3  # one grid for both robots (1 m cells close nothing): cql + 2 references
    assert [robot.robot for robot, _ in tasks[0].drives] == ["burger", "waffle_pi"]
    assert tasks[0].world.metadata["imported_for"] == "burger"
    text = text.replace("[burger, waffle_pi]", "[burger, husky]")
    tasks = expand(load_spec(_spec(tmp_path, text)))
    assert len(tasks) == 6 and {len(t.drives) for t in tasks} == {1}  # husky plans on its own grid


def test_compare_and_sweep_make_the_same_runs(tmp_path):
    """The quick path and the sweep share the run: the same plan and physics, bit for bit."""
    (tmp_path / "tiny.yaml").write_text(TINY_WORLD)
    out = tmp_path / "compare"
    args = ["compare", "--world", str(tmp_path / "tiny.yaml"), "--algos", "cql", "--runs", "2", "--protocols"]
    args += ["paper", "--simulate", "--robot", "burger", "--jobs", "1", "--quiet", "--out", str(out)]
    assert main(args) == 0
    compared = json.loads((out / "results.json").read_text())["runs"]
    spec = _spec(tmp_path, WITH_PHYSICS)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "sweep"), "--jobs", "1", "--quiet"]) == 0
    swept = [json.loads(r) for r in _records(tmp_path / "sweep")]
    for record in swept:
        for key in ("key", "family", "problem", "map"):
            del record[key]
    assert len(compared) == len(swept) == 4
    by_run = {(r["algo"], r["seed"]): r for r in compared}
    for record in swept:
        assert record == by_run[(record["algo"], record["seed"])]


def test_sigterm_stops_a_sweep_like_ctrl_c_keeping_what_finished(tmp_path):
    spec = _spec(tmp_path, WITH_PHYSICS.replace("seeds: 2", "seeds: 8"))
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "iqlsim",
        "sweep",
        str(spec),
        "--out",
        str(out),
        "--quiet",
        "--jobs",
        "2",
    ]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_for_complete(out / "runs.sqlite", 2, process)
    workers = psutil.Process(process.pid).children(recursive=True)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert len(err.strip().splitlines()) == 1 and "--resume' continues" in err, err
    _, alive = psutil.wait_procs(workers, timeout=20)
    assert not alive
    states = [state for _, state, _, _ in _rows(out)]
    assert states.count("complete") >= 2 and set(states) <= {"complete", "pending"}


def test_a_run_that_always_kills_its_worker_fails_alone(tmp_path):
    import sweep_faults

    tasks, store = _tasks_and_store(tmp_path)
    engine.run_in_pool(tasks, _on_outcome(store), 2, functools.partial(sweep_faults.die_always, 0))
    failures = store.failures()
    assert [f["label"].split(" on ")[0] for f in failures] == ["iql seed 0"], failures
    # Once in company (a death no one is blamed for), then MAX_DEATHS alone: 3 attempts since the pool
    # and compare share one retry loop and one limit (core/workers.py); 4 when the sweep's was 3.
    assert engine.run_in_workers is workers.run_in_workers
    assert "WorkerDied" in failures[0]["error"] and f"died {workers.MAX_DEATHS} times" in failures[0]["error"]
    assert failures[0]["attempts"] == 1 + workers.MAX_DEATHS == 3
    assert store.counts()["complete"] == len(tasks) - 1  # its partners in flight were not blamed


def test_a_record_with_nan_fails_that_run_only(tmp_path):
    import sweep_faults

    tasks, store = _tasks_and_store(tmp_path)
    engine.run_here(tasks, _on_outcome(store), sweep_faults.not_a_number)
    failures = store.failures()
    assert len(failures) == 3 and all("ValueError" in f["error"] for f in failures)  # the 3 CQL runs


def test_a_deleted_stores_leftover_log_does_not_corrupt_a_new_one(tmp_path):
    spec = _spec(tmp_path, PLAN_ONLY)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--jobs", "1"]) == 0
    (out / "runs.sqlite-wal").write_bytes(b"\x37\x7f\x06\x82" + bytes(4000))  # as a kill -9 can leave
    (out / "runs.sqlite").unlink()
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--jobs", "1"]) == 0
    assert {state for _, state, _, _ in _rows(out)} == {"complete"}


@pytest.mark.parametrize(
    "setup, says",
    [
        (lambda out: (out / "runs.sqlite").write_text("not sqlite"), "not a run store"),
        (lambda out: None, "another sweep is running in this folder"),
    ],
)
def test_a_store_that_cannot_be_used_is_one_line(tmp_path, capsys, setup, says):
    import fcntl

    spec = _spec(tmp_path, PLAN_ONLY)
    out = tmp_path / "out"
    out.mkdir()
    setup(out)
    with open(out / ".sweep.lock", "a") as lock:
        if "another" in says:
            fcntl.flock(lock, fcntl.LOCK_EX)
        resume = ["--resume"] if (out / "runs.sqlite").exists() else []
        code = main(["sweep", str(spec), "--out", str(out), "--quiet", *resume])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and says in err, err


def test_a_protocol_with_options_is_refused_in_a_sweep_file(tmp_path, capsys):
    spec = _spec(tmp_path, "maps: [tiny.yaml]\nprotocols: [paper+epsilon=0.3]\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "set options under 'planner:'" in capsys.readouterr().err


def test_a_run_that_hits_the_wall_clock_limit_is_a_failed_run_not_a_result(tmp_path, monkeypatch):
    import iqlsim.physics
    from iqlsim.sweep.task import attempt

    tasks = expand(load_spec(_spec(tmp_path, WITH_PHYSICS)))
    monkeypatch.setattr(iqlsim.physics, "simulate_run", lambda *a, **k: {"failure": "wall_clock"})
    outcome = attempt(tasks[0])
    assert outcome.record is None and "WallClockExceeded" in outcome.error
    assert "--retry-failed" in outcome.error  # so that the store holds it as failed, to run again


def test_a_sweep_without_protocols_trains_the_default_and_stores_the_oracle(tmp_path):
    spec = _spec(
        tmp_path,
        "maps: [tiny.yaml]\nplanners: [cql, cql+eq3+alg4]\nseeds: 2\nplanner:\n  max_episodes: 200\n",
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    learners = [json.loads(r) for r in _records(out)]
    learners = [r for r in learners if r["algo"] not in ("shortest", "optimal")]
    assert {r["algo"] for r in learners} == {"cql", "cql+eq3+alg4"}  # an ablation variant sweeps too
    for record in learners:
        assert record["protocol"].startswith("anneal") and record["episodes_trained"] == 200
        oracle = record["oracle"]
        assert record["converged"] == oracle["reached_optimal"]
        assert oracle["curve"]["episodes"][-1] == 200
    report = (out / "report.md").read_text()
    assert "anneal" in report
