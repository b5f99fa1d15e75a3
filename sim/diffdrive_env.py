"""``iqlsim/DiffDrive-v0``: the continuous robot of the physics check as a gymnasium env."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium
import numpy as np
from gymnasium import spaces

from iqlsim.sim.config import SimConfig
from iqlsim.sim.controller import PDFollower, advance_waypoint, path_left_m, suffix_lengths_m
from iqlsim.sim.lidar import SENSORS, Lidar, LidarConfig, Scan, lidar_for_robot
from iqlsim.sim.metrics import MovingCollision
from iqlsim.sim.path_file import path_ends_at_goal
from iqlsim.sim.stepper import Measurement, Stepper
from iqlsim.worlds import World, parse_world, resolve_world
from iqlsim.worlds.frames import GRID, Frame, world_frame

#: The observation vector, in order.
OBSERVATION_FIELDS = (
    "x_m",
    "y_m",
    "yaw_rad",
    "v_mps",
    "omega_radps",
    "wheel_left_radps",
    "wheel_right_radps",
    "target_x_m",
    "target_y_m",
    "path_left_m",
    "target_is_goal",
)
OBS = {name: index for index, name in enumerate(OBSERVATION_FIELDS)}

#: The speed entries of the observation are reported within this multiple of the robot's limits
#: (``max_speed_mps``, ``max_omega_radps``, and ``max_speed_mps / wheel_radius_m`` for a wheel), as
#: a sensor of that full-scale range reports them. The PD follower stays below 2x on every bundled
#: robot (the Jackal's wheels reach 1.83x); only a collision's impulse or a policy's extreme torques
#: go beyond (a wheel that loses grip spins up to pybullet's own cap of 100 rad/s, 15x the Burger's).
SPEED_RANGE = 5.0

#: ``lidar="robot"``: the robot's own sensor preset (:func:`sim.lidar.lidar_for_robot`).
ROBOT_LIDAR = "robot"

HUMAN_RENDER_REFUSAL = (
    "DiffDrive-v0 has no 'human' render mode (it opens no window, and pygame is not a dependency of "
    "iqlsim): make it with render_mode='rgb_array' and wrap it in gymnasium.wrappers.RecordVideo "
    "(needs moviepy: pip install 'iqlsim[video]'), or write an MP4 of a PD-driven run with "
    "'iqlsim simulate --video'"
)

# Used when the env is made without a world, e.g. by ``gymnasium.make`` in a smoke test.
DEFAULT_WORLD_TEXT = """\
name: diffdrive_default
description: empty 8x6 arena, the DiffDrive env's default
cell_size: 0.5
grid: |
  ........
  ......G.
  ........
  ........
  .S......
  ........
"""


def start_yaw_rad(waypoints_m: np.ndarray) -> float:
    """The robot starts facing its first move, as a planner's robot would stand at the start."""
    dx, dy = np.asarray(waypoints_m[1]) - np.asarray(waypoints_m[0])
    return math.atan2(dy, dx)


def plan_waypoints_m(plan, world: World) -> np.ndarray:
    """The waypoints (metres from the grid's corner) of ``plan``: a ``plan.json`` path (read and
    checked against ``world``, sim.plan_file), or a plan object or dict with its ``waypoints``
    cells (a :class:`planner.plan.PlanResult`)."""
    if isinstance(plan, (str, Path)):
        from iqlsim.sim.plan_file import read_plan

        return np.asarray(read_plan(plan, world).waypoints_m, dtype=float)
    cells = plan.get("waypoints") if isinstance(plan, dict) else getattr(plan, "waypoints", None)
    if cells is None:
        raise ValueError(
            "plan must be a plan.json path, or a PlanResult (or dict) with its 'waypoints' cells"
        )
    return np.array([world.cell_centre_m(int(x), int(y)) for x, y in cells], dtype=float).reshape(-1, 2)


