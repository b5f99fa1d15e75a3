"""A driven run as a rosbag2 (MCAP or sqlite3 storage) that RViz and Foxglove replay with their stock displays.

What the bag holds, every topic in standard messages (docs/ros.md has the table and why):

- ``/map`` (nav_msgs/OccupancyGrid, transient local): the world as the robot planned on it, at
  the world's cells, its origin the grid corner's pose in the frame (for a ROS import the map's
  own origin moved by any crop); 100 occupied, 0 free, as nav2's map_server publishes;
- ``/global_costmap/costmap`` (nav_msgs/OccupancyGrid, transient local): the same grid with the
  cells the robot's size closes (its centre nearer than footprint radius plus margin to an
  obstacle: :func:`worlds.cspace.inflate`, the grid ``simulate`` checks a plan against) at 99,
  nav2's "inscribed" value, and the obstacles at 100, "lethal";
- ``/plan`` (nav_msgs/Path, transient local): the waypoints driven, each facing the next;
- ``/odom`` (nav_msgs/Odometry), ``/tf`` (map -> odom -> base_footprint), ``/joint_states``
  (sensor_msgs/JointState), ``/clearance`` (std_msgs/Float64) and ``/footprint``
  (geometry_msgs/PolygonStamped), one message per trace row;
- ``/tf_static`` (transient local): base_footprint -> base_link, as the TurtleBot3 description's
  fixed ``base_joint``, so that a ``robot_state_publisher`` beside ``ros2 bag play`` gives
  base_link no second parent; in a run with sensing also base_link -> base_scan, the LiDAR's
  mount point (the description's ``scan_joint``).

A run with sensing (``run --replan none|replan``) adds ``/scan`` (sensor_msgs/LaserScan in
``base_scan``, one message per row of scans.npy, at its time) and ``/replans``
(visualization_msgs/MarkerArray: where the robot was at each replan of sim.json's
``sensing.replans`` and how it ended); a world with moving or unknown bodies adds
``/moving_obstacles`` (visualization_msgs/MarkerArray: each body's box or cylinder at each
trace row, deleted while it is not there) and ``/clearance_moving`` (std_msgs/Float64: trace.csv's
column). A static run without sensing holds none of the four, and is the bag it was before them.

Every stamp is the run's simulated time (trace.csv's ``t``: 0 at the start), never the wall
clock, and the messages are made from trace.csv's own numbers, so the same run gives the same
bag, byte for byte (the bag names the rosbags version that wrote it: the bytes are the same
for the same version).

This module needs the optional ``ros`` extra (``pip install "iqlsim[ros]"``: the pure-Python
``rosbags`` library, which serialises the ROS 2 messages and writes both storages); no ROS
installation is needed. It is imported only when a bag is asked for.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iqlsim.sim.config import SimConfig
from iqlsim.sim.errors import SimError
from iqlsim.sim.lidar import LidarConfig, Scan
from iqlsim.sim.trace import MOVING_COLUMNS, TRACE_COLUMNS
from iqlsim.worlds.cspace import inflate
from iqlsim.worlds.dynamics import CYLINDER
from iqlsim.worlds.frames import Frame
from iqlsim.worlds.world import World

INSTALL_HINT = 'pip install "iqlsim[ros]"'
"""What a user without the ``ros`` extra is told to run."""

STORAGES = ("mcap", "sqlite3")
DISTROS = {"jazzy": 9, "humble": 8}
"""The ROS 2 distribution a bag is written for, and the rosbag2 metadata version that gives:
Jazzy's own 9 (QoS profiles as YAML mappings, policies by name); for Humble 8, the newest
whose QoS profiles are one YAML string with the policies as numbers, which is what Humble's
reader parses (it writes 5; 6 to 8 add fields it does not read). The message definitions and
their type hashes come from that distribution's type store."""

MAP_FRAME, ODOM_FRAME, BASE_FRAME, FOOTPRINT_FRAME = "map", "odom", "base_link", "base_footprint"
SCAN_FRAME = "base_scan"
"""The LiDAR's frame, by TurtleBot3's name (turtlebot3_description: ``scan_joint``, base_link -> base_scan)."""
WHEEL_JOINTS = ("wheel_left_joint", "wheel_right_joint")
"""The TurtleBot3 description's names for the two driven wheels' joints."""
CIRCLE_POINTS = 16
"""Points of a round footprint's polygon: as nav2 makes one from ``robot_radius``."""
OCCUPIED, INSCRIBED, FREE = 100, 99, 0
"""OccupancyGrid values: nav2's map_server writes 100 and 0 (and -1 for unknown, which a world
has none of: the importer counts unknown space as occupied, as the planner does); its costmap
publishes lethal as 100 and inscribed as 99."""

