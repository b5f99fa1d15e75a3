"""Sweeps of dynamic scenarios: a map's ``walkers:`` (one problem per walker seed) and the sweep's
``replan:`` options (every drive with the LiDAR and the replanner), read, expanded and run."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest

from iqlsim.cli import main
from iqlsim.sweep.spec import expand, load_spec, world_digest
from iqlsim.sweep.sweep_file import SweepError

DYNAMIC = """\
name: dynamic
maps:
  - world: two_walls
    walkers: {count: 2, speed: 0.5, seeds: 2}
planners: [iql]
seeds: 1
simulate: true
robots: [burger]
replan: {replan: replan}
"""


def _file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    return path


def test_walkers_make_one_problem_per_seed_each_with_its_own_bodies(tmp_path):
    tasks = expand(load_spec(_file(tmp_path, DYNAMIC)))
    problems = sorted({task.problem for task in tasks})
    assert problems == ["two_walls-w00", "two_walls-w01"]
    by_problem = {task.problem: task for task in tasks if task.algo == "iql"}
    bodies = [len(by_problem[name].drives[0][1].dynamics.bodies) for name in problems]
    assert bodies == [2, 2]
    first, second = (by_problem[name].drives[0][1] for name in problems)
    assert first.dynamics.document() != second.dynamics.document()  # each seed its own walks
    assert len({task.key for task in tasks}) == len(tasks) == 2 * 3  # iql and the two references
    assert all(task.replan == {"replan": "replan"} for task in tasks)
    assert all(task.extra["walker_seed"] in (0, 1) for task in tasks)


def test_a_static_sweep_keeps_its_keys_and_its_canonical_form(tmp_path):
    """A sweep without walkers or replan: nothing new in its run keys or its stored spec, so a
    store made before these keys existed resumes as it did."""
    static = DYNAMIC.replace("    walkers: {count: 2, speed: 0.5, seeds: 2}\n", "").replace(
        "replan: {replan: replan}\n", ""
    )
    spec = load_spec(_file(tmp_path, static))
    assert "replan" not in spec.canonical() and "walkers" not in spec.canonical()["maps"][0]
    tasks = expand(spec)
    assert all(task.replan is None and "replan" not in task.defines for task in tasks)
    world = tasks[0].world
    assert world.dynamics.empty  # its digest is the grid's alone, as before the bodies
    from iqlsim.worlds.generate import with_walkers

    assert world_digest(with_walkers(world, 2, 0, 0.5)) != world_digest(world)


@pytest.mark.parametrize(
    "change, says",
    [
        (("simulate: true\n", ""), "'replan' options drive the plans"),
        (("{replan: replan}", "{replan: replan, lookahead_m: 0}"), "lookahead_m 0.0: must be in [0.05, 100]"),
        (("{replan: replan}", "{replan: sometimes}"), "'replan' must be off or none or replan"),
        (("{replan: replan}", "{replan: replan, radar: 1}"), "unknown replan option 'radar'"),
        (("{replan: replan}", "{replan: off, safety: stop}"), "safety stop needs the LiDAR: add replan none"),
        (("{replan: replan}", "{replan: off}"), "'replan' without a mode is the static physics"),
        (("{replan: replan}", "{lookahead_m: 3}"), "lookahead_m is an option of sensing"),
        (("speed: 0.5", "speed: 0"), "walkers' speed '0' must be in (0, 5]"),
        (("count: 2", "count: 0"), "'count'"),
        ((", seeds: 2", ""), "'walkers' needs 'seeds'"),
        (("seeds: 2}", "seeds: 2, pace: 3}"), "unknown key 'pace' in 'walkers'"),
    ],
)
def test_a_bad_dynamic_sweep_file_is_one_line_at_its_place(tmp_path, change, says):
    with pytest.raises(SweepError) as refused:
        load_spec(_file(tmp_path, DYNAMIC.replace(*change)))
    message = str(refused.value)
    assert says in message and "\n" not in message, message
    assert message.startswith(str(tmp_path / "sweep.yaml") + ":")


def _records(out: Path) -> dict[str, dict]:
    with sqlite3.connect(out / "runs.sqlite") as db:
        rows = db.execute("SELECT key, record FROM runs WHERE record IS NOT NULL").fetchall()
    return {key: json.loads(record) for key, record in rows}


def test_a_replanning_sweep_records_each_drives_sensing_the_same_every_time(tmp_path):
    path = _file(tmp_path, DYNAMIC)
    first, second = tmp_path / "a", tmp_path / "b"
    assert main(["sweep", str(path), "--out", str(first), "--quiet"]) == 0
    assert main(["sweep", str(path), "--out", str(second), "--quiet"]) == 0
    one, two = _records(first), _records(second)
    assert len(one) == 6 and one == two  # bit for bit: no wall time in a record
    for record in one.values():
        physics = record["physics"]["burger"]
        sensing = physics["sensing"]
        assert sensing["mode"] == "replan" and sensing["scans"] > 0
        assert physics["replans"] == sensing["replan_outcomes"].get("replanned", 0)
        assert "collisions_moving" in physics
    report = (first / "report.md").read_text()
    assert "## Moving bodies, per robot" in report and "| replans |" in report


def test_a_bad_replan_option_is_refused_at_its_own_line(tmp_path):
    text = DYNAMIC.replace("replan: {replan: replan}\n", "replan:\n  replan: replan\n  lidar: velodyne\n")
    with pytest.raises(SweepError) as refused:
        load_spec(_file(tmp_path, text))
    line = text.splitlines().index("  lidar: velodyne") + 1
    assert f"sweep.yaml:{line}:" in str(refused.value) and "no such sensor" in str(refused.value)
