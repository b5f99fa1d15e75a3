"""Residual PPO on DiffDrive-v0: the PD follower plus a learnt correction, judged on held-out paths.

Install the ``sb3`` extra first (torch's CPU wheel before it: docs/planner.md, "Stable-Baselines3
on the envs"), then::

    python examples/residual_diffdrive.py           # train (2-3 min on 2 cores), then drive the held-out paths
    python examples/residual_diffdrive.py --help    # every setting, from the Config dataclass below

Every episode drives the exact shortest path between a start and a goal that Grid-v0 draws
(``random_start`` and ``random_goal``) on the robot's configuration space of the world. The
policy's action is a correction to the PD follower's torques (``PDResidual``, residual policy
learning), so PPO starts from a follower that reaches the goal. After training, the greedy
policy and the bare PD follower drive the same held-out start/goal pairs, pairs that no
training episode drove; a success is the goal reached without touching anything.

Seeded: the same command prints the same figures on the same machine (torch runs on one thread).
The figures measured with the defaults are in docs/planner.md ("A recipe: residual PPO on
DiffDrive-v0").
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from dataclasses import dataclass, field

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO

import iqlsim  # noqa: F401  (registers the env ids; at the top, so vec-env workers import it too)
from iqlsim.options import add_options, from_args
from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.plan import plan
from iqlsim.sim.config import SimConfig
from iqlsim.sim.diffdrive_env import OBS, SPEED_RANGE, DiffDriveEnv, PDResidual
from iqlsim.sim.fit import robot_world
from iqlsim.sim.robots import resolve_robot
from iqlsim.worlds import World, resolve_world


def _opt(default, help_text: str):
    return field(default=default, metadata={"help": help_text})


@dataclass(frozen=True)
class Config:
    """Settings of the training run and its evaluation (each flag of --help is one field)."""

    seed: int = _opt(0, "seed of PPO and of the training paths' starts and goals")
    eval_seed: int = _opt(12345, "seed of the held-out paths' starts and goals")
    torch_threads: int = _opt(1, "torch threads (1: the figures repeat exactly)")
    world: str = _opt("two_walls", "the world: a bundled name or a world file")
    robot: str = _opt("husky", "the robot: its torques span the action box (a Burger's PD uses 10 %)")
    steps: int = _opt(100_000, "PPO training steps (control steps of 1/30 s)")
    n_steps: int = _opt(1024, "PPO rollout length between updates")
    residual_scale: float = _opt(0.25, "the residual's share of the motor limit (PDResidual)")
    log_std_init: float = _opt(-1.0, "PPO's initial log standard deviation of the residual")
    torque_cost: float = _opt(
        1e-3, "DiffDrive-v0's torque_cost (per N m^2 s; 1, its default, swamps a Husky)"
    )
    eval_episodes: int = _opt(20, "held-out start/goal pairs driven by each policy")


#: Distances beyond these count as these in the policy's observation (what matters is near).
DISTANCE_CAP_M = 5.0
CLEARANCE_CAP_M = 2.0


def features(
    observation: np.ndarray, clearance_m: float, pd_action: np.ndarray, config: SimConfig
) -> np.ndarray:
    """What the residual policy sees, in the robot's own frame and scaled to about [-1, 1]: the
    bearing to the next waypoint (cos, sin) and its distance, the forward and turning speeds and
    the two wheel speeds as fractions of the robot's limits, the path still to drive, whether
    the waypoint is the goal, the clearance, and the PD follower's action it will correct."""
    o = observation
    dx, dy = o[OBS["target_x_m"]] - o[OBS["x_m"]], o[OBS["target_y_m"]] - o[OBS["y_m"]]
    bearing = math.atan2(dy, dx) - o[OBS["yaw_rad"]]
    wheel_scale = config.max_speed_mps / config.wheel_radius_m
    speeds = np.array(
        [
            o[OBS["v_mps"]] / config.max_speed_mps,
            o[OBS["omega_radps"]] / config.max_omega_radps,
            o[OBS["wheel_left_radps"]] / wheel_scale,
            o[OBS["wheel_right_radps"]] / wheel_scale,
        ]
    )
    values = [
        math.cos(bearing),
        math.sin(bearing),
        min(math.hypot(dx, dy), DISTANCE_CAP_M) / DISTANCE_CAP_M,
        *np.clip(speeds, -SPEED_RANGE, SPEED_RANGE) / SPEED_RANGE,
        min(float(o[OBS["path_left_m"]]), DISTANCE_CAP_M) / DISTANCE_CAP_M,
        float(o[OBS["target_is_goal"]]),
        min(max(clearance_m, 0.0), CLEARANCE_CAP_M) / CLEARANCE_CAP_M,
        *pd_action,
    ]
    return np.clip(np.array(values, dtype=np.float32), -1.0, 1.0)