TOPICS = (
    ("/map", "nav_msgs/msg/OccupancyGrid"),
    ("/global_costmap/costmap", "nav_msgs/msg/OccupancyGrid"),
    ("/plan", "nav_msgs/msg/Path"),
    ("/tf_static", "tf2_msgs/msg/TFMessage"),
    ("/tf", "tf2_msgs/msg/TFMessage"),
    ("/odom", "nav_msgs/msg/Odometry"),
    ("/joint_states", "sensor_msgs/msg/JointState"),
    ("/clearance", "std_msgs/msg/Float64"),
    ("/footprint", "geometry_msgs/msg/PolygonStamped"),
    ("/scan", "sensor_msgs/msg/LaserScan"),
    ("/replans", "visualization_msgs/msg/MarkerArray"),
    ("/moving_obstacles", "visualization_msgs/msg/MarkerArray"),
    ("/clearance_moving", "std_msgs/msg/Float64"),
)
"""Every topic a bag may hold and its type, in the order the connections are written: the first
nine in every bag, :data:`SENSING_TOPICS` in a run with sensing, :data:`MOVING_TOPICS` in a
world with moving bodies (:func:`bag_topics`). Added at the end, so that a bag without them has
the connections, and the bytes, it had before they were added."""
SENSING_TOPICS = ("/scan", "/replans")
MOVING_TOPICS = ("/moving_obstacles", "/clearance_moving")
LATCHED = ("/map", "/global_costmap/costmap", "/plan", "/tf_static")
"""The topics written once, at t = 0, offered transient local so that a late subscriber
(RViz started after ``ros2 bag play``) still gets them: as map_server offers /map and tf2's
static broadcaster /tf_static (reliable, keep last 1)."""
TF_DEPTH = 100
"""tf2's dynamic broadcaster's history depth."""
DEFAULT_DEPTH = 10
"""rclcpp's default history depth, for every other topic."""


class BagUnavailable(SimError):
    """The ``ros`` extra is not installed."""


@dataclass(frozen=True, eq=False)
class TraceRows:
    """trace.csv's columns as read (positions and headings in ``frame_id``), one entry a row."""

    columns: dict[str, np.ndarray]
    frame_id: str

    def __len__(self) -> int:
        return len(self.columns["t"])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]


@dataclass(frozen=True, eq=False)
class BagRun:
    """Everything a bag is made of: the world at the cells driven, its output frame, the
    waypoints in that frame, the robot driven and its trace."""

    world: World
    frame: Frame
    waypoints_m: np.ndarray
    config: SimConfig
    trace: TraceRows
    about: dict[str, str]
    """What the bag's ``custom_data`` records (the run folder, the world, the frame)."""
    sensing: SensingRows | None = None
    """A run with sensing's scans and replans (None: a run without the LiDAR)."""


@dataclass(frozen=True)
class ReplanMark:
    """One replan of sim.json's ``sensing.replans`` as the bag shows it: when, where the robot
    was (in the frame of the positions it is given in) and how it ended (``replanned``,
    ``no_path``, ``goal_blocked``, ``start_blocked``)."""

    t_s: float
    x_m: float
    y_m: float
    outcome: str


@dataclass(frozen=True, eq=False)
class SensingRows:
    """A run's sensing as read: its LiDAR (sim.json's ``sensing.lidar``), every scan (scans.npy:
    the times [N] and the ranges [N, beams], +inf no return, -inf too close) and the replans."""

    lidar: LidarConfig
    scan_times_s: np.ndarray
    scan_ranges_m: np.ndarray
    replans: tuple[ReplanMark, ...]
    mode: str
    """sim.json's ``sensing.config.replan``: ``none`` or ``replan``."""

    def in_frame(self, frame: Frame) -> SensingRows:
        """The same with the replans' positions (read in the grid's frame) in ``frame``."""
        if not self.replans:
            return self
        points = frame.points_out([[mark.x_m, mark.y_m] for mark in self.replans])
        marks = tuple(
            ReplanMark(mark.t_s, float(x), float(y), mark.outcome)
            for mark, (x, y) in zip(self.replans, points, strict=True)
        )
        return SensingRows(self.lidar, self.scan_times_s, self.scan_ranges_m, marks, self.mode)


