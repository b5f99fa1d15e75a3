"""Robots and maps as ROS users have them (issue 9): import for a robot, plan, drive, in the
map's frame; sensible endpoints; paths out and in; the four robots on the paper's worlds."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from iqlsim.cli import main
from iqlsim.sim.path_file import export_path, read_path
from iqlsim.sim.robots import resolve_robot
from iqlsim.worlds import load_world, resolve_world
from iqlsim.worlds.cspace import clearance_cells
from iqlsim.worlds.frames import MAP, world_frame
from iqlsim.worlds.lattice import legal_moves, step_distances

MAPS = Path(__file__).parent / "fixtures" / "maps" / "ros"
SHARED_MAPS = ["tb3_sandbox", "map_circular", "depot", "TenByTen", "testmap"]
ROBOTS = ["burger", "waffle_pi", "jackal", "husky"]


def _import(tmp_path, name, *extra) -> Path:
    out = tmp_path / f"{name}.yaml"
    assert (
        main(["world", "import", str(MAPS / f"{name}.yaml"), "--robot", "burger", *extra, "--out", str(out)])
        == 0
    )
    return out


@pytest.mark.physics
@pytest.mark.parametrize("name", SHARED_MAPS)
def test_import_for_burger_then_plan_and_run_work_first_time_in_the_map_frame(tmp_path, name, capsys):
    world_file = _import(tmp_path, name)
    notes = capsys.readouterr().out
    world = load_world(world_file)
    assert world.metadata["imported_for"] == "burger"
    if world.metadata["map_resolution_m"] < resolve_robot("burger").config().footprint_radius_m:
        assert "chose" in notes and f"{world.cell_size_m:g} m cells for burger" in notes
    # The exact references need no training: the map is drivable as imported, with no guessing.
    algo = "optimal" if name == "depot" else "cql"
    plan_dir, run_dir = tmp_path / "plan", tmp_path / "run"
    assert main(["plan", "--world", str(world_file), "--algo", algo, "--out", str(plan_dir), "--quiet"]) == 0
    assert main(["run", "--world", str(world_file), "--algo", algo, "--out", str(run_dir), "--quiet"]) == 0
    plan = json.loads((run_dir / "plan.json").read_text())
    sim = json.loads((run_dir / "sim.json").read_text())
    assert plan["robot"]["name"] == "burger" and plan["frame"]["frame_id"] == MAP
    assert sim["reached_goal"] and sim["collisions"] == 0 and sim["frame"]["frame_id"] == MAP
    assert sim["min_clearance_m"] > 0
    # In the map's frame: the first waypoint is the start cell's centre turned into map coordinates.
    frame = world_frame(world)
    expected = frame.points_out([world.cell_centre_m(*world.start)])[0]
    assert np.allclose(plan["waypoints_m"][0], expected, atol=1e-9)


@pytest.mark.parametrize("name", ["tb3_sandbox", "depot", "map_circular"])
def test_picked_endpoints_are_far_apart_where_the_robot_fits(tmp_path, name, capsys):
    world = load_world(_import(tmp_path, name))
    need = resolve_robot("burger").config().clearance_needed_m
    clearance = clearance_cells(world.obstacles) * world.cell_size_m
    for x, y in (world.start, world.goal):
        assert clearance[y, x] >= need - 1e-9  # never a gap narrower than the robot
        assert legal_moves(world.obstacles)[:, y, x].sum() == 8  # in the open, not in a nook
    space = clearance < need - 1e-9
    moves = step_distances(space, world.start)
    # Far apart: the goal is the farthest cell the robot can reach from the start (the double
    # sweep of worlds/occupancy.py), so nothing reachable is further away.
    assert moves[world.goal[1], world.goal[0]] == moves.max() > 20
    assert "where burger fits" in capsys.readouterr().out


def test_a_map_the_robot_cannot_cross_is_refused_naming_the_passage(tmp_path, capsys):
    out = tmp_path / "narrow.yaml"
    # tb3_sandbox: start inside the hexagon, goal outside it, with Husky: the walls leave no way.
    args = ["world", "import", str(MAPS / "tb3_sandbox.yaml"), "--robot", "husky", "--start", "-1.9,-0.4"]
    assert main([*args, "--goal", "1.6,1.4", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "husky" in err and not out.exists()
    assert ("narrows to" in err and "at cell" in err) or "from an obstacle" in err, err
    # In map metres, as the user gave the endpoints; never the tool's internal cells.
    assert "the start (-1.9, -0.4) m is" in err and "cell [" not in err, err


def test_a_narrow_way_between_given_endpoints_is_named_in_map_metres(tmp_path, capsys):
    out = tmp_path / "narrow.yaml"
    args = ["world", "import", str(MAPS / "tb3_sandbox.yaml"), "--robot", "waffle_pi", "--start", "-1.9,-0.4"]
    assert main([*args, "--goal", "1.6,1.4", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and not out.exists()
    assert (
        "waffle_pi needs 0.37 m from obstacles, but the widest way from the start (-1.9, -0.4) m to the goal "
        "(1.6, 1.4) m narrows to 0.369 m at (1.675, 1.275) m" in err
    ), err


def test_a_native_world_too_tight_for_a_robot_is_refused_before_training(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--world", "corridors", "--algo", "iql", "--robot", "jackal", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "narrows to 0.25 m at cell [10, 16]" in err and "--cell-size 1.07" in err and not out.exists()
    # The cell size it names works.
    assert main(["run", "--world", "corridors", "--algo", "shortest", "--robot", "jackal", "--cell-size", "1.07",
                 "--out", str(out), "--quiet"]) == 0  # fmt: skip
    assert json.loads((out / "sim.json").read_text())["reached_goal"]


@pytest.mark.physics
@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("world", ["two_walls", "mixed_obstacles"])
def test_the_four_robots_drive_both_paper_worlds(tmp_path, capsys, robot, world):
    out = tmp_path / "run"
    args = ["run", "--world", world, "--algo", "iql", "--protocol", "paper", "--robot", robot]
    assert main([*args, "--cell-size", "fit", "--out", str(out), "--quiet"]) == 0
    chosen = json.loads((out / "plan.json").read_text())["cell_size_m"]
    assert (
        f"iqlsim run: --cell-size fit: {world} at {chosen:g} m a cell for {robot}" in capsys.readouterr().err
    )
    sim = json.loads((out / "sim.json").read_text())
    assert sim["reached_goal"] and sim["collisions"] == 0 and sim["min_clearance_m"] > 0
    limit = resolve_robot(robot).config().motor_torque_limit_nm
    assert max(sim["torque_peak_nm"]["left"], sim["torque_peak_nm"]["right"]) <= limit + 1e-9
    assert sim["time_at_torque_limit_s"] < 0.1 * sim["time_s"]
    plan = json.loads((out / "plan.json").read_text())
    assert plan["robot"]["inflated_cells"] == 0  # fit: the grid as the paper drew it
    assert plan["cell_size_m"] >= 0.5


@pytest.mark.physics
@pytest.mark.parametrize("fmt", ["nav_path", "echo", "csv"])
@pytest.mark.parametrize("world_kind", ["native", "ros_yaw"])
def test_export_then_simulate_path_reproduces_the_plans_own_simulation(tmp_path, fmt, world_kind):
    if world_kind == "native":
        world = "two_walls"
    else:  # nav2's test map, whose origin turns the grid by 1 rad in the map frame
        world = str(tmp_path / "testmap.yaml")
        args = ["world", "import", str(MAPS / "testmap.yaml"), "--robot", "burger", "--out", world]
        assert main(args) == 0
        assert world_frame(load_world(world)).yaw_rad == 1.0
    run_dir = tmp_path / "run"
    assert main(["run", "--world", world, "--algo", "cql", "--out", str(run_dir), "--quiet"]) == 0
    exported = tmp_path / f"path.{'csv' if fmt == 'csv' else 'yaml'}"
    assert main(["path", "export", str(run_dir / "plan.json"), "--format", fmt, "--out", str(exported)]) == 0
    again = tmp_path / "again"
    assert main(["simulate", "--world", world, "--path", str(exported), "--out", str(again)]) == 0
    assert (again / "trace.csv").read_bytes() == (run_dir / "trace.csv").read_bytes()
    first, second = (json.loads((d / "sim.json").read_text()) for d in (run_dir, again))
    assert second["path"]["format"] == fmt and second["path"]["poses"] == len(first["plan"]["waypoints"])
    assert {k: v for k, v in first.items() if k != "plan"} == {k: v for k, v in second.items() if k != "path"}


def test_a_nav_path_is_a_nav_msgs_path_and_its_echo_form_what_ros2_topic_echo_prints():
    import yaml

    plan = {"waypoints_m": [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], "frame": {"frame_id": "map"}}
    echo = export_path(plan, "echo")
    assert echo.endswith("\n---\n") and "&" not in echo and "*" not in echo  # no YAML anchors
    text = export_path(plan, "nav_path")
    assert echo == text + "---\n" and not text.rstrip().endswith("---")
    message = yaml.safe_load(text)
    assert message["header"]["frame_id"] == "map"
    poses = message["poses"]
    assert [p["header"]["frame_id"] for p in poses] == ["map"] * 3
    quaternions = [p["pose"]["orientation"] for p in poses]
    assert all(math.isclose(q["z"] ** 2 + q["w"] ** 2, 1.0) for q in quaternions)
    yaws = [2 * math.atan2(q["z"], q["w"]) for q in quaternions]
    assert yaws == pytest.approx([0.0, math.pi / 2, math.pi / 2])  # each faces the next; the last as before


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("x,y\n1,1\n", "at least two"),
        ("x,y\n1,1\n99,1\n", "lies off world"),
        ("x,y,frame_id\n1,1,odom\n2,1,odom\n", "frame 'odom'"),
        ("1,1\nabc,2\n", ":2: expected x,y"),
        ("header:\n  frame_id: grid\nposes: []\n---\nheader: {}\nposes: []\n", "holds 2 messages"),
        ("header:\n  frame_id: grid\nposes:\n- pose: {}\n", "poses[0] has no pose.position"),
    ],
)
def test_a_bad_path_file_gets_one_line(tmp_path, capsys, text, says):
    path = tmp_path / "path.txt"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", "--world", "two_walls", "--path", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err, err
    assert not out.exists()


def test_a_csv_from_another_planner_drives_without_a_header(tmp_path):
    world = resolve_world("two_walls")
    path = tmp_path / "mine.csv"
    centres = [world.cell_centre_m(x, y) for x, y in [world.start, (world.start[0] + 1, world.start[1])]]
    path.write_text("".join(f"{x},{y}\n" for x, y in centres))
    driven = read_path(path, world)
    assert driven.fmt == "csv" and driven.frame_id == "grid" and np.array_equal(driven.waypoints_m, centres)


@pytest.mark.physics
def test_compare_gives_the_physics_verdicts_per_robot(tmp_path):
    out = tmp_path / "c"
    args = ["compare", "--world", "two_walls", "--algos", "cql,iql", "--runs", "3", "--simulate", "--quiet"]
    args += ["--robots", "burger,husky", "--cell-size", "fit", "--snapshot-px", "64"]
    assert main([*args, "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    assert [r["name"] for r in results["robots"]] == ["burger", "husky"]
    assert results["robots"][1]["cell_size_m"]["two_walls"] == 1.7
    learner_runs = [r for r in results["runs"] if r["algo"] in ("cql", "iql")]
    assert len(learner_runs) == 6  # planned once: the fitted grids are the same for both robots
    for run in results["runs"]:
        assert set(run["physics"]) == {"burger", "husky"}
    heavy = [
        r["physics"]["husky"]["torque_rms_nm"]["total"]
        for r in learner_runs
        if r["physics"]["husky"]["reached_goal"]
    ]
    light = [
        r["physics"]["burger"]["torque_rms_nm"]["total"]
        for r in learner_runs
        if r["physics"]["burger"]["reached_goal"]
    ]
    assert min(heavy) > 10 * max(light)  # a 50 kg Husky is not a 1 kg Burger
    report = (out / "report.md").read_text()
    assert "## The paper's physical claims, robot by robot" in report
    table = report.split("robot by robot")[1].split("##")[0]
    assert "| `burger` | 0.5 m | two_walls |" in table and "| `husky` | 1.7 m | two_walls |" in table
    assert "## Physics check (pybullet), robot `husky`" in report and "peak / motor limit" in report
    assert (out / "snapshot_husky_two_walls_cell_iql.png").exists()
    header = (out / "results.csv").read_text().splitlines()[0]
    assert "physics.husky.torque_limit_used.total" in header


def test_robots_that_plan_on_different_grids_are_refused_together(tmp_path, capsys):
    args = ["compare", "--world", "two_walls", "--algos", "cql", "--runs", "1", "--simulate"]
    assert main([*args, "--robots", "burger,waffle_pi", "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "plan on different grids" in err and "--cell-size fit" in err and not (tmp_path / "c").exists()


@pytest.mark.physics
def test_a_path_from_another_planner_sits_beside_the_planners_in_the_report(tmp_path):
    plan_dir = tmp_path / "mine"
    assert (
        main(["plan", "--world", "two_walls", "--algo", "shortest", "--out", str(plan_dir), "--quiet"]) == 0
    )
    mine = tmp_path / "other_planner.csv"
    assert main(["path", "export", str(plan_dir / "plan.json"), "--format", "csv", "--out", str(mine)]) == 0
    out = tmp_path / "c"
    args = ["compare", "--world", "two_walls", "--algos", "cql,iql", "--runs", "3", "--protocols", "paper"]
    args += ["--simulate", "--robots", "burger,jackal", "--cell-size", "fit", "--path", str(mine), "--quiet"]
    args += ["--snapshot-px", "64"]  # small snapshots: the test is about the tables
    assert main([*args, "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    (path,) = results["paths"]
    assert path["label"] == "other_planner" and set(path["physics"]) == {"burger", "jackal"}
    # The exported shortest path drives as the shortest reference's plan does, robot by robot.
    shortest = next(r for r in results["runs"] if r["algo"] == "shortest")
    scales = {}
    for robot in ("burger", "jackal"):
        driven = dict(path["physics"][robot])
        scales[robot] = driven.pop("path_scaled_by")  # --cell-size fit scales the path with the cells
        assert driven == shortest["physics"][robot]
    report = (out / "report.md").read_text()
    assert report.count("| path `other_planner`") == 2  # one table per robot
    for scale in scales.values():  # a scaled path says so in its row
        row = (
            "| path `other_planner` | 1/1 |"
            if scale == 1.0
            else f"(scaled {scale:g}x with the cells) | 1/1 |"
        )
        assert row in report
    # 'iqlsim report' draws the same report from the saved results, robots and paths included.
    again = tmp_path / "again"
    again.mkdir()
    assert main(["report", str(out / "results.json"), "--out", str(again)]) == 0
    redrawn = (again / "report.md").read_text()
    assert redrawn.split("## Snapshots")[0].rstrip() == report.split("## Snapshots")[0].rstrip()
    assert json.loads((again / "results.json").read_text())["paths"] == results["paths"]


def test_the_diffdrive_env_takes_a_robot_by_name():
    import gymnasium

    import iqlsim  # noqa: F401  (registers the envs)

    env = gymnasium.make("iqlsim/DiffDrive-v0", robot="husky")
    try:
        assert env.unwrapped.config.robot == "husky" and env.unwrapped.config.motor_torque_limit_nm == 28.0
        assert env.action_space.high[0] == 1.0  # a fraction of that limit
    finally:
        env.close()
    with pytest.raises(ValueError, match="either robot"):
        from iqlsim.sim.config import SimConfig
        from iqlsim.sim.diffdrive_env import DiffDriveEnv

        DiffDriveEnv(robot="husky", config=SimConfig())
