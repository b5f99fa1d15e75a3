"""iqlsim/DiffDrive-v0 on worlds with moving and unknown bodies, and its optional LiDAR scan."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

import iqlsim  # noqa: F401  (registers the env ids)
from iqlsim.envs import DIFFDRIVE_ENV_ID
from iqlsim.sim.diffdrive_env import DiffDriveEnv, PDPolicy
from iqlsim.sim.kinematics import wrap_angle
from iqlsim.sim.lidar import SENSORS
from iqlsim.worlds import bundled_world_names, resolve_world

pytestmark = pytest.mark.physics

DYNAMIC_WORLDS = [name for name in bundled_world_names() if not resolve_world(name).dynamics.empty]
MOVING_KEYS = {"in_contact_moving", "clearance_moving_m", "moving_hit"}


def make(world: str = "two_walls_door", **kwargs) -> DiffDriveEnv:
    return gymnasium.make(DIFFDRIVE_ENV_ID, world=world, robot="burger", **kwargs).unwrapped


def drive(env: DiffDriveEnv, steps: int, seed: int | None = 0):
    """The PD follower for up to ``steps`` steps: the observations and infos, reset's first."""
    policy = PDPolicy(env.config)
    observation, info = env.reset(seed=seed)
    observations, infos = [observation], [info]
    for _ in range(steps):
        observation, _, terminated, truncated, info = env.step(policy(env.unclipped_observation))
        observations.append(observation)
        infos.append(info)
        if terminated or truncated:
            break
    return observations, infos


def test_the_bundled_dynamic_worlds_are_the_five_known():
    # If one is added, the tests below cover it; if one went, say so here.
    assert set(DYNAMIC_WORLDS) >= {
        "two_walls_crossing",
        "two_walls_person",
        "two_walls_door",
        "mixed_obstacles_crossing",
        "mixed_obstacles_walkers",
    }


@pytest.mark.parametrize("world", DYNAMIC_WORLDS)
def test_check_env_passes_on_each_dynamic_world_without_a_warning(world):
    env = make(world)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env, skip_render_check=True)
    finally:
        env.close()


@pytest.mark.parametrize("lidar", ["lds01", "robot"])
def test_check_env_passes_with_the_scan_without_a_warning(lidar):
    env = make(lidar=lidar)
    try:
        assert isinstance(env.observation_space, spaces.Dict)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_info_has_the_moving_figures_on_a_dynamic_world_only():
    static, dynamic = make("two_walls"), make("two_walls_door")
    try:
        _, static_info = static.reset(seed=0)
        assert not MOVING_KEYS & set(static_info)
        assert not MOVING_KEYS & set(static.step(np.zeros(2, np.float32))[4])
        _, info = dynamic.reset(seed=0)
        # The door is not there before 8 s: no body present, nothing to be near.
        assert info["clearance_moving_m"] == math.inf
        assert info["in_contact_moving"] is False and info["moving_hit"] is None
    finally:
        static.close()
        dynamic.close()


def test_the_pd_follower_runs_into_the_shut_door_and_info_says_it_was_the_robot():
    env = make()
    try:
        _, infos = drive(env, 900)
        last = infos[-1]
        assert last["failure"] == "collision" and last["in_contact_moving"] and not last["in_contact"]
        hit = last["moving_hit"]
        assert (hit["body"], hit["kind"], hit["fault"]) == ("door", "unknown", "robot")
        assert hit["approach_mps"] > 0.05 and hit["body_speed_mps"] == 0.0
        assert 8.0 < hit["time_s"] <= last["time_s"]
        # The clearance appears with the door, then shrinks as the robot comes on.
        clearance = [info["clearance_moving_m"] for info in infos]
        times = [info["time_s"] for info in infos]
        assert all(c == math.inf for c, t in zip(clearance, times, strict=True) if t < 8.0 - 1e-9)
        assert 1.0 < clearance[times.index(8.0)] < 2.0 and clearance[-2] < 0.05
        assert all(info["moving_hit"] is None for info in infos[:-1])
    finally:
        env.close()


def door_beam(env: DiffDriveEnv) -> tuple[int, float]:
    """The index of the last scan's beam towards the door's centre, and the door's face's distance."""
    door = env.world.dynamics.bodies[0]
    scan = env.last_scan
    ox, oy = scan.origin_m
    bearing = wrap_angle(math.atan2(door.y_m - oy, door.x_m - ox) - scan.yaw_rad)
    index = round((bearing - scan.angle_min_rad) / scan.angle_increment_rad) % len(scan.ranges_m)
    face_m = math.hypot(door.x_m - door.shape.length_m / 2 - ox, door.y_m - oy)
    return index, face_m


