"""Snapshots and plots: images of the expected size that show the scene, the plan and the run."""

from __future__ import annotations

import io

import numpy as np
import pytest
from helpers import grid_world
from PIL import Image

from iqlsim.io import write_figure_atomic
from iqlsim.sim.config import SimConfig
from iqlsim.sim.render import DRIVEN_RGB, clearance_figure, driven_paths_image, snapshots, torque_figure
from iqlsim.sim.runner import simulate
from iqlsim.worlds.render import PATH_RGB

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
CELLS = [(1, 2), (2, 2), (3, 3), (4, 4), (5, 3), (6, 2), (7, 2), (8, 2)]


@pytest.fixture(scope="module")
def run():
    waypoints = np.array([WORLD.cell_centre_m(x, y) for x, y in CELLS])
    return waypoints, simulate(WORLD, waypoints, CONFIG)


def count_colour(image: np.ndarray, rgb, tolerance: int = 40) -> int:
    return int(np.sum(np.all(np.abs(image.astype(int) - np.array(rgb)) <= tolerance, axis=2)))


def test_snapshots_are_non_blank_images_of_the_expected_size(run):
    waypoints, sim_run = run
    images = snapshots(WORLD, CONFIG, waypoints, sim_run.trace)
    top, perspective = images["top"], images["perspective"]
    # The top view spans the grid plus its one-cell border walls: 12 x 7 cells.
    assert top.shape == (round(320 * 7 / 12), 320, 3)
    assert perspective.shape == (240, 320, 3)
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
    cell_px = 320 / 12
    column = int((sim_run.trace.x[-1] / WORLD.cell_size_m + 1) * cell_px)
    row = int((WORLD.height + 1 - sim_run.trace.y[-1] / WORLD.cell_size_m) * cell_px)
    patch = top[row - 2 : row + 3, column - 2 : column + 3].astype(int)
    assert patch.mean() < 90  # the dark chassis, not the light floor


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


def test_driven_paths_image_draws_every_planner(run):
    _, sim_run = run
    image = driven_paths_image(
        WORLD, {"cql": [sim_run.trace.xy], "iql": [sim_run.trace.xy + 0.05]}, cell_px=20
    )
    assert image.shape[1] == 200 and image.shape[0] > 100
    blue = count_colour(image, (31, 119, 180), tolerance=30)
    orange = count_colour(image, (255, 127, 14), tolerance=30)
    assert blue > 30 and orange > 30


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
    assert top.std() > 10 and count_colour(top, DRIVEN_RGB) > 50


@pytest.mark.physics
def test_the_video_is_h264_that_browsers_play_and_the_same_bytes_every_time(tmp_path):
    from iqlsim.cli import main

    args = ["run", "--world", "two_walls", "--algo", "shortest", "--video", "--video-px", "96", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    video = (tmp_path / "a" / "video.mp4").read_bytes()
    assert video[4:8] == b"ftyp" and b"avc1" in video and b"mp4v" not in video  # H.264, not MPEG-4 Part 2
    assert video == (tmp_path / "b" / "video.mp4").read_bytes()