def observation_space(config: SimConfig, extent_m: np.ndarray, plan_length_m: float) -> spaces.Box:
    """The bounds of the class docstring's Observation Space, for a robot on a grid of
    ``extent_m`` (width, height) metres driving a plan of ``plan_length_m``."""
    width_m, height_m = (float(v) for v in extent_m)
    speed = SPEED_RANGE * config.max_speed_mps
    omega = SPEED_RANGE * config.max_omega_radps
    wheel = SPEED_RANGE * config.max_speed_mps / config.wheel_radius_m
    bounds = {
        "x_m": (0.0, width_m),
        "y_m": (0.0, height_m),
        "yaw_rad": (-math.pi, math.pi),
        "v_mps": (-speed, speed),
        "omega_radps": (-omega, omega),
        "wheel_left_radps": (-wheel, wheel),
        "wheel_right_radps": (-wheel, wheel),
        "target_x_m": (0.0, width_m),
        "target_y_m": (0.0, height_m),
        # Straight to the next waypoint (at most the diagonal away), then along the plan.
        "path_left_m": (0.0, plan_length_m + math.hypot(width_m, height_m)),
        "target_is_goal": (0.0, 1.0),
    }
    low, high = (np.array([bounds[name][side] for name in OBSERVATION_FIELDS]) for side in (0, 1))
    return spaces.Box(low, high, dtype=np.float64)


def resolve_lidar(lidar: str | LidarConfig | None, robot: str) -> LidarConfig | None:
    """The sensor of the env's ``lidar`` argument: None (no scan), a :data:`sim.lidar.SENSORS`
    preset's name, ``"robot"`` for the preset of the robot named ``robot``, or a
    :class:`LidarConfig` (validated); a ValueError naming the choices for anything else."""
    if lidar is None:
        return None
    if isinstance(lidar, LidarConfig):
        return lidar.validate()
    if lidar == ROBOT_LIDAR:
        return lidar_for_robot(robot)
    if isinstance(lidar, str) and lidar in SENSORS:
        return SENSORS[lidar]
    raise ValueError(
        f"lidar {str(lidar)[:60]!r}: no such sensor; give {ROBOT_LIDAR!r} (the robot's own), one of "
        f"{', '.join(SENSORS)} (sim/lidar.py SENSORS), a LidarConfig, or None for no scan"
    )


def scan_space(config: LidarConfig) -> spaces.Box:
    """The ``scan`` entry's space: one range per beam in [0, ``range_max_m``], float32."""
    return spaces.Box(0.0, config.range_max_m, shape=(config.beams,), dtype=np.float32)


def scan_observation(scan: Scan) -> np.ndarray:
    """A scan's ranges as the ``scan`` entry holds them: no return (LaserScan's +inf) as
    ``range_max``, too close (-inf) as 0, so that every value lies in :func:`scan_space`."""
    ranges = np.nan_to_num(scan.ranges_m, posinf=scan.range_max_m, neginf=0.0)
    # Rounding is monotonic: a range at most range_max stays at most float32(range_max).
    return ranges.astype(np.float32)


