"""A ROS user's first import looks right (issue 22, item 4): positions in map metres, an endpoint
on an obstacle named as such, snapping said, and a map given where a world is wanted answered
with the command that imports it."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest

import iqlsim  # noqa: F401  (registers the env ids)
from iqlsim.cli import main
from iqlsim.worlds.world import WorldError, load_world_checked

MAPS = Path(__file__).parent / "fixtures" / "maps"
TB3 = MAPS / "ros" / "tb3_sandbox.yaml"


def _import(tmp_path, capsys, *args):
    out = tmp_path / "world.yaml"
    code = main(["world", "import", str(TB3), *map(str, args), "--out", str(out)])
    return code, out, capsys.readouterr()


@pytest.mark.parametrize("crop", [[], ["--no-crop", "--cell-size", "0.1"]])
def test_a_goal_on_a_pillar_is_inside_an_obstacle_in_map_metres(tmp_path, capsys, crop):
    # (1.1, 1.1) m is inside one of tb3_sandbox's pillars: SLAM drew its outline, its inside
    # stayed unknown. It was "the widest way ... narrows to 0 m at cell [111, 111] of the 0.1 m grid".
    code, out, captured = _import(
        tmp_path, capsys, "--robot", "burger", "--start=-1.5,0", "--goal", "1.1,1.1", *crop
    )
    assert code == 2 and not out.exists()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "the goal (1.1, 1.1) m is inside an obstacle" in err, err
    assert "cell [" not in err


def test_a_start_in_unknown_space_outside_the_map_s_area_says_so(tmp_path, capsys):
    code, _, captured = _import(tmp_path, capsys, "--start", "5,5")
    assert code == 2
    assert "the start (5, 5) m is in unknown space, outside the area the map knows" in captured.err


def test_a_start_off_the_map_names_its_extent_in_metres(tmp_path, capsys):
    code, _, captured = _import(tmp_path, capsys, "--start", "30,0")
    assert code == 2
    assert (
        "the start (30, 0) m is off the map, which is 19.2 x 19.2 m from its origin (-10, -10) m"
        in captured.err
    )


def test_an_endpoint_moved_to_its_cell_centre_is_reported(tmp_path, capsys):
    # --no-crop keeps the map's origin (-10, -10): -0.5 m falls in the 0.1 m cell [95, 100],
    # whose centre is -0.45 m. That snap used to be silent.
    code, out, captured = _import(
        tmp_path, capsys, "--no-crop", "--cell-size", "0.1", "--start=-0.5,0", "--goal", "1.5,0.5"
    )
    assert code == 0, captured.err
    assert (
        "the start (-0.5, 0) m is moved to (-0.45, 0.05) m, the centre of its 0.1 m cell (plans go from cell "
        "centre to cell centre)" in captured.out
    )
    assert "the goal (1.5, 0.5) m is moved to (1.55, 0.55) m" in captured.out
    world, _ = load_world_checked(out)
    assert world.start == (95, 100)
    assert (
        "start [95, 100] at (-0.45, 0.05) m, goal [115, 105] at (1.55, 0.55) m in frame 'map'" in captured.out
    )


def test_an_endpoint_on_a_cell_centre_is_not_reported_as_moved(tmp_path, capsys):
    code, _, captured = _import(tmp_path, capsys, "--no-crop", "--cell-size", "0.1", "--start=-0.45,0.05")
    assert code == 0, captured.err
    assert "moved to" not in captured.out


def test_picked_endpoints_are_named_in_map_metres(tmp_path, capsys):
    code, out, captured = _import(tmp_path, capsys, "--robot", "burger")
    assert code == 0, captured.err
    world, _ = load_world_checked(out)
    (picked,) = [line for line in captured.out.splitlines() if ": picked the" in line]
    assert "picked the start (0.95, 2.25) m and the goal (-0.85, -2.25) m (49 moves apart)" in picked, picked
    assert (world.start, world.goal) == (
        (44, 54),
        (26, 9),
    )  # (44.5 * 0.1 - 3.5, 54.5 * 0.1 - 3.2) = (0.95, 2.25)


def test_a_cropped_import_has_the_cells_and_picks_of_the_whole_map(tmp_path, capsys):
    # The crop used to start at pixel [131, 137]: an odd pixel, so every 0.1 m cell (two
    # pixels) sat half a cell off the uncropped map's, and the two planned differently.
    worlds = {}
    for crop in ("--crop", "--no-crop"):
        code, out, captured = _import(
            tmp_path / crop.strip("-"), capsys, "--robot", "burger", "--cell-size", "0.1", crop
        )
        assert code == 0, captured.err
        worlds[crop], _ = load_world_checked(out)
    cropped, whole = worlds["--crop"], worlds["--no-crop"]
    x0, y0 = (round(v / 2) for v in cropped.metadata["crop_px"][:2])  # its corner, in whole-map cells
    assert (x0, y0) == (65, 68)
    window = whole.obstacles[y0 : y0 + cropped.height, x0 : x0 + cropped.width]
    assert np.array_equal(window, cropped.obstacles)
    outside = whole.obstacles.sum() - window.sum()
    assert outside == whole.obstacles.size - window.size  # the rest of the whole map: unknown, obstacle
    assert (cropped.start, cropped.goal) == (
        (whole.start[0] - x0, whole.start[1] - y0),
        (whole.goal[0] - x0, whole.goal[1] - y0),
    )


HINTS = [
    (MAPS / "ros" / "tb3_sandbox.yaml", "a ROS map_server map", None),
    (MAPS / "movingai" / "arena.map", "a MovingAI map", None),
    # A map_server image: import the map.yaml beside it that names it (its resolution and origin).
    (
        MAPS / "ros" / "tb3_sandbox.pgm",
        "the image of the ROS map tb3_sandbox.yaml",
        MAPS / "ros" / "tb3_sandbox.yaml",
    ),
    (MAPS / "ros" / "testmap.pgm", "the image of the ROS map testmap.yaml", MAPS / "ros" / "testmap.yaml"),
]


@pytest.mark.parametrize(
    ("source", "what", "imported"), HINTS, ids=["ros", "movingai", "image", "testmap_image"]
)
@pytest.mark.parametrize("command", ["plan", "run", "world validate"])
def test_a_map_given_as_a_world_says_how_to_import_it(tmp_path, capsys, source, what, imported, command):
    out = tmp_path / "out"
    args = ["world", "validate", str(source)] if command == "world validate" else [
        command, "--world", str(source), "--algo", "shortest", "--out", str(out)
    ]  # fmt: skip
    assert main(args) == 2
    captured = capsys.readouterr()
    text = (captured.out + captured.err).strip()
    assert len(text.splitlines()) == 1 and "Traceback" not in text, text
    assert f"this is {what}, not an iqlsim world file" in text
    imported = imported or source
    assert f"import it first: iqlsim world import {imported} --out {imported.stem}_world.yaml" in text
    assert not out.exists()


def test_an_image_no_map_yaml_names_is_to_be_imported_as_an_image(tmp_path, capsys):
    image = tmp_path / "maze.png"
    image.write_bytes((MAPS / "ros" / "tb3_sandbox.pgm").read_bytes())  # (any image)
    (tmp_path / "other.yaml").write_text("image: elsewhere.pgm\nresolution: 0.05\n")
    assert main(["plan", "--world", str(image), "--algo", "shortest", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "this is an image, not an iqlsim world file" in err
    assert f"iqlsim world import {image} --out maze_world.yaml" in err


@pytest.mark.parametrize("env_id", ["iqlsim/Grid-v0", "iqlsim/DiffDrive-v0"])
@pytest.mark.parametrize(("source", "what", "imported"), HINTS[:2], ids=["ros", "movingai"])
def test_the_gym_envs_given_a_map_say_how_to_import_it(env_id, source, what, imported):
    with pytest.raises(
        WorldError, match=f"this is {what}, not an iqlsim world file .import it first: iqlsim world import"
    ):
        gymnasium.make(env_id, world=str(source))


def test_the_written_worlds_endpoints_carry_no_float_noise(tmp_path):
    from iqlsim.commands.world import _summary
    from iqlsim.worlds.world import load_world

    path = tmp_path / "w.yaml"
    path.write_text(
        "cell_size: 0.1\nmetadata: {format: ros_map_server, origin: [-3.15, -3.15, 0.0]}\n"
        "grid: |\n" + "".join(f"  {'.' * 40}\n" for _ in range(40)) + "start: [31, 31]\ngoal: [10, 31]\n"
    )
    line = _summary("w.yaml", load_world(path))  # (31 + 0.5) * 0.1 - 3.15 is 4.44e-16 in floats
    assert "start [31, 31] at (0, 0) m, goal [10, 31] at (-2.1, 0) m" in line, line
