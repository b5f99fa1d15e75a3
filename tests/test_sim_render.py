"""Snapshots and plots: images of the expected size that show the scene, the plan and the run."""

from __future__ import annotations

import io

import numpy as np
import pytest
from helpers import grid_world
from PIL import Image

from iqlsim.io import write_figure_atomic
from iqlsim.sim.config import SimConfig
from iqlsim.sim.render import (
    ARROW_RGB,
    DRIVEN_RGB,
    clearance_figure,
    driven_paths_figure,
    nice_length_m,
    perspective_camera,
    snapshots,
    torque_figure,
)
from iqlsim.sim.runner import simulate
from iqlsim.worlds.render import GOAL_RGB, PATH_RGB, START_RGB

pytestmark = pytest.mark.physics
CONFIG = SimConfig(snapshot_px=320)

WORLD = grid_world(
    "..........",
    "....#.....",
    ".S..#...G.",
    "....#.....",
    "..........",
    name="render",
)
CELLS = [(1, 2), (2, 1), (3, 0), (4, 0), (5, 0), (6, 1), (7, 2), (8, 2)]
"""Under the wall, with room for the robot: the run ends standing on the goal."""


@pytest.fixture(scope="module")
def run():
    waypoints = np.array([WORLD.cell_centre_m(x, y) for x, y in CELLS])
    sim_run = simulate(WORLD, waypoints, CONFIG)
    assert sim_run.result.reached_goal
    return waypoints, sim_run


TOP_ROWS = round(320 * 7 / 12)
"""The top view spans the grid plus its one-cell border walls, 12 x 7 cells; its key is below."""
CELL_PX = 320 / 12


def count_colour(image: np.ndarray, rgb, tolerance: int = 40) -> int:
    return int(np.sum(np.all(np.abs(image.astype(int) - np.array(rgb)) <= tolerance, axis=2)))


def pixel_of(x_m: float, y_m: float) -> tuple[int, int]:
    """(row, column) of a floor point in the top view's scene."""
    return (
        int((WORLD.height + 1 - y_m / WORLD.cell_size_m) * CELL_PX),
        int((x_m / WORLD.cell_size_m + 1) * CELL_PX),
    )


def test_snapshots_are_non_blank_images_of_the_expected_size(run):
    waypoints, sim_run = run
    images = snapshots(WORLD, CONFIG, waypoints, sim_run.trace)
    scene_top, scene_perspective = images["top"][:TOP_ROWS], images["perspective"][:240]
    assert images["top"].shape[1:] == (320, 3) and images["top"].shape[0] > TOP_ROWS  # the key below
    assert images["perspective"].shape[1:] == (320, 3) and images["perspective"].shape[0] > 240
    top, perspective = scene_top, scene_perspective
    for image in (top, perspective):
        assert image.dtype == np.uint8
        assert image.std() > 10
    assert count_colour(top, DRIVEN_RGB) > 50  # the driven path is drawn
    assert count_colour(top, PATH_RGB) > 20  # the plan shows around it
    # The obstacle column (3 cells) is visible from above in its own colour.
    assert count_colour(top, (140, 92, 61), tolerance=25) > 3 * (320 / 12) ** 2 * 0.5


def test_top_view_shows_the_robot_where_the_run_ended(run):
    waypoints, sim_run = run
    top = snapshots(WORLD, CONFIG, waypoints, sim_run.trace)["top"]
    row, column = pixel_of(sim_run.trace.x[-1], sim_run.trace.y[-1])
    # Beside the heading arrow (which starts at the centre), the dark chassis, not the light floor.
    yaw = sim_run.trace.yaw[-1]
    side = (int(row - 4 * np.cos(yaw)), int(column - 4 * np.sin(yaw)))
    patch = top[side[0] - 1 : side[0] + 2, side[1] - 1 : side[1] + 2].astype(int)
    assert patch.mean() < 90


