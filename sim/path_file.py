"""Paths in and out: a plan as a ROS ``nav_msgs/Path`` or a CSV, and any such path to drive.

``iqlsim path export`` writes a plan's waypoints as poses in the plan's frame (``map`` for a ROS
import, ``grid`` for a native world; worlds/frames.py), each facing the next waypoint (the
last one facing as the one before it), as ``nav_path`` (a ``nav_msgs/msg/Path`` as one plain
YAML document, which ``yaml.safe_load`` and ``ros2 topic pub /plan nav_msgs/msg/Path "$(cat
FILE)"`` read as it is), ``echo`` (the same message exactly as ``ros2 topic echo --full-length``
prints it, ending in the ``---`` that closes each message there, which ``yaml.safe_load``
refuses) or ``csv`` (``x,y,yaw,frame_id``). ``iqlsim simulate --path`` reads any of them back,
or a CSV of ``x,y`` in metres from any other planner, and drives it. A point within ``SNAP_M`` of a cell's centre is taken as that centre,
so that an exported plan drives exactly as the plan itself did (the frame's shift and turn
would otherwise move it by a few units in the last place).
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from iqlsim.sim.errors import SimError
from iqlsim.worlds import World
from iqlsim.worlds.frames import world_frame
from iqlsim.worlds.inputs import InputError, decode_text, load_yaml_documents, read_bytes, shown

FORMATS = ("nav_path", "echo", "csv")
SNAP_M = 1e-6
MAX_POSES = 1_000_000
"""The most poses a path may have, whatever its length: a bound on memory alone (the reader's
rows and a run's waypoints take ~200 bytes a pose, 200 MB here; a million poses is a 5 km path
at 5 mm). Whether a path is too long for its world is its length in metres
(:func:`sim.runner.check_path_length`), not its count: a planner samples at its own spacing."""
MAX_BYTES = 64 * 1024 * 1024
"""A path file larger than this is refused unread: a CSV of :data:`MAX_POSES` rows of full
precision ``x,y,yaw,frame_id`` (~64 bytes a row). Its rows are counted as they are read, and
reading stops at the first past :data:`MAX_POSES`."""
MAX_NAV_PATH_BYTES = 2 * 1024 * 1024
"""A ``nav_path`` larger than this is refused before it is parsed: ~8,000 poses as ``ros2 topic
echo`` prints them (260 bytes a pose), which PyYAML (pure Python, to keep the input bounds)
parses in ~20 s and ~300 MB; 4 MB took 47 s and 625 MB. Nav2 samples at its costmap's 5 cm, so
this is a 400 m path; a denser or longer one drives as a CSV (``iqlsim path export --format
csv``)."""


def _yaws(points: np.ndarray) -> np.ndarray:
    """Each pose's heading: towards the next point; the last keeps the one before it."""
    steps = np.diff(points, axis=0)
    yaws = np.arctan2(steps[:, 1], steps[:, 0]) if len(steps) else np.zeros(0)
    return np.concatenate([yaws, yaws[-1:] if len(yaws) else [0.0]])


