"""DiffDrive-v0 on a ROS world says which frame it observes in, and how to get to the map's
(issue 22, item 5): observations in ``grid`` (the physics' frame, where the bounds are a box),
``info`` naming it and the world's own frame, ``env.unwrapped.frame`` turning points into it."""

from __future__ import annotations

import json
import math

import cv2
import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import iqlsim  # noqa: F401 - registers the envs
from iqlsim.cli import main
from iqlsim.sim.diffdrive_env import OBS

YAW = 0.3


def _ros_world(tmp_path) -> str:
    """A 40x20-pixel free map of 0.1 m with a wall, its origin at (3, -2) turned by 0.3 rad."""
    image = np.full((20, 40), 254, dtype=np.uint8)
    image[0, :] = image[-1, :] = image[:, 0] = image[:, -1] = 0
    image[5:15, 20] = 0
    cv2.imwrite(str(tmp_path / "m.pgm"), image)
    (tmp_path / "m.yaml").write_text(
        f"image: m.pgm\nresolution: 0.1\norigin: [3.0, -2.0, {YAW!r}]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    world = tmp_path / "w.yaml"
    assert main(["world", "import", str(tmp_path / "m.yaml"), "--robot", "burger", "--out", str(world)]) == 0
    return str(world)


@pytest.mark.physics
def test_diffdrive_on_a_ros_world_names_its_frames_and_maps_observations_to_the_trace(tmp_path):
    world = _ros_world(tmp_path)
    run = tmp_path / "run"
    assert main(["run", "--world", world, "--algo", "shortest", "--out", str(run), "--quiet"]) == 0
    env = gymnasium.make("iqlsim/DiffDrive-v0", world=world, plan=str(run / "plan.json"), robot="burger")
    observation, info = env.reset()
    assert info["frame_id"] == "grid"
    assert info["world_frame"]["frame_id"] == "map"
    assert info["world_frame"]["grid_origin"][2] == YAW
    frame = env.unwrapped.frame
    assert frame.frame_id == "map" and frame.yaw_rad == YAW
    # The observation is in the grid frame: the robot starts on the plan's first waypoint,
    # which plan.json gives in the map frame; the env's frame turns one into the other.
    plan = json.loads((run / "plan.json").read_text())
    start_map = frame.points_out(observation[[OBS["x_m"], OBS["y_m"]]])[0]
    assert np.allclose(start_map, plan["waypoints_m"][0], atol=1e-9)
    assert not np.allclose(observation[[OBS["x_m"], OBS["y_m"]]], plan["waypoints_m"][0], atol=1e-3)
    # And the trace's first row, in the map frame, is that same pose.
    with open(run / "trace.csv") as handle:
        header, first = handle.readline().strip().split(","), handle.readline().strip().split(",")
    row = dict(zip(header, first))
    assert row["frame_id"] == "map"
    assert math.isclose(float(row["x"]), start_map[0], abs_tol=1e-9)
    assert math.isclose(float(row["y"]), start_map[1], abs_tol=1e-9)
    assert math.isclose(float(row["yaw"]), float(frame.yaw_out(observation[OBS["yaw_rad"]])), abs_tol=1e-9)
    _, _, _, _, info = env.step(env.action_space.sample() * 0)
    assert info["frame_id"] == "grid" and info["world_frame"]["frame_id"] == "map"
    env.close()


@pytest.mark.physics
def test_diffdrive_on_a_ros_world_passes_gymnasiums_env_checker(tmp_path):
    env = gymnasium.make("iqlsim/DiffDrive-v0", world=_ros_world(tmp_path))
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.physics
def test_diffdrive_on_a_native_world_observes_in_its_own_frame():
    env = gymnasium.make("iqlsim/DiffDrive-v0", world="two_walls")
    _, info = env.reset()
    assert info["frame_id"] == "grid" and info["world_frame"]["frame_id"] == "grid"
    assert info["world_frame"]["grid_origin"] == [0.0, 0.0, 0.0]
    env.close()