N_FEATURES = 12
Pair = tuple[tuple[int, int], tuple[int, int]]


class PlannedPaths(gymnasium.Env):
    """DiffDrive-v0 on a new path each episode, steered by the PD follower plus the action.

    Without ``pairs``, each reset draws a start and a goal with Grid-v0's ``random_start`` and
    ``random_goal`` on the robot's configuration space (seeded by ``reset(seed=...)``), skipping
    the pairs in ``held_out``; with ``pairs``, the episodes drive those in turn. The path is the
    exact shortest one there; the robot drives it in a DiffDrive-v0 env wrapped in
    :class:`PDResidual`. Action: the residual. Observation: :func:`features`. Reward and the
    episode's end: DiffDrive-v0's; ``info["success"]`` at the end: the goal reached with no
    contact at any step.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        world: World,
        config: SimConfig,
        residual_scale: float,
        torque_cost: float,
        held_out: frozenset[Pair] = frozenset(),
        pairs: list[Pair] | None = None,
    ):
        self.world, self.config = world, config
        self.cspace = robot_world(world, config)
        self.residual_scale, self.torque_cost = residual_scale, torque_cost
        self.held_out, self.pairs = held_out, pairs
        self._grid = gymnasium.make("iqlsim/Grid-v0", world=self.cspace, random_start=True, random_goal=True)
        self._episodes = 0
        self._plans: dict[Pair, object] = {}
        self._driver: PDResidual | None = None
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(N_FEATURES,), dtype=np.float32)

    def draw_pair(self, seed: int | None = None) -> Pair:
        """The next start and goal from Grid-v0's draws that is not held out."""
        _, info = self._grid.reset(seed=seed)
        while (info["cell"], info["goal"]) in self.held_out:
            _, info = self._grid.reset()
        return info["cell"], info["goal"]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.pairs is not None:
            pair = self.pairs[self._episodes % len(self.pairs)]
        else:
            pair = self.draw_pair(int(self.np_random.integers(2**31)))
        self._episodes += 1
        start, goal = pair
        if pair not in self._plans:  # the exact shortest path in the configuration space
            task = dataclasses.replace(self.cspace, start=start, goal=goal)
            self._plans[pair] = plan(task, "shortest", 0, PlannerConfig())
        if self._driver is not None:
            self._driver.close()
        env = DiffDriveEnv(
            dataclasses.replace(self.world, start=start, goal=goal),
            plan=self._plans[pair],
            config=self.config,
            torque_cost=self.torque_cost,
        )
        self._driver = PDResidual(env, self.residual_scale)
        _, info = self._driver.reset()
        self._touched = bool(info["in_contact"])
        return self._features(info), {**info, "start": start, "goal": goal}

    def step(self, action):
        _, reward, terminated, truncated, info = self._driver.step(action)
        self._touched = self._touched or bool(info["in_contact"])
        if terminated or truncated:
            info = {**info, "success": bool(info["reached_goal"]) and not self._touched}
        return self._features(info), reward, terminated, truncated, info

    def _features(self, info: dict) -> np.ndarray:
        env = self._driver.unwrapped
        return features(env.unclipped_observation, info["clearance_m"], self._driver.pd_action, self.config)

    def close(self):
        if self._driver is not None:
            self._driver.close()
            self._driver = None
        self._grid.close()


