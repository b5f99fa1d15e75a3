"""A simulated 2D LiDAR: every beam of a scan in one pybullet ``rayTestBatch``, with seeded noise.

The scan follows ``sensor_msgs/LaserScan`` (and REP 117 for the values that are not a range):

* beam ``i`` points at ``angle_min + i * angle_increment`` from the sensor's heading,
  counter-clockwise seen from above (z up), so the ranges run counter-clockwise from
  ``angle_min``; a scan of less than a full turn spans ``-fov / 2 .. +fov / 2`` in ``beams``
  steps (its ends included: 541 beams over 270 degrees are 0.5 degrees apart, as the SICK LMS111
  reports them), a full turn ``beams`` steps of ``360 / beams`` degrees (the last beam one step
  short of the first, as the LDS-01 reports them);
* a range is in ``[range_min, range_max]``; ``+inf`` when nothing is within ``range_max``
  (no return), ``-inf`` when the nearest surface is closer than ``range_min`` (REP 117: "too
  close"). The rays are cast from the sensor itself, not from ``range_min``, so that a surface
  inside the blind zone is reported as too close rather than seen through.

The rays leave from the sensor's mount point on the robot (:class:`LidarConfig`'s mount fields,
in the robot's frame about the axle midpoint) at the pose the caller gives, level with the
floor: a 2D LiDAR on a planar robot. They never meet the robot's own body: the batch's collision
mask leaves out the robot's, its wheels' and the floor's collision groups
(:func:`ray_mask`), so the chassis a sensor sits inside or behind is invisible to it (tested).
The scan is taken at one instant (a spinning LiDAR's motion during a turn is not modelled).

Noise: Gaussian, sd ``noise_sd_m``, drawn from the numpy ``Generator`` the Lidar was given (one
value per beam at every scan, hit or not, so a scan's noise never depends on what other beams
hit), added to the ranges that hit and clipped to ``[range_min, range_max]``. The same seed and
the same poses give the same scans, bit for bit.

Presets (:data:`SENSORS`) are the real sensors' figures with their sources (docs/robots.md);
each bundled robot has one (:data:`ROBOT_SENSORS`, keyed by robot name: the robot files stay
flat SimConfig fields).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from iqlsim.core.bounds import Bound, field_bound
from iqlsim.core.bounds import option as _opt
from iqlsim.sim.errors import SimError

#: pybullet 3.2.7's ``rayTestBatch`` returns no result at all for 16,384 rays or more
#: (measured: 16,383 rays give 16,383 results, 16,384 give none), and a scan is one batch.
MAX_BEAMS = 16_383
#: When the sensor sits at or above the tops of the scene's boxes, the scan plane is cast at this
#: fraction of their height instead (see :func:`scan_height_m`).
BELOW_TOP_FRACTION = 0.5


def ray_mask() -> int:
    """The rays' collision mask: every group but the robot's chassis and caster, its wheels and
    the floor (:mod:`sim.scene`), so obstacles, walls and whatever else a scene adds (moving
    obstacles) stop them. A function, so that the configuration and the presets load without
    pybullet (a command's options can be built from :class:`LidarConfig` cheaply)."""
    from iqlsim.sim.scene import FLOOR_GROUP, ROBOT_GROUP, WHEEL_GROUP

    return ~(ROBOT_GROUP | WHEEL_GROUP | FLOOR_GROUP)


class LidarError(SimError):
    """A LiDAR configuration that cannot be used; the message names the field and the fix."""


_MOUNT_WHY = "the bundled robots' sensors sit within 0.3 m of the axle; none this model describes is 10 m off"


@dataclass(frozen=True)
class LidarConfig:
    """A 2D LiDAR: its beams, range, rate, noise and where it sits on the robot.

    The defaults are the TurtleBot3's LDS-01 as ROBOTIS's own Gazebo model of the Burger
    describes it, where the Burger carries it (:data:`SENSORS` ``lds01``)."""

    model: str = _opt("lds01", "the sensor this configuration describes (a name for the records)")
    beams: int = _opt(
        360,
        "beams per scan",
        Bound(1, MAX_BEAMS, "pybullet's one ray batch returns nothing from 16,384 rays", whole=True),
    )
    fov_deg: float = _opt(
        360.0,
        "field of view (degrees; 360 a full turn)",
        Bound(0.0, 360.0, "a 2D LiDAR sees at most a full turn", low_open=True),
    )
    range_min_m: float = _opt(
        0.12,
        "nearest range measured; nearer surfaces read -inf (m)",
        Bound(0.0, 100.0, "and below range_max_m"),
    )
    range_max_m: float = _opt(
        3.5,
        "farthest range measured; no return within it reads +inf (m)",
        Bound(0.0, 100.0, "the presets reach 3.5 to 30 m; long-range 2D scanners about 80 m", low_open=True),
    )
    rate_hz: float = _opt(
        5.0,
        "scans per second",
        Bound(0.1, 100.0, "the presets scan at 5 to 50 Hz; 2D scanners sold scan at up to 100 Hz"),
    )
    noise_sd_m: float = _opt(
        0.01,
        "standard deviation of the Gaussian range noise (m; 0: exact ranges)",
        Bound(0.0, 1.0, "the presets' are 1 to 12 mm; a metre of noise is no range finder"),
    )
    mount_x_m: float = _opt(
        -0.032,
        "sensor ahead of the wheel axle's midpoint (m; negative: behind)",
        Bound(-10.0, 10.0, _MOUNT_WHY),
    )
    mount_y_m: float = _opt(
        0.0, "sensor left of the wheel axle's midpoint (m; negative: right)", Bound(-10.0, 10.0, _MOUNT_WHY)
    )
    mount_height_m: float = _opt(
        0.182,
        "height of the scan plane above the floor (m)",
        Bound(0.0, 10.0, "the bundled robots' sensors sit 0.13 to 0.45 m up", low_open=True),
    )

    def validate(self) -> LidarConfig:
        """``self`` if every field is in its range and they agree; else :class:`LidarError`."""
        for item in dataclasses.fields(self):
            bound = field_bound(item)
            if bound is not None:
                message = bound.message(item.name, getattr(self, item.name))
                if message:
                    raise LidarError(f"lidar {message}")
        if not self.range_min_m < self.range_max_m:
            raise LidarError(
                f"lidar range_min_m {self.range_min_m!r} must be below range_max_m {self.range_max_m!r} "
                "(lower range_min_m)"
            )
        return self

    @property
    def full_turn(self) -> bool:
        return self.fov_deg == 360.0

    @property
    def angle_min_rad(self) -> float:
        """The first beam's angle from the sensor's heading (LaserScan's ``angle_min``)."""
        return -math.radians(self.fov_deg) / 2

    @property
    def angle_increment_rad(self) -> float:
        """Counter-clockwise step between beams (LaserScan's ``angle_increment``; 0 for one beam)."""
        fov = math.radians(self.fov_deg)
        if self.full_turn:
            return fov / self.beams
        return fov / (self.beams - 1) if self.beams > 1 else 0.0

    @property
    def angle_max_rad(self) -> float:
        """The last beam's angle (LaserScan's ``angle_max``)."""
        return self.angle_min_rad + (self.beams - 1) * self.angle_increment_rad

    def angles_rad(self) -> np.ndarray:
        """Each beam's angle from the sensor's heading, counter-clockwise from ``angle_min``."""
        return self.angle_min_rad + np.arange(self.beams) * self.angle_increment_rad

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


# The sensors' figures and where they come from (docs/robots.md, "Sensors", has the sources
# in full and why each robot has the one it has).
SENSORS: dict[str, LidarConfig] = {
    # ROBOTIS turtlebot3_simulations, turtlebot3_gazebo/models/turtlebot3_burger/model.sdf: 360
    # samples, 0-6.28 rad, 0.12-3.5 m, 5 Hz, Gaussian noise sd 0.01. Mounted as on the Burger:
    # turtlebot3_description's turtlebot3_burger.urdf puts base_scan 0.032 m behind the axle and
    # 0.172 m above base_link, itself 0.010 m above the floor (the Gazebo model says 0.171 m
    # above the floor; the description package is the robot's). The Waffle Pi's: robot presets.
    "lds01": LidarConfig("lds01", 360, 360.0, 0.12, 3.5, 5.0, 0.01, -0.032, 0.0, 0.182),
    # ROBOTIS e-Manual, LDS-02 (TurtleBot3s since 2022): 160-8,000 mm, 360 degrees, 1 degree,
    # "5 Hz or above", +-10 mm (160-300 mm), +-3.0 % (300-6,000 mm). The noise keeps the
    # LDS-01 model's 0.01 m sd: the 3 % is a bound, not a standard deviation.
    "lds02": LidarConfig("lds02", 360, 360.0, 0.16, 8.0, 5.0, 0.01, -0.032, 0.0, 0.182),
    # SICK LMS111-10100 datasheet: 270 degrees, 0.5 (or 0.25) degree, 25 or 50 Hz, 0.5-20 m,
    # statistical error 12 mm (1 sigma). Clearpath's default 2D LiDAR for Jackal (jackal_description
    # accessories.urdf.xacro: JACKAL_LASER_MODEL lms1xx by default) and one of Husky's.
    "lms111": LidarConfig("lms111", 541, 270.0, 0.5, 20.0, 50.0, 0.012, 0.12, 0.0, 0.40),
    # Hokuyo UST-10LX: 270 degrees at 0.25 degree (1,081 steps), 0.06-10 m, 40 Hz (25 ms).
    "ust10lx": LidarConfig("ust10lx", 1081, 270.0, 0.06, 10.0, 40.0, 0.01, 0.12, 0.0, 0.40),
    # Hokuyo UTM-30LX (SCIP 2.0 specification: 1,440 steps a turn, steps 0-1,080 measured, so
    # 1,081 beams over 270 degrees); 0.1-30 m, 25 ms a scan (40 Hz), about 10 mm.
    "utm30lx": LidarConfig("utm30lx", 1081, 270.0, 0.1, 30.0, 40.0, 0.01, 0.26, 0.0, 0.45),
}

#: Each bundled robot's sensor (by robot name; a robot not listed gets ``lds01``, the default).
#: Mount points: the TurtleBot3s' from ROBOTIS's description URDFs; Jackal's LMS111 on its front
#: mount and Husky's on its top plate are estimates (docs/robots.md).
ROBOT_SENSORS: dict[str, LidarConfig] = {
    "default": SENSORS["lds01"],
    "burger": SENSORS["lds01"],
    # turtlebot3_description's turtlebot3_waffle_pi.urdf: base_scan at (-0.064, 0, 0.122) from
    # base_link, 0.010 m above the floor; the wheels' axle at base_link's x = 0.
    "waffle_pi": dataclasses.replace(SENSORS["lds01"], mount_x_m=-0.064, mount_height_m=0.132),
    "jackal": SENSORS["lms111"],
    "husky": dataclasses.replace(SENSORS["lms111"], mount_x_m=0.26, mount_height_m=0.45),
}
DEFAULT_SENSOR = "lds01"


def lidar_for_robot(robot: str) -> LidarConfig:
    """The preset LiDAR of the robot named ``robot`` (``lds01`` for one without a preset)."""
    return ROBOT_SENSORS.get(robot, SENSORS[DEFAULT_SENSOR])


def resolve_sensor(name: str) -> LidarConfig:
    """A sensor preset by name (:data:`SENSORS`); :class:`LidarError` naming the choices."""
    if name not in SENSORS:
        raise LidarError(f"lidar {name[:60]!r}: no such sensor (one of: {', '.join(SENSORS)})")
    return SENSORS[name]


def scan_height_m(config: LidarConfig, obstacle_height_m: float) -> float:
    """Where the scan plane is cast: the mount height if it is below the tops of the scene's boxes,
    else half their height. A grid world's obstacles stand for walls of any height; the boxes are
    ``obstacle_height_m`` tall only because the physics needs a size, and a sensor above them
    (Husky's, at 0.45 m, over the default 0.3 m boxes) would otherwise see over every wall."""
    if config.mount_height_m < obstacle_height_m:
        return config.mount_height_m
    return BELOW_TOP_FRACTION * obstacle_height_m


@dataclass(frozen=True, eq=False)
class Scan:
    """One scan, as ``sensor_msgs/LaserScan`` holds it, with where it was taken (world frame)."""

    time_s: float
    #: The sensor's position (x, y) and heading in the world's frame when it scanned.
    origin_m: tuple[float, float]
    yaw_rad: float
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    #: One per beam, counter-clockwise from ``angle_min``: a range, +inf (no return), -inf (too close).
    ranges_m: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """Which beams returned a range."""
        return np.isfinite(self.ranges_m)

    def directions(self) -> np.ndarray:
        """Each beam's unit direction (x, y) in the world's frame."""
        angles = self.yaw_rad + self.angle_min_rad + np.arange(len(self.ranges_m)) * self.angle_increment_rad
        return np.column_stack([np.cos(angles), np.sin(angles)])

    def points_m(self) -> np.ndarray:
        """Each beam's hit point (x, y) in the world's frame; NaN where it returned no range."""
        ranges = np.where(self.hit, self.ranges_m, np.nan)
        return np.asarray(self.origin_m) + ranges[:, None] * self.directions()

    def beam_ends_m(self) -> np.ndarray:
        """Where each beam's free space ends: its hit point, ``range_max`` along it for no return,
        the sensor itself for too close (what an occupancy belief folds in, with :attr:`hit`)."""
        reach = np.where(self.hit, self.ranges_m, np.where(self.ranges_m > 0, self.range_max_m, 0.0))
        return np.asarray(self.origin_m) + reach[:, None] * self.directions()

    def laser_scan_fields(self, period_s: float) -> dict:
        """The fields of a ``sensor_msgs/LaserScan`` (header aside) for this scan: the bag
        exporter's message, taken at one instant (``time_increment`` 0)."""
        return {
            "angle_min": self.angle_min_rad,
            "angle_max": self.angle_min_rad + (len(self.ranges_m) - 1) * self.angle_increment_rad,
            "angle_increment": self.angle_increment_rad,
            "time_increment": 0.0,
            "scan_time": period_s,
            "range_min": self.range_min_m,
            "range_max": self.range_max_m,
            "ranges": self.ranges_m.astype(np.float32),
            "intensities": np.zeros(0, dtype=np.float32),
        }


class Lidar:
    """A LiDAR in a pybullet client: :meth:`scan` casts one scan from a pose, :meth:`due` says
    when the next one is due at the sensor's rate.

    ``obstacle_height_m`` is the scene's box height (:func:`scan_height_m`); ``rng`` the run's
    generator for the noise (needed when ``config.noise_sd_m`` is above 0).
    """

    def __init__(
        self,
        client,
        config: LidarConfig,
        *,
        obstacle_height_m: float,
        rng: np.random.Generator | None = None,
    ):
        self.config = config.validate()
        if config.noise_sd_m > 0 and rng is None:
            raise LidarError("a noisy LiDAR needs the run's numpy Generator (rng=...), or noise_sd_m 0")
        self._rng = rng
        self._client_id = client._client
        from iqlsim.sim.bullet import pybullet

        self._ray_test_batch = pybullet.rayTestBatch
        self._mask = ray_mask()
        self.height_m = scan_height_m(config, obstacle_height_m)
        angles = config.angles_rad()
        self._cos, self._sin = np.cos(angles), np.sin(angles)
        self._from = np.empty((config.beams, 3))
        self._to = np.empty((config.beams, 3))
        self._from[:, 2] = self._to[:, 2] = self.height_m
        self._next_scan = 0  # the index of the next scan due: scan k is due at k / rate_hz

    def sensor_pose(self, x_m: float, y_m: float, yaw_rad: float) -> tuple[float, float]:
        """The sensor's position in the world for the robot's base pose (axle midpoint, yaw)."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        mx, my = self.config.mount_x_m, self.config.mount_y_m
        return x_m + c * mx - s * my, y_m + s * mx + c * my

    def due(self, time_s: float) -> bool:
        """True once per scan period: at the first call at or after each ``k / rate_hz`` (a caller
        at 30 Hz with a 5 Hz sensor gets every sixth step; with a 50 Hz sensor, every step)."""
        # A nanosecond of slack: k / rate and the caller's k' * dt may round apart.
        if time_s + 1e-9 < self._next_scan / self.config.rate_hz:
            return False
        self._next_scan = math.floor(time_s * self.config.rate_hz + 1e-9) + 1
        return True

    def cast(self, x_m: float, y_m: float, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
        """The bare rays from the robot's pose: (hit fraction of ``range_max`` per beam, 1 for
        no hit; the body id each hit, -1 for none), one ``rayTestBatch``."""
        sx, sy = self.sensor_pose(x_m, y_m, yaw_rad)
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        reach = self.config.range_max_m
        # The beams' directions turned by the yaw (cos(a + yaw), sin(a + yaw)), written out.
        dx = self._cos * c - self._sin * s
        dy = self._sin * c + self._cos * s
        self._from[:, 0], self._from[:, 1] = sx, sy
        self._to[:, 0] = sx + reach * dx
        self._to[:, 1] = sy + reach * dy
        results = self._ray_test_batch(
            self._from, self._to, collisionFilterMask=self._mask, physicsClientId=self._client_id
        )
        if len(results) != self.config.beams:
            raise LidarError(f"pybullet returned {len(results)} rays for {self.config.beams} beams")
        fractions = np.fromiter((r[2] for r in results), dtype=np.float64, count=self.config.beams)
        bodies = np.fromiter((r[0] for r in results), dtype=np.int64, count=self.config.beams)
        return fractions, bodies

    def scan(self, x_m: float, y_m: float, yaw_rad: float, time_s: float = 0.0) -> Scan:
        """One scan from the robot's base pose (axle midpoint and yaw, world frame)."""
        config = self.config
        fractions, bodies = self.cast(x_m, y_m, yaw_rad)
        hit = bodies >= 0
        ranges = np.where(hit, fractions * config.range_max_m, np.inf)
        too_close = hit & (ranges < config.range_min_m)
        if config.noise_sd_m > 0:
            noise = config.noise_sd_m * self._rng.standard_normal(config.beams)
            noisy = np.clip(ranges + noise, config.range_min_m, config.range_max_m)
            ranges = np.where(hit, noisy, ranges)
        ranges[too_close] = -np.inf
        return Scan(
            time_s=float(time_s),
            origin_m=self.sensor_pose(x_m, y_m, yaw_rad),
            yaw_rad=float(yaw_rad),
            angle_min_rad=config.angle_min_rad,
            angle_increment_rad=config.angle_increment_rad,
            range_min_m=config.range_min_m,
            range_max_m=config.range_max_m,
            ranges_m=ranges,
        )