class DiffDriveEnv(gymnasium.Env):
    """A differential-drive robot in pybullet following a planned path through a grid world.

    ## Description
    The world file becomes a headless pybullet scene (floor, obstacle boxes, walled border) and
    a TurtleBot3-sized robot (``sim/assets/diffdrive.urdf``, sizes from :class:`SimConfig`)
    starts on the first waypoint facing the second. Waypoints are cell centres in metres; the
    env tracks which one is next with the acceptance-radius rule of ``sim.controller``. One
    ``step`` is one control step (``control_decimation`` physics steps at ``physics_hz``).
    :class:`PDPolicy` (the PD follower) is a policy for it; ``sim.runner.simulate`` is that
    policy run on this env. The robot is ``config`` (a :class:`SimConfig`) or ``robot`` (a preset
    name such as ``"husky"`` or a robot file, docs/robots.md), the default robot without either.
    The path is ``waypoints_m`` or ``plan`` (a ``plan.json`` or a :class:`planner.plan.PlanResult`);
    made through ``gymnasium.make("iqlsim/DiffDrive-v0", world=...)`` with neither, the env plans
    the exact shortest path for the robot itself (:func:`iqlsim.envs.make_diffdrive`). Constructed
    directly with neither, it drives the straight line from start to goal.

    A world with moving and unknown bodies (docs/worlds.md, Moving obstacles; the bundled
    ``two_walls_crossing``, ``two_walls_person``, ``two_walls_door``, ``mixed_obstacles_crossing``
    and ``mixed_obstacles_walkers``) has them in the physics, placed by the sim clock
    (``sim.scene.MovingBodies``, docs/simulation.md). The planned path does not know them:
    the plan is made on the world's map. On such a world ``info`` also holds
    ``in_contact_moving`` (a contact with a body within the step), ``clearance_moving_m`` (m,
    chassis to the nearest body present; inf while none is) and ``moving_hit`` (None, or at a
    step with such a contact the keys of a ``sim.json`` ``moving_collisions`` entry: ``time_s``,
    ``body``, ``kind``, ``fault`` (``robot`` or ``body``: who moved into whom), ``approach_mps``,
    ``body_speed_mps``); a static world's ``info`` has none of the three.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: the left and right wheel torques as fractions of the robot's
    motor limit ``config.motor_torque_limit_nm`` (``step`` multiplies by it), held for the control
    step; values beyond -1 and 1 are saturated at the limit. :class:`PDPolicy` sends its torques
    divided by the limit, so a run differs from one in N m only by the action's float32 rounding.

    ## Observation Space
    ``Box((11,), float64)``, see ``OBSERVATION_FIELDS``: pose (x, y in metres from the grid's
    bottom-left corner, yaw in radians), forward speed and yaw rate, the two wheel speeds (rad/s),
    the next waypoint (x, y), the path length still to drive through it to the plan's end (m),
    and 1.0 if that waypoint is the last one, else 0.0. Positions and yaw are in the frame
    ``grid`` on every world, a ROS import too (``info["frame_id"]`` says so at every step): the
    frame the physics runs in, in which the bounds below are a box (in a ROS map's frame, turned
    by its origin's yaw, they would not be). ``trace.csv`` and ``plan.json`` give the same
    positions in the world's own frame (``map`` for a ROS import, docs/worlds.md, Frames):
    ``info["world_frame"]`` names it with the grid corner's pose in it, and ``env.unwrapped.frame``
    (a :class:`worlds.frames.Frame`) turns an observation's points into it:
    ``frame.points_out(observation[[0, 1]])``, ``frame.yaw_out(observation[2])``. Every bound is finite: x and y within the
    grid (the border walls keep the robot inside it), yaw in [-pi, pi], the speeds within
    ``SPEED_RANGE`` (5) times the robot's limits, the waypoint within the grid (every waypoint
    must lie on it), the path left between 0 and the plan's length plus the grid's diagonal.
    Values are clipped to these bounds, which only a collision's impulse, a policy's extreme
    torques or a robot pushed through a wall (``collision_policy="continue"``) ever reach (the PD
    follower never does, on any bundled robot): ``info["observation_clipped"]`` says when a step's
    was, and ``unclipped_observation`` holds the measurement as it was. ``sim.runner.simulate``
    drives :class:`PDPolicy` on that and records its trace and metrics from it, so a bound can
    only ever change what a learning policy sees, never the physics check's numbers. The
    observation is float64 because the runner's trace is made of the same numbers: float32 would
    round them (gymnasium's and Stable-Baselines3's env checkers accept float64, and SB3's
    policies cast it to float32 themselves).

    With ``lidar`` (a :data:`sim.lidar.SENSORS` preset's name such as ``"lds01"``, ``"robot"``
    for the robot's own preset, or a :class:`sim.lidar.LidarConfig`) the observation is
    ``Dict({"state": the Box above, "scan": Box(0, range_max_m, (beams,), float32)})``: one
    scan from the robot's pose at every reset and step (at the control rate, whatever the
    sensor's ``rate_hz``; one ``rayTestBatch``, 0.4 to 2 ms CPU for 360 beams), beams
    counter-clockwise from ``angle_min`` as ``sim.lidar`` casts them, moving bodies seen where
    they are at the step's end. Unlike ``sensor_msgs/LaserScan``, whose ranges are +inf for no
    return and -inf for too close (REP 117), the entry holds ``range_max_m`` and 0 for those, so
    that it lies in its Box; ``env.unwrapped.last_scan`` is the scan with the infinities (a
    :class:`sim.lidar.Scan`). The range noise is drawn from
    ``numpy.random.default_rng(lidar_seed)``, one stream across episodes, which
    ``reset(seed=s)`` restarts as ``default_rng([lidar_seed, s])``: the same seeds give the same
    observations bit for bit. ``lidar=None`` (the default) is the Box alone.

    ## Rewards
    ``progress_reward_per_m`` per metre of plan length driven, minus ``torque_cost`` times the
    step's integral of tau_left^2 + tau_right^2, minus ``collision_penalty`` at each new contact
    with an obstacle, a wall or a moving body, plus ``goal_bonus`` on reaching the goal.

    ## Termination
    Terminated when the robot stops within the goal tolerance of the last waypoint, or on touching
    an obstacle or a moving body (whoever's fault) when the collision policy is ``stop``.
    Truncated after ``stuck_time_s`` without ``stuck_progress_m`` of progress, or at the time
    limit (``SimConfig.time_limit_s``, by default 60 s plus 3 times the plan's length at top
    speed; the env ends its own episodes, so its id is registered without a step limit of its
    own). ``info["failure"]`` says why a run ended short of the goal (``collision``, ``stuck``,
    ``timeout``, ``plan_incomplete`` when the plan's last waypoint is not the world's goal) and
    is None otherwise.

    ## Rendering
    ``render_mode="rgb_array"``: a top-down image of the scene, the plan and the path driven so
    far. There is no ``"human"`` mode: it is refused with a message naming what to use instead.

    ## Closing
    ``close`` disconnects the env's pybullet client (a second ``close`` does nothing). A
    ``reset`` or ``step`` after it raises ``gymnasium.error.ClosedEnvironmentError`` (gymnasium's
    own error for a closed env) saying so, rather than pybullet's "Not connected to physics
    server"; ``render`` still draws the last state, from a client of its own.

    ## Residual policies
    :class:`PDResidual` wraps the env so that a policy's action is a correction added to the
    PD follower's: a policy that outputs zeros drives the PD follower's run exactly.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        world: World | str | None = None,
        waypoints_m: np.ndarray | list | None = None,
        config: SimConfig | None = None,
        render_mode: str | None = None,
        progress_reward_per_m: float = 1.0,
        torque_cost: float = 1.0,
        collision_penalty: float = 1.0,
        goal_bonus: float = 1.0,
        robot: str | None = None,
        plan=None,
        lidar: str | LidarConfig | None = None,
        lidar_seed: int = 0,
    ):
        if isinstance(world, str):
            world = resolve_world(world)
        self.world = world if world is not None else parse_world(DEFAULT_WORLD_TEXT, "<DiffDriveEnv default>")
        if robot is not None and config is not None:
            raise ValueError("give either robot (a preset name or robot file) or config, not both")
        if robot is not None:
            from iqlsim.sim.robots import resolve_robot

            config = resolve_robot(robot).config()
        self.config = (config or SimConfig()).validate()
        if plan is not None:
            if waypoints_m is not None:
                raise ValueError("give either plan (a plan.json or a PlanResult) or waypoints_m, not both")
            waypoints_m = plan_waypoints_m(plan, self.world)
        if waypoints_m is None:
            waypoints_m = [
                self.world.cell_centre_m(*self.world.start),
                self.world.cell_centre_m(*self.world.goal),
            ]
        self.waypoints_m = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
        if len(self.waypoints_m) < 2:
            raise ValueError("DiffDriveEnv needs at least two waypoints (start and goal)")
        extent_m = np.array([self.world.width, self.world.height]) * self.world.cell_size_m
        outside = ~np.all((self.waypoints_m >= 0.0) & (self.waypoints_m <= extent_m), axis=1)
        if outside.any():
            index = int(np.argmax(outside))
            raise ValueError(
                f"waypoint {index} at {tuple(self.waypoints_m[index].tolist())} m lies outside the world "
                f"{self.world.name}, which spans (0, 0) to {tuple(extent_m.tolist())} m"
            )
        # One rule for the env and the simulator: the path's last point lies in the goal cell.
        self.plan_reaches_goal = path_ends_at_goal(self.world, self.waypoints_m)
        self._suffix_m = suffix_lengths_m(self.waypoints_m)
        # Read at every control step: the rows as Python floats (the same doubles).
        self._waypoint_rows = [tuple(row) for row in self.waypoints_m.tolist()]
        self._suffix_rows = self._suffix_m.tolist()
        self._last_index = len(self.waypoints_m) - 1
        self.time_limit_s = self.config.time_limit_for(float(self._suffix_m[0]))
        if render_mode == "human":
            raise ValueError(HUMAN_RENDER_REFUSAL)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.control_dt_s)}
        self.progress_reward_per_m = progress_reward_per_m
        self.torque_cost = torque_cost
        self.collision_penalty = collision_penalty
        self.goal_bonus = goal_bonus

        #: The LiDAR of the observation's ``scan`` entry (None: no scan).
        self.lidar_config = resolve_lidar(lidar, self.config.robot)
        if isinstance(lidar_seed, bool) or not isinstance(lidar_seed, (int, np.integer)) or lidar_seed < 0:
            raise ValueError(f"lidar_seed {lidar_seed!r}: must be a whole number, 0 or more")
        self.lidar_seed = int(lidar_seed)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._state_space = observation_space(self.config, extent_m, float(self._suffix_m[0]))
        self.observation_space = self._state_space
        self._lidar: Lidar | None = None
        self._lidar_rng = np.random.default_rng(self.lidar_seed)
        #: The last observation's scan as sim.lidar gives it (+inf, -inf kept); None without a LiDAR.
        self.last_scan: Scan | None = None
        if self.lidar_config is not None:
            self.observation_space = spaces.Dict(
                {"state": self._state_space, "scan": scan_space(self.lidar_config)}
            )
        # The bodies a moving_hit's index names; None on a static world (no moving keys in info).
        self._moving_bodies = None if self.world.dynamics.empty else self.world.dynamics.bodies
        self._stepper = Stepper(self.world, self.config)
        #: The world's own frame (``map`` for a ROS import, else ``grid``): where trace.csv and
        #: plan.json put the positions this env observes in the frame ``grid``.
        self.frame: Frame = world_frame(self.world)
        self._path_xy: list[tuple[float, float]] = []
        #: The last observation as measured, before it was clipped to ``observation_space``.
        self.unclipped_observation: np.ndarray | None = None
        self._clipped = False

    # -- gymnasium API --------------------------------------------------------------------
    def __deepcopy__(self, memo=None):
        raise TypeError(
            "a DiffDrive-v0 env owns a pybullet client, which cannot be copied (a copy would drive the "
            "original's robot): make another env with gymnasium.make instead"
        )

    __copy__ = __deepcopy__

    def __reduce_ex__(self, protocol):
        raise TypeError(
            "a DiffDrive-v0 env owns a pybullet client, which cannot be pickled: pickle the arguments that made "
            "it and make the env again (SubprocVecEnv takes a function that makes it)"
        )

    def _refuse_if_closed(self, call: str) -> None:
        if self._stepper.client is None:
            raise gymnasium.error.ClosedEnvironmentError(
                f"{call}() on a closed DiffDrive-v0 env: close() gave its pybullet client back; "
                'make another env (gymnasium.make("iqlsim/DiffDrive-v0", ...)) to drive again'
            )

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._refuse_if_closed("reset")
        # Nothing here is random (the start pose is the plan's); the seed is accepted so that
        # callers can treat this env like any other.
        if options:
            raise ValueError(
                f"DiffDrive-v0 takes no reset options (got {', '.join(map(repr, sorted(options)))}): its start is the "
                "first waypoint; make the env with other waypoints= for another path"
            )
        super().reset(seed=seed)
        start = self.waypoints_m[0]
        measurement = self._stepper.reset(float(start[0]), float(start[1]), start_yaw_rad(self.waypoints_m))
        if self.lidar_config is not None:
            if seed is not None:
                self._lidar_rng = np.random.default_rng([self.lidar_seed, seed])
            # In the scene just rebuilt.
            self._lidar = Lidar(
                self._stepper.client,
                self.lidar_config,
                obstacle_height_m=self.config.obstacle_height_m,
                rng=self._lidar_rng,
            )
        self._index = advance_waypoint(
            1, start[0], start[1], self.waypoints_m, self.config.acceptance_radius_m
        )
        self._path_left = self._left(measurement)
        self._best_path_left = self._path_left
        self._best_time_s = 0.0
        self._was_in_contact = measurement.in_contact or measurement.in_contact_moving
        self._path_xy = [(measurement.state.x_m, measurement.state.y_m)]
        self.last_measurement = measurement
        observation = self._observation(measurement)
        return observation, self._info(measurement, reached_goal=False, failure=None)

    def step(self, action):
        self._refuse_if_closed("step")
        cfg = self.config
        torques = np.asarray(action, dtype=np.float64).reshape(2) * cfg.motor_torque_limit_nm
        before_m = self._path_left
        measurement, new_contact, terminated, truncated, failure, reached_goal = self.advance(
            float(torques[0]), float(torques[1])
        )
        progress = before_m - self._path_left
        torque_square = (measurement.torque_left_nm**2 + measurement.torque_right_nm**2) * cfg.control_dt_s
        reward = (
            self.progress_reward_per_m * progress
            - self.torque_cost * torque_square
            - (self.collision_penalty if new_contact else 0.0)
            + (self.goal_bonus if reached_goal else 0.0)
        )
        observation = self._observation(measurement)
        info = self._info(measurement, reached_goal=reached_goal, failure=failure)
        return observation, float(reward), terminated, truncated, info

    def advance(
        self, torque_left_nm: float, torque_right_nm: float
    ) -> tuple[Measurement, bool, bool, bool, str | None, bool]:
        """One control step with the torques in N m, without an observation, reward or info:
        ``(measurement, new_contact, terminated, truncated, failure, reached_goal)``.

        The physics and the episode's bookkeeping of :meth:`step` (which calls it): the next
        waypoint, the path left (``path_left_m``), the stuck and goal rules. ``sim.runner.simulate``
        drives the PD follower through it directly, where a learning policy needs ``step``.
        """
        cfg = self.config
        measurement = self._stepper.step(torque_left_nm, torque_right_nm)  # saturates them
        state = measurement.state
        self._index = index = advance_waypoint(
            self._index, state.x_m, state.y_m, self._waypoint_rows, cfg.acceptance_radius_m
        )
        # _left, written out: straight to the target, then along the plan (path_left_m's sum).
        target_x_m, target_y_m = self._waypoint_rows[index]
        self._path_left = path_left = (
            math.hypot(target_x_m - state.x_m, target_y_m - state.y_m) + self._suffix_rows[index]
        )
        self._path_xy.append((state.x_m, state.y_m))
        self.last_measurement = measurement

        # A moving body's contact ends a run under "stop" as a wall's does (docs/simulation.md).
        in_contact = measurement.in_contact or measurement.in_contact_moving
        new_contact = in_contact and not self._was_in_contact
        self._was_in_contact = in_contact
        at_end = (
            index == self._last_index
            and self._distance_to_target(measurement) <= cfg.goal_tolerance_m
            and abs(state.v_mps) <= cfg.stop_speed_mps
        )
        if self._best_path_left - path_left >= cfg.stuck_progress_m:
            self._best_path_left, self._best_time_s = path_left, measurement.time_s

        terminated = truncated = False
        failure = None
        if in_contact and cfg.collision_policy == "stop":
            terminated, failure = True, "collision"
        elif at_end:
            terminated = True
            failure = None if self.plan_reaches_goal else "plan_incomplete"
        elif measurement.time_s - self._best_time_s >= cfg.stuck_time_s:
            truncated, failure = True, "stuck"
        elif measurement.time_s >= self.time_limit_s - 1e-9:
            truncated, failure = True, "timeout"
        return measurement, new_contact, terminated, truncated, failure, at_end and failure is None

    def replace_path(self, waypoints_m) -> None:
        """Drive ``waypoints_m`` ((N, 2) metres, frame ``grid``) from here on: a replan
        (:mod:`sim.replan`), whose first waypoint is the centre of the cell it was made from. The
        robot heads for the first of the others it has not reached or passed, as at a reset, so
        the PD follower turns to the new path from where it is, without going back to that
        centre; the path left and the stuck detector start again from the new path. The time
        limit stays the first plan's (docs/replanning.md)."""
        points = np.asarray(waypoints_m, dtype=float).reshape(-1, 2)
        if len(points) < 2 or not np.isfinite(points).all():
            raise ValueError(f"a new path needs at least two finite waypoints, got {len(points)}")
        self.waypoints_m = points
        self.plan_reaches_goal = path_ends_at_goal(self.world, points)
        self._suffix_m = suffix_lengths_m(points)
        self._waypoint_rows = [tuple(row) for row in points.tolist()]
        self._suffix_rows = self._suffix_m.tolist()
        self._last_index = len(points) - 1
        measurement = self.last_measurement
        state = measurement.state
        self._index = advance_waypoint(
            1, state.x_m, state.y_m, self._waypoint_rows, self.config.acceptance_radius_m
        )
        self._path_left = self._best_path_left = self._left(measurement)
        self._best_time_s = measurement.time_s

    def hold_progress(self) -> None:
        """Count this moment as progress for the stuck detector: the replanner is waiting on
        purpose (a walker crossing the way ahead, sim.replan); the time limit still holds."""
        self._best_path_left = self._path_left
        self._best_time_s = self.last_measurement.time_s

    @property
    def path_ahead(self) -> list[tuple[float, float]]:
        """The waypoints still to drive (metres, frame ``grid``): the target and those after it."""
        return self._waypoint_rows[self._index :]

    @property
    def target(self) -> tuple[float, float, bool]:
        """The waypoint to head for (x, y in metres, frame ``grid``) and whether it is the last:
        the observation's ``target_x_m``, ``target_y_m`` and ``target_is_goal``."""
        x_m, y_m = self._waypoint_rows[self._index]
        return x_m, y_m, self._index == self._last_index

    @property
    def path_left_m(self) -> float:
        """The observation's ``path_left_m``: straight to the target, then along the plan."""
        return self._path_left

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from iqlsim.sim.render import top_down_snapshot

        x, y = self._path_xy[-1]
        state = self.last_measurement.state
        return top_down_snapshot(
            self.world, self.config, self.waypoints_m, np.array(self._path_xy), (x, y, state.yaw_rad)
        )

    def close(self):
        self._stepper.close()

    # -- helpers --------------------------------------------------------------------------
    def _distance_to_target(self, measurement: Measurement) -> float:
        tx, ty = self._waypoint_rows[self._index]
        return math.hypot(tx - measurement.state.x_m, ty - measurement.state.y_m)

    def _left(self, measurement: Measurement) -> float:
        return path_left_m(
            self._index, measurement.state.x_m, measurement.state.y_m, self._waypoint_rows, self._suffix_rows
        )

    def _observation(self, measurement: Measurement) -> np.ndarray | dict[str, np.ndarray]:
        s = measurement.state
        target = self.waypoints_m[self._index]
        is_goal = 1.0 if self._index == len(self.waypoints_m) - 1 else 0.0
        observation = np.array(
            [
                s.x_m,
                s.y_m,
                s.yaw_rad,
                s.v_mps,
                s.omega_radps,
                s.wheel_left_radps,
                s.wheel_right_radps,
                target[0],
                target[1],
                self._path_left,
                is_goal,
            ],
            dtype=np.float64,
        )
        self.unclipped_observation = observation
        state_space = self._state_space
        clipped = np.clip(observation, state_space.low, state_space.high)
        self._clipped = not np.array_equal(clipped, observation)
        if self._lidar is None:
            return clipped
        self.last_scan = scan = self._lidar.scan(s.x_m, s.y_m, s.yaw_rad, measurement.time_s)
        return {"state": clipped, "scan": scan_observation(scan)}

    def _info(self, measurement: Measurement, reached_goal: bool, failure: str | None) -> dict:
        info = {
            "time_s": measurement.time_s,
            "torque_left_nm": measurement.torque_left_nm,
            "torque_right_nm": measurement.torque_right_nm,
            "clearance_m": measurement.clearance_m,
            "in_contact": measurement.in_contact,
            "waypoint_index": self._index,
            "reached_goal": reached_goal,
            "failure": failure,
            "observation_clipped": self._clipped,
            # The observation's frame, and the world's own (docs: Observation Space).
            "frame_id": GRID,
            "world_frame": self.frame.to_dict(),  # a new dict each call: a caller may keep or change it
        }
        if self._moving_bodies is not None:
            info["in_contact_moving"] = measurement.in_contact_moving
            info["clearance_moving_m"] = measurement.clearance_moving_m
            info["moving_hit"] = self._moving_hit(measurement)
        return info

    def _moving_hit(self, measurement: Measurement) -> dict | None:
        """The step's first contact with a moving body as ``sim.json`` records a collision."""
        hit = measurement.moving_hit
        if hit is None:
            return None
        body = self._moving_bodies[hit.body]
        return MovingCollision(
            time_s=float(hit.time_s),
            body=body.name,
            kind=body.kind,
            fault=hit.fault,
            approach_mps=float(hit.approach_mps),
            body_speed_mps=float(hit.body_speed_mps),
        ).to_dict()


