"""``iqlsim plan`` and ``iqlsim compare`` end to end on a small world, and their bad-input errors."""

import csv
import io
import json
import re
import subprocess
import sys

import cv2
import pytest

import iqlsim.planner.train
import iqlsim.progress
from iqlsim import planner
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
    assert main([*args, "--protocol", "settled", "--out", str(out)]) in (0, 4)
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
        (["plan", "--world", "two_walls", "--algo", "iql", "--max-episodes", "-1"], "--max-episodes -1"),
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
        physics = run["physics"]["default"]  # the one robot that drove them: the default
        assert physics["reached_goal"] is True and physics["collisions"] == 0
        assert physics["torque_rms_nm"]["total"] > 0 and physics["min_clearance_m"] > 0
    with open(tmp_path / "a" / "results.csv") as handle:
        rows = list(csv.DictReader(handle))
    total = runs[0]["physics"]["default"]["torque_rms_nm"]["total"]
    assert float(rows[0]["physics.default.torque_rms_nm.total"]) == total
    report = (tmp_path / "a" / "report.md").read_text()
    assert "## Physics check" in report and "less torque (RMS)" in report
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


class Terminal(io.StringIO):
    """A stderr that says it is a terminal (as in an interactive shell): progress is a tqdm bar."""

    def isatty(self) -> bool:
        return True


@pytest.fixture
def frequent_progress(monkeypatch):
    """A progress report at every return of the kernel (every 1024 moves) and a plain line at
    every report."""
    monkeypatch.setattr(planner.train, "PROGRESS_INTERVAL_S", 0.0)
    monkeypatch.setattr(planner.train, "PAUSE_STEPS", 1024)
    monkeypatch.setattr(iqlsim.progress, "LINE_INTERVAL_S", 0.0)


def _files(out) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(out.iterdir())}


@pytest.mark.parametrize("stderr", ["pipe", "terminal"])
def test_plan_progress_is_on_stderr_only_and_changes_no_output(
    tmp_path, small_world, frequent_progress, monkeypatch, capsys, stderr
):
    out = tmp_path / "out"
    args = ["plan", "--world", str(small_world), "--algo", "cql", "--seed", "2", "--out", str(out)]
    seen = {}
    for flags in ([], ["--quiet"]):
        terminal = Terminal()
        if stderr == "terminal":
            monkeypatch.setattr(sys, "stderr", terminal)
        assert main([*args, *flags]) == 0
        captured = capsys.readouterr()
        seen[bool(flags)] = (_files(out), captured.out, captured.err + terminal.getvalue())
    (files, stdout, progress), (quiet_files, quiet_stdout, quiet_progress) = seen[False], seen[True]
    assert files == quiet_files and stdout == quiet_stdout
    assert "training" not in stdout and quiet_progress == ""  # the run converges: no hint either
    if stderr == "terminal":
        assert "\r" in progress and "training cql on small" in progress and " steps, greedy " in progress
    else:
        lines = progress.splitlines()
        assert len(lines) > 1 and all(
            line.startswith("iqlsim plan: training cql on small: episode ") for line in lines
        )
        assert lines[-1].endswith(" s") and ", done, " in lines[-1] and "greedy path" in lines[-1]