def test_the_robot_carries_an_arrow_along_its_heading(run):
    waypoints, sim_run = run
    top = snapshots(WORLD, CONFIG, waypoints, sim_run.trace)["top"]
    row, column = pixel_of(sim_run.trace.x[-1], sim_run.trace.y[-1])
    yaw = sim_run.trace.yaw[-1]
    radius_px = CONFIG.footprint_radius_m / WORLD.cell_size_m * CELL_PX

    def white_near(sign: float) -> int:
        """White pixels in a 5 x 5 patch just beyond the chassis, ahead (1) or behind (-1)."""
        distance = radius_px + 3
        r = int(round(row - sign * distance * np.sin(yaw)))
        c = int(round(column + sign * distance * np.cos(yaw)))
        return count_colour(top[r - 2 : r + 3, c - 2 : c + 3], ARROW_RGB, tolerance=30)

    assert white_near(1.0) >= 3 and white_near(-1.0) == 0


def test_the_goal_stays_in_view_around_a_robot_standing_on_it(run):
    waypoints, sim_run = run
    top = snapshots(WORLD, CONFIG, waypoints, sim_run.trace)["top"][:TOP_ROWS]
    goal_row, goal_column = pixel_of(*WORLD.cell_centre_m(*WORLD.goal))
    rows, columns = np.nonzero(np.all(np.abs(top.astype(int) - np.array(GOAL_RGB)) <= 40, axis=2))
    near = np.hypot(rows - goal_row, columns - goal_column) <= CELL_PX
    angles = np.arctan2(rows[near] - goal_row, columns[near] - goal_column)
    # A ring around the robot: goal-coloured pixels all the way round, not a dot under the chassis.
    sectors = np.unique(np.floor((angles + np.pi) / (2 * np.pi) * 12).astype(int) % 12)
    assert len(sectors) == 12


def test_the_key_names_every_mark_and_the_top_view_has_a_scale_bar_in_metres(run):
    waypoints, sim_run = run
    images = snapshots(WORLD, CONFIG, waypoints, sim_run.trace)
    key = images["top"][TOP_ROWS:]
    for colour in (PATH_RGB, DRIVEN_RGB, START_RGB, GOAL_RGB):
        assert count_colour(key, colour, tolerance=30) > 10, colour
    assert (key < 60).all(axis=2).sum() > 200  # the words
    # The scale bar: the longest dark horizontal run in the key is the bar, nice_length_m long.
    dark = (key.astype(int) < 40).all(axis=2)

    def longest_run(row: np.ndarray) -> int:
        edges = np.flatnonzero(np.diff(np.r_[0, row.astype(int), 0]))
        return int(np.max(edges[1::2] - edges[::2])) if len(edges) else 0

    longest = max(longest_run(row) for row in dark)
    span_m = (WORLD.width + 2) * WORLD.cell_size_m
    expected = nice_length_m(span_m) / span_m * 320
    assert abs(longest - expected) <= 1.5
    assert nice_length_m(6.0) == 1.0 and nice_length_m(10.0) == 2.0 and nice_length_m(37.4) == 5.0


def test_a_caption_goes_above_both_snapshots(run):
    waypoints, sim_run = run
    plain = snapshots(WORLD, CONFIG, waypoints, sim_run.trace)
    captioned = snapshots(WORLD, CONFIG, waypoints, sim_run.trace, caption=["render: CQL, seed 3", "reached"])
    for view in ("top", "perspective"):
        extra = captioned[view].shape[0] - plain[view].shape[0]
        assert extra > 20
        assert np.array_equal(captioned[view][extra:], plain[view])  # the picture itself unchanged
        assert (captioned[view][:extra] < 60).all(axis=2).sum() > 50  # dark words on white