def parse_trace_csv(text: str, source: str) -> TraceRows:
    """trace.csv as :class:`TraceRows`; anything but the file ``simulate`` writes (another
    header, a short row, a value that is not a finite number, time not increasing, two frames)
    is a :class:`SimError` naming the file and line."""
    lines = text.splitlines()
    header = ",".join((*TRACE_COLUMNS, "frame_id"))
    # A world with moving bodies adds their clearance before frame_id (sim.trace.MOVING_COLUMNS;
    # inf while no body is present): bagged as /clearance_moving.
    moving = ",".join((*TRACE_COLUMNS, *MOVING_COLUMNS, "frame_id"))
    fix = "give the trace.csv that 'iqlsim simulate' or 'iqlsim run' wrote"
    if not lines or lines[0] not in (header, moving):
        raise SimError(f"{source}:1: not a trace.csv: the header is not {header!r} ({fix})")
    if len(lines) < 2:
        raise SimError(f"{source}: a trace.csv with no rows ({fix})")
    width = len(TRACE_COLUMNS)
    extra = len(MOVING_COLUMNS) if lines[0] == moving else 0
    table = np.empty((len(lines) - 1, width))
    moving_table = np.empty((len(lines) - 1, extra))
    frame_ids = set()
    for number, line in enumerate(lines[1:], start=2):
        cells = line.split(",")
        if len(cells) != width + extra + 1:
            raise SimError(f"{source}:{number}: {len(cells)} values, not {width + extra + 1} ({fix})")
        try:
            table[number - 2] = [float(cell) for cell in cells[:width]]
            if extra:
                values = [float(cell) for cell in cells[width : width + extra]]
                if any(math.isnan(value) for value in values):
                    raise ValueError
                moving_table[number - 2] = values
        except ValueError:
            raise SimError(f"{source}:{number}: a value that is not a number ({fix})") from None
        frame_ids.add(cells[-1])
    if not np.isfinite(table).all():
        row = int(np.argwhere(~np.isfinite(table))[0][0]) + 2
        raise SimError(f"{source}:{row}: a value that is not finite ({fix})")
    if len(frame_ids) != 1:
        raise SimError(f"{source}: rows in frames {sorted(frame_ids)}, not one ({fix})")
    t = table[:, 0]
    if t[0] != 0.0:
        raise SimError(f"{source}:2: the time of the first row is {float(t[0])!r}, not 0 ({fix})")
    behind = np.flatnonzero(np.diff(t) <= 0)
    if behind.size:
        number = int(behind[0]) + 3  # the row after the step, a line below the header
        raise SimError(
            f"{source}:{number}: the time {float(t[number - 2])!r} is not after line {number - 1}'s {float(t[number - 3])!r} "
            f"(the time column increases row by row) ({fix})"
        )
    columns = {name: table[:, i] for i, name in enumerate(TRACE_COLUMNS)}
    if extra:
        columns.update({name: moving_table[:, i] for i, name in enumerate(MOVING_COLUMNS)})
    return TraceRows(columns, frame_ids.pop())


SENSING_FIX = "give the sim.json 'iqlsim run --replan' wrote, or run it again"
SCANS_FIX = "give the scans.npy 'iqlsim run --replan' wrote beside this sim.json, or run it again"
MAX_OUTCOME_CHARS = 64
"""A replan's ``outcome`` is a word of sim.replan's (``replanned``, ``no_path``, ...); the bag
shows any short one, so that a new outcome there needs no change here."""


def _finite_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def parse_sensing(sensing, source: str) -> tuple[LidarConfig, tuple[ReplanMark, ...], str, int | None]:
    """sim.json's ``sensing`` object as (its LiDAR, its replans in the grid's frame, the replan
    mode, the number of scans it records or None); anything else is a :class:`SimError`
    naming ``source`` (sim.json) and the key."""
    where = f"{source}: sensing"
    if not isinstance(sensing, dict):
        raise SimError(f"{where} is not an object ({SENSING_FIX})")
    lidar = sensing.get("lidar")
    if not isinstance(lidar, dict):
        raise SimError(f"{where}.lidar is missing or not an object ({SENSING_FIX})")
    try:
        config = LidarConfig(**lidar).validate()
    except SimError as exc:
        raise SimError(f"{where}.lidar: {exc} ({SENSING_FIX})") from None
    except (TypeError, ValueError) as exc:  # a key this version has not, or a value of the wrong kind
        raise SimError(f"{where}.lidar is not a LiDAR this version reads ({exc}) ({SENSING_FIX})") from None
    replans = sensing.get("replans", [])
    if not isinstance(replans, list):
        raise SimError(f"{where}.replans is not a list ({SENSING_FIX})")
    marks = []
    for k, replan in enumerate(replans):
        fields = replan if isinstance(replan, dict) else {}
        numbers = [fields.get(key) for key in ("t_s", "x_m", "y_m")]
        outcome = fields.get("outcome")
        named = isinstance(outcome, str) and 0 < len(outcome) <= MAX_OUTCOME_CHARS
        if not all(_finite_number(v) for v in numbers) or not named:
            raise SimError(
                f"{where}.replans[{k}] is not a replan (finite t_s, x_m, y_m and an outcome) ({SENSING_FIX})"
            )
        if numbers[0] < 0 or (marks and numbers[0] < marks[-1].t_s):
            raise SimError(
                f"{where}.replans[{k}]: t_s {numbers[0]!r} is before the replan above it or 0 ({SENSING_FIX})"
            )
        marks.append(ReplanMark(*(float(v) for v in numbers), outcome))
    config_doc = sensing.get("config")
    mode = config_doc.get("replan") if isinstance(config_doc, dict) else None
    if mode not in ("none", "replan"):
        raise SimError(f"{where}.config.replan is not 'none' or 'replan' ({SENSING_FIX})")
    scans = sensing.get("scans")
    count = scans if isinstance(scans, int) and not isinstance(scans, bool) else None
    return config, tuple(marks), mode, count


