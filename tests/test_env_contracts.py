"""The gymnasium envs as RL users use them: copies, reset options, step limits, render modes."""

from __future__ import annotations

import copy
import pickle
import subprocess
import sys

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
    # Stable-Baselines3's SubprocVecEnv starts its workers with forkserver: they import iqlsim only
    # if the id says to ("iqlsim:iqlsim/Grid-v0") or the main script does, and pytest's main module
    # is not this file (docs/planner.md, "In worker processes").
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


SCRIPT = """\
{first}
import gymnasium
import numpy as np
{top}

def make():
    return gymnasium.make("iqlsim/Grid-v0")

if __name__ == "__main__":
    {guarded}
    envs = gymnasium.vector.AsyncVectorEnv([make, make], context="{context}")
    envs.reset(seed=0)
    envs.step(np.array([2, 2]))
    envs.close()
    print("stepped")
"""


@pytest.mark.parametrize(
    ("context", "where"),
    [("forkserver", "top"), ("spawn", "top"), ("spawn", "before gymnasium"), ("forkserver", "guarded")],
)
def test_the_plain_id_works_in_fresh_workers_if_the_script_imports_iqlsim_at_its_top(
    context, where, tmp_path
):
    # forkserver (SubprocVecEnv's default) and spawn workers import the main script first, as
    # __mp_main__, so its top-level imports run there, in either order with gymnasium's; what sits
    # under `if __name__ == "__main__":` does not (docs/planner.md, "In worker processes").
    lines = {"first": "", "top": "", "guarded": ""}
    lines[{"top": "top", "before gymnasium": "first", "guarded": "guarded"}[where]] = "import iqlsim"
    script = tmp_path / "train.py"
    script.write_text(SCRIPT.format(context=context, **lines))
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    if where != "guarded":
        assert done.returncode == 0 and done.stdout.strip() == "stepped", done.stderr
    else:
        assert done.returncode != 0 and "Namespace iqlsim not found" in done.stderr


IMPORT_ORDERS = {
    "iqlsim first": "import iqlsim\nassert 'gymnasium' not in sys.modules\nimport gymnasium",
    "gymnasium first": "import gymnasium\nimport iqlsim",
    "a gymnasium submodule first": "import iqlsim\nfrom gymnasium.spaces import Discrete\nimport gymnasium",
    "iqlsim.envs alone": "import iqlsim.envs\nimport gymnasium",
}


@pytest.mark.parametrize("order", IMPORT_ORDERS)
def test_the_ids_are_registered_whichever_of_iqlsim_and_gymnasium_is_imported_first(order):
    # import iqlsim never imports gymnasium (0.2-0.3 s the command line does not need): the ids are
    # registered once gymnasium is imported, by a hook that then leaves sys.meta_path and leaves
    # gymnasium's loader as it was.
    code = f"""\
import sys
{IMPORT_ORDERS[order]}
env = gymnasium.make("iqlsim/Grid-v0")
env.reset(seed=0)
assert "iqlsim/Grid-u_trap-v0" in gymnasium.registry and "iqlsim/DiffDrive-v0" in gymnasium.registry
assert not any(getattr(f, "is_iqlsim_hook", False) for f in sys.meta_path), sys.meta_path
assert "exec_module" not in vars(gymnasium.__loader__) and gymnasium.__spec__.loader is gymnasium.__loader__
print("made")
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "made", done.stderr


def test_import_iqlsim_does_not_import_gymnasium():
    code = "import sys, iqlsim; print(sorted(m for m in sys.modules if m.split('.')[0] == 'gymnasium'))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stderr


def test_a_failed_gymnasium_import_leaves_the_hook_to_register_the_ids_at_the_next():
    # A gymnasium whose __init__ raises once (a broken install being repaired, say): the next
    # import, which succeeds, still registers the ids.
    code = """\
import builtins, sys
import iqlsim
real_import, failed = builtins.__import__, []
def import_failing_once(name, *args, **kwargs):
    if name.startswith("gymnasium.envs") and not failed:
        failed.append(name)
        raise ImportError("a broken gymnasium")
    return real_import(name, *args, **kwargs)
builtins.__import__ = import_failing_once
try:
    import gymnasium
except ImportError as error:
    print("failed:", error)
builtins.__import__ = real_import
for name in [m for m in sys.modules if m.split(".")[0] == "gymnasium"]:
    del sys.modules[name]
import gymnasium
gymnasium.make("iqlsim/Grid-v0").reset(seed=0)
print("made")
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["failed: a broken gymnasium", "made"], done.stdout


ENV_IDS = [
    pytest.param("iqlsim/Grid-v0", id="Grid-v0"),
    pytest.param("iqlsim/DiffDrive-v0", id="DiffDrive-v0", marks=pytest.mark.physics),
]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_render_mode_the_metadata_declares_renders_and_no_other_is_taken(env_id):
    plain = gymnasium.make(env_id)
    modes = plain.unwrapped.metadata["render_modes"]
    plain.reset(seed=0)
    assert plain.render() is None and isinstance(plain.unwrapped.metadata["render_fps"], int)
    plain.close()
    assert "human" not in modes
    for mode in modes:
        env = gymnasium.make(env_id, render_mode=mode)
        try:
            env.reset(seed=0)
            env.step(env.action_space.sample())
            frame = env.render()
            if mode == "rgb_array":
                assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
            else:
                assert mode == "ansi" and isinstance(frame, str) and frame
        finally:
            env.close()
    for mode in ("human", "rgb_array_list", "depth_array"):
        with pytest.raises(ValueError, match="render mode|render_mode"):
            gymnasium.make(env_id, render_mode=mode)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_record_video_without_moviepy_fails_at_the_wrap_naming_moviepy(env_id, monkeypatch, tmp_path):
    # gymnasium's RecordVideo writes with moviepy, which iqlsim does not depend on: the wrap
    # itself fails, before any episode runs (docs/planner.md, "The gymnasium env").
    monkeypatch.setitem(sys.modules, "moviepy", None)  # import moviepy raises ImportError
    env = gymnasium.make(env_id, render_mode="rgb_array")
    try:
        with pytest.raises(gymnasium.error.DependencyNotInstalled, match="(?i)moviepy is not installed"):
            gymnasium.wrappers.RecordVideo(env, str(tmp_path / "videos"))
    finally:
        env.close()
