"""Pictures of a dynamic world's run: the moving and unknown bodies where they were when the
picture shows, a moving body's trail, the replans, later plans and scan returns a caller gives;
a static world's pictures unchanged by the new keywords' defaults."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import grid_world

from iqlsim.sim import render
from iqlsim.sim.config import SimConfig
from iqlsim.sim.render import (
    MOVING_BODY_RGB,
    REPLAN_RGB,
    SCAN_RGB,
    TRAIL_RGB,
    Marks,
    SnapshotStudio,
    encode_video,
    snapshots,
    top_camera,
)
from iqlsim.sim.runner import simulate
from iqlsim.sim.scene import connect
from iqlsim.worlds import parse_world
from iqlsim.worlds.render import UNKNOWN_RGB

pytestmark = pytest.mark.physics
CONFIG = SimConfig(snapshot_px=320, video_px=96, video_fps=2)

WORLD = parse_world(
    """name: seen
cell_size: 0.5
grid: |
  ..........
  ..........
  ..........
  .S......G.
  ..........
  ..........
  ..........
moving:
  - name: walker
    path: [[1, 5.5], [8, 5.5]]
    speed: 0.5
    mode: pingpong
unknown:
  - name: crate
    at: [4, 1]
    size: [0.5, 0.5]
  - name: late
    at: [6, 1]
    size: [0.5, 0.5]
    appears_at: 3000
