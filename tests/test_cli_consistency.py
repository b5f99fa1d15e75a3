"""The command line behaves the same way across commands (issue 11's first-use findings)."""

from __future__ import annotations

import json

import pytest

from iqlsim.cli import main


@pytest.mark.physics
def test_a_robot_that_does_not_reach_the_goal_exits_3_unless_allowed(tmp_path, capsys):
    args = ["run", "--world", "two_walls", "--algo", "shortest", "--time-limit-s", "2", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 3
    assert (
        json.loads((tmp_path / "a" / "sim.json").read_text())["failure"] == "timeout"
    )  # written all the same
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        err[-1]
        == "iqlsim run: the robot did not reach the goal (timeout): exit 3 ('--allow-failure' exits 0)"
    )
    assert main([*args, "--allow-failure", "--out", str(tmp_path / "b")]) == 0
    plan = str(tmp_path / "a" / "plan.json")
    assert main(["simulate", "--plan", plan, "--time-limit-s", "2", "--out", str(tmp_path / "c")]) == 3


def test_world_validate_takes_a_bundled_name_as_every_command_does(capsys):
    assert main(["world", "validate", "two_walls", "mixed_obstacles"]) == 0
    assert capsys.readouterr().out.splitlines()[:2] == ["two_walls: ok", "mixed_obstacles: ok"]


@pytest.mark.parametrize("option", ["--algos", "--state", "--protocols", "--world"])
def test_an_option_given_twice_is_refused_not_silently_replaced(tmp_path, capsys, option):
    value = {"--algos": "cql", "--state": "cell", "--protocols": "paper", "--world": "two_walls"}[option]
    args = ["compare", option, value, option, value, "--runs", "1", "--out", str(tmp_path / "o")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{option} is given twice" in err
    assert not (tmp_path / "o").exists()


def test_compare_takes_worlds_comma_separated_like_its_other_lists(tmp_path):
    out = tmp_path / "o"
    args = ["compare", "--world", "two_walls,mixed_obstacles", "--algos", "cql", "--runs", "1", "--quiet"]
    assert main([*args, "--jobs", "1", "--out", str(out)]) == 0
    assert {w["name"] for w in json.loads((out / "results.json").read_text())["worlds"]} == {
        "two_walls",
        "mixed_obstacles",
    }


@pytest.mark.physics
def test_simulate_takes_the_world_cell_size_and_robot_the_plan_records(tmp_path):
    plan = tmp_path / "p"
    args = [
        "plan",
        "--world",
        "two_walls",
        "--algo",
        "shortest",
        "--robot",
        "waffle_pi",
        "--cell-size",
        "fit",
    ]
    assert main([*args, "--out", str(plan), "--quiet"]) == 0
    assert main(["simulate", "--plan", str(plan / "plan.json"), "--out", str(tmp_path / "s")]) == 0
    sim = json.loads((tmp_path / "s" / "sim.json").read_text())
    assert sim["config"]["robot"] == "waffle_pi" and sim["reached_goal"]


def test_simulate_of_a_path_still_needs_the_world(tmp_path, capsys):
    path = tmp_path / "p.csv"
    path.write_text("x,y\n0.75,0.75\n1.25,0.75\n")
    assert main(["simulate", "--path", str(path), "--out", str(tmp_path / "s")]) == 2
    assert "give --world" in capsys.readouterr().err


@pytest.mark.parametrize("text, says", [(None, "no such plan file"), ("{bad", "not a plan.json (not JSON)")])
def test_simulate_without_world_names_what_is_wrong_with_the_plan(tmp_path, capsys, text, says):
    plan = tmp_path / "plan.json"
    if text is not None:
        plan.write_text(text)
    assert main(["simulate", "--plan", str(plan), "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err and not (tmp_path / "s").exists()


@pytest.mark.parametrize("command", ["plan", "run", "simulate", "compare"])
def test_help_groups_say_what_their_options_are_not_which_class_holds_them(capsys, command):
    assert main([command, "--help"]) == 0
    titles = [line for line in capsys.readouterr().out.splitlines() if line and not line[0].isspace()]
    assert titles and not any("Config" in line for line in titles), titles
    assert any(
        line.startswith(("robot, controller", "hyper-parameters of the grid learners")) for line in titles
    )