def parse_scans(
    table: np.ndarray,
    lidar: LidarConfig,
    source: str,
    count: int | None = None,
    last_time_s: float = math.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """scans.npy's array (:func:`iqlsim.commands.simulate.sensing_files`: a row a scan, its time
    then one range per beam) as (times [N], ranges [N, beams]), checked against the LiDAR that
    took it (``lidar``), the number of scans sim.json records (``count``) and the trace's end
    (``last_time_s``): a :class:`SimError` naming ``source`` and the row otherwise."""
    if not isinstance(table, np.ndarray) or table.dtype != np.float64:
        kind = table.dtype if isinstance(table, np.ndarray) else type(table).__name__
        raise SimError(f"{source}: a {kind} array, not float64 ({SCANS_FIX})")
    want = 1 + lidar.beams
    if table.ndim != 2 or table.shape[1] != want:
        raise SimError(
            f"{source}: an array of shape {table.shape}, not (scans, {want}): a row is a scan's time "
            f"and the {lidar.beams} ranges of sim.json's {lidar.model} ({SCANS_FIX})"
        )
    if count is not None and len(table) != count:
        raise SimError(f"{source}: {len(table)} scans, but sim.json records {count} ({SCANS_FIX})")
    times = np.array(table[:, 0])
    bad = np.flatnonzero(~np.isfinite(times) | (times < 0))
    if bad.size:
        row = int(bad[0])
        raise SimError(
            f"{source}: row {row} (from 0): its time {float(times[row])!r} is not a time >= 0 s ({SCANS_FIX})"
        )
    behind = np.flatnonzero(np.diff(times) <= 0)
    if behind.size:
        row = int(behind[0]) + 1
        raise SimError(
            f"{source}: row {row} (from 0): its time {float(times[row])!r} s is not after row {row - 1}'s "
            f"{float(times[row - 1])!r} ({SCANS_FIX})"
        )
    if len(times) and times[-1] > last_time_s + 1e-6:
        raise SimError(
            f"{source}: its last scan, at {float(times[-1])!r} s, is after the trace's last row "
            f"({last_time_s!r} s): the scans are another run's ({SCANS_FIX})"
        )
    ranges = np.array(table[:, 1:])
    # REP 117: a range within [range_min, range_max], +inf no return, -inf too close; nothing else.
    finite = np.isfinite(ranges)
    wrong = np.isnan(ranges) | (finite & ((ranges < lidar.range_min_m) | (ranges > lidar.range_max_m)))
    if wrong.any():
        row, beam = (int(i) for i in np.argwhere(wrong)[0])
        raise SimError(
            f"{source}: row {row} (from 0), beam {beam}: {float(ranges[row, beam])!r} is no range of the "
            f"{lidar.model} ({lidar.range_min_m:g} to {lidar.range_max_m:g} m, +inf or -inf) ({SCANS_FIX})"
        )
    return times, ranges


def sensing_rows(
    sensing, table: np.ndarray, sim_source: str, scans_source: str, last_time_s: float
) -> SensingRows:
    """sim.json's ``sensing`` and scans.npy's array, checked (:func:`parse_sensing`,
    :func:`parse_scans`), as :class:`SensingRows` (the replans in the grid's frame)."""
    lidar, replans, mode, count = parse_sensing(sensing, sim_source)
    times, ranges = parse_scans(table, lidar, scans_source, count, last_time_s)
    return SensingRows(lidar, times, ranges, replans, mode)


def bag_topics(run: BagRun) -> tuple[tuple[str, str], ...]:
    """The topics (and types) ``run``'s bag holds, in :data:`TOPICS`' order."""
    held = {topic for topic, _ in TOPICS} - set(SENSING_TOPICS) - set(MOVING_TOPICS)
    if run.sensing is not None:
        held |= set(SENSING_TOPICS)
    if not run.world.dynamics.empty:
        held.add("/moving_obstacles")
    if "clearance_moving" in run.trace.columns:
        held.add("/clearance_moving")
    return tuple((topic, msgtype) for topic, msgtype in TOPICS if topic in held)


def _rosbags():
    """The rosbags modules, or :class:`BagUnavailable` saying how to install them."""
    try:
        from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise BagUnavailable(f"writing a bag needs the optional 'ros' extra: {INSTALL_HINT}") from None
    return {
        "Qos": Qos,
        "QosDurability": QosDurability,
        "QosHistory": QosHistory,
        "QosLiveliness": QosLiveliness,
        "QosReliability": QosReliability,
        "QosTime": QosTime,
        "StoragePlugin": StoragePlugin,
        "Writer": Writer,
        "CompressionFormat": CompressionFormat,
        "CompressionMode": CompressionMode,
        "typestores": {
            "jazzy": lambda: get_typestore(Stores.ROS2_JAZZY),
            "humble": lambda: get_typestore(Stores.ROS2_HUMBLE),
        },
    }


def require_rosbags() -> None:
    """Raise :class:`BagUnavailable` (one line: how to install it) unless the ``ros`` extra is there."""
    _rosbags()


def _qos(lib, depth: int, latched: bool):
    """One offered QoS profile: reliable, keep last ``depth``, transient local if ``latched``;
    deadline, lifespan and lease 0 (rmw's "unspecified": the defaults)."""
    zero = lib["QosTime"](0, 0)
    return lib["Qos"](
        lib["QosHistory"].KEEP_LAST,
        depth,
        lib["QosReliability"].RELIABLE,
        lib["QosDurability"].TRANSIENT_LOCAL if latched else lib["QosDurability"].VOLATILE,
        zero,
        zero,
        lib["QosLiveliness"].AUTOMATIC,
        zero,
        False,
    )


def stamp_ns(t_s: np.ndarray) -> np.ndarray:
    """Simulated seconds as whole nanoseconds (the bag's times and the headers' stamps)."""
    return np.rint(np.asarray(t_s, dtype=float) * 1e9).astype(np.int64)


def wheel_positions(t_s: np.ndarray, speeds: np.ndarray) -> np.ndarray:
    """Wheel angles (rad) from 0 at the start: the trapezoidal integral of the measured wheel
    speeds over the control steps (trace.csv holds the speeds, not the joints' angles)."""
    steps = np.diff(t_s) * (speeds[1:] + speeds[:-1]) / 2
    return np.concatenate([[0.0], np.cumsum(steps)])


def base_link_height_m(config: SimConfig) -> float:
    """base_link's height above base_footprint (the floor): the sim's base origin is the axle's
    midpoint (sim/robot.py), a wheel radius up. The TurtleBot3 description puts its base_link
    0.010 m up instead (its ``base_joint``); the trace's x, y are the same point's either way."""
    return float(config.wheel_radius_m)


def footprint_outline(config: SimConfig) -> np.ndarray:
    """The chassis' outline [N, 2] in base_footprint (x forward, y left, about the axle's midpoint,
    which the chassis is centred on): a box's four corners, or a circle as nav2 draws one."""
    if config.chassis_shape == "box":
        half_x, half_y = config.chassis_length_m / 2, config.chassis_width_m / 2
        return np.array([[half_x, half_y], [-half_x, half_y], [-half_x, -half_y], [half_x, -half_y]])
    angles = 2 * math.pi * np.arange(CIRCLE_POINTS) / CIRCLE_POINTS
    return config.chassis_radius_m * np.column_stack([np.cos(angles), np.sin(angles)])


def path_yaws(points: np.ndarray) -> np.ndarray:
    """Each waypoint's heading: towards the next, the last as the one before it."""
    if len(points) < 2:
        return np.zeros(len(points))
    steps = np.diff(points, axis=0)
    yaws = np.arctan2(steps[:, 1], steps[:, 0])
    return np.concatenate([yaws, yaws[-1:]])


def occupancy_values(world: World, config: SimConfig) -> tuple[np.ndarray, np.ndarray]:
    """/map's and the costmap's cells, row 0 the bottom row as OccupancyGrid orders them."""
    obstacles = world.obstacles
    grid = np.where(obstacles, OCCUPIED, FREE).astype(np.int8)
    closed = inflate(obstacles, world.cell_size_m, config.clearance_needed_m)
    costmap = np.where(obstacles, OCCUPIED, np.where(closed, INSCRIBED, FREE)).astype(np.int8)
    return grid.reshape(-1), costmap.reshape(-1)


class _Messages:
    """The message constructors of one typestore, with the few shapes every topic shares."""

    def __init__(self, typestore):
        self.store = typestore
        self.T = typestore.types

    def time(self, ns: int):
        return self.T["builtin_interfaces/msg/Time"](
            sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000)
        )

    def header(self, ns: int, frame_id: str):
        return self.T["std_msgs/msg/Header"](stamp=self.time(ns), frame_id=frame_id)

    def quaternion(self, yaw: float):
        return self.T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def pose(self, x: float, y: float, yaw: float, z: float = 0.0):
        point = self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))
        return self.T["geometry_msgs/msg/Pose"](position=point, orientation=self.quaternion(float(yaw)))

    def transform(self, ns: int, parent: str, child: str, x: float, y: float, yaw: float, z: float = 0.0):
        translation = self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))
        return self.T["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent),
            child_frame_id=child,
            transform=self.T["geometry_msgs/msg/Transform"](
                translation=translation, rotation=self.quaternion(float(yaw))
            ),
        )

    def vector(self, x: float = 0.0, y: float = 0.0, z: float = 0.0):
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def marker(
        self,
        ns: int,
        namespace: str,
        marker_id: int,
        action: int,
        kind: int = 0,
        pose=None,
        scale: tuple[float, float, float] = (0.0, 0.0, 0.0),
        rgba: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        text: str = "",
    ):
        """A visualization_msgs/Marker in ``map`` that stays until replaced (lifetime 0)."""
        T = self.T
        empty = np.zeros(0, dtype=np.uint8)
        return T["visualization_msgs/msg/Marker"](
            header=self.header(ns, MAP_FRAME),
            ns=namespace,
            id=marker_id,
            type=kind,
            action=action,
            pose=pose if pose is not None else self.pose(0.0, 0.0, 0.0),
            scale=self.vector(*scale),
            color=T["std_msgs/msg/ColorRGBA"](*(float(v) for v in rgba)),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=False,
            points=[],
            colors=[],
            texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](header=self.header(0, ""), format="", data=empty),
            uv_coordinates=[],
            text=text,
            mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=empty),
            mesh_use_embedded_materials=False,
        )

    def grid(self, world: World, frame: Frame, values: np.ndarray):
        info = self.T["nav_msgs/msg/MapMetaData"](
            map_load_time=self.time(0),
            resolution=float(world.cell_size_m),
            width=world.width,
            height=world.height,
            origin=self.pose(frame.x_m, frame.y_m, frame.yaw_rad),
        )
        return self.T["nav_msgs/msg/OccupancyGrid"](header=self.header(0, MAP_FRAME), info=info, data=values)