def test_the_scan_sees_the_door_shut_at_8_s():
    env = make(lidar="lds01")
    try:
        env.reset(seed=0)
        policy = PDPolicy(env.config)
        seen = {}  # time: (the beam's range in the observation, in the scan, the face's distance)
        while env.last_measurement.time_s < 8.0 - 1e-9:
            observation, *_ = env.step(policy(env.unclipped_observation))
            index, face_m = door_beam(env)
            seen[round(env.last_measurement.time_s, 6)] = (
                observation["scan"][index],
                env.last_scan.ranges_m[index],
                face_m,
            )
        # Open, the beam passes both doorways and meets nothing within 3.5 m: range_max (inf in the scan).
        assert seen[7.966667][:2] == (np.float32(3.5), math.inf)
        observed, scanned, face_m = seen[8.0]
        assert 1.0 < face_m < 2.0
        assert observed == pytest.approx(face_m, abs=0.05) and observed == np.float32(scanned)
    finally:
        env.close()


def test_no_return_and_too_close_are_range_max_and_0_where_the_scan_has_inf():
    env = make(lidar="lds01")
    try:
        observation, _ = env.reset(seed=0)
        ranges, scan = env.last_scan.ranges_m, observation["scan"]
        assert np.isposinf(ranges).any()
        assert np.array_equal(scan[np.isposinf(ranges)], np.full(np.isposinf(ranges).sum(), np.float32(3.5)))
        assert np.array_equal(scan[np.isfinite(ranges)], ranges[np.isfinite(ranges)].astype(np.float32))
        assert not np.isneginf(ranges).any()  # nothing within 0.12 m at the start
        assert env.observation_space.contains(observation)
    finally:
        env.close()


def assert_same(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x["state"], y["state"]) and np.array_equal(x["scan"], y["scan"])


def test_the_same_seeds_give_the_same_observations_bit_for_bit():
    first, second = make(lidar="lds01", lidar_seed=4), make(lidar="lds01", lidar_seed=4)
    try:
        one, _ = drive(first, 20, seed=7)
        assert_same(one, drive(second, 20, seed=7)[0])
        assert_same(one, drive(first, 20, seed=7)[0])  # the same env, reset with the seed again
    finally:
        first.close()
        second.close()


def test_another_lidar_seed_gives_other_noise_and_the_same_motion():
    first, second = make(lidar="lds01", lidar_seed=0), make(lidar="lds01", lidar_seed=1)
    try:
        for seed in (None, 7):
            a, b = drive(first, 10, seed=seed)[0], drive(second, 10, seed=seed)[0]
            for x, y in zip(a, b, strict=True):
                assert np.array_equal(x["state"], y["state"])
                hit = x["scan"] < np.float32(3.5)
                difference = np.abs(x["scan"][hit] - y["scan"][hit])
                assert difference.max() > 0 and difference.max() < 0.1  # noise of sd 0.01 m
    finally:
        first.close()
        second.close()


def test_a_reset_without_a_seed_draws_on():
    env = make(lidar="lds01")
    try:
        first, _ = env.reset(seed=2)
        again, _ = env.reset()
        assert np.array_equal(first["state"], again["state"])
        assert not np.array_equal(first["scan"], again["scan"])
    finally:
        env.close()


def test_the_default_env_is_the_one_made_without_the_new_arguments():
    plain = gymnasium.make(DIFFDRIVE_ENV_ID, world="two_walls_door", robot="burger").unwrapped
    default = make(lidar=None, lidar_seed=9)
    scanning = make(lidar="lds01")
    try:
        assert isinstance(default.observation_space, spaces.Box)
        assert default.observation_space == plain.observation_space
        assert scanning.observation_space["state"] == plain.observation_space
        expected, expected_infos = drive(plain, 30)
        observations, infos = drive(default, 30)
        assert all(np.array_equal(a, b) for a, b in zip(expected, observations, strict=True))
        assert infos == expected_infos
        # The scan's rays change nothing in the physics.
        with_scan, _ = drive(scanning, 30)
        assert all(np.array_equal(a, b["state"]) for a, b in zip(expected, with_scan, strict=True))
    finally:
        plain.close()
        default.close()
        scanning.close()


@pytest.mark.parametrize(("robot", "beams", "range_max_m"), [("burger", 360, 3.5), ("jackal", 541, 20.0)])
def test_lidar_robot_is_the_robots_own_preset(robot, beams, range_max_m):
    env = DiffDriveEnv(robot=robot, lidar="robot")
    try:
        scan = env.observation_space["scan"]
        assert scan.shape == (beams,) and scan.dtype == np.float32
        assert (float(scan.low.min()), float(scan.high.max())) == (0.0, range_max_m)
    finally:
        env.close()


def test_a_bad_lidar_name_is_one_value_error_naming_the_choices():
    with pytest.raises(ValueError, match="no such sensor") as error:
        DiffDriveEnv(lidar="lds03")
    message = str(error.value)
    assert "'lds03'" in message and "'robot'" in message
    assert all(name in message for name in SENSORS)


@pytest.mark.parametrize("seed", [-1, 1.5, True])
def test_a_bad_lidar_seed_is_refused(seed):
    with pytest.raises(ValueError, match="lidar_seed"):
        DiffDriveEnv(lidar="lds01", lidar_seed=seed)