class PDPolicy:
    """The PD waypoint follower of ``sim.controller`` as a policy: observation in, action out
    (its torques divided by the motor limit, float32, within [-1, 1] as the follower saturates
    them at the limit)."""

    def __init__(self, config: SimConfig):
        self.follower = PDFollower(config)
        self.torque_limit_nm = config.motor_torque_limit_nm

    def reset(self) -> None:
        self.follower.reset()

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        limit = self.torque_limit_nm
        return (self.torques_nm(observation) / limit).astype(np.float32)

    def torques_nm(self, observation: np.ndarray) -> np.ndarray:
        """The follower's wheel torques in N m (float64): the action before scaling and rounding."""
        o = observation
        command = self.follower.command(
            x_m=float(o[OBS["x_m"]]),
            y_m=float(o[OBS["y_m"]]),
            yaw_rad=float(o[OBS["yaw_rad"]]),
            wheel_left_radps=float(o[OBS["wheel_left_radps"]]),
            wheel_right_radps=float(o[OBS["wheel_right_radps"]]),
            target_x_m=float(o[OBS["target_x_m"]]),
            target_y_m=float(o[OBS["target_y_m"]]),
            path_left_m=float(o[OBS["path_left_m"]]),
            target_is_goal=bool(o[OBS["target_is_goal"]] > 0.5),
        )
        return np.array([command.torque_left_nm, command.torque_right_nm], dtype=np.float64)