def messages(run: BagRun, store) -> Iterator[tuple[str, int, object]]:
    """Every message of the bag as (topic, time in ns, message), in time order: the latched
    topics at 0, then each trace row's five (and, in a world with moving bodies, its two more),
    with a run's scans and replans merged in at their times (after the row of the same time)."""
    m = _Messages(store)
    T = m.T
    config = run.config
    grid, costmap = occupancy_values(run.world, config)
    yield "/map", 0, m.grid(run.world, run.frame, grid)
    yield "/global_costmap/costmap", 0, m.grid(run.world, run.frame, costmap)
    points = np.asarray(run.waypoints_m, dtype=float).reshape(-1, 2)
    poses = [
        T["geometry_msgs/msg/PoseStamped"](header=m.header(0, MAP_FRAME), pose=m.pose(x, y, yaw))
        for (x, y), yaw in zip(points, path_yaws(points))
    ]
    yield "/plan", 0, T["nav_msgs/msg/Path"](header=m.header(0, MAP_FRAME), poses=poses)
    # base_footprint is the pose on the floor (what odometry reports, as TurtleBot3's does);
    # base_link the sim's base origin above it: the axle's midpoint, a wheel radius up.
    static = [m.transform(0, FOOTPRINT_FRAME, BASE_FRAME, 0.0, 0.0, 0.0, base_link_height_m(config))]
    if run.sensing is not None:
        lidar = run.sensing.lidar
        x, y, z = scan_mount_m(lidar, config)
        static.append(m.transform(0, BASE_FRAME, SCAN_FRAME, x, y, 0.0, z))
    yield "/tf_static", 0, T["tf2_msgs/msg/TFMessage"](transforms=static)
    streams: list[Iterable[tuple[str, int, object]]] = [_row_messages(run, m)]
    if run.sensing is not None:
        streams += [_scan_messages(run.sensing, m), _replan_messages(run.sensing, m)]
    # heapq.merge is stable: at one time, the row's messages, then the scan, then the replans.
    yield from heapq.merge(*streams, key=lambda item: item[1])