def test_the_perspective_view_frames_the_whole_run():
    from iqlsim.sim.scene import connect

    client = connect()
    try:
        long_path = np.array([[0.5, 0.5], [9.0, 0.5], [9.0, 6.0]])
        camera = perspective_camera(client, CONFIG, (9.0, 6.0, 1.0), 320, long_path)
        pixels, _ = camera.project(np.column_stack([long_path, np.zeros(3)]))
        assert (pixels >= 0).all() and (pixels[:, 0] <= 320).all() and (pixels[:, 1] <= 240).all()
        spread = (pixels.max(axis=0) - pixels.min(axis=0)) / [320, 240]
        assert spread.max() > 0.75  # it fills the frame, not a speck in the middle
        # A short run is seen from close by (camera_distance_m), a long one from far enough back.
        short = perspective_camera(client, CONFIG, (1.0, 1.0, 0.0), 320, np.array([[0.9, 1.0]]))

        def eye_to(camera, point) -> float:
            view = np.asarray(camera.view).reshape(4, 4).T
            return float(np.linalg.norm(-view[:3, :3].T @ view[:3, 3] - point))

        assert eye_to(short, [1.0, 1.0, 0.0]) < CONFIG.camera_distance_m + 0.3
        assert eye_to(camera, [9.0, 6.0, 0.0]) > 3 * CONFIG.camera_distance_m
    finally:
        client.disconnect()


def test_the_perspective_snapshot_shows_the_goal_and_the_run_across_the_picture(run):
    waypoints, sim_run = run
    perspective = snapshots(WORLD, CONFIG, waypoints, sim_run.trace)["perspective"][:240]
    assert count_colour(perspective, GOAL_RGB, tolerance=30) > 10
    rows, columns = np.nonzero(np.all(np.abs(perspective.astype(int) - np.array(DRIVEN_RGB)) <= 40, axis=2))
    # The driven path (what the wall leaves of it in view) spans over half the picture.
    assert max((columns.max() - columns.min()) / 320, (rows.max() - rows.min()) / 240) > 0.45


def png_size(figure) -> tuple[int, int]:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return Image.open(io.BytesIO(buffer.getvalue())).size


def test_torque_and_clearance_plots(run, tmp_path):
    _, sim_run = run
    for make in (torque_figure, clearance_figure):
        figure = make(sim_run.trace, CONFIG)
        assert png_size(figure) == (770, 352)
        assert len(figure.axes[0].lines) >= 2
        write_figure_atomic(tmp_path / f"{make.__name__}.png", figure)
        assert (tmp_path / f"{make.__name__}.png").stat().st_size > 5000


def test_the_single_run_plots_say_whose_run_and_draw_the_motor_limit(run):
    _, sim_run = run
    caption = ["render: CQL, seed 3, cell states", "robot burger: TurtleBot3 Burger"]
    for make in (torque_figure, clearance_figure):
        title = make(sim_run.trace, CONFIG, caption).axes[0].get_title(loc="left")
        assert title.splitlines()[1:] == caption
    axis = torque_figure(sim_run.trace, CONFIG).axes[0]  # the limit is drawn however low the torques
    limit = CONFIG.motor_torque_limit_nm
    levels = sorted(line.get_ydata()[0] for line in axis.lines if line.get_linestyle() == "--")
    assert levels == [-limit, limit] and axis.get_ylim()[1] > limit
    assert any(text.get_text().startswith("motor limit") for text in axis.get_legend().get_texts())


def test_driven_paths_are_small_multiples_in_metres_over_the_world(run):
    from matplotlib.image import AxesImage

    _, sim_run = run
    paths = {"CQL": [sim_run.trace.xy, sim_run.trace.xy + 0.05], "IQL": [sim_run.trace.xy]}
    figure = driven_paths_figure(WORLD, paths, "Driven paths on render", {"CQL": "2 converged"})
    panels = [ax for ax in figure.axes if ax.get_visible()]
    assert [ax.get_title() for ax in panels] == ["CQL: 2 runs, 2 converged", "IQL: 1 run"]
    assert figure.get_suptitle() == "Driven paths on render"
    for ax, runs in zip(panels, paths.values()):
        assert any(isinstance(child, AxesImage) for child in ax.get_children())  # the world beneath
        assert len(ax.lines) == len(runs) + 2  # a line per run, then the start and the goal
        assert ax.get_xlabel() == "x (m)"
        assert ax.get_xlim() == (0.0, WORLD.width * WORLD.cell_size_m)  # metres, not pixels
    assert panels[0].get_ylabel() == "y (m)"
    legend = [text.get_text() for text in figure.legends[0].get_texts()]
    assert "start" in legend and "goal" in legend


