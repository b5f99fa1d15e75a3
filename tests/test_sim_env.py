"""iqlsim/DiffDrive-v0: the gymnasium contract, determinism, and the PD follower as its policy."""

from __future__ import annotations

import dataclasses
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import iqlsim  # noqa: F401  (registers the env ids)
from iqlsim.envs import DIFFDRIVE_ENV_ID
from iqlsim.sim.config import SimConfig
from iqlsim.sim.diffdrive_env import OBS, DiffDriveEnv, PDPolicy, PDResidual
from iqlsim.sim.robots import robot_names
from iqlsim.sim.runner import simulate

pytestmark = pytest.mark.physics


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_without_a_warning(render_mode):
    # Made through the registered id, so check_env also exercises the registration's render modes.
    env = gymnasium.make(DIFFDRIVE_ENV_ID, render_mode=render_mode).unwrapped
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env, skip_render_check=render_mode is None)
    finally:
        env.close()


def test_rgb_array_render_is_a_picture():
    env = gymnasium.make(DIFFDRIVE_ENV_ID, render_mode="rgb_array").unwrapped
    try:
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
            action = policy(observation)
            assert env.action_space.contains(action)
            observation, *_ = env.step(action)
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


@pytest.mark.parametrize("robot", ["burger", "husky"])
def test_actions_are_fractions_of_the_robots_motor_limit(robot):
    env = gymnasium.make(DIFFDRIVE_ENV_ID, robot=robot)
    limit = env.unwrapped.config.motor_torque_limit_nm
    try:
        assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.array([1.0, -0.25], dtype=np.float32))
        assert (info["torque_left_nm"], info["torque_right_nm"]) == (limit, -0.25 * limit)
        _, _, _, _, info = env.step(np.array([10.0, -10.0]))  # beyond the box: saturated
        assert (info["torque_left_nm"], info["torque_right_nm"]) == (limit, -limit)
    finally:
        env.close()


def _drive(env: DiffDriveEnv, policy: PDPolicy, to_action) -> tuple[np.ndarray, dict]:
    policy.reset()
    observation, info = env.reset(seed=0)
    seen = [observation]
    for _ in range(100_000):
        observation, _, terminated, truncated, info = env.step(to_action(policy, observation))
        seen.append(observation)
        if terminated or truncated:
            return np.array(seen), info
    raise AssertionError("the env never ended the episode")


def test_the_pd_policy_drives_as_in_newton_metres_but_for_the_float32_rounding_of_its_action():
    # Fractions in float64 (outside the float32 box, but step takes them) drive the N m run of
    # before up to float64 rounding. The float32 action moves the default robot by about one
    # float32 step of its position (pybullet computes in float32) and its wheels by microradians
    # a second; a chaotic run can amplify that (docs/simulation.md).
    env = DiffDriveEnv()
    limit = env.config.motor_torque_limit_nm
    try:
        as_float32, info32 = _drive(env, PDPolicy(env.config), lambda policy, o: policy(o))
        as_float64, info64 = _drive(env, PDPolicy(env.config), lambda policy, o: policy.torques_nm(o) / limit)
    finally:
        env.close()
    assert info32["reached_goal"] and info64["reached_goal"] and len(as_float32) == len(as_float64)
    pose = [OBS["x_m"], OBS["y_m"], OBS["yaw_rad"]]
    assert np.abs(as_float32[:, pose] - as_float64[:, pose]).max() < 1e-6
    assert np.abs(as_float32 - as_float64).max() < 1e-5


def test_the_runner_is_the_env_driven_by_the_pd_policy_bit_for_bit():
    env = DiffDriveEnv()
    try:
        driven, info = _drive(env, PDPolicy(env.config), lambda policy, o: policy(o))
    finally:
        env.close()
    run = simulate(env.world, env.waypoints_m, env.config)
    trace = np.column_stack([run.trace.x, run.trace.y, run.trace.yaw, run.trace.v, run.trace.omega])
    assert np.array_equal(
        trace, driven[:, [OBS[name] for name in ("x_m", "y_m", "yaw_rad", "v_mps", "omega_radps")]]
    )
    assert run.result.reached_goal == info["reached_goal"]


