"""Stable-Baselines3 on the envs (the optional ``sb3`` extra): its env checker, its vectorised
envs in worker processes, and a smoke run of ``examples/train_sb3.py``."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.vec_env import SubprocVecEnv  # noqa: E402

import iqlsim  # noqa: E402, F401  (registers the env ids)

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_sb3.py"


@pytest.mark.parametrize(
    "env_id",
    [
        pytest.param("iqlsim/Grid-v0", id="Grid-v0"),
        pytest.param("iqlsim/DiffDrive-v0", id="DiffDrive-v0", marks=pytest.mark.physics),
    ],
)
def test_sb3_check_env_passes_without_a_warning(env_id):
    env = gymnasium.make(env_id).unwrapped
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env, warn=True)
    finally:
        env.close()


def _step_twice(envs) -> None:
    try:
        observations = envs.reset()
        assert observations.shape == (2,)
        observations, rewards, _, _ = envs.step(np.array([2, 2]))
        assert observations.shape == rewards.shape == (2,)
    finally:
        envs.close()


def test_the_module_prefixed_id_runs_in_subproc_vec_env_workers():
    # SubprocVecEnv's default start method (forkserver) gives workers that import nothing of
    # this test process; "iqlsim:" makes gymnasium import iqlsim there first.
    _step_twice(make_vec_env("iqlsim:iqlsim/Grid-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv))


def test_the_plain_id_runs_in_forked_workers_of_a_process_that_imported_iqlsim():
    envs = make_vec_env(
        "iqlsim/Grid-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv, vec_env_kwargs={"start_method": "fork"}
    )
    _step_twice(envs)


@pytest.mark.physics
def test_the_example_trains_and_reports_in_a_smoke_run(tmp_path):
    args = ["--dqn-steps", "300", "--ppo-steps", "128", "--ppo-n-steps", "64", "--ppo-eval-episodes", "1"]
    done = subprocess.run(
        [sys.executable, str(EXAMPLE), "both", *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["DQN"] * 3 + ["PPO"] * 2 + ["PD"], done.stdout
    assert "DQN greedy policy reached the goal from" in lines[1] and "free cells" in lines[1]
    assert lines[-1].startswith("PD follower: return") and "reached the goal" in lines[-1]


RECIPE = EXAMPLE.with_name("residual_diffdrive.py")


def _recipe_module():
    import importlib.util

    if "residual_diffdrive" not in sys.modules:  # its dataclasses look their module up there
        spec = importlib.util.spec_from_file_location("residual_diffdrive", RECIPE)
        sys.modules["residual_diffdrive"] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules["residual_diffdrive"])
    return sys.modules["residual_diffdrive"]


def _recipe_env(recipe, **kwargs):
    from iqlsim.sim.robots import resolve_robot
    from iqlsim.worlds import resolve_world

    robot = resolve_robot("husky").config().validate()
    return recipe.PlannedPaths(resolve_world("two_walls"), robot, 0.25, 1e-3, **kwargs)


@pytest.mark.physics
def test_the_recipes_env_passes_sb3s_check_env_without_a_warning():
    recipe = _recipe_module()
    env = _recipe_env(recipe)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env, warn=True)
    finally:
        env.close()


def _trained_pairs(recipe, held_out=frozenset(), episodes: int = 12) -> list:
    env = _recipe_env(recipe, held_out=held_out)
    try:
        infos = [env.reset(seed=0)[1]] + [env.reset()[1] for _ in range(episodes - 1)]
    finally:
        env.close()
    return [(info["start"], info["goal"]) for info in infos]


@pytest.mark.physics
def test_the_recipe_never_trains_on_a_held_out_pair_and_draws_the_same_pairs_from_a_seed():
    recipe = _recipe_module()
    drawer = _recipe_env(recipe)
    held_out = recipe.held_out_pairs(drawer, 6, seed=7)
    assert recipe.held_out_pairs(drawer, 6, seed=7) == held_out and len(set(held_out)) == 6
    drawer.close()
    free = _trained_pairs(recipe)
    assert _trained_pairs(recipe) == free and len(set(free)) > 1
    # Hold out pairs that training would have driven: it drives others instead.
    skipping = _trained_pairs(recipe, held_out=frozenset(free[1:12:2]))
    assert not set(skipping) & set(free[1:12:2]) and skipping[0] == free[0]


SMOKE = ["--steps", "128", "--n-steps", "64", "--eval-episodes", "2"]


@pytest.mark.physics
def test_the_recipe_trains_evaluates_and_prints_both_success_rates_in_a_smoke_run(tmp_path):
    done = subprocess.run(
        [sys.executable, str(RECIPE), *SMOKE], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == 4, lines
    assert lines[0].startswith("Residual PPO on DiffDrive-v0 (husky on two_walls), 128 steps")
    assert lines[1].startswith("held out: 2 start/goal pairs")
    assert lines[2].startswith("residual PPO (greedy): success ") and " of 2 (" in lines[2]
    assert lines[3].startswith("PD follower:") and " of 2 (" in lines[3]
    assert list(tmp_path.iterdir()) == []  # it writes nothing


@pytest.mark.physics
def test_the_recipe_gives_the_same_figures_twice_with_the_same_seed(capsys):
    import torch

    recipe = _recipe_module()
    config = recipe.from_args(recipe.Config, _recipe_parser(recipe).parse_args(SMOKE))
    threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads)
    try:
        runs = [recipe.run(config) for _ in range(2)]
    finally:
        torch.set_num_threads(threads)
    capsys.readouterr()
    assert runs[0]["learnt"] == runs[1]["learnt"] and runs[0]["follower"] == runs[1]["follower"]
    assert len(runs[0]["learnt"]) == 2


def _recipe_parser(recipe):
    import argparse

    parser = argparse.ArgumentParser()
    recipe.add_options(parser, recipe.Config)
    return parser
