"""``iqlsim plan`` and ``iqlsim compare`` end to end on a small world, and their bad-input errors."""

import csv
import json
import subprocess
import sys

import cv2
import pytest

from iqlsim.cli import main
from iqlsim.io import dumps_json

SMALL_WORLD = """\
name: small
description: a 9x4 world with a hook-shaped wall
cell_size: 0.25
grid: |
  ........G
  ...###...
  .....#...
  S....#...
"""

PLAN_KEYS = {
    "world",
    "protocol",
    "regret",
    "algo",
    "seed",
    "state",
    "converged",
    "episodes",
    "total_steps",
    "waypoints",
    "waypoints_m",
    "metrics",
    "config",
}
METRIC_KEYS = {
    "steps",
    "length_cells",
    "turns_45",
    "turns_90",
    "turns_135",
    "turns_180",
    "min_clearance_cells",
    "mean_clearance_cells",
}


@pytest.fixture
def small_world(tmp_path):
    path = tmp_path / "small.yaml"
    path.write_text(SMALL_WORLD)
    return path


@pytest.mark.parametrize("algo", ["cql", "sarsa", "nnql", "iql", "shortest", "optimal"])
def test_plan_writes_plan_json_and_png(tmp_path, small_world, algo, capsys):
    out = tmp_path / "out"
    args = ["plan", "--world", str(small_world), "--algo", algo, "--seed", "4", "--protocol", "paper"]
    assert main([*args, "--out", str(out)]) == 0
    record = json.loads((out / "plan.json").read_text())
    assert record["protocol"] == "paper" and record["config"]["protocol"] == "paper"
    assert PLAN_KEYS <= set(record)
    assert METRIC_KEYS <= set(record["metrics"])
    assert record["algo"] == algo and record["seed"] == 4 and record["state"] == "cell"
    assert record["waypoints"][0] == [0, 0] and record["waypoints"][-1] == [8, 3]
    assert record["waypoints_m"][0] == [0.125, 0.125]
    assert record["waypoints_m"][-1] == [8.5 * 0.25, 3.5 * 0.25]
    image = cv2.imread(str(out / "plan.png"))
    assert image is not None and image.shape[0] < image.shape[1]  # 4 rows, 9 columns
    assert "wrote" in capsys.readouterr().out


def test_an_unconverged_plan_says_so_and_records_its_regret(tmp_path, small_world, capsys):
    # SARSA under the settled protocol explores uniformly and never settles (docs/planner.md).
    out = tmp_path / "out"
    args = ["plan", "--world", str(small_world), "--algo", "sarsa", "--max-episodes", "50"]
    assert main([*args, "--out", str(out)]) == 0
    record = json.loads((out / "plan.json").read_text())
    assert record["protocol"] == "settled+max_episodes=50" and not record["converged"]
    assert record["regret"]["optimum_return"] > 0 and record["regret"]["optimal"] is False
    assert "did not converge in 50 episodes" in capsys.readouterr().out


def test_plan_options_reach_the_config(tmp_path, small_world):
    out = tmp_path / "out"
    args = ["plan", "--world", str(small_world), "--algo", "iql", "--out", str(out)]
    assert main([*args, "--state", "cell_heading", "--alpha", "0.25", "--turn-cost-90", "3"]) == 0
    record = json.loads((out / "plan.json").read_text())
    assert record["state"] == "cell_heading"
    assert record["config"]["alpha"] == 0.25 and record["config"]["turn_cost_90"] == 3.0


def _runs_bytes(out) -> bytes:
    return dumps_json(json.loads((out / "results.json").read_text())["runs"]).encode()


