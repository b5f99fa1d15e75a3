"""SimConfig: every number of the physics check in one typed dataclass (docs/simulation.md).

The robot defaults are a TurtleBot3 Burger (ROBOTIS e-manual figures: about 1 kg, 33 mm wheels,
160 mm track, 0.22 m/s and 2.84 rad/s top speeds, XL430 wheel motors of 1.4 N m stall torque at
11.1 V), which fits a 0.5 m cell with room either side. The command line is generated from the
fields (``iqlsim.options``), so each default is written once, here, and so is each number's
range (``iqlsim.core.bounds.Bound``; docs/simulation.md lists them with their reasons): the options,
robot files, sweep files and :meth:`SimConfig.validate` all check against it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from iqlsim.core.bounds import Bound, field_bound
from iqlsim.core.bounds import option as _opt
from iqlsim.sim.errors import SimError

if TYPE_CHECKING:
    from iqlsim.worlds import World

FIT = "fit"
"""``--cell-size fit``: the world's cells, enlarged to the centimetre as far as the robot needs
(:func:`sim.fit.scaled`)."""

CollisionPolicy = Literal["stop", "continue"]
ChassisShape = Literal["cylinder", "box"]
Renderer = Literal["auto", "tiny", "egl"]


# The ranges, and why each ends where it does (docs/simulation.md's tables repeat them).
MAX_SIMULATED_S = 86_400.0
"""The longest simulated time a run may be given (a day: no world of 256 cells a side needs it)."""
SIM_CELL_SIZE_RANGE_M = (0.01, 20.0)
"""The cells the simulator drives on: at 20 m a 256-cell world is 5 km across, hours of driving
for the bundled robots (0.2 to 1.2 m); below 1 cm bullet's contact margins exceed the cells."""
_SIZE_WHY = "the bundled robots measure 0.01 to 1 m; none this model describes reaches 10 m"
_MASS_WHY = "the bundled robots weigh 0.01 to 50 kg; a tonne is past any this model describes"
_FRICTION_WHY = "real materials are below 2; bullet's contacts misbehave far above"
_GAIN_WHY = "the bundled robots' gains are 0.03 to 130; far above, every step saturates the motors"
_DISTANCE_WHY = "no world of 256 cells needs more"


def _size(zero: bool = False) -> Bound:
    return Bound(0.0, 10.0, _SIZE_WHY, low_open=not zero)


def _mass() -> Bound:
    return Bound(0.0, 1000.0, _MASS_WHY, low_open=True)


def _friction(zero: bool = False) -> Bound:
    return Bound(0.0, 10.0, _FRICTION_WHY, low_open=not zero)


def _gain(zero: bool = False) -> Bound:
    return Bound(0.0, 1e4, _GAIN_WHY, low_open=not zero)


def _whole(low: int, high: int, why: str) -> Bound:
    return Bound(low, high, why, whole=True)