def scan_mount_m(lidar: LidarConfig, config: SimConfig) -> tuple[float, float, float]:
    """base_scan in base_link: the mount point ahead of and left of the axle's midpoint, and its
    height above the floor less base_link's own (:func:`base_link_height_m`), so that base_scan
    is ``mount_height_m`` above base_footprint, as the TurtleBot3 description puts it (the
    Burger's 0.172 m above a base_link 0.010 m up: 0.182 m)."""
    return (
        float(lidar.mount_x_m),
        float(lidar.mount_y_m),
        float(lidar.mount_height_m) - base_link_height_m(config),
    )


def _row_messages(run: BagRun, m: _Messages) -> Iterator[tuple[str, int, object]]:
    """Each trace row's messages, at its time."""
    T = m.T
    trace, config = run.trace, run.config
    zero_covariance = np.zeros(36)
    outline = footprint_outline(config)
    t = trace["t"]
    left = wheel_positions(t, trace["wheel_speed_left"])
    right = wheel_positions(t, trace["wheel_speed_right"])
    names = list(WHEEL_JOINTS)
    moving = "clearance_moving" in trace.columns
    bodies = None if run.world.dynamics.empty else _BodyTracks(run, m)
    for k, ns in enumerate(stamp_ns(t).tolist()):
        x, y, yaw = float(trace["x"][k]), float(trace["y"][k]), float(trace["yaw"][k])
        # The physics' pose is exact (no drift to correct), so odom coincides with map.
        to_odom = m.transform(ns, MAP_FRAME, ODOM_FRAME, 0.0, 0.0, 0.0)
        to_footprint = m.transform(ns, ODOM_FRAME, FOOTPRINT_FRAME, x, y, yaw)
        yield "/tf", ns, T["tf2_msgs/msg/TFMessage"](transforms=[to_odom, to_footprint])
        pose = T["geometry_msgs/msg/PoseWithCovariance"](pose=m.pose(x, y, yaw), covariance=zero_covariance)
        twist = T["geometry_msgs/msg/Twist"](
            linear=m.vector(x=trace["v"][k]), angular=m.vector(z=trace["omega"][k])
        )
        odometry = T["nav_msgs/msg/Odometry"](
            header=m.header(ns, ODOM_FRAME),
            child_frame_id=FOOTPRINT_FRAME,
            pose=pose,
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=zero_covariance),
        )
        yield "/odom", ns, odometry
        joints = T["sensor_msgs/msg/JointState"](
            header=m.header(ns, ""),
            name=names,
            position=np.array([left[k], right[k]]),
            velocity=np.array([trace["wheel_speed_left"][k], trace["wheel_speed_right"][k]]),
            effort=np.array([trace["torque_left"][k], trace["torque_right"][k]]),
        )
        yield "/joint_states", ns, joints
        yield "/clearance", ns, T["std_msgs/msg/Float64"](data=float(trace["clearance"][k]))
        c, s = math.cos(yaw), math.sin(yaw)
        corners = [
            T["geometry_msgs/msg/Point32"](x=float(x + c * px - s * py), y=float(y + s * px + c * py), z=0.0)
            for px, py in outline
        ]
        polygon = T["geometry_msgs/msg/Polygon"](points=corners)
        yield (
            "/footprint",
            ns,
            T["geometry_msgs/msg/PolygonStamped"](header=m.header(ns, MAP_FRAME), polygon=polygon),
        )
        if moving:
            yield "/clearance_moving", ns, T["std_msgs/msg/Float64"](data=float(trace["clearance_moving"][k]))
        if bodies is not None:
            yield "/moving_obstacles", ns, bodies.markers(k, ns)


