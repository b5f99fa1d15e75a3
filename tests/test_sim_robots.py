"""Robot presets (sim/robots.py): the bundled robots, robot files, --robot, and each robot driving."""

import json
import textwrap

import pytest

from iqlsim.cli import main
from iqlsim.sim.config import SimConfig
from iqlsim.sim.robots import ROBOT_FIELDS, RobotError, parse_robot, resolve_robot, robot_names

ROBOTS = ["burger", "waffle_pi", "jackal", "husky"]

#: An L-shaped corridor (a straight, a turn, a straight), in cells wide enough for each robot.
L_CORRIDOR = """\
name: ell
cell_size: {cell}
grid: |
  #######
  #S....#
  ####..#
  ####..#
  ####.G#
  #######
"""
CELL = {"burger": 0.5, "waffle_pi": 0.75, "jackal": 1.1, "husky": 1.7}


def test_the_four_platforms_are_bundled_and_valid():
    assert set(ROBOTS) <= set(robot_names())
    for name in ROBOTS:
        robot = resolve_robot(name)
        assert robot.name == name and robot.sources and robot.title
        config = robot.config().validate()
        assert config.robot == name
        assert set(robot.values) <= set(ROBOT_FIELDS)


def test_published_numbers_are_the_ones_in_the_files():
    # A few figures from the manufacturers' specifications (docs/robots.md gives the sources).
    burger, waffle, jackal, husky = (resolve_robot(n).config() for n in ROBOTS)
    assert (burger.robot_mass_kg, burger.wheel_radius_m, burger.track_width_m) == (1.0, 0.033, 0.160)
    assert (burger.max_speed_mps, burger.max_omega_radps, burger.motor_torque_limit_nm) == (0.22, 2.84, 1.4)
    assert (waffle.robot_mass_kg, waffle.track_width_m, waffle.motor_torque_limit_nm) == (1.8, 0.287, 2.7)
    assert (jackal.chassis_length_m, jackal.chassis_width_m) == (0.508, 0.430)
    # Jackal's published top speed is 2.0 m/s; the preset drives at a navigation limit of 1.0 m/s
    # (docs/robots.md: at 2.0 the follower cuts the grid's 45-degree corners by 0.3 m).
    assert jackal.max_speed_mps == 1.0
    assert (husky.robot_mass_kg, husky.chassis_length_m, husky.chassis_width_m) == (50.0, 0.990, 0.670)
    assert husky.footprint_radius_m == pytest.approx(0.5977, abs=1e-4)


@pytest.mark.parametrize("name", ROBOTS)
def test_each_robot_drives_a_corridor_with_a_turn(tmp_path, name):
    world = tmp_path / "ell.yaml"
    world.write_text(L_CORRIDOR.format(cell=CELL[name]))
    out = tmp_path / "out"
    args = ["run", "--world", str(world), "--algo", "shortest", "--robot", name, "--out", str(out), "--quiet"]
    assert main(args) == 0
    sim = json.loads((out / "sim.json").read_text())
    assert sim["reached_goal"] and sim["collisions"] == 0
    assert sim["config"]["robot"] == name
    assert sim["config"]["motor_torque_limit_nm"] == resolve_robot(name).config().motor_torque_limit_nm
    assert 0 < sim["torque_limit_used"]["total"] <= 1.0 + 1e-9
    assert sim["time_at_torque_limit_s"] < 0.25 * sim["time_s"]


def test_options_override_the_robot_file(tmp_path, capsys):
    world = tmp_path / "ell.yaml"
    world.write_text(L_CORRIDOR.format(cell=1.7))
    out = tmp_path / "out"
    args = ["run", "--world", str(world), "--algo", "shortest", "--robot", "husky", "--max-speed-mps", "0.5"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    config = json.loads((out / "sim.json").read_text())["config"]
    assert config["max_speed_mps"] == 0.5 and config["robot_mass_kg"] == 50.0


def test_a_robot_too_big_for_the_world_is_refused_before_planning(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "--world", "corridors", "--algo", "cql", "--robot", "husky", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "husky needs 0.848 m" in err and "0.5 m cells" in err, err
    assert "narrows to 0.25 m at cell" in err and "--cell-size 1.7" in err
    assert not out.exists()


def test_an_unknown_robot_gets_one_line_naming_the_choices(capsys):
    assert (
        main(["simulate", "--world", "two_walls", "--plan", "x.json", "--out", "o", "--robot", "r2d2"]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "r2d2" in err and "burger" in err and "husky" in err


GOOD = """\
name: mine
title: My robot
sources: [my datasheet]
robot_mass_kg: 2.0
"""


@pytest.mark.parametrize(
    ("text", "where", "says"),
    [
        (GOOD + "wheel_radius: 0.05\n", ":5:1:", "unknown key 'wheel_radius'"),
        (GOOD + "robot_mass_kg: 3\n", ":5:1:", "given twice"),
        (GOOD.replace("2.0", "heavy"), ":4:16:", "must be a number"),
        (GOOD.replace("2.0", "-2.0"), ":4:16:", "must be in (0, 1,000]"),
        (GOOD.replace("2.0", ".nan"), ":4:16:", "finite"),
        (GOOD + "chassis_shape: sphere\n", ":5:16:", "one of cylinder, box"),
        (GOOD.replace("name: mine\n", ""), ":1:1:", "'name' is missing"),
        (GOOD.replace("[my datasheet]", "[]"), ":3:10:", "list of where the numbers come from"),
        (
            GOOD + "track_width_m: 0.5\n",
            ":",
            "outside the chassis: narrow the track or enlarge chassis_radius_m",
        ),
        (GOOD + "a: &x 1\nb: *x\n", ":5:4:", "anchors and aliases"),
        ("- a list\n", ":1:1:", "must be a YAML mapping"),
        ("? [a, b]\n: 1\n", ":1:3:", "a key must be a plain word"),
        ("name: [\n", ":2:1:", "YAML syntax error"),
    ],
)
def test_a_bad_robot_file_gets_one_line_with_the_place_and_the_fix(tmp_path, capsys, text, where, says):
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    with pytest.raises(RobotError) as caught:
        parse_robot(text, str(path))
    message = str(caught.value)
    assert message.startswith(f"{path}{where}") and says in message, message
    assert "(" in message or ": narrow" in message  # what to do about it
    assert (
        main(["simulate", "--world", "two_walls", "--plan", "p.json", "--out", "o", "--robot", str(path)])
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err


def test_a_robot_file_from_anywhere(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(GOOD + "motor_torque_limit_nm: 2.5\n")
    robot = resolve_robot(str(path))
    assert robot.name == "mine" and robot.config().motor_torque_limit_nm == 2.5
    assert robot.config().wheel_radius_m == SimConfig().wheel_radius_m  # the rest: the defaults


def test_a_box_chassis_must_hold_its_wheels():
    text = textwrap.dedent(GOOD) + "chassis_shape: box\nchassis_length_m: 0.3\nchassis_width_m: 0.1\n"
    with pytest.raises(RobotError, match="wheels outside the chassis"):
        parse_robot(text, "box.yaml")
