"""Outputs in the world's frame (worlds/frames.py): a ROS map's own coordinates, round trip."""

import csv
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from iqlsim.cli import main
from iqlsim.worlds import load_world
from iqlsim.worlds.frames import GRID, MAP, Frame, world_frame

MAPS = Path(__file__).parent / "fixtures" / "maps" / "ros"
START, GOAL = (-1.875, -0.375), (1.6, 1.4)  # metres in tb3_sandbox's map frame (origin -10, -10)
# world import's default crop (the known area plus 0.5 m, from pixel [131, 137]) grown to the
# uncropped map's 0.1 m cell lines starts the grid at pixel [130, 136].
GRID_CORNER = (-10 + 130 * 0.05, -10 + 136 * 0.05)


def _trace(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_a_ros_map_plans_and_drives_in_the_maps_own_coordinates(tmp_path, capsys):
    world_file = tmp_path / "sandbox.yaml"
    assert (
        main(
            [
                "world", "import", str(MAPS / "tb3_sandbox.yaml"), "--robot", "burger",
                "--start", f"{START[0]},{START[1]}", "--goal", f"{GOAL[0]},{GOAL[1]}",
                "--out", str(world_file),
            ]
        )
        == 0
    )  # fmt: skip
    world = load_world(world_file)
    assert world_frame(world) == Frame(MAP, -3.5, -3.2, 0.0)
    assert (world_frame(world).x_m, world_frame(world).y_m) == pytest.approx(GRID_CORNER)
    half = world.cell_size_m / 2  # (0.1 m cells: what import --robot burger chose)
    out = tmp_path / "run"
    assert main(["run", "--world", str(world_file), "--algo", "shortest", "--out", str(out), "--quiet"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    assert plan["frame"]["frame_id"] == MAP and plan["frame"]["grid_origin"] == [-3.5, -3.2, 0.0]
    first, last = plan["waypoints_m"][0], plan["waypoints_m"][-1]
    # The first and last waypoints are the centres of the cells holding the given map points.
    assert max(abs(first[0] - START[0]), abs(first[1] - START[1])) <= half + 1e-9
    assert max(abs(last[0] - GOAL[0]), abs(last[1] - GOAL[1])) <= half + 1e-9
    sim = json.loads((out / "sim.json").read_text())
    assert sim["frame"]["frame_id"] == MAP and sim["reached_goal"]
    rows = _trace(out / "trace.csv")
    assert {r["frame_id"] for r in rows} == {MAP}
    x0, y0 = float(rows[0]["x"]), float(rows[0]["y"])
    xn, yn = float(rows[-1]["x"]), float(rows[-1]["y"])
    assert math.hypot(x0 - first[0], y0 - first[1]) < 1e-6  # it starts on the first waypoint
    assert math.hypot(xn - last[0], yn - last[1]) < 0.1  # and stops at the goal
    # simulate reads the plan back in its frame and drives it the same.
    again = tmp_path / "again"
    args = ["simulate", "--world", str(world_file), "--plan", str(out / "plan.json"), "--out", str(again)]
    assert main(args) == 0
    assert (again / "trace.csv").read_bytes() == (out / "trace.csv").read_bytes()


def test_a_native_world_stays_in_the_grid_frame(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "--world", "two_walls", "--algo", "shortest", "--out", str(out), "--quiet"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    assert plan["frame"]["frame_id"] == GRID and plan["frame"]["grid_origin"] == [0.0, 0.0, 0.0]
    world = load_world(Path(__file__).parents[1] / "worlds" / "two_walls.yaml")
    x, y = plan["waypoints"][0]
    assert plan["waypoints_m"][0] == list(world.cell_centre_m(x, y))
    assert {r["frame_id"] for r in _trace(out / "trace.csv")} == {GRID}


def test_a_plan_from_another_frame_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--world", "two_walls", "--algo", "shortest", "--out", str(out), "--quiet"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    plan["frame"]["grid_origin"] = [5.0, 0.0, 0.0]
    moved = tmp_path / "moved.json"
    moved.write_text(json.dumps(plan))
    capsys.readouterr()
    args = ["simulate", "--world", "two_walls", "--plan", str(moved), "--out", str(tmp_path / "s")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "frame" in err and "plan again" in err


def _yawed_map(tmp_path, yaw):
    """A 40x20-pixel free map with a wall, its origin at (3, -2) turned by ``yaw``."""
    image = np.full((20, 40), 254, dtype=np.uint8)
    image[0, :] = image[-1, :] = image[:, 0] = image[:, -1] = 0
    image[5:15, 20] = 0
    cv2.imwrite(str(tmp_path / "m.pgm"), image)
    (tmp_path / "m.yaml").write_text(
        f"image: m.pgm\nresolution: 0.1\norigin: [3.0, -2.0, {yaw!r}]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return tmp_path / "m.yaml"


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, 0.3])
def test_a_turned_origin_turns_the_grid_in_the_map_frame(tmp_path, yaw):
    # map_server's origin is the pose of the lower-left pixel: a grid point p is origin + R(yaw) p.
    c, s = math.cos(yaw), math.sin(yaw)

    def map_point(gx, gy):
        return 3.0 + c * gx - s * gy, -2.0 + s * gx + c * gy

    start, goal = map_point(0.55, 1.05), map_point(3.45, 1.05)  # either side of the wall
    world_file = tmp_path / "w.yaml"
    args = ["world", "import", str(_yawed_map(tmp_path, yaw)), "--cell-size", "0.3"]
    args += ["--start", f"{start[0]!r},{start[1]!r}", "--goal", f"{goal[0]!r},{goal[1]!r}"]
    assert main([*args, "--out", str(world_file)]) == 0
    world = load_world(world_file)
    assert world.start == (1, 3) and world.goal == (11, 3)  # the cells of (0.55, 1.05), (3.45, 1.05)
    frame = world_frame(world)
    assert frame.yaw_rad == pytest.approx(yaw)
    out = tmp_path / "run"
    # The default robot needs 0.2 m with its own margin; 0.3 m cells leave the start 0.15 m from the wall.
    args = ["run", "--world", str(world_file), "--algo", "shortest", "--clearance-margin-m", "0.05"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    for (gx, gy), (mx, my) in zip(plan["waypoints"], plan["waypoints_m"]):
        expected = map_point((gx + 0.5) * 0.3, (gy + 0.5) * 0.3)
        assert (mx, my) == pytest.approx(expected, abs=1e-9)
    rows = _trace(out / "trace.csv")
    yaw0 = float(rows[0]["yaw"])  # the robot starts facing its first move, turned into the map
    gx0, gy0 = plan["waypoints"][0]
    gx1, gy1 = plan["waypoints"][1]
    heading_grid = math.atan2(gy1 - gy0, gx1 - gx0)
    assert math.cos(yaw0 - (heading_grid + yaw)) == pytest.approx(1.0, abs=1e-6)
