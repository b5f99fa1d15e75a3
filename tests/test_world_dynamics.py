"""Moving and unknown obstacles (worlds/dynamics.py): where each body is at time t, the seeded
walkers, the world file's new keys and their one-line refusals, the picture, and the schema."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from iqlsim.cli import main
from iqlsim.worlds import resolve_world
from iqlsim.worlds.dynamics import (
    BOX,
    CYLINDER,
    LOOP,
    NO_DYNAMICS,
    ONCE,
    PINGPONG,
    Footprint,
    MovingObstacle,
    Shape,
    WalkerSpec,
    expand_walkers,
    leg_blocked_cell,
)
from iqlsim.worlds.lattice import MOVES, legal_moves
from iqlsim.worlds.world import WorldError, bundled_world_names, bundled_world_path, load_world, parse_world

ROOT = Path(__file__).resolve().parents[1]
PERSON = Shape(CYLINDER, 0.5, 0.5, 1.7)
DYNAMIC_BUNDLED = (
    "mixed_obstacles_crossing",
    "mixed_obstacles_walkers",
    "two_walls_crossing",
    "two_walls_door",
    "two_walls_passerby",
    "two_walls_person",
)
TWO_WALLS = (ROOT / "worlds" / "two_walls.yaml").read_text()
"""two_walls: start [4, 9], goal [16, 10], walls in columns 8 and 11 from y = 5 to 13."""


def _body(mode: str, start_time: float = 2.0) -> MovingObstacle:
    # Legs of 2 m east then 1 m north at 0.5 m/s: every time below lands on a number a float holds exactly.
    return MovingObstacle("m", PERSON, ((0.0, 0.0), (2.0, 0.0), (2.0, 1.0)), 0.5, start_time, mode)


# -- where a body is at time t -----------------------------------------------------------------
@pytest.mark.parametrize(
    ("mode", "t", "where", "velocity"),
    [
        (ONCE, 0.0, (0.0, 0.0), (0.0, 0.0)),  # stands at its first point until its start time
        (ONCE, 2.0, (0.0, 0.0), (0.0, 0.0)),
        (ONCE, 4.0, (1.0, 0.0), (0.5, 0.0)),
        (ONCE, 7.0, (2.0, 0.5), (0.0, 0.5)),
        (ONCE, 8.0, (2.0, 1.0), (0.0, 0.0)),  # the end: it stops there for good
        (ONCE, 100.0, (2.0, 1.0), (0.0, 0.0)),
        (PINGPONG, 9.0, (2.0, 0.5), (0.0, -0.5)),  # 3.5 m: turned at the end, back along the path
        (PINGPONG, 12.0, (1.0, 0.0), (-0.5, 0.0)),
        (PINGPONG, 15.0, (0.5, 0.0), (0.5, 0.0)),  # 6.5 m: turned at the first point, out again
        # 3.5 m: half a metre into the closing leg from (2, 1) back to (0, 0), sqrt(5) m long
        (LOOP, 9.0, (2 - 1 / math.sqrt(5), 1 - 0.5 / math.sqrt(5)), (-1 / math.sqrt(5), -0.5 / math.sqrt(5))),
    ],
)
def test_a_body_moves_along_its_path_at_its_speed(mode, t, where, velocity):
    pose = _body(mode).pose_at(t)
    assert (pose.x_m, pose.y_m) == pytest.approx(where, abs=1e-12)
    assert (pose.vx_m_s, pose.vy_m_s) == pytest.approx(velocity, abs=1e-12)


def test_a_box_faces_the_way_it_goes_and_a_loop_returns_to_its_start():
    body = MovingObstacle(
        "cart", Shape(BOX, 1.0, 0.5, 1.0), ((0.0, 0.0), (2.0, 0.0), (2.0, 1.0)), 0.5, 0.0, LOOP
    )
    assert body.pose_at(1.0).yaw_rad == 0.0
    assert body.pose_at(5.0).yaw_rad == math.pi / 2
    period = body.length_m / body.speed_m_s
    assert body.length_m == pytest.approx(3.0 + math.sqrt(5.0))
    again = body.pose_at(period + 1.0)
    assert (again.x_m, again.y_m) == pytest.approx((0.5, 0.0))


def test_the_same_time_gives_the_same_pose_bit_for_bit():
    body = _body(PINGPONG)
    times = [0.1 * k for k in range(400)]
    assert [body.pose_at(t) for t in times] == [_body(PINGPONG).pose_at(t) for t in times]


# -- footprints ------------------------------------------------------------------------------
def test_a_cylinder_on_a_cell_centre_covers_that_cell_alone():
    world = parse_world(
        "name: c\ngrid: |\n  .....\n  .....\n  S...G\nmoving:\n  - {path: [[2, 1], [2, 2]], speed: 1}\n"
    )
    occupied = world.dynamics.occupied_cells(0.0, world.obstacles.shape, world.cell_size_m)
    assert np.argwhere(occupied).tolist() == [
        [1, 2]
    ]  # [y, x]: touching the neighbours' edges is not covering them


@pytest.mark.parametrize(
    ("yaw", "overlaps"),
    [(0.0, False), (math.pi / 4, True)],  # a 1 x 0.2 m box beside a cell: turned 45 degrees it reaches in
)
def test_a_turned_box_is_tested_on_its_own_axes(yaw, overlaps):
    footprint = Footprint(Shape(BOX, 1.0, 0.2, 1.0), 0.0, 0.0, yaw)
    assert footprint.overlaps_rect(0.15, 0.15, 0.65, 0.65) is overlaps


def test_a_leg_through_a_wall_names_the_first_cell_it_enters():
    obstacles = np.zeros((3, 6), dtype=bool)
    obstacles[1, 2] = obstacles[1, 4] = True
    assert leg_blocked_cell((0.25, 0.75), (2.75, 0.75), obstacles, 0.5) == (2, 1)
    assert leg_blocked_cell((2.75, 0.75), (0.25, 0.75), obstacles, 0.5) == (4, 1)
    assert leg_blocked_cell((0.25, 0.5), (2.75, 0.5), obstacles, 0.5) is None  # along the cells' edge: grazes


# -- walkers ---------------------------------------------------------------------------------
def _walkers(seed: int, count: int = 6, group: int = 0):
    world = load_world(bundled_world_path("mixed_obstacles"))
    spec = WalkerSpec(count=count, speed=0.8, seed=seed, steps=40)
    return world, expand_walkers(spec, group, world.obstacles, world.cell_size_m, world.start, world.goal)


def test_walkers_are_the_same_for_the_same_seed_and_differ_for_another():
    _, first = _walkers(3)
    _, again = _walkers(3)
    assert first == again
    assert first != _walkers(4)[1] and first != _walkers(3, group=1)[1]


def test_the_bundled_walkers_are_pinned_bit_for_bit():
    # The walks of worlds/mixed_obstacles_walkers.yaml: a change in how they are drawn changes them
    # for every scenario set made so far, so it must be deliberate (update the digest with it).
    bodies = load_world(bundled_world_path("mixed_obstacles_walkers")).dynamics.bodies
    text = repr([(b.name, b.path_m, b.speed_m_s, b.mode) for b in bodies])
    assert len(bodies) == 4
    assert hashlib.sha256(text.encode()).hexdigest()[:16] == PINNED_WALKERS


PINNED_WALKERS = "bf3ae135c67b07ad"


def test_walkers_walk_legal_moves_and_set_off_apart_and_off_the_start():
    world, walkers = _walkers(11, count=12)
    legal = legal_moves(world.obstacles)
    cell = world.cell_size_m
    firsts = set()
    for walker in walkers:
        cells = [(round(x / cell - 0.5), round(y / cell - 0.5)) for x, y in walker.path_m]
        firsts.add(cells[0])
        for (ax, ay), (bx, by) in zip(cells, cells[1:], strict=False):
            steps = max(abs(bx - ax), abs(by - ay))
            move = MOVES.index(((bx - ax) // steps, (by - ay) // steps))
            for k in range(steps):  # each leg is a straight run of legal moves
                assert legal[move, ay + k * MOVES[move][1], ax + k * MOVES[move][0]]
        assert cells[0] not in (world.start, world.goal)
    assert len(firsts) == len(walkers)


def test_walkers_keep_to_their_region():
    text = TWO_WALLS + "walkers:\n  - {count: 3, speed: 1, region: [[12, 0], [19, 6]], steps: 50}\n"
    for body in parse_world(text).dynamics.bodies:
        xs, ys = zip(*body.path_m, strict=True)
        assert 6.0 <= min(xs) and max(xs) <= 10.0 and 0.0 <= min(ys) and max(ys) <= 3.5


# -- the world file --------------------------------------------------------------------------
def test_a_world_without_the_new_keys_has_no_dynamics_at_all():
    for name in bundled_world_names():
        world = load_world(bundled_world_path(name))
        assert (world.dynamics is NO_DYNAMICS) == (name not in DYNAMIC_BUNDLED), name
    assert parse_world(TWO_WALLS).to_yaml() == parse_world(parse_world(TWO_WALLS).to_yaml()).to_yaml()
    assert "moving" not in parse_world(TWO_WALLS).to_yaml()


@pytest.mark.parametrize("name", DYNAMIC_BUNDLED)
def test_a_dynamic_world_is_written_back_as_it_was_read(name):
    world = load_world(bundled_world_path(name))
    again = parse_world(world.to_yaml(), "again.yaml")
    assert again.dynamics == world.dynamics and not world.dynamics.empty
    assert (again.obstacles == world.obstacles).all()


def test_metres_are_in_the_world_frame():
    ros = (
        "name: r\nmetadata:\n  format: ros_map_server\n  origin: [-3.0, 2.0, 0.0]\n"
        "grid: |\n  ....\n  ....\n  S..G\n"
        "moving:\n  - {path_m: [[-2.75, 3.25], [-1.25, 3.25]], speed: 1}\n"
        "unknown:\n  - {at_m: [-2.75, 2.75], shape: cylinder, radius: 0.1, appears_at: 3}\n"
    )
    moving, unknown = parse_world(ros).dynamics.bodies
    assert moving.path_m == ((0.25, 1.25), (1.75, 1.25))
    assert (unknown.x_m, unknown.y_m) == (0.25, 0.75)
    assert not unknown.present_at(2.999) and unknown.present_at(3.0)


BAD = [
    # the entry's text, "LINE:COL" (the grid is lines 3-5 of the file, the key on line 6), message
    ("moving:\n  - {path: [[0, 2], [3, 2]], speed: 0}", "7:37", "moving 1: 'speed' 0 m/s must be in (0, 5]"),
    ("moving:\n  - {path: [[0, 2], [3, 2]], speed: 9}", "7:37", "'speed' 9 m/s must be in (0, 5]"),
    ("moving:\n  - {path: [[0, 2], [3, 2]], speed: fast}", "7:37", "'speed' must be a number, got 'fast'"),
    ("moving:\n  - {path: [[0, 2], [3, 2]]}", "7:5", "moving 1: missing 'speed'"),
    ("moving:\n  - {path: [[0, 0], [4, 0]], speed: 1}", "7:21", "passes through the obstacle cell [2, 0]"),
    ("moving:\n  - {path: [[0, 2], [3, 2]], speed: 1}", "7:12", "moving_1 sets off on the start [0, 2]"),
    (
        "moving:\n  - {path: [[4, 2], [4, 1]], speed: 1}",
        "7:12",
        "moving_1 stands on the goal [4, 1] for good",
    ),
    ("moving:\n  - {path: [[1, 0], [9, 0]], speed: 1}", "7:21", "the point [9, 0] is off the grid"),
    ("moving:\n  - {path: [[1, 0], [1, 0]], speed: 1}", "7:21", "repeats the one before"),
    (
        "moving:\n  - {path: [[0, 1], [1, 1], [0, 1]], speed: 1, mode: loop}",
        "7:29",
        "a loop closes by itself",
    ),
    (
        "moving:\n  - {path: [[0, 1], [1, 1]], speed: 1, mode: circle}",
        "7:46",
        "'mode' must be one of once, loop",
    ),
    (
        "moving:\n  - {path: [[0, 1]], speed: 1}",
        "7:12",
        "'path' must be a list of at least two [x, y] points",
    ),
    (
        "moving:\n  - {path: [[0, 1], [1, 1]], path_m: [[0, 1], [1, 1]], speed: 1}",
        "7:38",
        "give 'path' (cells) or",
    ),
    ("moving:\n  - {speed: 1}", "7:5", "missing 'path' (cells) or 'path_m' (metres)"),
    ("moving:\n  - {path: [[0, 1], [1, 1]], speed: 1, colour: red}", "7:40", "unknown key 'colour'"),
    ("moving:\n  - {path: [[0, 1], [1, 1]], speed: 1, shape: box}", "7:5", "a box needs its 'size'"),
    (
        "moving:\n  - {path: [[0, 1], [1, 1]], speed: 1, size: [1, 1]}",
        "7:46",
        "a cylinder has a 'radius', not a 'size'",
    ),
    (
        "moving:\n  - {path: [[0, 1], [1, 1]], speed: 1, radius: 0}",
        "7:48",
        "'radius' 0 m must be in [0.01, 50]",
    ),
    (
        "moving:\n  - {path: [[0, 1], [1, 1]], speed: 1, start_time: -1}",
        "7:52",
        "'start_time' -1 s must be in [0, 3,600]",
    ),
    (
        "moving:\n  - {path: [[0, 1], [1, 1]], speed: 1, name: a b}",
        "7:46",
        "'name' 'a b' is not a plain name",
    ),
    ("moving: {path: [[0, 1], [1, 1]]}", "6:9", "'moving' must be a list of entries, got dict"),
    ("moving:\n  - just a string", "7:5", "moving 1: an entry must be a mapping of keys"),
    (
        "walkers:\n  - {count: 0, speed: 1}",
        "7:13",
        "walkers 1: 'count' 0 must be a whole number from 1 to 100",
    ),
    ("walkers:\n  - {count: 1.5, speed: 1}", "7:13", "'count' must be a whole number, got 1.5"),
    (
        "walkers:\n  - {count: 2, speed: 1, region: [[0, 0], [9, 1]]}",
        "7:34",
        "'region' [[0, 0], [9, 1]] is off the 5x3 grid",
    ),
    (
        "walkers:\n  - {count: 2, speed: 1, region: [[3, 2], [1, 0]]}",
        "7:34",
        "has its corners the wrong way round",
    ),
    ("walkers:\n  - {count: 13, speed: 1}", "7:13", "fewer than its 13 walkers"),
    ("walkers:\n  - {count: 2, speed: 1, mode: loop}", "7:32", "'mode' must be one of pingpong, once"),
    ("unknown:\n  - {at: [4, 1], size: [0.5, 0.5]}", "7:10", "unknown_1 stands on the goal [4, 1] for good"),
    ("unknown:\n  - {at: [0, 2], size: [0.5, 0.5]}", "7:10", "unknown_1 is on the start [0, 2] at t = 0 s"),
    (
        "unknown:\n  - {at: [0, 2], size: [0.5, 0.5], appears_at: 4}",
        "7:10",
        "unknown_1 would appear on the start",
    ),
    ("unknown:\n  - {at: [7, 1], size: [0.5, 0.5]}", "7:10", "'at' [7, 1] is off the grid"),
    (
        "unknown:\n  - {at: [3, 1], size: [0.5, 0.5], yaw: 4}",
        "7:41",
        "'yaw' 4 rad must be in [-3.14159, 3.14159]",
    ),
    (
        "unknown:\n  - {at: [3, 1], size: [0.5, 0.5], name: d}\n  - {at: [3, 0], size: [0.5, 0.5], name: d}",
        "8:42",
        "the name 'd' is taken by unknown 1",
    ),
]
GRID = "name: bad\ngrid: |\n  S....\n  ....G\n  .....\n"
"""A 5x3 grid, start [0, 2] and goal [4, 1]; the moving entries add a wall at [2, 0]."""


@pytest.mark.parametrize(("entry", "where", "message"), BAD, ids=[m for _, _, m in BAD])
def test_a_bad_dynamic_key_is_one_line_at_its_place(entry, where, message):
    text = GRID.replace("  .....\n", "  ..#..\n") + entry + "\n"
    with pytest.raises(WorldError) as caught:
        parse_world(text, "bad.yaml")
    lines = [line for line in caught.value.lines() if message in line]
    assert lines, caught.value.lines()
    assert lines[0].startswith(f"bad.yaml:{where}: "), lines[0]
    assert "(" in lines[0] and lines[0].endswith(")")  # every problem says how to fix it


def test_the_bodies_are_bounded_in_all(tmp_path):
    walkers = "walkers:\n" + "".join(f"  - {{count: 100, speed: 1, seed: {k}}}\n" for k in range(3))
    big = "name: big\ngrid: |\n" + "".join(
        f"  {'S' if y == 0 else '.'}{'.' * 38}{'G' if y == 39 else '.'}\n" for y in range(40)
    )
    with pytest.raises(WorldError, match="300 moving and unknown obstacles, more than 200"):
        parse_world(big + walkers)


def test_world_validate_lists_every_problem_with_exit_2(tmp_path, capsys):
    path = tmp_path / "w.yaml"
    path.write_text(
        TWO_WALLS
        + "moving:\n  - {path: [[2, 9], [14, 9]], speed: 1}\n  - {path: [[4, 9], [4, 2]], speed: 0}\n"
    )
    assert main(["world", "validate", str(path)]) == 2
    out = capsys.readouterr().out.splitlines()
    # Both problems, each at its place: the leg's end through the wall, the speed of 0.
    assert sorted(out) == [
        f"{path}:26:21: moving 1: the path passes through the obstacle cell [8, 9] on its way to this point "
        "(route it round the walls, or make a standing body an 'unknown:' entry)",
        f"{path}:27:37: moving 2: 'speed' 0 m/s must be in (0, 5] (a running person; faster bodies no ground "
        "robot here can avoid) (give its speed along the path, in m/s)",
    ]


# -- the bundled examples --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "paper"), [("two_walls_crossing", "two_walls"), ("mixed_obstacles_crossing", "mixed_obstacles")]
)
def test_each_paper_world_has_a_person_crossing_it_on_the_same_map(name, paper):
    world, static = load_world(bundled_world_path(name)), load_world(bundled_world_path(paper))
    assert (world.obstacles == static.obstacles).all() and (world.start, world.goal) == (
        static.start,
        static.goal,
    )
    (person,) = world.dynamics.bodies
    assert person.mode == PINGPONG and person.shape.kind == CYLINDER
    # The person sweeps the whole map side to side: it crosses every way from start to goal.
    span = np.array(person.path_m)
    across = span[:, 1] if name.startswith("two_walls") else span[:, 0]
    assert across.min() <= 0.5 and across.max() >= 9.5


def test_the_door_is_open_in_the_map_and_shut_in_physics_from_8_s():
    world = load_world(bundled_world_path("two_walls_door"))
    (door,) = world.dynamics.bodies
    assert not world.obstacles[9:11, 11].any()  # the planner's map: an open doorway
    shut = world.dynamics.occupied_cells(8.0, world.obstacles.shape, world.cell_size_m)
    assert np.argwhere(shut).tolist() == [[9, 11], [10, 11]]
    assert not world.dynamics.occupied_cells(7.99, world.obstacles.shape, world.cell_size_m).any()


@pytest.mark.parametrize("name", DYNAMIC_BUNDLED)
def test_a_dynamic_bundled_world_names_its_schema_for_the_editor(name):
    first = bundled_world_path(name).read_text().splitlines()[0]
    assert first == "# yaml-language-server: $schema=../docs/schema/world.schema.json"


# -- world new --walkers, world render --------------------------------------------------------
def test_world_new_adds_seeded_walkers(tmp_path, capsys):
    args = ["world", "new", "--size", "30x20", "--random", "--seed", "5", "--walkers", "7"]
    assert main([*args, "--out", str(tmp_path / "a.yaml")]) == 0
    assert main([*args, "--out", str(tmp_path / "b.yaml")]) == 0
    text = (tmp_path / "a.yaml").read_text()
    assert text == (tmp_path / "b.yaml").read_text().replace("name: b", "name: a")
    world = load_world(tmp_path / "a.yaml")
    assert len(world.dynamics.bodies) == 7 and world.dynamics.walkers[0].seed == 5


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--walkers", "3"], "--walkers only applies to a random world (add --random"),
        (["--random", "--walkers", "0"], "--walkers 0: must be a whole number from 1 to 100"),
        (["--random", "--walkers", "101"], "--walkers 101: must be a whole number from 1 to 100"),
        (
            ["--random", "--density", "0.9", "--walkers", "100"],
            "fewer than its 100 walkers (give fewer walkers)",
        ),
    ],
)
def test_world_new_refuses_bad_walkers_in_one_line(args, message, tmp_path, capsys):
    out = tmp_path / "w.yaml"
    assert main(["world", "new", "--size", "10x10", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err and not out.exists()


def test_render_draws_the_bodies_over_the_static_picture():
    from iqlsim.worlds.render import MOVING_RGB, UNKNOWN_RGB, render_world

    crossing, static = (
        load_world(bundled_world_path("two_walls_crossing")),
        load_world(bundled_world_path("two_walls")),
    )
    drawn = render_world(crossing, cell_px=20)
    assert (render_world(crossing, cell_px=20, dynamics=False) == render_world(static, cell_px=20)).all()
    # The person at t = 0: (5.0, 0.25) m, 40 px a metre, image rows from the north.
    assert tuple(drawn[390, 200]) == MOVING_RGB
    # Its path half way up, a 1 px line on a pixel's edge (anti-aliased over columns 199 and 200).
    assert _near(drawn[200, 199:201], MOVING_RGB) and not _near(
        render_world(static, cell_px=20)[200, 199:201], MOVING_RGB
    )
    door = render_world(load_world(bundled_world_path("two_walls_door")), cell_px=20)
    assert _near(door[199:201, 229:231].reshape(-1, 3), UNKNOWN_RGB)  # the door's cross, at (5.75, 5.0) m


def _near(pixels, rgb, tolerance: int = 40) -> bool:
    """Some pixel of ``pixels`` [N, 3] is within ``tolerance`` of ``rgb`` in every channel."""
    distance = np.abs(np.asarray(pixels, dtype=int).reshape(-1, 3) - np.array(rgb)).max(axis=1)
    return bool((distance <= tolerance).any())


# -- the JSON Schema -------------------------------------------------------------------------
def test_the_committed_schema_is_the_generated_one():
    from iqlsim.worlds.schema import SCHEMA_PATH, schema_text

    assert (ROOT / SCHEMA_PATH).read_text(encoding="utf-8") == schema_text(), (
        "run python -m iqlsim.worlds.schema"
    )


def test_the_schema_declares_every_key_the_loader_knows(monkeypatch):
    import iqlsim.worlds.schema as schema

    properties = schema.world_schema()["properties"]
    assert list(properties) == list(schema.KNOWN_KEYS)
    for key, spec in schema.ENTRY_SPECS.items():
        entry = schema.world_schema()["$defs"][key]
        assert list(entry["properties"]) == [name for name, _, _ in schema.declared_keys(spec)]
    monkeypatch.setattr(schema, "KNOWN_KEYS", (*schema.KNOWN_KEYS, "lidar"))
    with pytest.raises(ValueError, match="the loader knows keys the schema does not declare: lidar"):
        schema.world_schema()


def test_the_reference_page_tables_are_the_declarations():
    from iqlsim.worlds.schema import ENTRY_SPECS, entry_table

    page = (ROOT / "docs" / "worlds.md").read_text()
    for key, spec in ENTRY_SPECS.items():
        assert f"An entry of `{key}:`" in page and entry_table(spec) in page, key


def _validator():
    jsonschema = pytest.importorskip("jsonschema", reason="the schema tests need jsonschema (the test extra)")
    schema = json.loads((ROOT / "docs" / "schema" / "world.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _document(text: str):
    from iqlsim.worlds.inputs import load_yaml

    return load_yaml(text, "w.yaml", "world")[0]  # as the loader reads it (YAML 1.2 numbers)


@pytest.mark.parametrize("name", bundled_world_names())
def test_the_schema_accepts_every_bundled_world(name):
    errors = list(_validator().iter_errors(_document(bundled_world_path(name).read_text())))
    assert errors == [], [e.message for e in errors]


@pytest.mark.parametrize(
    "entry",
    [
        "moving:\n  - {path: [[0, 1], [1, 1]], speed: 0}",
        "moving:\n  - {path: [[0, 1], [1, 1]], speed: 1, colour: red}",
        "moving:\n  - {path: [[0, 1], [1, 1]], speed: 1, shape: box}",
        "moving:\n  - {path: [[0, 1], [1, 1]], path_m: [[0, 1], [1, 1]], speed: 1}",
        "moving:\n  - {path: [[0, 1]], speed: 1}",
        "walkers:\n  - {count: 0, speed: 1}",
        "walkers:\n  - {count: 2, speed: 1, mode: loop}",
        "unknown:\n  - {at: [3, 1]}",
        "unknown:\n  - {at: [3, 1], shape: cylinder, size: [1, 1]}",
        "moving: {speed: 1}",
        "cell_size: 0",
        "lidar: true",
    ],
)
def test_the_schema_refuses_what_the_loader_refuses(entry):
    text = GRID + entry + "\n"
    with pytest.raises(WorldError):
        parse_world(text)
    assert list(_validator().iter_errors(_document(text))), entry


@pytest.mark.physics
def test_a_world_with_moving_obstacles_is_driven_with_them_and_bagged(tmp_path, capsys):
    # Every kind of body is simulated now (sim.scene.MovingBodies): no notice that the robot
    # drives the static map; the trace has their clearance, and the bag reads past it.
    pytest.importorskip("rosbags")
    for world in ("two_walls_crossing", "two_walls"):
        out = tmp_path / world
        args = ["run", "--world", world, "--algo", "shortest", "--robot", "burger", "--quiet", "--bag"]
        assert main([*args, "--out", str(out)]) == 0
        captured = capsys.readouterr()
        err = captured.err
        assert "does not place or move" not in err and "error" not in err, err
        assert ("; moving bodies: min clearance" in captured.out) == (world == "two_walls_crossing"), (
            captured.out
        )
        header = (out / "trace.csv").read_text().splitlines()[0]
        assert ("clearance_moving" in header) == (world == "two_walls_crossing"), header
        assert (out / "bag" / "bag.mcap").is_file()


def test_a_body_the_physics_does_not_simulate_is_named_on_stderr(capsys, monkeypatch):
    import iqlsim.commands.common as common

    world = resolve_world("two_walls_crossing")
    common.say_static_drive("iqlsim run", world)
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(common, "SIMULATED_BODY_KINDS", frozenset({"unknown"}))
    common.say_static_drive("iqlsim run", world)
    assert "1 obstacle the simulator does not place or move yet" in capsys.readouterr().err