MOVING_RGBA = (0.90, 0.30, 0.20, 0.85)
UNKNOWN_RGBA = (0.60, 0.25, 0.80, 0.85)
"""The bodies' colours: a moving body (and a walker) red-orange, an unknown one purple."""
REPLANNED_RGBA, FAILED_RGBA, LABEL_RGBA = (
    (0.20, 0.80, 0.30, 0.9),
    (0.90, 0.15, 0.15, 0.9),
    (1.0, 1.0, 1.0, 1.0),
)
REPLAN_MARK_M, REPLAN_LABEL_M = 0.2, 0.15
"""A replan's sphere (its diameter) and its label's letters (their height)."""


class _BodyTracks:
    """The world's bodies at every trace row, in the bag's frame: where each is (``pose_at``),
    whether it is there (``present_at``), read at the row's time as trace.csv gives it."""

    def __init__(self, run: BagRun, m: _Messages):
        self.m, self.bodies = m, run.world.dynamics.bodies
        t = run.trace["t"].tolist()
        self.present, self.xy, self.yaw = [], [], []
        for body in self.bodies:
            poses = [body.pose_at(time) for time in t]
            self.present.append([body.present_at(time) for time in t])
            self.xy.append(run.frame.points_out([[pose.x_m, pose.y_m] for pose in poses]))
            self.yaw.append(run.frame.yaw_out(np.array([pose.yaw_rad for pose in poses])))

    def markers(self, k: int, ns: int):
        """Row ``k``'s MarkerArray: each body's box or cylinder standing on the floor, or its
        deletion while it is not there (a body that has not appeared yet, as a door still open)."""
        m, T = self.m, self.m.T
        Marker = T["visualization_msgs/msg/Marker"]
        markers = []
        for index, body in enumerate(self.bodies):
            if not self.present[index][k]:
                markers.append(m.marker(ns, body.name, index, Marker.DELETE))
                continue
            shape = body.shape
            x, y = self.xy[index][k]
            markers.append(
                m.marker(
                    ns,
                    body.name,
                    index,
                    Marker.ADD,
                    Marker.CYLINDER if shape.kind == CYLINDER else Marker.CUBE,
                    pose=m.pose(x, y, float(self.yaw[index][k]), shape.height_m / 2),
                    scale=(shape.length_m, shape.width_m, shape.height_m),
                    rgba=UNKNOWN_RGBA if body.kind == "unknown" else MOVING_RGBA,
                )
            )
        return T["visualization_msgs/msg/MarkerArray"](markers=markers)