def held_out_pairs(env: PlannedPaths, count: int, seed: int) -> list[Pair]:
    """``count`` different start/goal pairs from Grid-v0's draws, seeded by ``seed``."""
    pairs: list[Pair] = []
    pair = env.draw_pair(seed)
    for _ in range(1000 * count):
        if pair not in pairs:
            pairs.append(pair)
        if len(pairs) == count:
            return pairs
        pair = env.draw_pair()
    raise ValueError(f"{env.world.name} has fewer than {count} start/goal pairs for this robot")


def drive(env: PlannedPaths, act, episodes: int) -> list[dict]:
    """``episodes`` episodes of ``act`` (observation -> residual): each one's success, return,
    time, and mean correction to the PD follower's torques (sent minus PD, as a share of the
    motor limit)."""
    ends = []
    for _ in range(episodes):
        observation, _ = env.reset()
        total, corrections = 0.0, []
        while True:
            observation, reward, terminated, truncated, info = env.step(act(observation))
            total += reward
            corrections.append(float(np.abs(info["action"] - info["pd_action"]).mean()))
            if terminated or truncated:
                end = {"success": info["success"], "return": total, "time_s": info["time_s"]}
                ends.append({**end, "correction": float(np.mean(corrections))})
                break
    return ends


def summary(ends: list[dict]) -> str:
    wins = [end for end in ends if end["success"]]
    line = (
        f"success {len(wins)} of {len(ends)} ({100 * len(wins) / len(ends):.1f} %), "
        f"mean return {np.mean([end['return'] for end in ends]):.3f}"
    )
    if wins:
        line += f", mean time to the goal {np.mean([end['time_s'] for end in wins]):.2f} s"
    return line + f", mean correction {np.mean([end['correction'] for end in ends]):.3f} of the motor limit"


def run(config: Config) -> dict:
    world = resolve_world(config.world)
    robot = resolve_robot(config.robot).config().validate()

    def make(held_out=frozenset(), pairs=None) -> PlannedPaths:
        return PlannedPaths(world, robot, config.residual_scale, config.torque_cost, held_out, pairs)

    drawer = make()
    held_out = held_out_pairs(drawer, config.eval_episodes, config.eval_seed)
    drawer.close()
    train_env = make(held_out=frozenset(held_out))
    model = PPO(
        "MlpPolicy",
        train_env,
        n_steps=config.n_steps,
        batch_size=64,
        policy_kwargs={"log_std_init": config.log_std_init},
        seed=config.seed,
        device="cpu",
    )
    began = time.perf_counter()
    model.learn(config.steps)
    seconds = time.perf_counter() - began
    episodes = train_env._episodes
    train_env.close()

    policies = {
        "learnt": lambda o: model.predict(o, deterministic=True)[0],
        # A zero residual is the bare PD follower, exactly (tests/test_sim_env.py checks it).
        "follower": lambda o: np.zeros(2, dtype=np.float32),
    }
    ends = {}
    for name, act in policies.items():
        evaluation = make(pairs=held_out)
        ends[name] = drive(evaluation, act, len(held_out))
        evaluation.close()
    learnt, follower = ends["learnt"], ends["follower"]
    print(
        f"Residual PPO on DiffDrive-v0 ({config.robot} on {world.name}), {config.steps} steps "
        f"({episodes} episodes), seed {config.seed}: {seconds:.0f} s of training"
    )
    print(f"held out: {len(held_out)} start/goal pairs no training episode drove (seed {config.eval_seed})")
    print(f"residual PPO (greedy): {summary(learnt)}")
    print(f"PD follower:           {summary(follower)}")
    return {"seconds": seconds, "learnt": learnt, "follower": follower}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_options(parser, Config)
    config = from_args(Config, parser.parse_args(argv))
    torch.set_num_threads(config.torch_threads)
    run(config)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