def test_every_observation_bound_is_finite_and_physical():
    env = gymnasium.make(DIFFDRIVE_ENV_ID, world="two_walls")
    try:
        space, world, config = env.observation_space, env.unwrapped.world, env.unwrapped.config
        assert space.dtype == np.float64 and np.isfinite(space.low).all() and np.isfinite(space.high).all()
        extent = (world.width * world.cell_size_m, world.height * world.cell_size_m)
        assert (space.low[OBS["x_m"]], space.high[OBS["x_m"]]) == (0.0, extent[0])
        assert (space.low[OBS["target_y_m"]], space.high[OBS["target_y_m"]]) == (0.0, extent[1])
        assert space.high[OBS["v_mps"]] == pytest.approx(5 * config.max_speed_mps)
        assert space.high[OBS["wheel_left_radps"]] == pytest.approx(
            5 * config.max_speed_mps / config.wheel_radius_m
        )
    finally:
        env.close()


FULL_AHEAD = np.array([1.0, 1.0], dtype=np.float32)
EPISODES = {
    # name: (SimConfig changes, action of (rng, PD policy, observation), how it ends)
    "pd_to_the_goal": ({}, lambda rng, pd, o: pd(o), None),
    "pd_out_of_time": ({"time_limit_s": 2.0}, lambda rng, pd, o: pd(o), "timeout"),
    "random_torques": ({}, lambda rng, pd, o: rng.uniform(-1, 1, 2).astype(np.float32), "stuck"),
    "full_ahead_into_a_wall": ({}, lambda rng, pd, o: FULL_AHEAD, "collision"),
    # Pushed on through the wall by the contact (the robot leaves the grid: positions are clipped).
    "full_ahead_on_through_contact": (
        {"collision_policy": "continue"},
        lambda rng, pd, o: FULL_AHEAD,
        "stuck",
    ),
    "spinning_on_the_spot": ({}, lambda rng, pd, o: np.array([1.0, -1.0], dtype=np.float32), "stuck"),
}


def _measured_episode(env: DiffDriveEnv, act) -> tuple[list, dict]:
    """(observation, unclipped observation, info) of every step of an episode, and its last info."""
    rng = np.random.default_rng(0)
    policy = PDPolicy(env.config)
    observation, info = env.reset(seed=0)
    steps = [(observation, env.unclipped_observation, info)]
    for _ in range(100_000):
        observation, _, terminated, truncated, info = env.step(act(rng, policy, observation))
        steps.append((observation, env.unclipped_observation, info))
        if terminated or truncated:
            return steps, info
    raise AssertionError("the env never ended the episode")


@pytest.mark.parametrize("robot", robot_names())
def test_the_pd_follower_never_reaches_the_observation_bounds(robot):
    # The bounds are a sensor's full-scale range: the follower's own driving stays within them,
    # so the clip never changes what the PD policy, the trace or the metrics read.
    from iqlsim.envs import make_diffdrive
    from iqlsim.sim.fit import scaled
    from iqlsim.sim.robots import resolve_robot
    from iqlsim.worlds import resolve_world

    config = resolve_robot(robot).config()
    env = make_diffdrive(world=scaled(resolve_world("two_walls"), "fit", config), config=config)
    try:
        steps, info = _measured_episode(env, lambda rng, pd, o: pd(o))
        assert info["reached_goal"], info
        outside = [
            i for i, (_, unclipped, _) in enumerate(steps) if not env.observation_space.contains(unclipped)
        ]
        assert outside == [] and not any(step_info["observation_clipped"] for _, _, step_info in steps)
    finally:
        env.close()


