"""SimConfig: every number of the physics check in one typed dataclass (docs/simulation.md).

The robot defaults are a TurtleBot3 Burger (ROBOTIS e-manual figures: about 1 kg, 33 mm wheels,
160 mm track, 0.22 m/s and 2.84 rad/s top speeds, XL430 wheel motors of 1.4 N m stall torque at
11.1 V), which fits a 0.5 m cell with room either side. The command line is generated from the
fields (``iqlsim.options``), so each default is written once, here.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

from iqlsim.sim.errors import SimError

CollisionPolicy = Literal["stop", "continue"]
ChassisShape = Literal["cylinder", "box"]
Renderer = Literal["auto", "tiny", "egl"]


def _opt(default, help_text: str):
    return field(default=default, metadata={"help": help_text})


@dataclass(frozen=True)
class SimConfig:
    """Robot, controller and simulator settings of the pybullet physics check."""

    # --- robot (URDF sizes and masses, TurtleBot3 Burger-like) ---
    robot: str = _opt(
        "default",
        "robot preset (sim/robots): a bundled name or a robot file (a world imported with --robot brings its "
        "own); the options below override it",
    )
    robot_mass_kg: float = _opt(1.0, "total robot mass: chassis plus both wheels plus caster (kg)")
    chassis_shape: ChassisShape = _opt(
        "cylinder",
        "the chassis, the robot's outline against obstacles: a cylinder or a box centred on the axle",
    )
    chassis_radius_m: float = _opt(0.10, "radius of the cylindrical chassis (m)")
    chassis_length_m: float = _opt(0.0, "length of a box chassis, front to back (m; box only)")
    chassis_width_m: float = _opt(0.0, "width of a box chassis, side to side (m; box only)")
    chassis_height_m: float = _opt(0.16, "height of the chassis cylinder (m)")
    chassis_com_back_m: float = _opt(0.02, "centre of mass behind the wheel axle, towards the caster (m)")
    ground_clearance_m: float = _opt(0.01, "gap between the floor and the chassis bottom (m)")
    wheel_radius_m: float = _opt(0.033, "driven wheel radius (m)")
    wheel_width_m: float = _opt(0.018, "driven wheel width (m)")
    wheel_mass_kg: float = _opt(0.05, "mass of each driven wheel (kg)")
    track_width_m: float = _opt(0.16, "distance between the two driven wheels' contact lines (m)")
    caster_radius_m: float = _opt(0.01, "radius of the ball caster (m)")
    caster_back_m: float = _opt(0.08, "caster centre behind the wheel axle (m)")
    caster_mass_kg: float = _opt(0.01, "caster ball mass (kg)")
    wheel_drive_inertia_kgm2: float = _opt(
        1e-3, "drivetrain inertia reflected to each wheel axle, rotor x gear ratio^2 (kg m^2)"
    )
    motor_torque_limit_nm: float = _opt(1.4, "wheel motor torque saturation, XL430 stall torque (N m)")
    wheel_friction: float = _opt(1.0, "lateral (Coulomb) friction coefficient of the rubber wheels")
    caster_friction: float = _opt(0.01, "friction coefficient of the low-friction ball caster")
    floor_friction: float = _opt(1.0, "friction coefficient of the floor (bullet multiplies the pair)")
    obstacle_friction: float = _opt(0.5, "friction coefficient of obstacles and walls")
    obstacle_height_m: float = _opt(0.3, "height of obstacle boxes and border walls (m)")
    # --- controller (pure PD waypoint follower, sim/controller.py) ---
    heading_kp: float = _opt(3.0, "heading PD proportional gain (rad/s per rad of heading error)")
    heading_kd: float = _opt(0.1, "heading PD derivative gain (rad/s per rad/s of heading-error rate)")
    distance_kp: float = _opt(1.0, "distance PD proportional gain (m/s per m of path left)")
    distance_kd: float = _opt(0.05, "distance PD derivative gain (m/s per m/s of path-left rate)")
    wheel_speed_kp: float = _opt(0.03, "wheel speed loop proportional gain (N m per rad/s of error)")
    wheel_speed_ki: float = _opt(0.3, "wheel speed loop integral gain (N m per rad of error)")
    max_speed_mps: float = _opt(0.22, "forward speed limit (m/s)")
    max_omega_radps: float = _opt(2.84, "yaw rate limit (rad/s)")
    max_accel_mps2: float = _opt(0.5, "forward acceleration limit of the command (m/s^2)")
    max_angular_accel_radps2: float = _opt(3.0, "yaw acceleration limit of the command (rad/s^2)")
    acceptance_radius_m: float = _opt(0.1, "switch to the next waypoint within this distance (m)")
    clearance_margin_m: float = _opt(
        0.10,
        "plans keep the robot's centre at least its footprint radius plus this from every obstacle: "
        "room for the follower's tracking error (m; docs/robots.md)",
    )
    goal_tolerance_m: float = _opt(0.05, "the goal counts as reached within this distance of it (m)")
    stop_speed_mps: float = _opt(0.02, "and once the robot is slower than this (m/s)")
    # --- simulator ---
    physics_hz: int = _opt(240, "physics steps per simulated second (fixed time step)")
    control_decimation: int = _opt(8, "physics steps per control step (240/8 = 30 Hz control)")
    solver_iterations: int = _opt(50, "constraint solver iterations per physics step (fixed)")
    time_limit_s: float = _opt(
        0.0,
        "a run ends as 'timeout' after this much simulated time; 0: automatic, 60 s plus 3 times the "
        "planned path's length at --max-speed-mps (s)",
    )
    stuck_time_s: float = _opt(5.0, "a run ends as 'stuck' after this long without progress (s)")
    stuck_progress_m: float = _opt(0.05, "progress along the plan that resets the stuck timer (m)")
    near_obstacle_margin_m: float = _opt(0.2, "clearance below this counts as time near an obstacle (m)")
    collision_policy: CollisionPolicy = _opt(
        "stop", "on contact with an obstacle: 'stop' ends the run as 'collision', 'continue' counts it"
    )
    # --- snapshots and video (sim/render.py) ---
    snapshot_px: int = _opt(640, "width of the snapshot images in pixels")
    renderer: Renderer = _opt(
        "auto",
        "snapshot renderer: tiny (pybullet's CPU TinyRenderer), egl (the GPU plugin), auto (egl where a GPU "
        "device exists and the plugin loads, else tiny)",
    )
    camera_distance_m: float = _opt(1.6, "perspective camera distance from the robot (m)")
    camera_pitch_deg: float = _opt(-35.0, "perspective camera pitch, negative looks down (degrees)")
    camera_yaw_offset_deg: float = _opt(
        -150.0, "perspective camera yaw relative to the robot heading (degrees)"
    )
    video_fps: int = _opt(10, "frames per simulated second of the --video MP4")
    video_px: int = _opt(480, "width of the --video frames in pixels")

    @property
    def physics_dt_s(self) -> float:
        return 1.0 / self.physics_hz

    @property
    def control_dt_s(self) -> float:
        return self.control_decimation / self.physics_hz

    @property
    def footprint_radius_m(self) -> float:
        """The radius of the smallest circle about the axle's midpoint that holds the chassis
        (and so the whole robot, SimConfig.validate checks that): its reach when it turns."""
        if self.chassis_shape == "box":
            return math.hypot(self.chassis_length_m / 2, self.chassis_width_m / 2)
        return self.chassis_radius_m

    @property
    def chassis_mass_kg(self) -> float:
        return self.robot_mass_kg - 2 * self.wheel_mass_kg - self.caster_mass_kg

    def time_limit_for(self, path_length_m: float) -> float:
        """The time limit of a run along a plan of ``path_length_m``: ``time_limit_s``, or if
        that is 0, long enough for any world size (60 s plus 3x the path at top speed)."""
        if self.time_limit_s > 0:
            return self.time_limit_s
        return 60.0 + 3.0 * path_length_m / self.max_speed_mps

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def clearance_needed_m(self) -> float:
        """How far a plan keeps the robot's centre from obstacles: the footprint radius plus the
        margin (:mod:`sim.fit` plans in the configuration space this gives)."""
        return self.footprint_radius_m + self.clearance_margin_m

    def validate(self) -> SimConfig:
        """Raise :class:`SimError` naming the option and the fix for any impossible value."""
        for item in dataclasses.fields(self):
            value = getattr(self, item.name)
            flag = "--" + item.name.replace("_", "-")
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                problem = number_problem(item.name, value)
                if problem:
                    raise SimError(f"{flag} {problem}, got {value!r}")
        if self.chassis_mass_kg <= 0:
            raise SimError(
                f"--robot-mass-kg {self.robot_mass_kg} leaves no mass for the chassis after the wheels and caster "
                f"({2 * self.wheel_mass_kg + self.caster_mass_kg} kg): raise it or lower --wheel-mass-kg"
            )
        # The chassis is the robot's outline against obstacles, so the wheels (seen from
        # above, rectangles of radius x width) and the caster must lie within it.
        wheel_side = self.track_width_m / 2 + self.wheel_width_m / 2
        if self.chassis_shape == "box":
            if self.chassis_length_m <= 0 or self.chassis_width_m <= 0:
                raise SimError(
                    "a box chassis needs --chassis-length-m and --chassis-width-m, both > 0 "
                    f"(got {self.chassis_length_m!r} and {self.chassis_width_m!r})"
                )
            wheels_inside = (
                wheel_side <= self.chassis_width_m / 2 and self.wheel_radius_m <= self.chassis_length_m / 2
            )
            caster_inside = self.caster_back_m + self.caster_radius_m <= self.chassis_length_m / 2
            size = "--chassis-width-m or --chassis-length-m"
        else:
            wheels_inside = math.hypot(self.wheel_radius_m, wheel_side) <= self.chassis_radius_m
            caster_inside = self.caster_back_m + self.caster_radius_m <= self.chassis_radius_m
            size = "--chassis-radius-m"
        if not wheels_inside:
            raise SimError(
                f"--track-width-m {self.track_width_m} with --wheel-radius-m {self.wheel_radius_m} puts the wheels "
                f"outside the chassis: narrow the track or enlarge {size}"
            )
        if not self.caster_radius_m < self.wheel_radius_m:
            raise SimError(
                "--caster-radius-m must be smaller than --wheel-radius-m so the chassis sits on the wheels"
            )
        if not caster_inside:
            raise SimError(f"--caster-back-m puts the caster outside the chassis: lower it or enlarge {size}")
        if not 0 <= self.chassis_com_back_m < self.caster_back_m:
            raise SimError(
                "--chassis-com-back-m must lie between the axle (0) and the caster (--caster-back-m) "
                "or the robot tips over"
            )
        if self.goal_tolerance_m > self.acceptance_radius_m:
            raise SimError("--goal-tolerance-m must not exceed --acceptance-radius-m")
        if self.snapshot_px < 64 or self.video_px < 64:
            raise SimError("--snapshot-px and --video-px must be at least 64 pixels")
        return self


# Parameters where zero is meaningful: no friction, no derivative or integral action, a robot
# whose centre of mass is on the axle. Every other number must be strictly positive.
_MAY_BE_ZERO = {
    "time_limit_s",
    "chassis_length_m",  # (a cylinder has none; validate asks a box for both)
    "chassis_width_m",
    "chassis_com_back_m",
    "heading_kd",
    "distance_kd",
    "wheel_speed_ki",
    "caster_friction",
    "obstacle_friction",
    "near_obstacle_margin_m",
    "clearance_margin_m",
    "stuck_progress_m",
}
_MAY_BE_NEGATIVE = {"camera_pitch_deg", "camera_yaw_offset_deg"}


def number_problem(name: str, value: float) -> str | None:
    """What is wrong with ``value`` for the numeric field ``name`` on its own ("must be > 0"),
    or None: every number must be finite, and positive unless zero or negative values mean
    something for that field (_MAY_BE_ZERO, _MAY_BE_NEGATIVE)."""
    if not math.isfinite(value):
        return "must be a finite number"
    if name not in _MAY_BE_NEGATIVE and (value < 0 or (value == 0 and name not in _MAY_BE_ZERO)):
        return f"must be {'>= 0' if name in _MAY_BE_ZERO else '> 0'}"
    return None
