"""World -> ROS / MovingAI / PNG -> world keeps every cell, the start and the goal."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from iqlsim.cli import main
from iqlsim.worlds.generate import random_world
from iqlsim.worlds.world import bundled_world_names, bundled_world_path, load_world, load_world_checked

MAPS = Path(__file__).parent / "fixtures" / "maps"
BUNDLED = bundled_world_names()


def _export(world_file, fmt, out_dir):
    assert main(["world", "export", str(world_file), "--format", fmt, "--out", str(out_dir)]) == 0


def _import(src, out, *args):
    assert main(["world", "import", str(src), "--out", str(out), *map(str, args)]) == 0
    return load_world(out)


def _same(a, b):
    assert a.obstacles.shape == b.obstacles.shape
    assert (a.obstacles == b.obstacles).all()
    assert (a.start, a.goal) == (b.start, b.goal)
    assert a.cell_size_m == b.cell_size_m


@pytest.mark.parametrize("name", BUNDLED)
def test_world_to_ros_and_back(name, tmp_path, capsys):
    world = load_world(bundled_world_path(name))
    _export(name, "ros", tmp_path / "ros")
    document = yaml.safe_load((tmp_path / "ros" / "map.yaml").read_text())
    assert document == {
        "image": "map.pgm",
        "mode": "trinary",
        "resolution": world.cell_size_m,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.25,
    }
    pixels = cv2.imread(str(tmp_path / "ros" / "map.pgm"), cv2.IMREAD_UNCHANGED)
    assert set(np.unique(pixels)) <= {0, 254}
    assert (pixels == 0).tolist() == world.obstacles[::-1].tolist()  # the PGM's first row is north
    # ROS takes start and goal in metres; the cell centres bring back the same cells.
    start_m = "{},{}".format(*world.cell_centre_m(*world.start))
    goal_m = "{},{}".format(*world.cell_centre_m(*world.goal))
    back = _import(
        tmp_path / "ros" / "map.yaml", tmp_path / "back.yaml", "--start", start_m, "--goal", goal_m
    )
    _same(world, back)


def test_imported_ros_map_keeps_its_origin_through_export(tmp_path, capsys):
    c, s = math.cos(1.0), math.sin(1.0)
    # testmap's origin is [2, 3] turned by 1 rad: these are its pixels (0, 0) and (9, 9).
    start, goal = (2.0 + 0.05 * (c - s), 3.0 + 0.05 * (s + c)), (2.0 + 0.95 * (c - s), 3.0 + 0.95 * (s + c))
    ends = ["--start", f"{start[0]!r},{start[1]!r}", "--goal", f"{goal[0]!r},{goal[1]!r}"]
    first = _import(MAPS / "ros" / "testmap.yaml", tmp_path / "a.yaml", *ends)
    _export(tmp_path / "a.yaml", "ros", tmp_path / "ros")
    assert yaml.safe_load((tmp_path / "ros" / "map.yaml").read_text())["origin"] == [2.0, 3.0, 1.0]
    second = _import(tmp_path / "ros" / "map.yaml", tmp_path / "b.yaml", *ends)
    _same(first, second)


def test_ros_map_to_world_and_back_keeps_the_free_pixels(tmp_path, capsys):
    source = cv2.imread(str(MAPS / "ros" / "testmap.pgm"), cv2.IMREAD_UNCHANGED)
    _import(MAPS / "ros" / "testmap.yaml", tmp_path / "w.yaml")
    _export(tmp_path / "w.yaml", "ros", tmp_path / "ros")
    exported = cv2.imread(str(tmp_path / "ros" / "map.pgm"), cv2.IMREAD_UNCHANGED)
    assert ((exported == 254) == (source == 254)).all()


@pytest.mark.parametrize("name", BUNDLED)
def test_world_to_movingai_and_back(name, tmp_path, capsys):
    world = load_world(bundled_world_path(name))
    _export(name, "movingai", tmp_path / "mai")
    map_file, scen_file = tmp_path / "mai" / f"{name}.map", tmp_path / "mai" / f"{name}.map.scen"
    rows = map_file.read_text().splitlines()
    assert rows[:4] == ["type octile", f"height {world.height}", f"width {world.width}", "map"]
    assert rows[4:] == [
        row.replace("S", ".").replace("G", ".").replace("#", "@") for row in world.grid_rows()
    ]
    fields = scen_file.read_text().splitlines()[1].split("\t")
    # The .scen's coordinates are (column, row from the top).
    assert [int(v) for v in fields[4:8]] == [
        world.start[0],
        world.height - 1 - world.start[1],
        world.goal[0],
        world.height - 1 - world.goal[1],
    ]
    back = _import(map_file, tmp_path / "back.yaml", "--scen", scen_file, "--index", "0")
    _same(world, back)


@pytest.mark.parametrize("name", BUNDLED)
def test_world_to_png_and_back(name, tmp_path, capsys):
    world = load_world(bundled_world_path(name))
    _export(name, "png", tmp_path / "png")
    image = cv2.imread(str(tmp_path / "png" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
    assert image.shape == (world.height, world.width)
    # The PNG takes pixels (column, row from the top).
    start = f"{world.start[0]},{world.height - 1 - world.start[1]}"
    goal = f"{world.goal[0]},{world.height - 1 - world.goal[1]}"
    back = _import(tmp_path / "png" / f"{name}.png", tmp_path / "back.yaml", "--start", start, "--goal", goal)
    _same(world, back)


def test_random_world_round_trips_through_every_format(tmp_path, capsys):
    world = random_world(37, 23, 0.3, np.random.default_rng(5), name="rnd")
    (tmp_path / "rnd.yaml").write_text(world.to_yaml())
    for fmt in ("ros", "movingai", "png"):
        _export(tmp_path / "rnd.yaml", fmt, tmp_path / fmt)
    ros = _import(
        tmp_path / "ros" / "map.yaml",
        tmp_path / "r.yaml",
        "--start",
        "{},{}".format(*world.cell_centre_m(*world.start)),
        "--goal",
        "{},{}".format(*world.cell_centre_m(*world.goal)),
    )
    mai = _import(
        tmp_path / "movingai" / "rnd.map",
        tmp_path / "m.yaml",
        "--scen",
        tmp_path / "movingai" / "rnd.map.scen",
    )
    _same(world, ros)
    _same(world, mai)
    _, warnings = load_world_checked(tmp_path / "m.yaml")
    assert warnings == []