def _scan_messages(sensing: SensingRows, m: _Messages) -> Iterator[tuple[str, int, object]]:
    """Each scan of scans.npy as a LaserScan in base_scan, at its time."""
    lidar = sensing.lidar
    LaserScan = m.T["sensor_msgs/msg/LaserScan"]
    for time_s, ns, ranges in zip(
        sensing.scan_times_s.tolist(),
        stamp_ns(sensing.scan_times_s).tolist(),
        sensing.scan_ranges_m,
        strict=True,
    ):
        # Where it was taken is the TF's to say (base_scan at that time): the bag's scan is the sensor's own.
        scan = Scan(
            time_s=time_s,
            origin_m=(math.nan, math.nan),
            yaw_rad=math.nan,
            angle_min_rad=lidar.angle_min_rad,
            angle_increment_rad=lidar.angle_increment_rad,
            range_min_m=lidar.range_min_m,
            range_max_m=lidar.range_max_m,
            ranges_m=ranges,
        )
        yield (
            "/scan",
            ns,
            LaserScan(header=m.header(ns, SCAN_FRAME), **scan.laser_scan_fields(lidar.period_s)),
        )


def _replan_messages(sensing: SensingRows, m: _Messages) -> Iterator[tuple[str, int, object]]:
    """At each replan's time, a MarkerArray of every replan so far (a sphere where the robot was,
    green if it replanned, red if it found no way; a label with the time and the outcome), so that
    a player seeking into the run, or started late, shows them all."""
    Marker = m.T["visualization_msgs/msg/Marker"]
    shown = []
    for k, mark in enumerate(sensing.replans):
        ns = int(stamp_ns(mark.t_s))
        good = mark.outcome == "replanned"
        shown += [
            m.marker(
                ns,
                "replans",
                2 * k,
                Marker.ADD,
                Marker.SPHERE,
                pose=m.pose(mark.x_m, mark.y_m, 0.0, REPLAN_MARK_M / 2),
                scale=(REPLAN_MARK_M,) * 3,
                rgba=REPLANNED_RGBA if good else FAILED_RGBA,
            ),
            m.marker(
                ns,
                "replans",
                2 * k + 1,
                Marker.ADD,
                Marker.TEXT_VIEW_FACING,
                pose=m.pose(mark.x_m, mark.y_m, 0.0, REPLAN_MARK_M + REPLAN_LABEL_M),
                scale=(0.0, 0.0, REPLAN_LABEL_M),
                rgba=LABEL_RGBA,
                text=f"replan {k + 1} at {mark.t_s:.1f} s: {mark.outcome}",
            ),
        ]
        yield "/replans", ns, m.T["visualization_msgs/msg/MarkerArray"](markers=list(shown))


def _depth(topic: str) -> int:
    return 1 if topic in LATCHED else TF_DEPTH if topic == "/tf" else DEFAULT_DEPTH


def write_bag(path: str | Path, run: BagRun, storage: str = "mcap", distro: str = "jazzy") -> dict[str, int]:
    """Write ``run`` as a new rosbag2 folder ``path`` (which must not exist: the caller writes
    into a temporary place and renames); returns the message count of each topic.

    MCAP chunks are zstd-compressed (Foxglove, the mcap tools and rosbag2's MCAP plugin read
    them); sqlite3 storage is written plain, as rosbag2 writes it by default. ``distro``
    (:data:`DISTROS`) chooses the metadata version and the message definitions.
    """
    if storage not in STORAGES:
        raise SimError(f"unknown bag storage {storage!r} (choose one of: {', '.join(STORAGES)})")
    if distro not in DISTROS:
        raise SimError(f"unknown ROS 2 distribution {distro!r} (choose one of: {', '.join(DISTROS)})")
    lib = _rosbags()
    store = lib["typestores"][distro]()
    plugin = lib["StoragePlugin"].MCAP if storage == "mcap" else lib["StoragePlugin"].SQLITE3
    writer = lib["Writer"](Path(path), version=DISTROS[distro], storage_plugin=plugin)
    if storage == "mcap":
        writer.set_compression(lib["CompressionMode"].STORAGE, lib["CompressionFormat"].ZSTD)
    for key, value in sorted(run.about.items()):
        writer.set_custom_data(key, value)
    topics = bag_topics(run)
    counts = dict.fromkeys((topic for topic, _ in topics), 0)
    with writer:
        connections = {
            topic: writer.add_connection(
                topic,
                msgtype,
                typestore=store,
                offered_qos_profiles=[_qos(lib, _depth(topic), topic in LATCHED)],
            )
            for topic, msgtype in topics
        }
        types = dict(topics)
        for topic, ns, message in messages(run, store):
            writer.write(connections[topic], ns, store.serialize_cdr(message, types[topic]))
            counts[topic] += 1
    return counts
