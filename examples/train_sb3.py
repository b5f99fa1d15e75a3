"""Stable-Baselines3 on iqlsim's gymnasium envs: DQN on Grid-v0, PPO on DiffDrive-v0.

Install torch's CPU wheel first (a plain ``pip install torch`` fetches the CUDA build, gigabytes),
then the ``sb3`` extra::

    pip install torch==2.13.0    # or: pip install torch --index-url https://download.pytorch.org/whl/cpu
    pip install -e ".[sb3]"

    python examples/train_sb3.py dqn     # DQN on Grid-v0: its greedy policy vs the exact shortest paths
    python examples/train_sb3.py ppo     # PPO on DiffDrive-v0: vs the PD follower on the same reward
    python examples/train_sb3.py --help  # every setting, from the Config dataclass below

Seeded: the same command prints the same figures on the same machine (torch runs on one thread).
The figures measured with the defaults are in docs/planner.md ("Stable-Baselines3 on the envs").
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
from stable_baselines3 import DQN, PPO

import iqlsim  # noqa: F401  (registers the env ids; at the top, so vec-env workers import it too)
from iqlsim.options import add_options, from_args
from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.metrics import path_metrics
from iqlsim.planner.model import build_model
from iqlsim.planner.reference import reference_path
from iqlsim.sim.diffdrive_env import PDPolicy
from iqlsim.worlds import reachable, resolve_world


def _opt(default, help_text: str):
    return field(default=default, metadata={"help": help_text})


@dataclass(frozen=True)
class Config:
    """Settings of the two training runs (each flag of --help is one field)."""

    seed: int = _opt(0, "seed of the agent, its exploring starts and its evaluation")
    torch_threads: int = _opt(1, "torch threads (1: the figures repeat exactly)")
    dqn_world: str = _opt("two_walls", "Grid-v0's world: a bundled name or a world file")
    dqn_steps: int = _opt(60_000, "DQN training steps (moves)")
    dqn_max_moves: int = _opt(200, "moves before Grid-v0 truncates an episode (PlannerConfig.max_steps)")
    dqn_reward_scale: float = _opt(100.0, "the classic reward (goal +100) is divided by this for the network")
    dqn_gamma: float = _opt(0.95, "DQN discount (the paper's gamma)")
    dqn_n_steps: int = _opt(5, "DQN n-step returns: values travel n cells per update")
    ppo_robot: str = _opt(
        "husky", "DiffDrive-v0's robot: its torques span the action box (a Burger uses 3 %)"
    )
    ppo_steps: int = _opt(100_000, "PPO training steps (control steps of 1/30 s)")
    ppo_n_steps: int = _opt(2048, "PPO rollout length between updates")
    ppo_torque_cost: float = _opt(
        1e-3, "DiffDrive-v0's torque_cost (per N m^2 s; 1, its default, swamps a Husky)"
    )
    ppo_eval_episodes: int = _opt(10, "PPO evaluation episodes with sampled actions (one more is greedy)")


def free_starts(world) -> list[tuple[int, int]]:
    """Every free cell connected to the goal but the goal: where Grid-v0's ``random_start``
    draws from, in the same order."""
    connected = reachable(world.obstacles, world.goal)
    return [
        (x, y)
        for y in range(world.height)
        for x in range(world.width)
        if connected[y, x] and (x, y) != world.goal
    ]


def greedy_path(env: gymnasium.Env, action_of_obs: np.ndarray, start, max_moves: int):
    """The cells the greedy policy visits from ``start``, and whether it reached the goal."""
    obs, info = env.reset(options={"start": start})
    cells = [info["cell"]]
    for _ in range(max_moves):
        obs, _, terminated, _, info = env.step(int(action_of_obs[obs]))
        if info["cell"] != cells[-1]:
            cells.append(info["cell"])
        if terminated:
            return cells, True
    return cells, False


def run_dqn(config: Config) -> dict:
    world = resolve_world(config.dqn_world)
    planner_config = PlannerConfig(max_steps=config.dqn_max_moves)
    # "classic": steps, collisions and the goal, so the best policy drives the shortest path.
    # Exploring starts: every training episode starts on a free cell drawn by the env's np_random
    # (seeded by DQN's seed), so DQN sees the whole map early rather than only what a random walk
    # from the world's start reaches.
    env = gymnasium.make(
        "iqlsim/Grid-v0", world=world, config=planner_config, reward="classic", random_start=True
    )
    # DQN's Huber loss clips errors beyond 1: rewards of order 1 keep the gradients whole.
    train_env = gymnasium.wrappers.TransformReward(env, lambda reward: reward / config.dqn_reward_scale)
    model = DQN(
        "MlpPolicy",
        train_env,
        learning_rate=1e-3,
        buffer_size=100_000,
        learning_starts=1000,
        batch_size=64,
        gamma=config.dqn_gamma,
        n_steps=config.dqn_n_steps,
        train_freq=4,
        target_update_interval=500,
        exploration_fraction=0.2,
        exploration_final_eps=0.05,
        seed=config.seed,
        device="cpu",
    )
    began = time.perf_counter()
    model.learn(config.dqn_steps)
    seconds = time.perf_counter() - began

    # The greedy policy as a table (one forward pass over every observation), then driven from
    # every free cell and compared with the exact shortest path from there (planner.reference).
    action_of_obs, _ = model.predict(np.arange(env.observation_space.n), deterministic=True)
    evaluation = gymnasium.make("iqlsim/Grid-v0", world=world, config=planner_config, reward="classic")
    ratios, reached_from_start, start_figures = [], 0, None
    starts = free_starts(world)
    for start in starts:
        cells, reached = greedy_path(evaluation, action_of_obs, start, config.dqn_max_moves)
        if not reached:
            continue
        reached_from_start += 1
        shortest = reference_path(
            build_model(dataclasses.replace(world, start=start), planner_config), "shortest"
        )
        greedy_m = path_metrics(world, planner_config, cells)["length_cells"]
        shortest_m = path_metrics(world, planner_config, shortest)["length_cells"]
        ratios.append(greedy_m / shortest_m)
        if start == world.start:
            start_figures = (greedy_m, shortest_m)
    ratios = np.array(ratios)
    figures = {
        "seconds": seconds,
        "success": reached_from_start / len(starts),
        "starts": len(starts),
        "shortest_share": float(np.mean(ratios <= 1 + 1e-9)) if len(ratios) else math.nan,
        "mean_ratio": float(ratios.mean()) if len(ratios) else math.nan,
        "from_start": start_figures,
    }
    print(
        f"DQN on Grid-v0 ({world.name}), {config.dqn_steps} steps, seed {config.seed}: {seconds:.0f} s of training"
    )
    print(
        f"DQN greedy policy reached the goal from {reached_from_start} of {len(starts)} free cells "
        f"({100 * figures['success']:.1f} %); of those paths {100 * figures['shortest_share']:.1f} % are exactly "
        f"shortest, on average {figures['mean_ratio']:.3f} x the shortest length"
    )
    if start_figures is None:
        print("DQN greedy policy from the world's start: did not reach the goal")
    else:
        print(
            f"DQN greedy policy from the world's start: {start_figures[0]:.2f} cells, "
            f"the exact shortest path {start_figures[1]:.2f} cells"
        )
    return figures


def episode(env: gymnasium.Env, act) -> tuple[float, dict]:
    observation, info = env.reset(seed=0)
    total = 0.0
    while True:
        observation, reward, terminated, truncated, info = env.step(act(observation))
        total += reward
        if terminated or truncated:
            return total, info


def run_ppo(config: Config) -> dict:
    def make():
        return gymnasium.make(
            "iqlsim/DiffDrive-v0", robot=config.ppo_robot, torque_cost=config.ppo_torque_cost
        )

    env = make()
    model = PPO("MlpPolicy", env, n_steps=config.ppo_n_steps, batch_size=64, seed=config.seed, device="cpu")
    began = time.perf_counter()
    model.learn(config.ppo_steps)
    seconds = time.perf_counter() - began

    pd_return, pd_info = episode(env, PDPolicy(env.unwrapped.config))
    greedy_return, greedy_info = episode(env, lambda o: model.predict(o, deterministic=True)[0])
    sampled = [
        episode(env, lambda o: model.predict(o, deterministic=False)[0])
        for _ in range(config.ppo_eval_episodes)
    ]
    env.close()
    sampled_returns = np.array([total for total, _ in sampled])
    reached = sum(bool(info["reached_goal"]) for _, info in sampled)
    failures = sorted({str(info["failure"]) for _, info in sampled})
    print(
        f"PPO on DiffDrive-v0 ({config.ppo_robot}, default arena), {config.ppo_steps} steps, seed {config.seed}: "
        f"{seconds:.0f} s of training"
    )
    print(
        f"PPO greedy: return {greedy_return:.3f}, {_outcome(greedy_info)}; sampled: mean return "
        f"{sampled_returns.mean():.3f}, reached the goal in {reached} of {len(sampled)} (ends: {', '.join(failures)})"
    )
    print(f"PD follower: return {pd_return:.3f}, {_outcome(pd_info)}")
    return {
        "seconds": seconds,
        "greedy_return": greedy_return,
        "greedy_reached": bool(greedy_info["reached_goal"]),
        "sampled_mean_return": float(sampled_returns.mean()),
        "sampled_reached": reached,
        "pd_return": pd_return,
        "pd_reached": bool(pd_info["reached_goal"]),
    }


def _outcome(info: dict) -> str:
    if info["reached_goal"]:
        return f"reached the goal in {info['time_s']:.1f} s"
    return f"ended as {info['failure']} at {info['time_s']:.1f} s"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("which", choices=["dqn", "ppo", "both"], help="which agent to train")
    add_options(parser, Config)
    args = parser.parse_args(argv)
    config = from_args(Config, args)
    torch.set_num_threads(config.torch_threads)
    if args.which in ("dqn", "both"):
        run_dqn(config)
    if args.which in ("ppo", "both"):
        run_ppo(config)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
