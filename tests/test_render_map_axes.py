"""A top view of a ROS world carries the map frame's metres (issue 22, item 5): positions can be
read off the picture in the coordinates RViz shows; a native world's picture is as before."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from iqlsim.sim import render
from iqlsim.sim.config import SimConfig
from iqlsim.sim.render import SnapshotStudio, top_camera
from iqlsim.worlds.ros import import_ros

MAP_AXIS_RGB = (130, 50, 160)  # the colour of the map-frame lines


def test_the_lines_colour_is_the_renderers():
    assert getattr(render, "MAP_AXIS_RGB", None) == MAP_AXIS_RGB


def _ros_world(tmp_path, yaw: float = 0.0):
    """A 40x20-pixel free map of 0.1 m with a wall, its origin at (3, -2)."""
    image = np.full((20, 40), 254, dtype=np.uint8)
    image[0, :] = image[-1, :] = image[:, 0] = image[:, -1] = 0
    image[5:15, 20] = 0
    cv2.imwrite(str(tmp_path / "m.pgm"), image)
    (tmp_path / "m.yaml").write_text(
        f"image: m.pgm\nresolution: 0.1\norigin: [3.0, -2.0, {yaw!r}]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return import_ros(tmp_path / "m.yaml")[0]


def _top(world, key: bool = False):
    """The top view (no plan drawn) and its camera."""
    studio = SnapshotStudio(world, SimConfig())
    try:
        start = world.cell_centre_m(*world.start)
        image = studio.top(np.zeros((0, 2)), np.zeros((0, 2)), (*start, 0.0), width_px=640, key=key)
        return image, top_camera(studio.client, world, 640)
    finally:
        studio.close()


def _axis_coloured(image: np.ndarray) -> np.ndarray:
    return np.abs(image.astype(int) - np.array(MAP_AXIS_RGB)).sum(axis=2) < 60


@pytest.mark.physics
def test_a_ros_world_s_top_view_has_map_metre_lines_where_the_map_says(tmp_path):
    world = _ros_world(tmp_path)
    native = dataclasses.replace(world, metadata={})  # the same cells, in the frame grid
    (ros_image, camera), (native_image, _) = _top(world), _top(native)
    assert not _axis_coloured(native_image).any()  # a native world's picture has none
    coloured = _axis_coloured(ros_image)
    # Map x = 5 m is grid x = 2 m from the corner at (3, -2): a line down the picture there.
    (column, top), (_, bottom) = np.round(camera.project([[2.0, 0.1, 0.0], [2.0, 1.9, 0.0]])[0]).astype(int)
    run = coloured[min(top, bottom) : max(top, bottom), column - 1 : column + 2].any(axis=1)
    assert run.mean() > 0.8, run.mean()
    # Map y = -1.5 m is grid y = 0.5 m: a line across it.
    (left, row), (right, _) = np.round(camera.project([[0.1, 0.5, 0.0], [3.9, 0.5, 0.0]])[0]).astype(int)
    run = coloured[row - 1 : row + 2, left:right].any(axis=0)
    assert run.mean() > 0.8, run.mean()
    # Nothing moves but the lines and their labels: the rest of the picture is the native one.
    changed = np.any(ros_image != native_image, axis=2)
    assert changed.mean() < 0.2


@pytest.mark.physics
@pytest.mark.parametrize("yaw", [0.0, 0.5])
def test_the_key_of_a_ros_world_says_what_the_lines_are(tmp_path, yaw):
    world = _ros_world(tmp_path, yaw)
    (with_key, _), (without, _) = _top(world, key=True), _top(world)
    native_key = _top(dataclasses.replace(world, metadata={}), key=True)[0]
    # The ROS world's key has one more note ("purple lines: map frame x, y in m").
    assert not np.array_equal(with_key[without.shape[0] :], native_key[without.shape[0] :])
    assert _axis_coloured(without).sum() > 500
