"""The paper's own planner under the default protocol gives a drivable plan where users try it.

`iqlsim plan --world W --algo iql` with nothing else given, on every bundled world, for every
robot preset on two_walls, and on an imported ROS map: a plan (exit 0, ``plan_found``), judged
by the oracle and saying so. `iqlsim run` drives one of them to the goal. A learner that gives
no plan exits 4 instead (tests/test_cli_plan_compare.py), never 2.
"""

import json
from pathlib import Path

import pytest

from iqlsim.cli import main

MAPS = Path(__file__).parent / "fixtures" / "maps"

CASES = [
    ("two_walls", "burger"),
    ("two_walls", "waffle_pi"),
    ("two_walls", "jackal"),
    ("two_walls", "husky"),
    ("mixed_obstacles", None),
    ("u_trap", None),
    ("corridors", None),
    ("clutter", None),
    ("tb3_sandbox", "burger"),
]


def _world(tmp_path: Path, name: str) -> str:
    if name != "tb3_sandbox":
        return name
    imported = tmp_path / "tb3.yaml"
    args = ["world", "import", str(MAPS / "ros" / "tb3_sandbox.yaml"), "--robot", "burger"]
    assert main([*args, "--out", str(imported)]) == 0
    return str(imported)


@pytest.mark.parametrize(("world", "robot"), CASES)
def test_iql_with_the_defaults_gives_a_plan_judged_by_the_oracle(tmp_path, capsys, world, robot):
    out = tmp_path / "plan"
    args = ["plan", "--world", _world(tmp_path, world), "--algo", "iql", "--quiet", "--out", str(out)]
    assert main([*args, *(["--robot", robot] if robot else [])]) == 0
    record = json.loads((out / "plan.json").read_text())
    assert record["plan_found"] and len(record["waypoints"]) >= 2
    assert record["protocol"] == "anneal" and record["episodes_trained"] == record["config"]["max_episodes"]
    oracle = record["oracle"]
    assert record["converged"] == oracle["reached_optimal"]
    captured = capsys.readouterr()
    said = "within 1% of its own optimum from episode" if record["converged"] else "not within 1% of its own"
    assert said in captured.out
    if not record["converged"]:  # one line on stderr says why, and which docs
        assert captured.err.count("\n") == 1 and "did not reach its own optimum" in captured.err


@pytest.mark.physics
def test_run_drives_the_default_iql_plan_to_the_goal(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "--world",
                "mixed_obstacles",
                "--algo",
                "iql",
                "--robot",
                "burger",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    sim = json.loads((out / "sim.json").read_text())
    assert sim["reached_goal"] and sim["collisions"] == 0
    assert json.loads((out / "plan.json").read_text())["converged"]  # IQL reaches its optimum here