def export_path(plan: dict, fmt: str) -> str:
    """The text of a plan (a ``plan.json`` dict) as a ``nav_path`` YAML, its ``echo`` form or a CSV."""
    if fmt not in FORMATS:
        raise SimError(f"unknown path format {fmt!r}: choose one of {', '.join(FORMATS)}")
    points = np.asarray(plan["waypoints_m"], dtype=float).reshape(-1, 2)
    frame_id = plan.get("frame", {}).get("frame_id", "grid")
    yaws = _yaws(points)
    if fmt == "csv":
        rows = [f"{x!r},{y!r},{yaw!r},{frame_id}\n" for (x, y), yaw in zip(points.tolist(), yaws.tolist())]
        return "x,y,yaw,frame_id\n" + "".join(rows)
    stamp = {"sec": 0, "nanosec": 0}
    header = {"stamp": stamp, "frame_id": frame_id}
    poses = [
        {
            "header": header,
            "pose": {
                "position": {"x": x, "y": y, "z": 0.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
            },
        }
        for (x, y), yaw in zip(points.tolist(), yaws.tolist())
    ]
    # ros2 topic echo prints rosidl_runtime_py.message_to_yaml(msg) (yaml.dump of the fields in
    # their message order, allow_unicode, width=sys.maxsize, block style) and then ends the
    # message with "---" (ros2topic/verb/echo.py, end='---\n'). ros2 topic pub reads its values
    # with yaml.safe_load, which takes one document only: the default form leaves the "---" out.
    text = yaml.dump(
        {"header": header, "poses": poses},
        Dumper=_PlainDumper,
        sort_keys=False,
        default_flow_style=False,
        allow_unicode=True,
        width=sys.maxsize,
    )
    return text + "---\n" if fmt == "echo" else text


class _PlainDumper(yaml.SafeDumper):
    """Writes a repeated header out in full, as ``ros2 topic echo`` does (no YAML anchors)."""

    def ignore_aliases(self, data) -> bool:
        return True


@dataclass(frozen=True, eq=False)
class DrivenPath:
    """A path from a file, checked against the world: points in the grid's frame (metres)."""

    source: str
    fmt: str
    frame_id: str
    waypoints_m: np.ndarray
    sha256: str

    def provenance(self) -> dict:
        """What ``sim.json`` records of the path it drove (as ``plan`` for a plan)."""
        return {
            "file": self.source,
            "sha256": self.sha256,
            "format": self.fmt,
            "frame_id": self.frame_id,
            "poses": len(self.waypoints_m),
        }


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SimError(f"{where} must be a finite number, got {shown(value, 40)}")
    return float(value)


def _read_csv(text: str, source: str) -> tuple[list[tuple[float, float]], str | None]:
    # Row by row, never all rows at once: a file of short rows holds more than MAX_POSES.
    rows = (row for row in csv.reader(io.StringIO(text)) if row and any(cell.strip() for cell in row))
    first = next(rows, None)
    if first is None:
        raise SimError(f"{source}: the path file is empty (give x,y rows in metres)")
    names = [cell.strip().lower() for cell in first]
    start = 1 if not _is_float(names[0]) else 0
    x_col, y_col = (names.index("x"), names.index("y")) if start and {"x", "y"} <= set(names) else (0, 1)
    frame_col = names.index("frame_id") if start and "frame_id" in names else None
    yaw_col = names.index("yaw") if start and "yaw" in names else None
    points, frames = [], set()
    for number, row in enumerate(rows if start else itertools.chain([first], rows), start=start + 1):
        if len(points) == MAX_POSES:
            raise SimError(
                f"{source}: more than {MAX_POSES:,} points, more than a path may have (the memory a run "
                "keeps a pose): sample the path more coarsely"
            )
        where = f"{source}:{number}"
        try:
            x, y = float(row[x_col]), float(row[y_col])
        except (ValueError, IndexError):
            raise SimError(
                f"{where}: expected x,y in metres, got {','.join(row)[:60]!r} (one point a row)"
            ) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise SimError(f"{where}: x and y must be finite numbers")
        if yaw_col is not None and yaw_col < len(row) and row[yaw_col].strip():
            _check_yaw(row[yaw_col], where)
        points.append((x, y))
        if frame_col is not None and frame_col < len(row):
            frames.add(row[frame_col].strip())
    if len(frames) > 1:
        raise SimError(
            f"{source}: the rows name several frames ({', '.join(sorted(frames))}): give one path in one frame"
        )
    return points, next(iter(frames), None)


QUATERNION_FIX = (
    "give the heading as a quaternion about z, x 0, y 0, z sin(yaw/2), w cos(yaw/2), as 'iqlsim path export' "
    "writes it, or leave orientation out: only the positions are driven"
)


def _check_yaw(text: str, where: str) -> None:
    """A CSV's ``yaw`` (radians), when given, is a finite number: a NaN heading is a broken
    pose, not one to drive past silently (only x and y are driven)."""
    try:
        yaw = float(text)
    except ValueError:
        yaw = math.nan
    if not math.isfinite(yaw):
        raise SimError(
            f"{where}: yaw {shown(text.strip(), 24)} is not a finite number (give the heading in radians, or leave "
            "the yaw column out: only x and y are driven)"
        )


def _check_orientation(pose: dict, where: str) -> None:
    """A pose's ``orientation``, when given, is a quaternion of finite numbers."""
    if "orientation" not in pose:
        return
    orientation = pose["orientation"]
    if not isinstance(orientation, dict):
        raise SimError(
            f"{where}.pose.orientation must be a quaternion {{x, y, z, w}}, got {shown(orientation, 40)} "
            f"({QUATERNION_FIX})"
        )
    for axis in ("x", "y", "z", "w"):
        value = orientation.get(axis, 0.0)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SimError(
                f"{where}.pose.orientation.{axis} is {shown(value, 24)}, not a finite number ({QUATERNION_FIX})"
            )


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _read_nav_path(text: str, source: str) -> tuple[list[tuple[float, float]], str | None]:
    try:
        documents = [d for d in load_yaml_documents(text, source, "nav_path") if d is not None]
    except InputError as exc:
        raise SimError(
            f"{exc.where}: {exc.message} ({exc.fix}; a path file is a nav_msgs/Path in YAML, as 'iqlsim path "
            "export' writes it or 'ros2 topic echo --full-length' prints it)"
        ) from None
    if len(documents) != 1:
        raise SimError(
            f"{source}: holds {len(documents)} messages; give one nav_msgs/Path "
            "('ros2 topic echo --once --full-length /plan')"
        )
    message = documents[0]
    poses = message.get("poses") if isinstance(message, dict) else None
    if not isinstance(poses, list):
        raise SimError(f"{source}: a nav_msgs/Path has a 'poses' list; this file has none")
    header = message.get("header") if isinstance(message.get("header"), dict) else {}
    frame_id = header.get("frame_id") if isinstance(header.get("frame_id"), str) else None
    points = []
    for index, item in enumerate(poses):
        where = f"{source}: poses[{index}]"
        if item == "...":
            raise SimError(
                f"{where} is '...': 'ros2 topic echo' cut the path at {index} poses (echo it again with "
                "--full-length)"
            )
        try:
            position = item["pose"]["position"]
            points.append(
                (
                    _number(position["x"], f"{where}.pose.position.x"),
                    _number(position["y"], f"{where}.pose.position.y"),
                )
            )
        except (KeyError, TypeError):
            raise SimError(
                f"{where} has no pose.position.x and .y (a geometry_msgs/PoseStamped has them)"
            ) from None
        _check_orientation(item["pose"], where)
        pose_frame = (
            (item.get("header") or {}).get("frame_id") if isinstance(item.get("header"), dict) else None
        )
        if frame_id and pose_frame and pose_frame != frame_id:
            raise SimError(
                f"{where} is in frame '{pose_frame}', the path in '{frame_id}': give one path in one frame"
            )
    return points, frame_id


def path_ends_at_goal(world: World, waypoints_m: np.ndarray) -> bool:
    """Whether a path (metres, the grid's frame) ends at the world's goal: its last point lies in
    the goal cell. The goal is a cell, as a planner's is; a path from another planner may end
    anywhere in it, and one route sampled at other spacings ends at different points of it (at
    50,000 poses, a sampler that leaves out the end stops 0.2 mm short of the centre), so the
    verdict does not hang on the last point being the centre to the nanometre. A grid plan ends
    on a cell's centre, which is in that cell. (DiffDrive-v0, and so ``sim.runner.simulate``, judges its
    runs by it; the path file is its home so that any part of ``sim`` can ask it.)"""
    x_m, y_m = (float(v) for v in np.asarray(waypoints_m, dtype=float).reshape(-1, 2)[-1])
    cell = (math.floor(x_m / world.cell_size_m), math.floor(y_m / world.cell_size_m))
    return cell == tuple(world.goal)


def read_path(path: str | Path, world: World) -> DrivenPath:
    """Read a path file (``nav_path`` YAML or CSV, told apart by content) and check it against
    ``world``: in its frame, at least two points, every point on the grid."""
    source = str(path)
    try:
        raw = read_bytes(path, "path", MAX_BYTES, too_big="give a path, not a log")
        text = decode_text(raw, source)
    except InputError as exc:
        raise SimError(str(exc)) from None
    is_yaml = "poses" in text[:4096] or text.lstrip().startswith(("header", "---"))
    fmt = ("echo" if text.rstrip().endswith("---") else "nav_path") if is_yaml else "csv"
    if is_yaml and len(raw) > MAX_NAV_PATH_BYTES:
        raise SimError(
            f"{source}: a nav_path of {len(raw) / 2**20:.1f} MB, more than the {MAX_NAV_PATH_BYTES // 2**20} MB "
            "(~8,000 poses) one is read in (its YAML parses at ~100 kB/s): give the path as a CSV of x,y "
            "('iqlsim path export --format csv' writes one), which may hold a million points"
        )
    points, frame_id = (_read_nav_path if is_yaml else _read_csv)(text, source)
    frame = world_frame(world)
    if frame_id not in (None, "", frame.frame_id):
        raise SimError(
            f"{source}: the path is in frame '{frame_id}', but world '{world.name}' is in frame "
            f"'{frame.frame_id}' (transform the path into '{frame.frame_id}' first)"
        )
    if len(points) < 2:
        raise SimError(f"{source}: the path has {len(points)} point(s); a path to drive needs at least two")
    grid = frame.points_in(np.array(points, dtype=float))
    cells = world.cell_size_m
    centres = (np.floor(grid / cells) + 0.5) * cells
    snap = np.max(np.abs(grid - centres), axis=1) <= SNAP_M
    grid[snap] = centres[snap]
    width_m, height_m = world.width * cells, world.height * cells
    for index, (x, y) in enumerate(grid):
        if not (0 <= x <= width_m and 0 <= y <= height_m):
            shown = [round(v, 4) for v in points[index]]
            raise SimError(
                f"{source}: point {index} {shown} lies off world '{world.name}' ({width_m:g} x {height_m:g} m "
                f"in frame '{frame.frame_id}'): is the path for this map?"
            )
    return DrivenPath(source, fmt, frame_id or frame.frame_id, grid, hashlib.sha256(raw).hexdigest())