@dataclass(frozen=True)
class SimConfig:
    """Robot, controller and simulator settings of the pybullet physics check."""

    # --- robot (URDF sizes and masses, TurtleBot3 Burger-like) ---
    robot: str = _opt(
        "default",
        "robot preset (sim/robots): a bundled name or a robot file (a world imported with --robot brings its "
        "own); the options below override it",
    )
    robot_mass_kg: float = _opt(1.0, "total robot mass: chassis plus both wheels plus caster (kg)", _mass())
    chassis_shape: ChassisShape = _opt(
        "cylinder",
        "the chassis, the robot's outline against obstacles: a cylinder or a box centred on the axle",
    )
    chassis_radius_m: float = _opt(0.10, "radius of the cylindrical chassis (m)", _size())
    chassis_length_m: float = _opt(
        0.0, "length of a box chassis, front to back (m; box only)", _size(zero=True)
    )
    chassis_width_m: float = _opt(0.0, "width of a box chassis, side to side (m; box only)", _size(zero=True))
    chassis_height_m: float = _opt(0.16, "height of the chassis cylinder (m)", _size())
    chassis_com_back_m: float = _opt(
        0.02, "centre of mass behind the wheel axle, towards the caster (m)", _size(zero=True)
    )
    ground_clearance_m: float = _opt(0.01, "gap between the floor and the chassis bottom (m)", _size())
    wheel_radius_m: float = _opt(0.033, "driven wheel radius (m)", _size())
    wheel_width_m: float = _opt(0.018, "driven wheel width (m)", _size())
    wheel_mass_kg: float = _opt(0.05, "mass of each driven wheel (kg)", _mass())
    track_width_m: float = _opt(0.16, "distance between the two driven wheels' contact lines (m)", _size())
    caster_radius_m: float = _opt(0.01, "radius of the ball caster (m)", _size())
    caster_back_m: float = _opt(0.08, "caster centre behind the wheel axle (m)", _size())
    caster_mass_kg: float = _opt(0.01, "caster ball mass (kg)", _mass())
    wheel_drive_inertia_kgm2: float = _opt(
        1e-3,
        "drivetrain inertia reflected to each wheel axle, rotor x gear ratio^2 (kg m^2)",
        Bound(0.0, 100.0, "the bundled robots' are 0.001 to 0.06 kg m^2", low_open=True),
    )
    motor_torque_limit_nm: float = _opt(
        1.4,
        "wheel motor torque saturation, XL430 stall torque (N m)",
        Bound(0.0, 1e4, "the bundled robots' motors give 1.4 to 28 N m", low_open=True),
    )
    wheel_friction: float = _opt(
        1.0, "lateral (Coulomb) friction coefficient of the rubber wheels", _friction()
    )
    caster_friction: float = _opt(
        0.01, "friction coefficient of the low-friction ball caster", _friction(zero=True)
    )
    floor_friction: float = _opt(
        1.0, "friction coefficient of the floor (bullet multiplies the pair)", _friction()
    )
    obstacle_friction: float = _opt(0.5, "friction coefficient of obstacles and walls", _friction(zero=True))
    obstacle_height_m: float = _opt(
        0.3,
        "height of obstacle boxes and border walls (m)",
        Bound(
            0.0,
            10.0,
            "walls need only be taller than the robot; far taller boxes corrupt the clearance",
            True,
        ),
    )
    # --- controller (pure PD waypoint follower, sim/controller.py) ---
    heading_kp: float = _opt(3.0, "heading PD proportional gain (rad/s per rad of heading error)", _gain())
    heading_kd: float = _opt(
        0.1, "heading PD derivative gain (rad/s per rad/s of heading-error rate)", _gain(zero=True)
    )
    distance_kp: float = _opt(1.0, "distance PD proportional gain (m/s per m of path left)", _gain())
    distance_kd: float = _opt(
        0.05, "distance PD derivative gain (m/s per m/s of path-left rate)", _gain(zero=True)
    )
    wheel_speed_kp: float = _opt(0.03, "wheel speed loop proportional gain (N m per rad/s of error)", _gain())
    wheel_speed_ki: float = _opt(
        0.3, "wheel speed loop integral gain (N m per rad of error)", _gain(zero=True)
    )
    max_speed_mps: float = _opt(
        0.22,
        "forward speed limit (m/s)",
        Bound(0.01, 20.0, "1 cm/s to 20 m/s: the bundled robots drive 0.22 to 2 m/s"),
    )
    max_omega_radps: float = _opt(
        2.84, "yaw rate limit (rad/s)", Bound(0.01, 100.0, "the bundled robots turn at 1.8 to 4 rad/s")
    )
    max_accel_mps2: float = _opt(
        0.5,
        "forward acceleration limit of the command (m/s^2)",
        Bound(0.01, 1000.0, "the bundled robots accelerate at 2.5 to 10 m/s^2"),
    )
    max_angular_accel_radps2: float = _opt(
        3.0,
        "yaw acceleration limit of the command (rad/s^2)",
        Bound(0.01, 1000.0, "the bundled robots' are 3 to 10 rad/s^2"),
    )
    acceptance_radius_m: float = _opt(
        0.1,
        "switch to the next waypoint within this distance (m)",
        Bound(0.0, 10.0, "and at most the world's cell size: a larger radius skips waypoints", True),
    )
    clearance_margin_m: float = _opt(
        0.10,
        "plans keep the robot's centre at least its footprint radius plus this from every obstacle: "
        "room for the follower's tracking error (m; docs/robots.md)",
        _size(zero=True),
    )
    goal_tolerance_m: float = _opt(
        0.05,
        "the goal counts as reached within this distance of it (m)",
        Bound(0.0, 10.0, "at most --acceptance-radius-m", low_open=True),
    )
    stop_speed_mps: float = _opt(
        0.02,
        "and once the robot is slower than this (m/s)",
        Bound(
            0.0,
            20.0,
            "up to 20 m/s, the top of --max-speed-mps's range; at or above the robot's own top speed the "
            "goal counts on arrival",
            low_open=True,
        ),
    )
    # --- simulator ---
    physics_hz: int = _opt(
        240,
        "physics steps per simulated second (fixed time step)",
        _whole(
            60, 10_000, "bullet's contacts need 60 Hz or more; above 10 kHz a run costs hours for no accuracy"
        ),
    )
    control_decimation: int = _opt(
        8,
        "physics steps per control step (240/8 = 30 Hz control)",
        _whole(1, 1000, "and at most --physics-hz: a control step of at most a second"),
    )
    solver_iterations: int = _opt(
        50,
        "constraint solver iterations per physics step (fixed)",
        _whole(1, 1000, "bullet's default is 50; more buys only time"),
    )
    time_limit_s: float = _opt(
        0.0,
        "a run ends as 'timeout' after this much simulated time; 0: automatic, 60 s plus 3 times the "
        "planned path's length at --max-speed-mps (s)",
        Bound(0.0, MAX_SIMULATED_S, "0: automatic; a day of simulated time is more than any world needs"),
    )
    wall_clock_limit_s: float = _opt(
        600.0,
        "a run ends as 'wall_clock' after this much real time, however far its simulated time got (s): "
        "the guard against a run that would take hours",
        Bound(1.0, MAX_SIMULATED_S, "a second to a day of real time"),
    )
    stuck_time_s: float = _opt(
        5.0,
        "a run ends as 'stuck' after this long without progress (s)",
        Bound(0.0, MAX_SIMULATED_S, "at most a day, the longest run", low_open=True),
    )
    stuck_progress_m: float = _opt(
        0.05, "progress along the plan that resets the stuck timer (m)", Bound(0.0, 1000.0, _DISTANCE_WHY)
    )
    near_obstacle_margin_m: float = _opt(
        0.2, "clearance below this counts as time near an obstacle (m)", Bound(0.0, 1000.0, _DISTANCE_WHY)
    )
    collision_policy: CollisionPolicy = _opt(
        "stop", "on contact with an obstacle: 'stop' ends the run as 'collision', 'continue' counts it"
    )
    # --- snapshots and video (sim/render.py) ---
    snapshot_px: int = _opt(
        640,
        "width of the snapshot images in pixels",
        _whole(64, 4096, "a 4096 px picture is 48 MB; pybullet's renderer aborts far above"),
    )
    renderer: Renderer = _opt(
        "auto",
        "snapshot renderer: tiny (pybullet's CPU TinyRenderer), egl (the GPU plugin), auto (egl where a GPU "
        "device exists and the plugin loads, else tiny)",
    )
    camera_distance_m: float = _opt(
        1.6,
        "closest the perspective camera comes to the run it frames; farther back when the path needs it (m)",
        Bound(0.0, 1000.0, "a world of 256 cells of 20 m fits in view from 1 km", low_open=True),
    )
    camera_pitch_deg: float = _opt(
        -35.0,
        "perspective camera pitch, negative looks down (degrees)",
        Bound(
            -90.0,
            -1.0,
            "straight down to just above the horizon: at 0 and above the camera is on or under the floor",
        ),
    )
    camera_yaw_offset_deg: float = _opt(
        -150.0,
        "perspective camera yaw relative to the robot heading (degrees)",
        Bound(-360.0, 360.0, "one turn either way"),
    )
    video_fps: int = _opt(
        10,
        "frames per simulated second of the --video MP4",
        _whole(1, 60, "players show at most 60; the frames come from the 30 Hz control steps"),
    )
    video_px: int = _opt(
        480,
        "width of the --video frames in pixels",
        _whole(64, 4096, "a 4096 px frame is 48 MB; pybullet's renderer aborts far above"),
    )

    @classmethod
    def field_range(cls, name: str) -> Bound:
        """The range field ``name`` declares (for an option defined apart from the dataclass)."""
        return _BOUNDS[name]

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
        that is 0, long enough for any world size (60 s plus 3x the path at top speed), but
        never more than :data:`MAX_SIMULATED_S`."""
        if self.time_limit_s > 0:
            return self.time_limit_s
        return min(60.0 + 3.0 * path_length_m / self.max_speed_mps, MAX_SIMULATED_S)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def clearance_needed_m(self) -> float:
        """How far a plan keeps the robot's centre from obstacles: the footprint radius plus the
        margin (:mod:`sim.fit` plans in the configuration space this gives)."""
        return self.footprint_radius_m + self.clearance_margin_m

    def validate(self) -> SimConfig:
        """Raise :class:`SimError` naming the option and the fix for any impossible value: a
        number outside its field's range (``iqlsim.core.bounds``), or values that cannot go together."""
        for item in dataclasses.fields(self):
            bound = field_bound(item)
            if bound is not None:
                refusal = bound.message("--" + item.name.replace("_", "-"), getattr(self, item.name))
                if refusal:
                    raise SimError(refusal)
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
        if self.control_decimation > self.physics_hz:
            raise SimError(
                f"--control-decimation {self.control_decimation} is more than --physics-hz {self.physics_hz}: "
                "a control step of more than a second; lower it"
            )
        return self

    def check_world(self, world: World) -> SimConfig:
        """Raise :class:`SimError` if this robot cannot be simulated on ``world``: cells outside
        :data:`SIM_CELL_SIZE_RANGE_M`, or an acceptance radius larger than a cell (the follower
        would skip waypoints, and take the goal as reached before it drove)."""
        low, high = SIM_CELL_SIZE_RANGE_M
        cells = world.cell_size_m
        if not low <= cells <= high:
            across = max(world.width, world.height) * cells
            raise SimError(
                f"{world.source or world.name}: cells of {cells:g} m ({across:g} m across) are outside what "
                f"the simulator drives, {low:g} to {high:g} m (bullet's contacts and hours of driving set the "
                f"range): scale the grid with --cell-size M, or import the map at another --cell-size"
            )
        if self.acceptance_radius_m > cells:
            raise SimError(
                f"--acceptance-radius-m {self.acceptance_radius_m!r}: must be at most the cell size of "
                f"{world.name}, {cells:g} m (a larger radius skips waypoints)"
            )
        return self


_BOUNDS = {item.name: field_bound(item) for item in dataclasses.fields(SimConfig) if field_bound(item)}


def number_problem(name: str, value: float) -> str | None:
    """What is wrong with ``value`` for the numeric field ``name`` on its own ("must be in
    (0, 10] (why)"), or None: the range its field declares (robot files check with this)."""
    bound = _BOUNDS.get(name)
    return None if bound is None else bound.problem(value)
