"""The gymnasium envs as RL users use them: copies, reset options, step limits."""

from __future__ import annotations

import copy
import pickle

import gymnasium
import numpy as np
import pytest

import iqlsim  # noqa: F401 - registers the envs
from iqlsim.planner.config import PlannerConfig


def test_grid_env_reset_takes_start_goal_and_world_and_refuses_the_rest():
    env = gymnasium.make("iqlsim/Grid-v0")
    _, info = env.reset(options={"start": (2, 2)})
    assert info["cell"] == (2, 2)
    _, info = env.reset()
    assert info["cell"] == env.unwrapped.world.start  # a start is for one episode
    env.reset(options={"goal": (3, 3)})
    assert env.unwrapped.world.goal == (3, 3) and env.unwrapped.model.is_goal_full.any()
    env.reset(options={"world": "mixed_obstacles"})
    assert env.unwrapped.world.name == "mixed_obstacles"
    with pytest.raises(ValueError, match="'begin' are not known: give any of start, goal, world"):
        env.reset(options={"begin": (1, 1)})
    with pytest.raises(ValueError, match="not a free cell"):
        env.reset(options={"start": (99, 99)})  # off the grid


def test_planner_config_max_steps_is_the_grid_envs_step_limit():
    env = gymnasium.make("iqlsim/Grid-v0", config=PlannerConfig(max_steps=3))
    env.reset()
    truncated = [env.step(6)[3] for _ in range(3)]  # left, into the wall: never the goal
    assert truncated == [False, False, True]


@pytest.mark.physics
@pytest.mark.parametrize("how", [copy.deepcopy, pickle.dumps])
def test_a_diffdrive_env_cannot_be_copied_into_a_second_owner_of_its_simulation(how):
    env = gymnasium.make("iqlsim/DiffDrive-v0")
    env.reset()
    with pytest.raises(TypeError, match="owns a pybullet client"):
        how(env)
    env.step(env.action_space.sample())  # the original is untouched
    env.close()


@pytest.mark.physics
def test_a_diffdrive_env_refuses_reset_options_it_cannot_honour():
    env = gymnasium.make("iqlsim/DiffDrive-v0")
    with pytest.raises(ValueError, match="takes no reset options"):
        env.reset(options={"start": (1, 1)})
    env.close()


def _drive(env) -> dict:
    from iqlsim.sim.diffdrive_env import PDPolicy

    policy = PDPolicy(env.unwrapped.config)
    observation, info = env.reset()
    for _ in range(100_000):
        observation, _, terminated, truncated, info = env.step(policy(observation))
        if terminated or truncated:
            break
    return info


@pytest.mark.physics
def test_a_diffdrive_env_made_on_a_world_plans_its_own_path_around_the_walls():
    env = gymnasium.make("iqlsim/DiffDrive-v0", world="two_walls")
    try:
        assert len(env.unwrapped.waypoints_m) > 2 and env.unwrapped.plan_reaches_goal  # not the straight line
        info = _drive(env)
        assert info["reached_goal"] and info["failure"] is None
    finally:
        env.close()


@pytest.mark.physics
def test_a_diffdrive_env_takes_a_plan_json_or_a_plan_result(tmp_path):
    from iqlsim.cli import main
    from iqlsim.planner.config import PlannerConfig as Config
    from iqlsim.planner.plan import plan

    assert main(["plan", "--world", "two_walls", "--algo", "optimal", "--out", str(tmp_path), "--quiet"]) == 0
    from_file = gymnasium.make("iqlsim/DiffDrive-v0", world="two_walls", plan=str(tmp_path / "plan.json"))
    from iqlsim.worlds import resolve_world

    result = plan(resolve_world("two_walls"), "optimal", 0, Config())
    from_result = gymnasium.make("iqlsim/DiffDrive-v0", world="two_walls", plan=result)
    try:
        assert np.array_equal(from_file.unwrapped.waypoints_m, from_result.unwrapped.waypoints_m)
    finally:
        from_file.close()
        from_result.close()


def test_the_module_prefixed_id_works_in_fresh_subprocesses_as_vec_envs_start_them():
    # Stable-Baselines3's SubprocVecEnv starts its workers with forkserver: they never import iqlsim
    # unless the id says to ("iqlsim:iqlsim/Grid-v0"; docs/planner.md, "The gymnasium env").
    import env_factories

    envs = gymnasium.vector.AsyncVectorEnv([env_factories.make_prefixed] * 2, context="forkserver")
    try:
        observations, _ = envs.reset(seed=0)
        assert observations.shape == (2,)
        envs.step(np.array([2, 2]))
    finally:
        envs.close()
    with pytest.raises(Exception):  # noqa: B017 - the plain id is not registered in the worker, which dies
        gymnasium.vector.AsyncVectorEnv([env_factories.make_plain] * 2, context="forkserver")
