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
