"""Maps from other tools (ROS map_server, MovingAI, plain PNG) become valid, solvable worlds."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from iqlsim.cli import main
from iqlsim.worlds.lattice import free_regions, reachable
from iqlsim.worlds.movingai import import_movingai, octile_length, read_movingai_map, read_scenario
from iqlsim.worlds.occupancy import choose_endpoints, resample_any
from iqlsim.worlds.png import import_png
from iqlsim.worlds.ros import import_ros, occupied_pixels, read_ros_map
from iqlsim.worlds.world import MAX_SIDE_CELLS, WorldError, load_world_checked

MAPS = Path(__file__).parent / "fixtures" / "maps"
ROS_MAPS = sorted((MAPS / "ros").glob("*.yaml"))
MOVINGAI_MAPS = sorted((MAPS / "movingai").glob("*.map"))
# The shared ROS maps that exceed MAX_SIDE_CELLS at their own resolution, and a cell size that fits.
NEEDS_CELL_SIZE = {"tb3_sandbox": 0.1, "map_circular": 0.1, "depot": 0.15}
# Those that still do after world import's default crop to the known area plus 0.5 m (depot's
# every pixel is known; the TurtleBot3 maps are 94% unknown).
NEEDS_CELL_SIZE_CROPPED = {"depot": 0.15}


def _import_cli(tmp_path, capsys, *args):
    out = tmp_path / "world.yaml"
    code = main(["world", "import", *map(str, args), "--out", str(out)])
    captured = capsys.readouterr()
    return code, out, captured


@pytest.mark.parametrize("crop", ["--crop", "--no-crop"])
@pytest.mark.parametrize("map_yaml", ROS_MAPS, ids=[p.stem for p in ROS_MAPS])
def test_every_shared_ros_map_imports_validates_and_is_solvable(map_yaml, crop, tmp_path, capsys):
    needs = NEEDS_CELL_SIZE if crop == "--no-crop" else NEEDS_CELL_SIZE_CROPPED
    extra = ["--cell-size", needs[map_yaml.stem]] if map_yaml.stem in needs else []
    code, out, captured = _import_cli(tmp_path, capsys, map_yaml, crop, *extra)
    assert code == 0, captured.err
    world, warnings = load_world_checked(out)
    assert warnings == []  # the picked start and goal are not boxed in
    assert world.width <= MAX_SIDE_CELLS and world.height <= MAX_SIDE_CELLS
    assert reachable(world.obstacles, world.start)[world.goal[1], world.goal[0]]
    assert world.metadata["format"] == "ros_map_server"
    assert world.metadata["source"] == str(map_yaml)
    assert "picked the start" in captured.out  # no start or goal given: the importer says which
    assert main(["world", "validate", str(out)]) == 0


@pytest.mark.parametrize(("stem", "cell_size"), sorted(NEEDS_CELL_SIZE.items()))
def test_big_ros_maps_need_cell_size_and_the_error_suggests_one(stem, cell_size, tmp_path, capsys):
    code, out, captured = _import_cli(tmp_path, capsys, MAPS / "ros" / f"{stem}.yaml", "--no-crop")
    assert code == 2
    assert not out.exists()
    assert f"--cell-size {cell_size:g} or larger" in captured.err
    assert "Traceback" not in captured.err
    assert len(captured.err.splitlines()) == 1
    # Where the default crop would make the map fit, the error says so first.
    assert ("leave out --no-crop" in captured.err) == (stem not in NEEDS_CELL_SIZE_CROPPED)


@pytest.mark.parametrize(("stem", "cell_size"), sorted(NEEDS_CELL_SIZE_CROPPED.items()))
def test_a_ros_map_too_big_even_cropped_suggests_a_cell_size(stem, cell_size, tmp_path, capsys):
    code, out, captured = _import_cli(tmp_path, capsys, MAPS / "ros" / f"{stem}.yaml")
    assert code == 2 and not out.exists()
    assert f"--cell-size {cell_size:g} or larger" in captured.err and "--no-crop" not in captured.err
    assert len(captured.err.splitlines()) == 1


def test_world_import_crops_a_ros_map_to_its_known_area_by_default_and_says_so(tmp_path, capsys):
    # The TurtleBot3 world (tb3_sandbox, 384x384 px of 0.05 m, 94% unknown): without the crop the
    # Burger world was 192x192 cells of 0.1 m, about 90% of it unknown space.
    code, out, captured = _import_cli(
        tmp_path, capsys, MAPS / "ros" / "tb3_sandbox.yaml", "--robot", "burger"
    )
    assert code == 0, captured.err
    world, _ = load_world_checked(out)
    # The known area plus 0.5 m is the 134x125 pixels from [131, 137]; the cut is grown to the
    # uncropped map's 0.1 m cell lines (even pixels), so the cells are --no-crop's own.
    assert (world.width, world.height, world.cell_size_m) == (68, 63, 0.1)
    assert world.metadata["crop_px"] == [130, 136, 136, 126]
    assert world.metadata["origin"][:2] == pytest.approx([-10 + 130 * 0.05, -10 + 136 * 0.05])
    assert (
        "cropped to the 136x126 pixels of the map's known area plus 0.5 m (of 384x384, 94% unknown)"
        in captured.out
    )
    assert "--no-crop keeps the whole map" in captured.out
    code, out, captured = _import_cli(
        tmp_path, capsys, MAPS / "ros" / "tb3_sandbox.yaml", "--robot", "burger", "--no-crop"
    )
    assert code == 0, captured.err
    assert load_world_checked(out)[0].obstacles.shape == (192, 192) and "cropped" not in captured.out


def test_a_plain_image_is_not_cropped_unless_asked(tmp_path, capsys):
    image = np.zeros((12, 12), dtype=np.uint8)
    image[3:9, 3:9] = 255
    cv2.imwrite(str(tmp_path / "room.png"), image)
    for extra, shape in (([], (12, 12)), (["--crop"], (6, 6))):
        code, out, captured = _import_cli(tmp_path, capsys, tmp_path / "room.png", *extra)
        assert code == 0, captured.err
        assert load_world_checked(out)[0].obstacles.shape == shape


def test_shared_ros_maps_import_at_the_sizes_expected():
    sizes = {
        path.stem: import_ros(path, NEEDS_CELL_SIZE.get(path.stem))[0].obstacles.shape[::-1]
        for path in ROS_MAPS
    }
    assert sizes == {
        "TenByTen": (10, 10),
        "testmap": (10, 10),
        "tb3_sandbox": (192, 192),
        "map_circular": (192, 192),
        "depot": (202, 103),  # 604 px * 0.05 m / 0.15 m = 201.3: the overhanging cell counts as unknown
    }


def test_ros_thresholds_and_unknown_follow_map_server():
    pixels = np.array([[0, 26, 51, 179, 205, 254, 255]], dtype=np.uint8)
    occupied = occupied_pixels(pixels, "trinary", False, 0.65, 0.196)
    # 0, 26, 51 occupied; 179 (p=0.298) and 205 (p=0.196) unknown; 254 and 255 free.
    assert occupied.tolist() == [[True, True, True, True, True, False, False]]
    negated = occupied_pixels(pixels, "trinary", True, 0.65, 0.196)
    assert negated.tolist() == [[False, False, True, True, True, True, True]]
    raw = occupied_pixels(np.array([[0, 10, 50, 100, 101, 255]], dtype=np.uint8), "raw", False, 0.65, 0.196)
    assert raw.tolist() == [[False, False, True, True, True, True]]


def test_ros_image_top_row_is_north():
    ros_map = read_ros_map(MAPS / "ros" / "testmap.yaml")
    image = cv2.imread(str(MAPS / "ros" / "testmap.pgm"), cv2.IMREAD_UNCHANGED)
    # testmap.pgm's first column is occupied except in its last (bottom) row.
    assert image[-1, 0] == 254 and image[0, 0] == 0
    assert not ros_map.occupied[0, 0]  # y = 0 is the bottom row
    assert ros_map.occupied[-1, 0]


def _testmap_point(x_m: float, y_m: float) -> tuple[float, float]:
    """A point (metres from testmap's lower-left pixel corner, along its rows and columns) in
    testmap's map frame: its origin is [2, 3] turned by yaw 1 rad (map_server's definition)."""
    c, s = math.cos(1.0), math.sin(1.0)
    return 2.0 + c * x_m - s * y_m, 3.0 + s * x_m + c * y_m


def test_ros_start_and_goal_are_metres_in_the_map_frame():
    # testmap: resolution 0.1, origin [2, 3, yaw 1]; the bottom-left free pixel is at cell (0, 0).
    start, goal = _testmap_point(0.05, 0.05), _testmap_point(0.95, 0.95)
    world, notes = import_ros(MAPS / "ros" / "testmap.yaml", start_m=start, goal_m=goal)
    assert world.start == (0, 0)
    assert world.goal == (9, 9)
    assert world.metadata["origin"] == [2.0, 3.0, 1.0]
    assert any("yaw 1 rad turns the grid" in note for note in notes)
    # Without the turn the start would lie off the map: the yaw is applied, not ignored.
    with pytest.raises(
        WorldError, match=r"the start \(2.05, 3.05\) m is off the map, which is 1 x 1 m from its origin"
    ):
        import_ros(MAPS / "ros" / "testmap.yaml", start_m=(2.05, 3.05), goal_m=goal)


def test_ros_start_on_an_obstacle_is_named_in_map_metres(tmp_path, capsys):
    x, y = _testmap_point(0.05, 0.95)
    code, _, captured = _import_cli(
        tmp_path, capsys, MAPS / "ros" / "testmap.yaml", "--start", f"{x!r},{y!r}"
    )
    assert code == 2
    assert f"the start ({x:.6g}, {y:.6g}) m is inside an obstacle" in captured.err


def test_negative_map_frame_positions_parse(tmp_path, capsys):
    code, out, captured = _import_cli(
        tmp_path,
        capsys,
        MAPS / "ros" / "tb3_sandbox.yaml",
        "--cell-size",
        "0.1",
        "--no-crop",
        "--start",
        "-1.5,0",
        "--goal",
        "1.5,0.5",
    )
    assert code == 0, captured.err
    world, _ = load_world_checked(out)
    # origin -10 m, 0.1 m cells: x = -1.5 m is cell 85, y = 0 m is cell 100.
    assert world.start == (85, 100)
    assert world.goal == (115, 105)


def test_crop_keeps_the_known_area_and_a_margin_and_moves_the_origin():
    full, _ = import_ros(MAPS / "ros" / "tb3_sandbox.yaml", cell_size_m=0.05 * 4)
    cropped, notes = import_ros(MAPS / "ros" / "tb3_sandbox.yaml", crop=True)
    ros_map = read_ros_map(MAPS / "ros" / "tb3_sandbox.yaml")
    # The known pixels span x 141..254 and y 137 + 10 .. 251 - 10 (y up); 10 px (0.5 m) more each side.
    ys, xs = np.nonzero(ros_map.known)
    assert (xs.min(), ys.min(), xs.max(), ys.max()) == (141, 147, 254, 251)
    assert cropped.obstacles.shape == (125, 134)
    assert (~cropped.obstacles).sum() == (~ros_map.occupied).sum()  # not a free pixel lost
    assert cropped.metadata["origin"][:2] == pytest.approx([-10 + 131 * 0.05, -10 + 137 * 0.05])
    assert cropped.obstacles[:10].all() and cropped.obstacles[-10:].all()  # the margin: unknown, so obstacle
    assert any("cropped" in note for note in notes)
    assert full.obstacles.shape == (96, 96)
    # The same map-frame position lands on the same spot in both.
    same, _ = import_ros(MAPS / "ros" / "tb3_sandbox.yaml", crop=True, start_m=(-1.5, 0.0), goal_m=(1.5, 0.5))
    assert same.start == (
        39,
        63,
    )  # (-1.5 + 3.45) / 0.05 and (0 + 3.15) / 0.05: cell edges, the cells from them


def test_resampling_marks_a_cell_occupied_if_any_pixel_is():
    occupied = np.zeros((4, 6), dtype=bool)
    occupied[0, 5] = True  # one pixel in the bottom-right 2x2 block
    cells = resample_any(occupied, 0.05, 0.1)
    assert cells.shape == (2, 3)
    assert cells.tolist() == [[False, False, True], [False, False, False]]
    # 3x3 pixel blocks over 4x6 pixels: the top row of cells overhangs the map and is unknown.
    assert resample_any(occupied, 1.0, 3.0).tolist() == [[False, True], [True, True]]


@pytest.mark.parametrize("map_file", MOVINGAI_MAPS, ids=[p.stem for p in MOVINGAI_MAPS])
def test_every_shared_movingai_map_imports_validates_and_is_solvable(map_file, tmp_path, capsys):
    code, out, captured = _import_cli(tmp_path, capsys, map_file)
    assert code == 0, captured.err
    world, warnings = load_world_checked(out)
    assert warnings == []
    assert reachable(world.obstacles, world.start)[world.goal[1], world.goal[0]]
    count, labels = free_regions(world.obstacles)
    sizes = np.bincount(labels.ravel())[1:]
    assert labels[world.start[1], world.start[0]] == int(np.argmax(sizes)) + 1  # in the largest region


@pytest.mark.parametrize("index", [0, 1, 2])
def test_arena_scenarios_give_their_optimal_length_after_the_y_flip(index):
    scen = read_scenario(MAPS / "movingai" / "arena.map.scen", index)
    world, _ = import_movingai(MAPS / "movingai" / "arena.map", MAPS / "movingai" / "arena.map.scen", index)
    # MovingAI (column, row from the top) is world (x, H - 1 - row).
    assert world.start == (scen.start[0], 48 - scen.start[1])
    assert world.goal == (scen.goal[0], 48 - scen.goal[1])
    # The scenario's optimal length is for the same lattice (8-connected, no corner cutting):
    # a wrong flip would put the endpoints elsewhere and the length would not match.
    assert octile_length(world.obstacles, world.start, world.goal) == pytest.approx(
        scen.optimal_length, abs=1e-6
    )
    assert world.metadata["scen_optimal_length"] == scen.optimal_length


def test_movingai_rows_are_read_top_down():
    obstacles = read_movingai_map(MAPS / "movingai" / "maze-32-32-2.map")
    rows = (MAPS / "movingai" / "maze-32-32-2.map").read_text().splitlines()[4:]
    assert obstacles[31].tolist() == [c == "@" for c in rows[0]]  # the file's first row is the top
    assert obstacles[0].tolist() == [c == "@" for c in rows[31]]


def test_movingai_start_and_goal_in_map_coordinates(tmp_path, capsys):
    code, out, captured = _import_cli(
        tmp_path, capsys, MAPS / "movingai" / "arena.map", "--start", "3,3", "--goal", "45,44"
    )
    assert code == 0, captured.err
    world, _ = load_world_checked(out)
    assert (world.start, world.goal) == ((3, 45), (45, 4))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["--scen", MAPS / "movingai" / "arena.map.scen", "--index", "3"],
            "--index 3 is out of range, the file has 3 problems",
        ),
        (["--start", "0,0"], "--start 0,0 (column, row) is cell [0, 48], which is an obstacle"),
        (["--start", "3.5,3"], "MovingAI (column, row) coordinates are whole numbers"),
        (["--index", "1"], "--index picks a problem of a .scen file"),
        (["--resolution", "0.1"], "--resolution only applies to a plain image"),
        (["--start", "3,3", "--goal", "3,3"], "are the same cell [3, 45]"),
    ],
)
def test_movingai_mistakes_are_one_line_with_exit_2(args, message, tmp_path, capsys):
    code, out, captured = _import_cli(tmp_path, capsys, MAPS / "movingai" / "arena.map", *args)
    assert code == 2
    assert message in captured.err
    assert not out.exists()


def test_a_scenario_for_another_map_size_is_refused(tmp_path, capsys):
    code, _, captured = _import_cli(
        tmp_path,
        capsys,
        MAPS / "movingai" / "empty-16-16.map",
        "--scen",
        MAPS / "movingai" / "arena.map.scen",
    )
    assert code == 2
    assert "arena.map.scen:2:1: the problem is for a 49x49 map, empty-16-16.map is 16x16" in captured.err


def test_malformed_movingai_map_names_line_and_column(tmp_path):
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n")
    with pytest.raises(WorldError) as caught:
        read_movingai_map(bad)
    assert caught.value.lines() == [
        f"{bad}:6:2: unknown map character 'x' (use . G S (passable) or @ O T W (blocked))"
    ]
    bad.write_text("type octile\nheight two\nwidth 3\nmap\n...\n")
    with pytest.raises(WorldError, match="'height' must be a positive integer"):
        read_movingai_map(bad)


def test_plain_png_dark_pixels_are_obstacles_and_top_is_north(tmp_path):
    image = np.full((3, 4), 255, dtype=np.uint8)
    image[0, 3] = 0  # top-right pixel black
    image[2, 0] = 100  # bottom-left pixel dark grey
    image[1, 1] = 200  # light grey stays free
    path = tmp_path / "map.png"
    cv2.imwrite(str(path), image)
    world, _ = import_png(path, start=(1, 2), goal=(2, 0))
    assert world.obstacles.tolist() == [
        [True, False, False, False],
        [False, False, False, False],
        [False, False, False, True],
    ]
    assert (world.start, world.goal) == ((1, 0), (2, 2))


def test_endpoints_are_picked_in_the_largest_region_deterministically():
    obstacles = np.zeros((5, 9), dtype=bool)
    obstacles[:, 2] = True  # a 2-wide strip on the left, a 6-wide room on the right
    first = choose_endpoints("m", obstacles, None, None)
    second = choose_endpoints("m", obstacles.copy(), None, None)
    assert first == second
    assert first.start[0] > 2 and first.goal[0] > 2
    assert {first.start, first.goal} == {(3, 0), (8, 4)} or {first.start, first.goal} == {(8, 0), (3, 4)}
    assert "picked the start" in first.note


def test_picked_endpoints_avoid_one_cell_nooks():
    # A 6x5 room with a two-cell passage (5, 5) -> (6, 5) above its top-right corner. The
    # passage's end is the cell farthest from the room's first cell (7 moves), but it has a
    # single legal move, so a cell of the room is picked instead.
    obstacles = np.ones((6, 7), dtype=bool)
    obstacles[0:5, 0:6] = False
    obstacles[5, 5] = obstacles[5, 6] = False
    picked = choose_endpoints("m", obstacles, None, None)
    assert (6, 5) not in (picked.start, picked.goal)
