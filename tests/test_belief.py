"""The occupancy belief: exact ray traversal, marking and clearing by the evidence rules, the
configuration space and the changed cells, and, with the LiDAR, an unknown obstacle found."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import grid_world

from iqlsim.worlds.belief import Belief, BeliefConfig, BeliefError, traversed_cells
from iqlsim.worlds.cspace import inflate

#: 10 x 8 cells of 0.5 m, a wall in column 6 (x 3.0-3.5 m), rows 1-6.
ROOM = grid_world(
    "..........",
    "..#...#...",
    "......#...",
    "......#...",
    "S.....#..G",
    "......#...",
    "......#...",
    "..........",
    name="room",
)


def reference_cells(start, end, cell_size, shape) -> set[int]:
    """Every cell whose closed square the segment meets over a positive length (brute force)."""
    height, width = shape
    (sx, sy), (ex, ey) = np.asarray(start) / cell_size, np.asarray(end) / cell_size
    found = set()
    for y in range(height):
        for x in range(width):
            low, high = 0.0, 1.0
            for s, v, lo, hi in ((sx, ex - sx, x, x + 1), (sy, ey - sy, y, y + 1)):
                if v == 0:
                    if not lo <= s <= hi:
                        low, high = 1.0, 0.0
                    continue
                t0, t1 = sorted(((lo - s) / v, (hi - s) / v))
                low, high = max(low, t0), min(high, t1)
            if high - low > 1e-9:
                found.add(y * width + x)
    return found


@pytest.mark.parametrize("seed", range(6))
def test_the_traversal_finds_exactly_the_cells_each_segment_passes_through(seed):
    rng = np.random.default_rng(seed)
    shape, cell = (9, 12), 0.5
    starts = rng.uniform(-1.0, 7.0, size=(40, 2))
    ends = starts + rng.uniform(-4.0, 4.0, size=(40, 2))
    for start, end in zip(starts, ends, strict=True):
        got = set(traversed_cells(start[None], end[None], cell, shape).tolist())
        assert got == reference_cells(start, end, cell, shape)
    together = set(traversed_cells(starts, ends, cell, shape).tolist())
    assert together == set().union(
        *(reference_cells(s, e, cell, shape) for s, e in zip(starts, ends, strict=True))
    )


def test_a_diagonal_through_grid_corners_does_not_touch_the_cells_beside_them():
    cells = traversed_cells(np.array([[0.25, 0.25]]), np.array([[1.25, 1.25]]), 0.5, (4, 4))
    assert cells.tolist() == [0, 5, 10]  # (0, 0), (1, 1), (2, 2); not (1, 0) or (0, 1)
    along = traversed_cells(np.array([[0.25, 0.25]]), np.array([[2.25, 0.25]]), 0.5, (4, 6))
    assert along.tolist() == [0, 1, 2, 3, 4]


def beams_at(origin, points):
    points = np.asarray(points, dtype=float)
    return np.asarray(origin, dtype=float), points, np.ones(len(points), dtype=bool)


def test_the_given_map_is_the_first_belief_and_nothing_has_changed():
    belief = Belief(ROOM)
    snapshot = belief.snapshot()
    assert np.array_equal(snapshot.world.obstacles, ROOM.obstacles)
    assert snapshot.changed == frozenset() and snapshot.world.start == ROOM.start
    assert belief.snapshot(start=(3, 2)).world.start == (3, 2)


def test_a_free_cell_seen_occupied_once_is_occupied_and_reported_once():
    belief = Belief(ROOM)
    # A return at (2.25, 2.0) from (1.25, 2.25): the beam goes up-right into cell (4, 3).
    belief.fold_scan(*beams_at((1.25, 2.25), [(2.25, 1.8)]))
    assert belief.occupied[3, 4] and not ROOM.obstacles[3, 4]
    assert belief.snapshot().changed == frozenset({(4, 3)})
    assert belief.snapshot().changed == frozenset()  # nothing new since


def test_a_mapped_wall_needs_two_scans_seeing_through_it_and_a_seen_cell_four():
    belief = Belief(ROOM)
    through = (np.array([1.25, 2.25]), np.array([[4.75, 2.25]]), np.array([False]))  # no return
    belief.fold_scan(*through)
    assert belief.occupied[4, 6]  # prior +2, one miss: +1
    belief.fold_scan(*through)
    assert not belief.occupied[4, 6]
    assert belief.snapshot().changed == frozenset({(6, 4)})
    # A cell hit many times is held at the clamp, so four misses free it again.
    for _ in range(10):
        belief.fold_scan(*beams_at((1.25, 2.25), [(2.25, 1.8)]))
    assert belief.evidence[3, 4] == belief.config.clamp
    for _ in range(4):
        belief.fold_scan(np.array([1.25, 2.25]), np.array([[3.25, 1.5]]), np.array([False]))
    assert belief.evidence[3, 4] == 0 and not belief.occupied[3, 4]


def test_within_a_scan_a_return_wins_over_beams_passing_through_its_cell():
    belief = Belief(ROOM)
    # One beam ends in cell (3, 4); another passes through it on its way further.
    belief.fold_scan(np.array([0.75, 2.25]), np.array([[1.8, 2.25], [2.75, 2.25]]), np.array([True, False]))
    assert belief.evidence[4, 3] == -2 + 3
    assert belief.evidence[4, 2] == -2 - 1  # passed by both beams: one miss in one scan


@pytest.mark.parametrize("tolerance, front_marked", [(0.05, False), (0.0, True)])
def test_noisy_returns_off_a_wall_face_mark_the_wall_not_the_cell_in_front(tolerance, front_marked):
    belief = Belief(ROOM, config=BeliefConfig(surface_tolerance_m=tolerance))
    rng = np.random.default_rng(0)
    origin = np.array([1.25, 2.25])
    angles = np.radians(np.linspace(-10, 10, 21))
    for _ in range(20):
        ranges = 1.75 / np.cos(angles) + 0.01 * rng.standard_normal(len(angles))  # the face at x 3.0
        ends = origin + ranges[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
        belief.fold_scan(origin, ends, np.ones(len(angles), dtype=bool))
    assert belief.occupied[4, 6] and belief.occupied[3, 6]
    assert bool(belief.occupied[4, 5]) is front_marked  # the free cell in front of the face


def test_a_return_at_a_mapped_walls_corner_marks_the_wall_not_the_cell_past_the_corner():
    # From (1.218, 2.25) up-right to the top-left corner (3.0, 3.5) of the wall's last cell (6, 6):
    # 5 cm further along the beam lies in the free cell (6, 7) above it.
    origin = np.array([1.218, 2.25])
    corner = np.array([[3.0 - 1e-4, 3.5 - 1e-4]])
    belief = Belief(ROOM)
    belief.fold_scan(origin, corner, np.array([True]))
    assert belief.evidence[6, 6] == belief.config.clamp  # +2 from the map, +3 clamped to 4
    assert not belief.occupied[7, 6]
    bare = Belief(ROOM, config=BeliefConfig(prior_weight=0))  # no map to go by: the point beyond
    bare.fold_scan(origin, corner, np.array([True]))
    assert bare.occupied[7, 6]


def test_the_configuration_space_is_cspaces_and_the_path_ahead_trigger_sees_it():
    clearance = 0.3
    belief = Belief(ROOM, clearance_m=clearance)
    first = belief.snapshot()
    assert np.array_equal(first.blocked, inflate(ROOM.obstacles, 0.5, clearance))
    belief.fold_scan(*beams_at((1.25, 2.25), [(2.25, 1.8)]))  # cell (4, 3) now occupied
    snapshot = belief.snapshot()
    assert np.array_equal(snapshot.blocked, inflate(snapshot.world.obstacles, 0.5, clearance))
    assert snapshot.blocked_changed == frozenset(
        {(x, y) for y in range(8) for x in range(10) if snapshot.blocked[y, x] != first.blocked[y, x]}
    )
    assert {(4, 3), (3, 3), (4, 4), (4, 2)} <= snapshot.blocked_changed  # (5, 3) was blocked by the wall
    assert snapshot.changed_on([(1, 4), (2, 4), (3, 4), (4, 4)])  # beside the new obstacle
    assert not snapshot.changed_on([(1, 7), (2, 7), (3, 7)])
    planning = snapshot.planning_world()
    assert np.array_equal(planning.obstacles, snapshot.blocked) and planning.goal == ROOM.goal


@pytest.mark.filterwarnings("error")
def test_empty_scans_beams_of_no_length_and_beams_from_far_outside_are_folded_in_quietly():
    belief = Belief(ROOM)
    belief.fold_scan(np.array([1.0, 1.0]), np.zeros((0, 2)), np.zeros(0, dtype=bool))
    belief.fold_scan(np.array([1.0, 1.0]), np.array([[1.0, 1.0]]), np.array([False]))  # too close
    assert belief.snapshot().changed == frozenset()
    # From far outside the grid, along the diagonal through the grid's corners, twice: only the
    # cells (k, k) are passed, and the mapped wall at (6, 6) among them is opened.
    for _ in range(2):
        belief.fold_scan(
            np.array([-50.0, -50.0]), np.array([[60.0, 60.0], [-60.0, -50.0]]), np.array([False, False])
        )
    assert belief.snapshot().changed == frozenset({(6, 6)})
    assert belief.evidence[5, 6] == 2 and belief.evidence[7, 6] == -2  # beside the diagonal: untouched


def test_the_same_scans_give_the_same_belief_bit_for_bit():
    rng = np.random.default_rng(3)
    scans = [(rng.uniform(0.5, 2.5, 2), rng.uniform(0, 5, (50, 2)), rng.random(50) < 0.5) for _ in range(10)]

    def run():
        belief = Belief(ROOM)
        for scan in scans:
            belief.fold_scan(*scan)
        return belief.evidence.tobytes()

    assert run() == run()


@pytest.mark.parametrize(
    "args, message",
    [
        (((0.0, 0.0, 0.0), [[1.0, 1.0]], [True]), "origin"),
        (((0.0, 0.0), [1.0, 1.0], [True]), "origin"),
        (((0.0, 0.0), [[1.0, 1.0]], [True, False]), "origin"),
        (((0.0, 0.0), [[1.0, 1.0]], [1]), "booleans"),
        (((0.0, 0.0), [[math.nan, 1.0]], [True]), "finite"),
        (((math.inf, 0.0), [[1.0, 1.0]], [True]), "finite"),
    ],
)
def test_a_malformed_scan_is_refused_in_one_line(args, message):
    origin, ends, hit = args
    with pytest.raises(BeliefError, match=message):
        Belief(ROOM).fold_scan(np.asarray(origin), np.asarray(ends), np.asarray(hit))


@pytest.mark.parametrize(
    "change",
    [
        {"hit_weight": 0},
        {"miss_weight": 101},
        {"prior_weight": -1},
        {"clamp": 1},
        {"surface_tolerance_m": -0.1},
        {"hit_weight": 2.0},
    ],
)
def test_every_belief_option_is_bounded(change):
    with pytest.raises(BeliefError):
        Belief(ROOM, config=dataclasses.replace(BeliefConfig(), **change))
    with pytest.raises(BeliefError):
        Belief(ROOM, clearance_m=-0.1)


@pytest.mark.physics
def test_the_lidar_finds_an_obstacle_the_map_lacks_and_one_it_has_that_is_gone():
    from iqlsim.sim.config import SimConfig
    from iqlsim.sim.lidar import SENSORS, Lidar
    from iqlsim.sim.stepper import Stepper

    # The physics has a box at (3, 2) the map lacks, and lacks the map's box at (2, 6).
    truth = grid_world(
        "..........",
        "......#...",
        "......#...",
        "......#...",
        "S.....#..G",
        "......#...",
        "...#..#...",
        "..........",
        name="room",
    )
    stepper = Stepper(truth, SimConfig())
    stepper.reset(1.25, 2.25, 0.0)
    try:
        lidar = Lidar(stepper.client, SENSORS["lds01"], obstacle_height_m=0.3, rng=np.random.default_rng(0))
        belief = Belief(ROOM, clearance_m=0.205)
        seen = []
        for k, (x, y, yaw) in enumerate(
            [(1.25, 2.25, 0.0), (1.25, 2.25, 0.0), (0.75, 3.25, 1.0), (2.25, 3.25, 2.0)]
        ):
            stepper.robot.place(x, y, yaw)
            scan = lidar.scan(x, y, yaw, time_s=k * 0.2)
            belief.fold_scan(scan.origin_m, scan.beam_ends_m(), scan.hit)
            seen.append(belief.snapshot().changed)
        # The first scan marks the new box, and (a return at its corner) the cell beside it; the
        # second, from the same pose, clears that cell and the mapped box that is gone (two misses).
        assert seen[:2] == [frozenset({(3, 1), (4, 1)}), frozenset({(4, 1), (2, 6)})]
        snapshot = belief.snapshot()
        assert snapshot.changed == frozenset()  # nothing since the last snapshot
        # Against the map, exactly the two differences: noise neither marked nor cleared a wall.
        differs = snapshot.world.obstacles != ROOM.obstacles
        assert {(int(x), int(y)) for y, x in np.argwhere(differs)} == {(3, 1), (2, 6)}
        assert np.array_equal(snapshot.world.obstacles, truth.obstacles)
        assert snapshot.world.metadata["belief"]["seen_occupied_not_in_map"] == 1
    finally:
        stepper.client.disconnect()


def test_docs_simulation_lists_every_beliefconfig_range_with_its_reason():
    from pathlib import Path

    from iqlsim.core.bounds import field_bound
    from iqlsim.worlds.belief import BeliefConfig

    text = (Path(__file__).resolve().parents[1] / "docs" / "simulation.md").read_text(encoding="utf-8")
    section = text[text.index("## LiDAR") :]
    for item in dataclasses.fields(BeliefConfig):
        bound = field_bound(item)
        if bound is not None:
            assert f"`BeliefConfig.{item.name}" in section or f"`{item.name}`" in section, item.name
            assert bound.why in section, item.name


@pytest.mark.physics
def test_the_door_the_map_lacks_is_seen_from_the_start_and_closes_the_path_ahead():
    from iqlsim.sim.config import SimConfig
    from iqlsim.sim.lidar import Lidar, lidar_for_robot
    from iqlsim.sim.stepper import Stepper
    from iqlsim.worlds import resolve_world

    given = resolve_world("two_walls_door")  # the map the robot starts with: the doorway open
    door = given.dynamics.occupied_cells(10.0, given.obstacles.shape, given.cell_size_m)
    assert {(int(x), int(y)) for y, x in np.argwhere(door)} == {(11, 9), (11, 10)}
    truth = dataclasses.replace(given, obstacles=given.obstacles | door)  # the door shut, as a wall
    stepper = Stepper(truth, SimConfig())
    x_m, y_m = given.cell_centre_m(*given.start)
    stepper.reset(x_m, y_m, 0.0)
    try:
        lidar = Lidar(
            stepper.client, lidar_for_robot("burger"), obstacle_height_m=0.3, rng=np.random.default_rng(1)
        )
        belief = Belief(given, clearance_m=0.205)
        first = belief.snapshot()
        for k in range(3):  # three scans from the start, 0.2 s apart (the LDS-01's 5 Hz)
            scan = lidar.scan(x_m, y_m, 0.0, time_s=0.2 * k)
            belief.fold_scan(scan.origin_m, scan.beam_ends_m(), scan.hit)
        snapshot = belief.snapshot()
        differs = snapshot.world.obstacles != given.obstacles
        assert {(int(x), int(y)) for y, x in np.argwhere(differs)} == {(11, 9), (11, 10)}
        assert snapshot.world.dynamics.empty  # the belief is what was seen, not the file's truth
        straight_on = [(x, 9) for x in range(4, 17)]  # the way through both doorways
        assert snapshot.changed_on(straight_on)
        assert not snapshot.changed_on([(x, 17) for x in range(20)])  # far north: unchanged
        assert not first.changed_on(straight_on)
    finally:
        stepper.client.disconnect()