@pytest.mark.parametrize("name", list(EPISODES))
def test_an_observation_is_clipped_to_its_space_only_when_flagged(name):
    changes, act, failure = EPISODES[name]
    env = DiffDriveEnv(config=dataclasses.replace(SimConfig(), **changes))
    space = env.observation_space
    try:
        steps, info = _measured_episode(env, act)
        assert info["failure"] == failure
        for observation, unclipped, step_info in steps:
            assert space.contains(observation)
            assert step_info["observation_clipped"] == (not space.contains(unclipped))
            assert np.array_equal(observation, np.clip(unclipped, space.low, space.high))
        clipped = sum(step_info["observation_clipped"] for _, _, step_info in steps)
        # Extreme torques spin a wheel up to pybullet's cap of 100 rad/s, past 5x the Burger's
        # top wheel speed (and a robot pushed through the wall leaves the grid); the PD follower
        # stays within the bounds.
        assert (clipped > 0) == (not name.startswith("pd_")), clipped
    finally:
        env.close()


def test_the_runner_records_the_measurement_not_the_clipped_observation(monkeypatch):
    import iqlsim.sim.diffdrive_env as diffdrive_env

    env = DiffDriveEnv(world="two_walls")
    env.close()
    config = dataclasses.replace(SimConfig(), collision_policy="continue", time_limit_s=10.0)
    measured = simulate(env.world, env.waypoints_m, config)
    monkeypatch.setattr(diffdrive_env, "SPEED_RANGE", 0.5)  # bounds the follower's speeds reach
    narrow = simulate(env.world, env.waypoints_m, config)
    assert np.abs(narrow.trace.v).max() > 0.5 * config.max_speed_mps
    for column in ("x", "y", "v", "omega", "wheel_speed_left", "wheel_speed_right"):
        assert np.array_equal(getattr(narrow.trace, column), getattr(measured.trace, column)), column
    assert narrow.result.to_dict() == measured.result.to_dict()


def test_waypoints_off_the_grid_are_refused():
    with pytest.raises(ValueError, match=r"waypoint 1 at \(9\.0, 1\.0\) m lies outside the world"):
        DiffDriveEnv(waypoints_m=[[0.75, 0.75], [9.0, 1.0]])


def test_time_limit_grows_with_the_plan_and_the_env_enforces_it():
    assert gymnasium.spec(DIFFDRIVE_ENV_ID).max_episode_steps is None  # the env truncates itself
    config = SimConfig()
    assert config.time_limit_for(22.0) == pytest.approx(60.0 + 3.0 * 22.0 / config.max_speed_mps)
    assert SimConfig(time_limit_s=5.0).time_limit_for(1000.0) == 5.0


@pytest.mark.parametrize("make", [DiffDriveEnv, lambda **kwargs: gymnasium.make(DIFFDRIVE_ENV_ID, **kwargs)])
def test_human_rendering_is_refused_at_construction_naming_what_to_use(make):
    with pytest.raises(ValueError, match="no 'human' render mode") as refused:
        make(render_mode="human")
    assert "render_mode='rgb_array'" in str(refused.value) and "RecordVideo" in str(refused.value)
    assert "iqlsim simulate --video" in str(refused.value)


# -- a closed env ------------------------------------------------------------------------------


@pytest.mark.parametrize("call", ["step", "reset"])
def test_a_closed_env_refuses_to_drive_with_gymnasiums_closed_environment_error(call):
    env = gymnasium.make(DIFFDRIVE_ENV_ID)
    env.reset(seed=0)
    env.close()
    env.close()  # a second close does nothing
    act = {"step": lambda: env.step(env.action_space.sample()), "reset": lambda: env.reset(seed=0)}[call]
    with pytest.raises(gymnasium.error.ClosedEnvironmentError) as refused:
        act()
    message = str(refused.value)
    assert message.startswith(f"{call}() on a closed DiffDrive-v0 env") and "make another env" in message
    assert "Not connected to physics server" not in message


