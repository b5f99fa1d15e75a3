"""The grid gymnasium env: env_checker, determinism, render modes, and its agreement with the model."""

import dataclasses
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


# -- random starts and goals -------------------------------------------------------------------

#: A 7x3 world whose wall cuts off the right-hand pocket (x = 5, 6): no draw may land there.
POCKET_WORLD = """\
name: pocket
description: a free region of 12 cells and a pocket of 6 cut off from it by a wall
cell_size: 0.5
grid: |
  ....#..
  .S..#..
  ...G#..
"""

RANDOM = [
    pytest.param(True, False, id="start"),
    pytest.param(False, True, id="goal"),
    pytest.param(True, True, id="start-and-goal"),
]


def _drawn(env, seeds) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    return [(info["cell"], info["goal"]) for info in (env.reset(seed=seed)[1] for seed in seeds)]


@pytest.mark.parametrize(("random_start", "random_goal"), RANDOM)
def test_random_starts_and_goals_repeat_with_the_seed_and_vary_across_seeds(random_start, random_goal):
    def make():
        return gym.make("iqlsim/Grid-v0", random_start=random_start, random_goal=random_goal)

    seeds = range(12)
    first, again = _drawn(make(), seeds), _drawn(make(), seeds)
    assert first == again  # two envs, the same seeds: the same cells
    world = resolve_world("two_walls")
    starts, goals = {start for start, _ in first}, {goal for _, goal in first}
    assert len(starts) > 1 if random_start else starts == {world.start}
    assert len(goals) > 1 if random_goal else goals == {world.goal}


@pytest.mark.parametrize(("random_start", "random_goal"), RANDOM)
def test_a_reset_without_a_seed_goes_on_with_the_seeded_stream(random_start, random_goal):
    runs = []
    for _ in range(2):
        env = GridEnv(random_start=random_start, random_goal=random_goal)
        runs.append(_drawn(env, [5, None, None, None]))
    assert runs[0] == runs[1] and len(set(runs[0])) > 1


@pytest.mark.parametrize(("random_start", "random_goal"), RANDOM)
@pytest.mark.parametrize("world", ["two_walls", "u_trap", "clutter"])
def test_drawn_cells_are_free_distinct_and_connected_and_the_goal_is_the_episodes(
    world, random_start, random_goal
):
    from iqlsim.worlds import reachable

    env = GridEnv(world=world, random_start=random_start, random_goal=random_goal)
    obstacles = env.world.obstacles
    env.reset(seed=0)
    for _ in range(40):
        obs, info = env.reset()
        (x, y), goal = info["cell"], info["goal"]
        assert not obstacles[y, x] and not obstacles[goal[1], goal[0]] and (x, y) != goal
        assert reachable(obstacles, goal)[y, x]
        assert env.world.goal == goal  # the reward tables are the drawn goal's
        # Driving the shortest path from the drawn start ends the episode at the drawn goal.
        from_start = dataclasses.replace(env.world, start=(x, y))
        for action in path_actions(reference_path(build_model(from_start, env.config), "shortest")):
            obs, _, terminated, _, info = env.step(action)
        assert terminated and info["cell"] == goal


@pytest.mark.parametrize(("random_start", "random_goal"), RANDOM)
def test_draws_cover_the_connected_free_cells_and_never_the_cut_off_pocket(random_start, random_goal):
    from iqlsim.worlds import parse_world

    world = parse_world(POCKET_WORLD)
    env = GridEnv(
        world=world, config=PlannerConfig(max_steps=50), random_start=random_start, random_goal=random_goal
    )
    env.reset(seed=1)
    drawn = [env.reset()[1] for _ in range(400)]
    region = {(x, y) for y in range(3) for x in range(4)}  # x = 4 is the wall, x = 5, 6 the pocket
    if random_start:
        assert {info["cell"] for info in drawn} == region - ({world.goal} if not random_goal else set())
    if random_goal:
        assert {info["goal"] for info in drawn} == region - ({world.start} if not random_start else set())


def test_an_option_is_used_instead_of_a_draw():
    env = GridEnv(random_start=True, random_goal=True)
    _, info = env.reset(seed=0, options={"start": (2, 2)})
    assert info["cell"] == (2, 2) and info["goal"] != (2, 2)
    _, info = env.reset(seed=0, options={"goal": (3, 3)})
    assert info["goal"] == (3, 3) and info["cell"] != (3, 3)


def test_a_world_with_no_cell_to_draw_says_so():
    from iqlsim.worlds import parse_world

    # A world file's goal is always reachable; one made in code need not be: (4, 0) is walled in.
    world = parse_world(
        "name: boxed\ndescription: a pocket right of the wall\ncell_size: 0.5\ngrid: |\n  S.G#.\n"
    )
    boxed = dataclasses.replace(world, goal=(4, 0))
    with pytest.raises(ValueError, match=r"no free cell connected to \(4, 0\) on boxed to draw the start"):
        GridEnv(world=boxed, config=PlannerConfig(max_steps=10), random_start=True).reset(seed=0)


# -- one id per bundled world ------------------------------------------------------------------


def test_every_bundled_world_has_its_own_id_and_no_other_grid_id_is_registered():
    from iqlsim.envs import GRID_ENV_ID, bundled_world_names, grid_env_id
    from iqlsim.worlds import bundled_world_names as worlds_bundled

    assert bundled_world_names() == worlds_bundled() and len(worlds_bundled()) >= 5
    registered = {env_id for env_id in gym.registry if env_id.startswith("iqlsim/Grid")}
    assert registered == {GRID_ENV_ID} | {grid_env_id(name) for name in worlds_bundled()}
    for name in worlds_bundled():
        env = gym.make(grid_env_id(name))
        _, info = env.reset(seed=0)
        assert env.unwrapped.world.name == name and info["cell"] == env.unwrapped.world.start
        assert env.spec.max_episode_steps is None  # the env truncates itself, as Grid-v0 does


@pytest.mark.parametrize("world", ["u_trap", "corridors"])
def test_check_env_passes_on_a_world_id_with_random_starts_and_goals(world):
    env = gym.make(f"iqlsim/Grid-{world}-v0", random_start=True, random_goal=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
