"""iqlsim/DiffDrive-v0: the gymnasium contract, determinism, and the PD follower as its policy."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import iqlsim  # noqa: F401  (registers the env ids)
from iqlsim.envs import DIFFDRIVE_ENV_ID
from iqlsim.sim.config import SimConfig
from iqlsim.sim.diffdrive_env import OBS, DiffDriveEnv, PDPolicy

pytestmark = pytest.mark.physics


def test_check_env_passes():
    env = DiffDriveEnv()
    try:
        check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_check_env_passes_with_rgb_array_render():
    # Made through the registered id, so check_env also exercises the registration's render modes.
    env = gymnasium.make(DIFFDRIVE_ENV_ID, render_mode="rgb_array").unwrapped
    try:
        check_env(env)
        env.reset(seed=0)
        frame = env.render()
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
        assert frame.std() > 5  # not a blank image
    finally:
        env.close()


def test_registered_id_makes_the_env():
    env = gymnasium.make(DIFFDRIVE_ENV_ID)
    try:
        observation, _ = env.reset(seed=3)
        assert env.observation_space.contains(observation)
        assert isinstance(env.unwrapped, DiffDriveEnv)
    finally:
        env.close()


def rollout(steps: int, seed: int) -> list[np.ndarray]:
    env = DiffDriveEnv()
    policy = PDPolicy(env.config)
    try:
        observation, _ = env.reset(seed=seed)
        seen = [observation]
        for _ in range(steps):
            observation, *_ = env.step(policy(observation))
            seen.append(observation)
        return seen
    finally:
        env.close()


def test_two_envs_give_the_same_rollout():
    first, second = rollout(60, seed=0), rollout(60, seed=0)
    assert all(np.array_equal(a, b) for a, b in zip(first, second))


def test_reset_starts_the_same_run_again():
    env = DiffDriveEnv()
    policy = PDPolicy(env.config)
    try:
        runs = []
        for _ in range(2):
            observation, _ = env.reset(seed=1)
            policy.reset()
            for _ in range(30):
                observation, *_ = env.step(policy(observation))
            runs.append(observation)
        assert np.array_equal(runs[0], runs[1])
    finally:
        env.close()


def test_pd_policy_reaches_the_goal_and_terminates():
    env = DiffDriveEnv()
    policy = PDPolicy(env.config)
    try:
        observation, _ = env.reset(seed=0)
        for _ in range(3000):
            observation, reward, terminated, truncated, info = env.step(policy(observation))
            if terminated or truncated:
                break
        assert terminated and not truncated
        assert info["reached_goal"] and info["failure"] is None
        assert observation[OBS["target_is_goal"]] == 1.0
        assert reward > 0.5  # the goal bonus
    finally:
        env.close()


def test_actions_beyond_the_motor_limit_are_saturated():
    config = SimConfig()
    env = DiffDriveEnv(config=config)
    try:
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.array([10.0, -10.0]))
        assert info["torque_left_nm"] == config.motor_torque_limit_nm
        assert info["torque_right_nm"] == -config.motor_torque_limit_nm
    finally:
        env.close()


def test_time_limit_grows_with_the_plan_and_the_env_enforces_it():
    assert gymnasium.spec(DIFFDRIVE_ENV_ID).max_episode_steps is None  # the env truncates itself
    config = SimConfig()
    assert config.time_limit_for(22.0) == pytest.approx(60.0 + 3.0 * 22.0 / config.max_speed_mps)
    assert SimConfig(time_limit_s=5.0).time_limit_for(1000.0) == 5.0