def test_a_closed_env_still_renders_its_last_state():
    env = DiffDriveEnv(render_mode="rgb_array")
    env.reset(seed=0)
    before = env.render()
    env.close()
    assert np.array_equal(env.render(), before)


# -- residual policies -------------------------------------------------------------------------


def _residual_run(env, residual, episodes: int = 1) -> tuple[np.ndarray, np.ndarray, dict]:
    """Drive PDResidual(env) with a constant residual for ``episodes`` episodes: the last one's
    measurements, actions sent and end."""
    driver = PDResidual(env, residual_scale=0.1)
    for _ in range(episodes):
        driver.reset(seed=0)
        seen, sent = [env.unclipped_observation], []
        for _ in range(5000):
            _, _, terminated, truncated, info = driver.step(np.asarray(residual, dtype=np.float32))
            seen.append(env.unclipped_observation)
            sent.append(info["action"])
            if terminated or truncated:
                break
    return np.array(seen), np.array(sent), info


def _pd_run(env) -> tuple[np.ndarray, np.ndarray, dict]:
    """The runner's loop: PDPolicy on the unclipped measurement of the bare env."""
    policy = PDPolicy(env.config)
    env.reset(seed=0)
    seen, sent = [env.unclipped_observation], []
    for _ in range(5000):
        action = policy(env.unclipped_observation)
        _, _, terminated, truncated, info = env.step(action)
        seen.append(env.unclipped_observation)
        sent.append(action)
        if terminated or truncated:
            break
    return np.array(seen), np.array(sent), info


@pytest.mark.parametrize(
    ("robot", "world"), [("default", None), ("husky", "two_walls")]
)  # the Husky's PD follower saturates its torques: the clip is exercised too
def test_a_zero_residual_drives_the_pd_followers_run_exactly(robot, world):
    from iqlsim.envs import make_diffdrive

    env = make_diffdrive(world=world, robot=robot)
    try:
        residual = _residual_run(env, [0.0, 0.0], episodes=2)  # a reset forgets the last episode
        follower = _pd_run(env)
    finally:
        env.close()
    assert np.array_equal(residual[0], follower[0]) and np.array_equal(residual[1], follower[1])
    assert residual[2]["reached_goal"] and follower[2]["reached_goal"]
    assert {k: v for k, v in residual[2].items() if k not in ("pd_action", "action")} == follower[2]
    run = simulate(env.world, env.waypoints_m, env.config)  # the physics check drives the same run
    assert np.array_equal(run.trace.x, residual[0][:, OBS["x_m"]])
    assert np.array_equal(run.trace.yaw, residual[0][:, OBS["yaw_rad"]])


def test_a_residual_is_added_to_the_pd_action_at_its_scale_and_clipped():
    env = DiffDriveEnv(robot="husky")
    try:
        seen, sent, _ = _residual_run(env, [1.0, -1.0])
        driver = PDResidual(env, residual_scale=0.1)
        driver.reset(seed=0)
        _, _, _, _, info = driver.step(np.array([1.0, -1.0], dtype=np.float32))
        expected = np.clip(info["pd_action"] + np.float32(0.1) * np.array([1, -1], np.float32), -1, 1)
        assert np.array_equal(info["action"], expected) and not np.array_equal(
            info["action"], info["pd_action"]
        )
        follower = _pd_run(env)
    finally:
        env.close()
    assert np.abs(sent).max() <= 1.0
    assert not np.array_equal(seen[: len(follower[0])], follower[0][: len(seen)])  # it drove differently


def test_a_residual_wrapper_refuses_a_step_before_reset_and_a_scale_out_of_range():
    env = DiffDriveEnv()
    try:
        with pytest.raises(gymnasium.error.ResetNeeded, match="reset"):
            PDResidual(env).step(np.zeros(2, dtype=np.float32))
        for scale in (0.0, -0.1, 2.5):
            with pytest.raises(ValueError, match="residual_scale"):
                PDResidual(env, residual_scale=scale)
    finally:
        env.close()