class PDResidual(gymnasium.Wrapper):
    """DiffDrive-v0 steered by the PD follower plus a learnt correction: residual policy
    learning (Silver et al. 2018, arXiv:1812.06298; Johannink et al. 2019, arXiv:1812.03201).

    The wrapped env's action is the residual, ``Box(-1, 1, (2,), float32)``; the robot receives
    ``PDPolicy(measurement) + residual_scale * residual``, clipped to the motor limit's [-1, 1].
    The PD follower reads the unclipped measurement, as ``sim.runner.simulate`` drives it, once
    per step (it keeps memory between calls), so a zero residual drives the PD follower's run
    exactly: a learner starts from a policy that reaches the goal and has only to learn what
    improves on it. ``pd_action`` is the follower's action for the coming step (a policy may
    observe it: the recipe in ``examples/residual_diffdrive.py`` does). Observations, rewards
    and the episode's end are the env's; ``info["pd_action"]`` and ``info["action"]`` are the
    follower's action of the step and the one sent."""

    def __init__(self, env: gymnasium.Env, residual_scale: float = 0.25):
        super().__init__(env)
        if not 0.0 < residual_scale <= 2.0:
            raise ValueError(f"residual_scale {residual_scale!r}: must be above 0 and at most 2")
        self.residual_scale = float(residual_scale)
        self.pd = PDPolicy(env.unwrapped.config)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        #: The PD follower's action for the coming step; None before the first reset.
        self.pd_action: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        observation, info = self.env.reset(seed=seed, options=options)
        self.pd.reset()
        self.pd_action = self.pd(self.env.unwrapped.unclipped_observation)
        return observation, info

    def step(self, residual):
        if self.pd_action is None:
            raise gymnasium.error.ResetNeeded("PDResidual: call reset() before step()")
        pd_action = self.pd_action
        correction = np.float32(self.residual_scale) * np.asarray(residual, dtype=np.float32).reshape(2)
        action = np.clip(pd_action + correction, -1.0, 1.0).astype(np.float32)
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.pd_action = self.pd(self.env.unwrapped.unclipped_observation)
        return observation, reward, terminated, truncated, {**info, "pd_action": pd_action, "action": action}
