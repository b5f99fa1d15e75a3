"""The grid gymnasium env: env_checker, determinism, render modes, and its agreement with the model."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import iqlsim  # noqa: F401  (registers the env ids)
from iqlsim.planner.budget import map_budget
from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.grid_env import GridEnv
from iqlsim.planner.metrics import path_actions, path_metrics
from iqlsim.planner.model import build_model
from iqlsim.planner.reference import reference_path
from iqlsim.worlds import resolve_world

STATES = ["cell", "cell_heading"]


@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("render_mode", [None, "rgb_array", "ansi"])
def test_check_env_passes_without_a_warning(state, render_mode):
    env = gym.make("iqlsim/Grid-v0", config=PlannerConfig(state=state), render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=render_mode is None)


@pytest.mark.parametrize(("world", "max_steps"), [("two_walls", 0), ("two_walls", 37), ("corridors", 0)])
def test_truncated_after_the_learners_episode_budget(world, max_steps):
    env = gym.make("iqlsim/Grid-v0", world=world, config=PlannerConfig(max_steps=max_steps))
    expected = map_budget(env.unwrapped.world, PlannerConfig(max_steps=max_steps)).max_steps
    assert env.unwrapped.max_steps == expected == (max_steps or expected)
    env.reset(seed=0)
    for moves in range(1, expected + 1):
        _, _, terminated, truncated, _ = env.step(6)  # left into the wall forever
        assert not terminated
        assert truncated == (moves == expected)
    env.reset(seed=0)  # a reset starts the count again
    assert not env.step(6)[3]


@pytest.mark.parametrize("state", STATES)
def test_two_envs_roll_out_identically(state):
    envs = [gym.make("iqlsim/Grid-v0", world="u_trap", config=PlannerConfig(state=state)) for _ in range(2)]
    actions = np.random.default_rng(3).integers(0, 8, size=300)
    traces = []
    for env in envs:
        obs, _ = env.reset(seed=11)
        trace = [obs]
        for action in actions:
            obs, reward, terminated, truncated, _ = env.step(int(action))
            trace.append((obs, reward, terminated))
            if terminated or truncated:
                obs, _ = env.reset(seed=11)
        traces.append(trace)
    assert traces[0] == traces[1]


@pytest.mark.parametrize("reward", ["classic", "iql"])
def test_replaying_the_optimal_path_earns_its_cost_and_ends_at_the_goal(reward):
    world = resolve_world("two_walls")
    config = PlannerConfig()
    env = gym.make("iqlsim/Grid-v0", world=world, reward=reward)
    path = reference_path(build_model(world, config), "optimal")
    metrics = path_metrics(world, config, path)
    obs, info = env.reset(seed=0)
    assert info["cell"] == world.start
    total, terminated = 0.0, False
    for action in path_actions(path):
        assert not terminated
        obs, r, terminated, _, info = env.step(action)
        total += r
    assert terminated and info["cell"] == world.goal
    cost = metrics["cost"] if reward == "iql" else metrics["length_cells"] * config.step_cost
    assert total == pytest.approx(config.goal_reward - cost)


def test_renders():
    env = gym.make("iqlsim/Grid-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(2)
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert image.std() > 10  # not blank
    text_env = gym.make("iqlsim/Grid-v0", render_mode="ansi")
    text_env.reset(seed=0)
    text_env.step(2)
    text = text_env.render()
    assert "R" in text and "last move: right" in text
    assert len(text.splitlines()[0]) == 20


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="reward"):
        gym.make("iqlsim/Grid-v0", reward="dense")
    with pytest.raises(ValueError, match="render_mode"):
        GridEnv(render_mode="rgb_array_list")
    with pytest.raises(ValueError, match="Discrete"):
        env = GridEnv()
        env.reset(seed=0)
        env.step(8)


@pytest.mark.parametrize("make", [GridEnv, lambda **kwargs: gym.make("iqlsim/Grid-v0", **kwargs)])
def test_human_rendering_is_refused_at_construction_naming_what_to_use(make):
    # Through gymnasium.make too: given the class, gymnasium would wrap it in HumanRendering,
    # which needs pygame (not a dependency) and fails only at the first reset.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="no 'human' render mode") as refused:
            make(render_mode="human")
    assert "render_mode='ansi'" in str(refused.value) and "RecordVideo" in str(refused.value)
