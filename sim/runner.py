"""simulate(): the PD follower drives the plan on DiffDriveEnv; the trace becomes a SimResult.

The simulator is nothing but the env run with :class:`PDPolicy` until it terminates or is
truncated, so the env and the physics check share one stepping code path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iqlsim.sim.config import SimConfig
from iqlsim.sim.diffdrive_env import OBS, DiffDriveEnv, PDPolicy
from iqlsim.sim.errors import SimError
from iqlsim.sim.metrics import trace_metrics
from iqlsim.sim.result import SimResult
from iqlsim.sim.trace import Trace
from iqlsim.worlds import World


@dataclass(frozen=True, eq=False)
class SimRun:
    """One run: its result, its trace, and the waypoints it followed."""

    result: SimResult
    trace: Trace
    waypoints_m: np.ndarray


def _row(observation: np.ndarray, info: dict) -> dict:
    return {
        "t": info["time_s"],
        "x": observation[OBS["x_m"]],
        "y": observation[OBS["y_m"]],
        "yaw": observation[OBS["yaw_rad"]],
        "v": observation[OBS["v_mps"]],
        "omega": observation[OBS["omega_radps"]],
        "wheel_speed_left": observation[OBS["wheel_left_radps"]],
        "wheel_speed_right": observation[OBS["wheel_right_radps"]],
        "torque_left": info["torque_left_nm"],
        "torque_right": info["torque_right_nm"],
        "clearance": info["clearance_m"],
        "in_contact": info["in_contact"],
    }


def simulate(world: World, waypoints_m: np.ndarray, config: SimConfig) -> SimRun:
    """Drive ``waypoints_m`` ((N, 2) metres, world frame, start to goal) in ``world``.

    Deterministic: a fresh physics client and scene for every call, no randomness, so the same
    inputs give the same trace and result bit for bit. Never hangs: the env ends every run by
    the goal, a collision (policy ``stop``), the stuck detector or the time limit.
    """
    points = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
    if len(points) < 2:
        raise SimError(f"a plan needs at least two waypoints to drive, got {len(points)}")
    config.validate()
    env = DiffDriveEnv(world, points, config)
    policy = PDPolicy(config)
    try:
        observation, info = env.reset()
        rows = [_row(observation, info)]
        max_steps = int(np.ceil(env.time_limit_s / config.control_dt_s)) + 1
        for _ in range(max_steps):
            observation, _, terminated, truncated, info = env.step(policy(observation))
            rows.append(_row(observation, info))
            if terminated or truncated:
                break
    finally:
        env.close()
    trace = Trace.from_rows(rows)
    result = SimResult(
        reached_goal=bool(info["reached_goal"]),
        failure=info["failure"],
        metrics=trace_metrics(trace, points, config.near_obstacle_margin_m, config.motor_torque_limit_nm),
    )
    return SimRun(result=result, trace=trace, waypoints_m=points)
