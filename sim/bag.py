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
  base_link no second parent.

Every stamp is the run's simulated time (trace.csv's ``t``: 0 at the start), never the wall
clock, and the messages are made from trace.csv's own numbers, so the same run gives the same
bag, byte for byte (the bag names the rosbags version that wrote it: the bytes are the same
for the same version).

This module needs the optional ``ros`` extra (``pip install "iqlsim[ros]"``: the pure-Python
``rosbags`` library, which serialises the ROS 2 messages and writes both storages); no ROS
installation is needed. It is imported only when a bag is asked for.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iqlsim.sim.config import SimConfig
from iqlsim.sim.errors import SimError
from iqlsim.sim.trace import MOVING_COLUMNS, TRACE_COLUMNS
from iqlsim.worlds.cspace import inflate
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
)
"""Every topic and its type, in the order the connections are written."""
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


def parse_trace_csv(text: str, source: str) -> TraceRows:
    """trace.csv as :class:`TraceRows`; anything but the file ``simulate`` writes (another
    header, a short row, a value that is not a finite number, time not increasing, two frames)
    is a :class:`SimError` naming the file and line."""
    lines = text.splitlines()
    header = ",".join((*TRACE_COLUMNS, "frame_id"))
    # A world with moving bodies adds their clearance before frame_id (sim.trace.MOVING_COLUMNS):
    # read past, not bagged (inf while no body is present).
    moving = ",".join((*TRACE_COLUMNS, *MOVING_COLUMNS, "frame_id"))
    fix = "give the trace.csv that 'iqlsim simulate' or 'iqlsim run' wrote"
    if not lines or lines[0] not in (header, moving):
        raise SimError(f"{source}:1: not a trace.csv: the header is not {header!r} ({fix})")
    if len(lines) < 2:
        raise SimError(f"{source}: a trace.csv with no rows ({fix})")
    width = len(TRACE_COLUMNS)
    extra = len(MOVING_COLUMNS) if lines[0] == moving else 0
    table = np.empty((len(lines) - 1, width))
    frame_ids = set()
    for number, line in enumerate(lines[1:], start=2):
        cells = line.split(",")
        if len(cells) != width + extra + 1:
            raise SimError(f"{source}:{number}: {len(cells)} values, not {width + extra + 1} ({fix})")
        try:
            table[number - 2] = [float(cell) for cell in cells[:width]]
            if any(math.isnan(float(cell)) for cell in cells[width : width + extra]):
                raise ValueError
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
    return TraceRows({name: table[:, i] for i, name in enumerate(TRACE_COLUMNS)}, frame_ids.pop())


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
    topics at 0, then each trace row's five."""
    m = _Messages(store)
    T = m.T
    trace, config = run.trace, run.config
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
    yield "/tf_static", 0, T["tf2_msgs/msg/TFMessage"](transforms=static)
    zero_covariance = np.zeros(36)
    outline = footprint_outline(config)
    t = trace["t"]
    left = wheel_positions(t, trace["wheel_speed_left"])
    right = wheel_positions(t, trace["wheel_speed_right"])
    names = list(WHEEL_JOINTS)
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
    counts = dict.fromkeys((topic for topic, _ in TOPICS), 0)
    with writer:
        connections = {
            topic: writer.add_connection(
                topic,
                msgtype,
                typestore=store,
                offered_qos_profiles=[_qos(lib, _depth(topic), topic in LATCHED)],
            )
            for topic, msgtype in TOPICS
        }
        types = dict(TOPICS)
        for topic, ns, message in messages(run, store):
            writer.write(connections[topic], ns, store.serialize_cdr(message, types[topic]))
            counts[topic] += 1
    return counts