""",
    "seen.yaml",
)
WALKER, CRATE, LATE = WORLD.dynamics.bodies
STATIC = grid_world(".......", ".S...G.", ".......", name="plain")
NEW_COLOURS = (MOVING_BODY_RGB, TRAIL_RGB, REPLAN_RGB, SCAN_RGB, UNKNOWN_RGB)

REPLAN_M = (1.25, 0.75)
LATER_PLAN_M = np.array([[0.75, 0.25], [4.25, 0.25]])
"""Along the bottom row, clear of everything else drawn."""
HITS_M = np.array([[2.25, 2.25], [2.75, 2.25], [3.25, 2.25]])


def straight_run(world):
    start, goal = world.start, world.goal
    waypoints = np.array([world.cell_centre_m(x, start[1]) for x in range(start[0], goal[0] + 1)])
    return waypoints, simulate(world, waypoints, CONFIG)


@pytest.fixture(scope="module")
def run():
    return straight_run(WORLD)


@pytest.fixture(scope="module")
def pictures(run):
    waypoints, sim_run = run
    return snapshots(
        WORLD,
        CONFIG,
        waypoints,
        sim_run.trace,
        replans=[REPLAN_M],
        replanned_paths=[LATER_PLAN_M],
        scan_hits=HITS_M,
    )


@pytest.fixture(scope="module")
def camera():
    client = connect()
    try:
        yield top_camera(client, WORLD, CONFIG.snapshot_px)
    finally:
        client.disconnect()


def pixel(camera, x_m: float, y_m: float, z_m: float = 0.0) -> tuple[int, int]:
    """(row, column) of a point in the top view."""
    pixels, _ = camera.project([[x_m, y_m, z_m]])
    column, row = pixels[0]
    return int(row), int(column)


def nearest_colour_distance(image, centre: tuple[int, int], rgb, reach: int = 2) -> int:
    """How far (largest channel difference) the closest pixel within ``reach`` is from ``rgb``."""
    row, column = centre
    patch = image[row - reach : row + reach + 1, column - reach : column + reach + 1].astype(int)
    return int(np.abs(patch - np.array(rgb)).max(axis=2).min())


def count_colour(image, rgb, tolerance: int = 12) -> int:
    return int(np.sum(np.all(np.abs(image.astype(int) - np.array(rgb)) <= tolerance, axis=2)))


def test_the_top_view_shows_each_body_present_at_the_end_where_it_was_then(run, pictures, camera):
    _, sim_run = run
    end_s = float(sim_run.trace.t[-1])
    top = pictures["top"]
    walker = WALKER.pose_at(end_s)
    assert np.array_equal(top[pixel(camera, walker.x_m, walker.y_m, WALKER.shape.height_m)], MOVING_BODY_RGB)
    assert np.array_equal(top[pixel(camera, CRATE.x_m, CRATE.y_m, CRATE.shape.height_m)], UNKNOWN_RGB)
    # Not where it set off (the run is long enough for it to have left), and the body that only
    # appears later is not drawn at all: the floor shows there.
    start = WALKER.pose_at(0.0)
    assert math.hypot(walker.x_m - start.x_m, walker.y_m - start.y_m) > 0.6
    assert nearest_colour_distance(top, pixel(camera, start.x_m, start.y_m, 1.7), MOVING_BODY_RGB) > 60
    assert nearest_colour_distance(top, pixel(camera, LATE.x_m, LATE.y_m, 1.0), UNKNOWN_RGB, 4) > 60


def test_a_moving_bodys_trail_runs_where_it_went(run, pictures, camera):
    _, sim_run = run
    end_s = float(sim_run.trace.t[-1])
    top = pictures["top"]
    walker = WALKER.pose_at(end_s)
    checked = 0
    for t in np.arange(0.0, end_s, 0.5):
        pose = WALKER.pose_at(float(t))
        if math.hypot(pose.x_m - walker.x_m, pose.y_m - walker.y_m) < WALKER.shape.radius_m + 0.2:
            continue  # under the body itself
        assert nearest_colour_distance(top, pixel(camera, pose.x_m, pose.y_m), TRAIL_RGB) <= 45, t
        checked += 1
    assert checked >= 10
    # Beyond its path's ends, no trail.
    for x_m in (WALKER.path_m[0][0] - 0.3, WALKER.path_m[-1][0] + 0.3):
        assert nearest_colour_distance(top, pixel(camera, x_m, WALKER.path_m[0][1]), TRAIL_RGB) > 45


def test_replans_later_plans_and_scan_returns_are_drawn_where_given(pictures, camera):
    top = pictures["top"][: camera.height_px]
    assert nearest_colour_distance(top, pixel(camera, *REPLAN_M), REPLAN_RGB, 1) <= 10
    # The later plan is dashed: along it, its colour and the floor in turn.
    along = [pixel(camera, x_m, LATER_PLAN_M[0, 1]) for x_m in np.linspace(1.0, 4.0, 61)]
    dashed = [nearest_colour_distance(top, point, REPLAN_RGB, 0) <= 30 for point in along]
    assert 0.3 < np.mean(dashed) < 0.7
    assert sum(a != b for a, b in zip(dashed, dashed[1:])) >= 6  # several dashes, not one line
    for x_m, y_m in HITS_M:
        assert nearest_colour_distance(top, pixel(camera, x_m, y_m), SCAN_RGB, 0) <= 10


def test_the_key_names_the_bodies_shown_and_the_marks_given(run, pictures, camera):
    waypoints, sim_run = run
    key = pictures["top"][camera.height_px :]
    for colour in (MOVING_BODY_RGB, UNKNOWN_RGB, REPLAN_RGB, SCAN_RGB):
        assert count_colour(key, colour) > 10, colour
    # No replans, later plans or scan given: the key has the bodies and none of those.
    plain = snapshots(WORLD, CONFIG, waypoints, sim_run.trace)["top"][camera.height_px :]
    assert count_colour(plain, MOVING_BODY_RGB) > 10 and count_colour(plain, UNKNOWN_RGB) > 10
    assert count_colour(plain, REPLAN_RGB) == 0 and count_colour(plain, SCAN_RGB) == 0
    # The perspective view draws no scan (its height is not known here), and its key says so.
    assert count_colour(pictures["perspective"], SCAN_RGB) == 0


def test_the_perspective_scene_holds_the_bodies_where_they_were_at_the_end(run, pictures):
    waypoints, sim_run = run
    end_s = float(sim_run.trace.t[-1])
    studio = SnapshotStudio(WORLD, CONFIG)
    try:
        pose = render.final_pose(sim_run.trace)
        studio.perspective(waypoints, sim_run.trace.xy, pose, marks=Marks.of(WORLD, end_s))
        for spec, body in zip(studio.moving.specs, studio.moving.bodies, strict=True):
            (x, y, _), _ = studio.client.getBasePositionAndOrientation(body)
            if spec.present_at(end_s):
                assert (x, y) == pytest.approx((spec.pose_at(end_s).x_m, spec.pose_at(end_s).y_m), abs=1e-9)
            else:
                assert x < -100  # parked out of sight
    finally:
        studio.close()
    # Coloured as the key says (rendered with shading): the crate's purple is in view.
    perspective = pictures["perspective"].astype(int)
    purple = (perspective[..., 1] < 90) & (perspective[..., 0] > 100) & (perspective[..., 2] > 130)
    assert purple.sum() > 50


def test_the_video_shows_each_frame_at_its_own_time(run, monkeypatch):
    """Each frame's marks: the bodies at the frame's row time, a trail of the last 2 s, the
    replans from the row where the robot stood on them, the scan the callback gives."""
    waypoints, sim_run = run
    trace = sim_run.trace
    replan_row = len(trace) // 2
    replan = (float(trace.x[replan_row]), float(trace.y[replan_row]))
    later = np.array([replan, [4.25, 0.25]])
    asked: list[float] = []
    seen: list[tuple[float, Marks]] = []
    original = SnapshotStudio.top

    def top(self, planned_m, driven_m, pose, width_px=None, key=False, marks=None):
        seen.append((float(pose[0]), marks))
        return original(self, planned_m, driven_m, pose, width_px, key, marks)

    def hits_at(t_s: float):
        asked.append(t_s)
        return HITS_M

    monkeypatch.setattr(SnapshotStudio, "top", top)
    video = encode_video(
        WORLD, CONFIG, waypoints, trace, replans=[replan], replanned_paths=[later], scan_hits_at=hits_at
    )
    assert video[4:8] == b"ftyp"
    times = [marks.time_s for _, marks in seen]
    assert times == asked and len(times) == len(np.arange(0.0, trace.t[-1] + 1e-9, 1 / CONFIG.video_fps))
    assert set(times) <= set(trace.t.tolist())  # a row's time, the robot's pose's
    for t_s, (_, marks) in zip(times, seen, strict=True):
        assert marks.trail_from_s == max(0.0, t_s - render.VIDEO_TRAIL_S)
        shown = t_s >= trace.t[replan_row]
        assert len(marks.replans) == len(marks.replanned_paths) == int(shown)
        assert np.array_equal(marks.scan_hits, HITS_M)


def test_the_same_dynamic_run_gives_the_same_pictures(run, pictures):
    waypoints, sim_run = run
    again = snapshots(
        WORLD,
        CONFIG,
        waypoints,
        sim_run.trace,
        replans=[REPLAN_M],
        replanned_paths=[LATER_PLAN_M],
        scan_hits=HITS_M,
    )
    for view in ("top", "perspective"):
        assert np.array_equal(again[view], pictures[view])


def test_a_static_world_is_drawn_as_before_whatever_defaults_are_passed():
    waypoints, sim_run = straight_run(STATIC)
    trace = sim_run.trace
    plain = snapshots(STATIC, CONFIG, waypoints, trace, ["plain: a caption"])
    explicit = snapshots(
        STATIC, CONFIG, waypoints, trace, ["plain: a caption"], replans=(), replanned_paths=(), scan_hits=None
    )
    for view in ("top", "perspective"):
        assert np.array_equal(plain[view], explicit[view])
        for colour in NEW_COLOURS:  # nothing of a moving body, a replan or a scan drawn
            assert count_colour(plain[view], colour) == 0, (view, colour)
    assert encode_video(STATIC, CONFIG, waypoints, trace) == encode_video(
        STATIC, CONFIG, waypoints, trace, replans=(), replanned_paths=(), scan_hits_at=lambda t: None
    )
    assert Marks.of(STATIC, float(trace.t[-1])) is None  # a static world has nothing more to draw
