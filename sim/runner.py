"""simulate(): the PD follower drives the plan on DiffDriveEnv; the trace becomes a SimResult.

The simulator is the env driven by the PD follower until it terminates or is truncated, as
:class:`sim.diffdrive_env.PDPolicy` drives ``DiffDriveEnv.step``: through the env's own physics
and bookkeeping (``DiffDriveEnv.advance``, which ``step`` calls), leaving out only what a
learning policy reads (the clipped observation, the reward, the info dict), so the env and the
physics check share one stepping code path and the same trace bit for bit. Two guards keep a
run finite whatever it is given: a path may not be longer than a plan on its world can be
(:func:`check_path_length`: each state visited once, a cell's diagonal a move; a grid plan is
also checked by its count of waypoints, :func:`check_waypoint_count`, where it is read), and a
run that has not ended after ``wall_clock_limit_s`` of real time ends as ``wall_clock``, like a
timeout.
"""

from __future__ import annotations

import array
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from iqlsim.sim.config import SimConfig
from iqlsim.sim.controller import PDFollower
from iqlsim.sim.diffdrive_env import DiffDriveEnv
from iqlsim.sim.errors import SimError
from iqlsim.sim.metrics import trace_metrics
from iqlsim.sim.path_file import MAX_POSES
from iqlsim.sim.replan import Sensing
from iqlsim.sim.result import SimResult
from iqlsim.sim.stepper import Measurement
from iqlsim.sim.trace import MOVING_COLUMNS, TRACE_COLUMNS, Trace
from iqlsim.worlds import World

#: The most waypoints a plan may have per free cell of its world, by state model: a greedy path
#: visits a state at most once, and a state is a cell, or a cell and one of 8 headings or none.
WAYPOINTS_PER_FREE_CELL = {"cell": 1, "cell_heading": 9}
#: The real time is read every this many control steps (a few milliseconds of physics).
CLOCK_EVERY_STEPS = 64


@dataclass(frozen=True, eq=False)
class SimRun:
    """One run: its result, its trace, and the waypoints it followed."""

    result: SimResult
    trace: Trace
    waypoints_m: np.ndarray
    #: The LiDAR, belief and replans of a run with sensing (sim.replan.Sensing), else None.
    sensing: Sensing | None = None


#: PDPolicy's float32 action, packed and unpacked: the same rounding as numpy's astype(np.float32)
#: (a C cast to float), for the two torques of a control step, without an array.
_FLOAT32_PAIR = struct.Struct("=ff")


def _row(measurement: Measurement) -> tuple[float, ...]:
    """A trace row (sim.trace.TRACE_COLUMNS, in order) from a control step's measurement."""
    state = measurement.state
    return (
        measurement.time_s,
        *state,
        measurement.torque_left_nm,
        measurement.torque_right_nm,
        measurement.clearance_m,
    )


def _row_moving(measurement: Measurement) -> tuple[float, ...]:
    """A trace row with MOVING_COLUMNS after TRACE_COLUMNS (a world with moving bodies)."""
    return (*_row(measurement), measurement.clearance_moving_m)


def check_waypoint_count(world: World, count: int, source: str, state: str = "cell_heading") -> None:
    """Refuse a grid plan of ``count`` waypoints (cells) that is longer than a plan on ``world``
    can be: more than its free cells (state model ``cell``; nine times as many for
    ``cell_heading``). Such a plan revisits cells over and over, and would be driven for hours.
    A path in metres is checked by its length instead (:func:`check_path_length`)."""
    free = int(np.count_nonzero(~world.obstacles))
    most = free * WAYPOINTS_PER_FREE_CELL.get(state, max(WAYPOINTS_PER_FREE_CELL.values()))
    if count > most:
        raise SimError(
            f"{source}: {count:,} waypoints, more than a plan on world '{world.name}' can have ({most:,}: "
            f"{free:,} free cells, each visited once{' per heading' if most > free else ''}): give a plan "
            "that does not revisit its cells ('iqlsim plan' writes one)"
        )


def check_path_length(world: World, waypoints_m: np.ndarray, source: str) -> None:
    """Refuse a path (metres) longer than a plan on ``world`` can be: each free cell visited once
    per heading (nine states a cell, as :func:`check_waypoint_count` allows a ``cell_heading``
    plan), each move at most a cell's diagonal. Its number of poses is not the measure (a
    planner samples its path at its own spacing, Nav2 at 5 cm, others at millimetres), but is
    bounded for memory alone (``sim.path_file.MAX_POSES``). A grid plan within its count passes."""
    points = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
    if len(points) > MAX_POSES:
        raise SimError(
            f"{source}: {len(points):,} points, more than a path may have ({MAX_POSES:,}, for the memory a run "
            "keeps a point): sample the path more coarsely"
        )
    free = int(np.count_nonzero(~world.obstacles))
    states = free * max(WAYPOINTS_PER_FREE_CELL.values())
    most_m = states * math.sqrt(2.0) * world.cell_size_m
    length_m = float(np.sum(np.hypot(*np.diff(points, axis=0).T)))
    if not length_m <= most_m:  # (a NaN length too)
        raise SimError(
            f"{source}: a path of {length_m:,.1f} m, longer than a plan on world '{world.name}' can be "
            f"({most_m:,.1f} m: {free:,} free cells, each visited once per heading, a cell's diagonal at a time): "
            "give a path that does not revisit its cells"
        )