def test_compare_writes_every_output_and_is_reproducible(tmp_path, small_world):
    args = ["compare", "--world", str(small_world), "two_walls", "--algos", "cql,iql", "--runs", "3"]
    args += ["--state", "cell,cell_heading", "--max-episodes", "120"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    # The runs are the same byte for byte; the recorded command differs by its --out (and --jobs).
    first = _runs_bytes(tmp_path / "a")
    assert first == _runs_bytes(tmp_path / "b")
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()
    runs = json.loads(first)
    learners = [r for r in runs if r["algo"] in ("cql", "iql")]
    assert len(learners) == 2 * 2 * 2 * 3  # worlds x algos x states x runs
    assert {r["seed"] for r in learners} == {0, 1, 2}
    assert all(PLAN_KEYS <= set(r) for r in runs)
    assert {r["algo"] for r in runs} == {"cql", "iql", "shortest", "optimal"}
    # a bundled world is recorded as its package path, the same on every checkout
    assert {r["world_file"] for r in runs if r["world"] == "two_walls"} == {"worlds/two_walls.yaml"}
    with open(tmp_path / "a" / "results.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(runs) and "turns_90" in rows[0]
    report = (tmp_path / "a" / "report.md").read_text()
    assert report.count("| IQL |") == 4 and report.count("| optimal (exact) |") == 4
    assert "cell-heading states" in report and "Claims" in report
    assert "175.8" in report  # the paper's figure beside ours for two_walls
    assert cv2.imread(str(tmp_path / "a" / "learning_curves.png")) is not None


def test_compare_seed_reproduces_plan(tmp_path, small_world):
    assert (
        main(
            [
                "compare",
                "--world",
                str(small_world),
                "--algos",
                "iql",
                "--runs",
                "3",
                "--seed",
                "10",
                "--out",
                str(tmp_path / "c"),
            ]
        )
        == 0
    )
    run_12 = next(
        r for r in json.loads((tmp_path / "c" / "results.json").read_text())["runs"] if r["seed"] == 12
    )
    assert (
        main(
            [
                "plan",
                "--world",
                str(small_world),
                "--algo",
                "iql",
                "--seed",
                "12",
                "--out",
                str(tmp_path / "p"),
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "p" / "plan.json").read_text()) == run_12


BAD_WORLDS = {
    "ragged": ("grid: |\n  S...\n  ..G\n", "small.yaml:3:3: grid row 2 has 3 cells"),
    "unreachable": ("grid: |\n  S#.\n  ##G\n", "cannot be reached"),
    "yaml": ("grid: [\n", "YAML syntax error"),
}


@pytest.mark.parametrize("case", sorted(BAD_WORLDS))
def test_bad_world_is_one_line_and_exit_2(tmp_path, case, capsys):
    text, expected = BAD_WORLDS[case]
    path = tmp_path / "small.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["plan", "--world", str(path), "--algo", "iql", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["plan", "--world", "two_walls", "--algo", "dqn"], "invalid choice: 'dqn'"),
        (["plan", "--world", "nowhere", "--algo", "iql"], "no such world file or bundled world"),
        (["plan", "--world", "two_walls", "--algo", "iql", "--gamma", "0"], "--gamma 0.0: must be in (0, 1)"),
        (["plan", "--world", "two_walls", "--algo", "iql", "--max-episodes", "0"], "--max-episodes 0"),
        (["plan", "--world", "two_walls", "--algo", "iql", "--state", "pose"], "invalid choice: 'pose'"),
        (["compare", "--algos", "cql,dqn"], "--algos: unknown 'dqn'"),
        (["compare", "--runs", "0"], "--runs 0"),
        (["compare", "--state", "cell,pose"], "--state: unknown 'pose'"),
        (["compare", "--world", "two_walls", "two_walls"], "give each world once"),
        (["compare", "--algos", "shortest"], "--algos: unknown 'shortest'"),
        (["plan", "--world", "two_walls", "--algo", "iql", "--seed", "-1"], "a seed must be >= 0, got -1"),
        (["compare", "--seed", "-5"], "a seed must be >= 0, got -5"),
        (["compare", "--seed", "x"], "expected a whole number >= 0"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(tmp_path, args, expected, capsys):
    out = tmp_path / "out"
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_no_traceback_from_the_real_command(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("cell_size: -1\ngrid: |\n  S.G\n")
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "iqlsim",
            "plan",
            "--world",
            str(path),
            "--algo",
            "iql",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert done.stderr.strip() == (
        f"iqlsim plan: error: {path}:1:12: 'cell_size' must be positive and finite, got -1 (write metres per cell, e.g. 0.5)"
    )


TINY_WORLD = """\
name: tiny
cell_size: 0.5
grid: |
  ......
  S.#..G
  ......
"""


@pytest.mark.physics
def test_compare_simulate_adds_physics_and_is_independent_of_jobs(tmp_path):
    world = tmp_path / "tiny.yaml"
    world.write_text(TINY_WORLD)
    args = ["compare", "--world", str(world), "--algos", "cql,iql", "--runs", "2", "--simulate"]
    assert main([*args, "--jobs", "2", "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--jobs", "1", "--out", str(tmp_path / "b")]) == 0
    # The runs are the same byte for byte; the recorded command differs by its --out (and --jobs).
    first = _runs_bytes(tmp_path / "a")
    assert first == _runs_bytes(tmp_path / "b")
    assert (tmp_path / "a" / "results.csv").read_bytes() == (tmp_path / "b" / "results.csv").read_bytes()
    runs = json.loads(first)
    assert len(runs) == 2 * 2 + 2
    for run in runs:
        physics = run["physics"]
        assert physics["reached_goal"] is True and physics["collisions"] == 0
        assert physics["torque_rms_nm"]["total"] > 0 and physics["min_clearance_m"] > 0
    with open(tmp_path / "a" / "results.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert float(rows[0]["physics.torque_rms_nm.total"]) == runs[0]["physics"]["torque_rms_nm"]["total"]
    report = (tmp_path / "a" / "report.md").read_text()
    assert "## Physics check" in report and "IQL needs less torque than CQL" in report
    for name in (
        "driven_paths_tiny_cell.png",
        "snapshot_tiny_cell_iql.png",
        "snapshot_tiny_cell_optimal.png",
    ):
        assert cv2.imread(str(tmp_path / "a" / name)) is not None


def test_compare_refuses_a_bad_sim_option_before_training(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["compare", "--simulate", "--jobs", "0", "--out", str(out)]) == 2
    assert "--jobs 0" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    "command", [["plan", "--world", "two_walls", "--algo", "iql"], ["compare", "--runs", "1"]]
)
def test_an_out_that_is_a_file_is_refused_before_any_work(tmp_path, command, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("not a folder")
    assert main([*command, "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "is a file, not a folder" in err and len(err.strip().splitlines()) == 1
    assert blocker.read_text() == "not a folder"


def test_report_redraws_a_compare_from_its_results_byte_for_byte(tmp_path, small_world, capsys):
    first, again = tmp_path / "first", tmp_path / "again"
    args = [
        "compare",
        "--world",
        str(small_world),
        "--algos",
        "cql,nnql",
        "--runs",
        "2",
        "--protocols",
        "paper",
    ]
    assert main([*args, "--out", str(first)]) == 0
    assert main(["report", str(first / "results.json"), "--out", str(again)]) == 0
    for name in ("report.md", "results.csv", "results.json"):
        assert (again / name).read_bytes() == (first / name).read_bytes(), name
    assert (again / "figure_5a.png").exists() and (again / "learning_curves.png").exists()
    bad = tmp_path / "bad.json"
    bad.write_text('{"runs": [{"world": 1}]}')
    capsys.readouterr()
    assert main(["report", str(bad), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.json" in err[0]
    assert not (tmp_path / "x").exists()