@pytest.mark.parametrize("quiet", ["--quiet", "--no-progress"])
def test_compare_progress_counts_runs_on_stderr_and_changes_no_output(
    tmp_path, small_world, frequent_progress, capsys, quiet
):
    args = ["compare", "--world", str(small_world), "--algos", "cql,sarsa", "--runs", "2"]
    args += ["--max-episodes", "60", "--jobs", "1"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    shown = capsys.readouterr()
    assert main([*args, quiet, "--out", str(tmp_path / "b")]) == 0
    hushed = capsys.readouterr()
    files, quiet_files = _files(tmp_path / "a"), _files(tmp_path / "b")
    for name in set(files) - {"results.json", "report.md"}:  # those two record the command
        assert files[name] == quiet_files[name], name
    assert _runs_bytes(tmp_path / "a") == _runs_bytes(tmp_path / "b")
    command = re.compile(rb"^Command: .*$", re.M)
    assert command.sub(b"", files["report.md"]) == command.sub(b"", quiet_files["report.md"])
    assert shown.out.replace(str(tmp_path / "a"), "X") == hushed.out.replace(str(tmp_path / "b"), "X")
    progress = [line for line in shown.err.splitlines() if "training:" in line]
    assert progress and all(line.startswith("iqlsim compare: training: ") for line in progress)
    assert "; cql seed 0 on small (cell, anneal+max_episodes=60): episode " in shown.err
    assert progress[-1].startswith("iqlsim compare: training: 4/4 runs done, ")
    # One SARSA run ends the budget short of its optimum: the line says so, quiet or not.
    hint = (
        "iqlsim compare: 1 of 2 sarsa runs under anneal+max_episodes=60 did not reach their own optimum; they "
        "ended their budget short of their own exact optimum; SARSA's on-policy values"
    )
    assert hint in shown.err and "--algo cql" in shown.err
    assert [line for line in hushed.err.splitlines() if "training" in line] == []
    assert hint in hushed.err


@pytest.mark.parametrize(
    ("options", "head", "expected"),
    [
        (
            ["--algo", "cql", "--protocol", "settled", "--max-episodes", "40"],
            "did not converge",
            "it stopped at its limit of 40 episodes: raise --max-episodes, or leave it 0",
        ),
        (
            ["--algo", "iql", "--protocol", "settled", "--max-episodes", "20"],
            "did not converge",
            "IQL does not settle under the 'settled' protocol, by design",
        ),
        (
            ["--algo", "iql", "--max-episodes", "30"],
            "did not reach its own optimum",
            "after its 30-episode budget its greedy path is 1.03% below its own exact optimum",
        ),
    ],
)
def test_an_unconverged_plan_ends_with_a_hint_on_stderr(
    tmp_path, small_world, capsys, options, head, expected
):
    code = main(["plan", "--world", str(small_world), *options, "--quiet", "--out", str(tmp_path / "o")])
    assert code == 0, capsys.readouterr().err
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"iqlsim plan: the run {head}; ")
    assert expected in lines[0] and "did not converge" not in captured.out.replace("did not converge in", "")


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        (
            ["--algo", "cql", "--protocol", "settled", "--max-episodes", "3"],
            "cql trained 3 episodes under protocol 'settled+max_episodes=3'",
        ),
        (
            ["--algo", "cql", "--protocol", "settled", "--max-episodes", "20", "--max-steps", "3"],
            "20 of its episodes were cut at 3 moves (raise --max-steps",
        ),
        (
            ["--algo", "sarsa", "--protocol", "paper", "--max-episodes", "2"],
            "SARSA's values follow its own exploring moves",
        ),
    ],
)
@pytest.mark.parametrize("command", ["plan", "run"])
def test_a_learner_with_no_plan_exits_4_with_one_line_and_a_marked_plan(
    tmp_path, small_world, capsys, options, expected, command
):
    out = tmp_path / "o"
    scale = ["--cell-size", "1"]  # room for the default robot, which 'run' drives
    assert main([command, "--world", str(small_world), *scale, *options, "--quiet", "--out", str(out)]) == 4
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"iqlsim {command}: no plan: ") and expected in err[0]
    assert "--max-episodes, now" in err[0] or "--max-steps" in err[0] or "SARSA" in err[0]
    record = json.loads((out / "plan.json").read_text())
    assert record["plan_found"] is False and record["waypoints"] == [] and record["metrics"] is None
    assert not (out / "sim.json").exists()  # run drives nothing
    # simulate refuses the marked plan in one line, exit 2, naming why
    assert main(["simulate", "--plan", str(out / "plan.json"), "--out", str(tmp_path / "s")]) == 2
    assert "plan_found: false" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["plan", "run", "compare"])
def test_the_help_names_quiet(command, capsys):
    assert main([command, "--help"]) == 0
    text = capsys.readouterr().out
    assert "--quiet" in text and "--no-progress" not in text