def simulate(
    world: World,
    waypoints_m: np.ndarray,
    config: SimConfig,
    on_time: Callable[[float], None] | None = None,
    sensing: Sensing | None = None,
) -> SimRun:
    """Drive ``waypoints_m`` ((N, 2) metres, world frame, start to goal) in ``world``.

    Deterministic: a fresh physics client and scene for every call, no randomness, so the same
    inputs give the same trace and result bit for bit. Never hangs: the env ends every run by
    the goal, a collision (policy ``stop``), the stuck detector or the time limit, and a run
    still going after ``config.wall_clock_limit_s`` of real time ends as ``wall_clock`` (the one
    outcome that depends on the machine's speed, and only for a run that long).
    ``on_time(seconds)`` is told the simulated time every :data:`CLOCK_EVERY_STEPS` control
    steps (for progress; it changes nothing). ``sensing`` puts a LiDAR on the robot, with its
    belief, safety layer and replanner (:class:`sim.replan.Sensing`, used for this run only): it
    scans after the control steps it is due at, and may stop the robot or give it a new path.
    """
    points = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
    if len(points) < 2:
        raise SimError(f"a plan needs at least two waypoints to drive, got {len(points)}")
    config.validate().check_world(world)
    check_path_length(world, points, "the plan")
    env = DiffDriveEnv(world, points, config)
    follower = PDFollower(config)
    limit = config.motor_torque_limit_nm
    try:
        # The follower, the trace and the metrics read the measurement as it was: the env clips
        # its observation to its space for a learning policy, which would saturate them. The
        # loop is DiffDriveEnv.step driven by PDPolicy without what only a learning policy reads
        # (the clipped observation, the reward, the info dict): the env's own physics and
        # bookkeeping (DiffDriveEnv.advance), the follower on the same numbers PDPolicy reads
        # from the unclipped observation, and the action's float32 rounding, so that the trace
        # is the env's bit for bit (tests/test_sim_speedups.py drives both).
        env.reset()
        measurement = env.last_measurement
        if sensing is not None:
            sensing.attach(env)
            sensing.step(env, follower, measurement)  # it looks before it drives
        with_moving = not world.dynamics.empty
        row = _row_moving if with_moving else _row
        # The moving bodies' contact flags, and the first hit of each run of contact steps.
        contacts_moving, hits = bytearray((measurement.in_contact_moving,)), []
        if measurement.in_contact_moving:
            hits.append(measurement.moving_hit)
        max_steps = int(np.ceil(env.time_limit_s / config.control_dt_s)) + 1
        # The trace's rows, flat (TRACE_COLUMNS in order, 8 bytes a value), and its contact flags:
        # extending an array of doubles by a row's tuple costs a fifth of a numpy row's assignment.
        table, contacts = array.array("d", row(measurement)), bytearray((measurement.in_contact,))
        deadline = time.monotonic() + config.wall_clock_limit_s
        command, advance, rounded = follower.command, env.advance, _FLOAT32_PAIR
        extend, flag = table.extend, contacts.append
        failure, reached_goal = None, False
        for step in range(1, max_steps + 1):
            state = measurement.state
            target_x_m, target_y_m, target_is_goal = env.target
            torques = command(
                state.x_m,
                state.y_m,
                state.yaw_rad,
                state.wheel_left_radps,
                state.wheel_right_radps,
                target_x_m,
                target_y_m,
                env.path_left_m,
                target_is_goal,
            )
            # PDPolicy's action: the torques over the limit as float32, times the limit again.
            left, right = rounded.unpack(
                rounded.pack(torques.torque_left_nm / limit, torques.torque_right_nm / limit)
            )
            measurement, _, terminated, truncated, failure, reached_goal = advance(
                left * limit, right * limit
            )
            extend(row(measurement))
            flag(measurement.in_contact)
            if with_moving:
                if measurement.in_contact_moving and not contacts_moving[-1]:
                    hits.append(measurement.moving_hit)
                contacts_moving.append(measurement.in_contact_moving)
            if terminated or truncated:
                break
            if sensing is not None:
                sensing.step(env, follower, measurement)
            if step % CLOCK_EVERY_STEPS == 0:
                if time.monotonic() > deadline:
                    failure = "wall_clock"
                    break
                if on_time is not None:
                    on_time(step * config.control_dt_s)
    finally:
        env.close()
    names = TRACE_COLUMNS + (MOVING_COLUMNS if with_moving else ())
    rows = np.frombuffer(table, dtype=np.float64).reshape(-1, len(names))
    moving = {}
    if with_moving:
        moving = {
            "in_contact_moving": np.frombuffer(bytes(contacts_moving), dtype=np.uint8).astype(bool),
            "moving_hits": tuple(hits),
        }
    trace = Trace(
        **{name: rows[:, k].copy() for k, name in enumerate(names)},
        in_contact=np.frombuffer(bytes(contacts), dtype=np.uint8).astype(bool),
        **moving,
    )
    result = SimResult(
        reached_goal=reached_goal and failure is None,
        failure=failure,
        metrics=trace_metrics(
            trace, points, config.near_obstacle_margin_m, config.motor_torque_limit_nm, world.dynamics.bodies
        ),
    )
    return SimRun(result=result, trace=trace, waypoints_m=points, sensing=sensing)