def test_renderer_choice(monkeypatch):
    import pybullet

    from iqlsim.sim import render
    from iqlsim.sim.errors import SimError
    from iqlsim.sim.scene import connect

    client = connect()
    try:
        assert render.choose_renderer(client, "tiny") == pybullet.ER_TINY_RENDERER
        monkeypatch.setattr(render, "GPU_DEVICES", ("/nonexistent/gpu",))
        assert render.choose_renderer(client, "auto") == pybullet.ER_TINY_RENDERER  # no GPU: CPU renderer
        monkeypatch.setattr(render.pkgutil, "get_loader", lambda name: None)  # no EGL plugin at all
        with pytest.raises(SimError, match="--renderer egl"):
            render.choose_renderer(client, "egl")
    finally:
        client.disconnect()


def test_egl_snapshots_where_the_plugin_loads(run):
    """Where pybullet's EGL plugin loads (a GPU, or Mesa's software EGL), it draws the same scene."""
    from iqlsim.sim.errors import SimError

    waypoints, sim_run = run
    try:
        images = snapshots(WORLD, SimConfig(snapshot_px=320, renderer="egl"), waypoints, sim_run.trace)
    except SimError:
        pytest.skip("pybullet's EGL plugin does not load on this machine")
    top = images["top"]
    assert top.shape == snapshots(WORLD, CONFIG, waypoints, sim_run.trace)["top"].shape
    assert top[:TOP_ROWS].std() > 10 and count_colour(top[:TOP_ROWS], DRIVEN_RGB) > 50


@pytest.mark.physics
def test_the_video_is_h264_that_browsers_play_and_the_same_bytes_every_time(tmp_path):
    from iqlsim.cli import main

    world = tmp_path / "short.yaml"  # a short drive: a few dozen frames show the encoding
    world.write_text("name: short\ncell_size: 0.5\ngrid: |\n  S.#..G\n  ......\n")
    args = ["run", "--world", str(world), "--algo", "shortest", "--video", "--video-px", "96", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    video = (tmp_path / "a" / "video.mp4").read_bytes()
    assert video[4:8] == b"ftyp" and b"avc1" in video and b"mp4v" not in video  # H.264, not MPEG-4 Part 2
    assert video == (tmp_path / "b" / "video.mp4").read_bytes()


@pytest.mark.physics
def test_simulate_captions_its_snapshots_with_world_planner_robot_and_outcome(tmp_path, monkeypatch):
    from iqlsim.cli import main
    from iqlsim.commands import simulate as command

    captions = []
    original = command.snapshot_caption
    monkeypatch.setattr(command, "snapshot_caption", lambda *a: captions.append(original(*a)) or captions[-1])
    assert main(["run", "--world", "two_walls", "--algo", "shortest", "--quiet", "--out", str(tmp_path)]) == 0
    (caption,) = captions
    text = " | ".join(caption)
    assert text.startswith("two_walls: shortest (exact reference), cell states")
    assert "seed" not in text  # an exact reference is one run, whatever the seed
    assert "robot default" in text and "reached the goal in " in text and "0 collisions" in text
    top = np.asarray(Image.open(tmp_path / "snapshot_top.png").convert("RGB"))
    assert (top[:30] < 60).all(axis=2).sum() > 50  # the caption is drawn above the picture
    assert {"torque.svg", "clearance.svg"} <= {p.name for p in tmp_path.iterdir()}
