"""ROS map_server maps (``map.yaml`` plus a PGM or PNG image) in and out.

The image's first row is the map's top (north), its bottom-left pixel sits at ``origin``, and
a pixel's occupancy probability is ``p = (255 - value) / 255`` (``value / 255`` with
``negate: 1``), as in ROS 1 map_server and nav2's map_io:
``p > occupied_thresh`` occupied, ``p < free_thresh`` free, anything else unknown. The planner
has no "unknown", so only free pixels are free. ``mode: raw`` takes the pixel value as the
occupancy in percent (0..100; larger values are unknown). The world keeps the map frame
(:mod:`worlds.frames`): where its bottom-left corner lies in it, with the origin's yaw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from iqlsim.worlds.cspace import RobotSize
from iqlsim.worlds.inputs import InputError, load_yaml, read_image, read_text, shown
from iqlsim.worlds.occupancy import build_world, check_size, crop_to_free, resample_any, robot_cell_size
from iqlsim.worlds.world import CELL_SIZE_RANGE_M, Problem, World, WorldError, safe_name

MODES = ("trinary", "scale", "raw")
DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196
EXPORT_FREE_THRESH = 0.25
"""What nav2's map_saver writes; free pixels (254) are far below it either way."""
FREE_PIXEL, OCCUPIED_PIXEL = 254, 0
MAX_MAP_YAML_BYTES = 64 * 1024
"""A map_server map.yaml is a few lines; a larger one is refused unread."""
MAX_ORIGIN_M = 1e7
"""Farthest a map's origin may lie from its frame's zero in x or y: 10,000 km, so a UTM map
(northings up to 10,000 km) imports; farther is no place on Earth, and its waypoints would
come out as absurd numbers (1e308 once did)."""
MAX_ORIGIN_YAW_RAD = 4 * math.pi
"""Largest origin yaw either way: two turns, any heading written plainly (a larger yaw is the
same heading, and its cosine and sine lose their digits)."""
_EDGE_EPS = 1e-9
"""Cells a position lies in are found by floor(); this keeps (-1.5 - -2.85) / 0.05 = 26.999...
from landing one cell short of a position that is exactly on a cell edge."""


@dataclass(frozen=True)
class RosMap:
    """A map_server map as read: ``occupied`` is bool [y, x] pixels with y = 0 the bottom row."""

    occupied: np.ndarray
    resolution_m: float
    origin: tuple[float, float, float]
    image: str
    mode: str
    negate: int
    occupied_thresh: float
    free_thresh: float


def _mark(node: yaml.Node | None) -> tuple[int | None, int | None]:
    if node is None:
        return None, None
    return node.start_mark.line + 1, node.start_mark.column + 1


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _read_yaml(path: str) -> tuple[dict, dict[str, yaml.Node]]:
    try:
        text = read_text(path, "map", MAX_MAP_YAML_BYTES, missing="check the path to the map's .yaml")
        data, root = load_yaml(text, path, "map")
    except InputError as exc:
        raise WorldError.single(exc.path, exc.line, exc.col, exc.message, exc.fix) from None
    if not isinstance(root, yaml.MappingNode) or not isinstance(data, dict):
        raise WorldError.single(
            path,
            1,
            1,
            "a map_server map file must be a YAML mapping",
            "write keys such as image:, resolution:, origin:",
        )
    nodes = {k.value: v for k, v in root.value if isinstance(k, yaml.ScalarNode)}
    return data, nodes


def read_ros_map(path: str | Path) -> RosMap:
    """Read a map_server ``map.yaml`` and its image; every mistake is a :class:`WorldError`."""
    path = str(path)
    data, nodes = _read_yaml(path)
    problems: list[Problem] = []

    def bad(key: str, message: str, fix: str) -> None:
        line, col = _mark(nodes.get(key))
        problems.append(Problem(line, col, message, fix))

    if "grid" in data and "image" not in data:
        raise WorldError.single(
            path,
            None,
            None,
            "this is an iqlsim world file, not a ROS map_server map.yaml",
            "use it directly as --world, or import a map.yaml that names its image",
        )
    image = data.get("image")
    if "image" not in data:
        problems.append(
            Problem(None, None, "missing 'image'", "add 'image: map.pgm' naming the map's picture")
        )
    elif not isinstance(image, str) or not image:
        bad("image", f"'image' must be a file name, got {shown(image)}", "write e.g. 'image: map.pgm'")
        image = None
    resolution = data.get("resolution")
    if "resolution" not in data:
        problems.append(
            Problem(None, None, "missing 'resolution'", "add 'resolution: 0.05' (metres per pixel)")
        )
    elif not _is_number(resolution) or resolution <= 0:
        bad(
            "resolution",
            f"'resolution' must be a positive number, got {shown(resolution)}",
            "write metres per pixel",
        )
    elif not CELL_SIZE_RANGE_M[0] <= resolution <= CELL_SIZE_RANGE_M[1]:
        low, high = CELL_SIZE_RANGE_M
        bad(
            "resolution",
            f"'resolution' {resolution:g} m is out of range: a pixel is {low:g} to {high:g} m",
            "write metres per pixel, e.g. 0.05",
        )
    origin = data.get("origin")
    if "origin" not in data:
        problems.append(
            Problem(None, None, "missing 'origin'", "add 'origin: [x, y, yaw]' of the bottom-left pixel")
        )
    elif not (isinstance(origin, list) and len(origin) in (2, 3) and all(_is_number(v) for v in origin)):
        bad(
            "origin",
            f"'origin' must be [x, y, yaw] numbers, got {shown(origin)}",
            "write e.g. 'origin: [0.0, 0.0, 0.0]'",
        )
    else:
        limits = (("x", MAX_ORIGIN_M, "m"), ("y", MAX_ORIGIN_M, "m"), ("yaw", MAX_ORIGIN_YAW_RAD, "rad"))
        for (name, most, unit), value in zip(limits, origin):
            if abs(value) > most:
                bad(
                    "origin",
                    f"'origin' {name} {value:g} {unit} is out of range: at most {most:g} {unit} either way",
                    "write the bottom-left pixel's pose in the map frame, in metres and radians",
                )
                break
    negate = data.get("negate", 0)
    if negate not in (0, 1) or not isinstance(negate, (int, bool)):
        bad("negate", f"'negate' must be 0 or 1, got {shown(negate)}", "write 'negate: 0' (dark is occupied)")
    thresholds = {}
    for key, default in (("occupied_thresh", DEFAULT_OCCUPIED_THRESH), ("free_thresh", DEFAULT_FREE_THRESH)):
        value = data.get(key, default)
        if not _is_number(value) or not 0 <= value <= 1:
            bad(
                key,
                f"'{key}' must be a probability between 0 and 1, got {shown(value)}",
                f"write e.g. '{key}: {default}'",
            )
            value = default
        thresholds[key] = float(value)
    if thresholds["free_thresh"] >= thresholds["occupied_thresh"]:
        bad("free_thresh", "'free_thresh' must be below 'occupied_thresh'", "use e.g. 0.196 and 0.65")
    mode = data.get("mode", "trinary")
    if mode not in MODES:
        bad("mode", f"'mode' must be one of {', '.join(MODES)}, got {shown(mode)}", "write 'mode: trinary'")
    if problems:
        raise WorldError(path, problems)

    image_path = Path(image) if Path(image).is_absolute() else Path(path).parent / image
    try:
        pixels = read_image(image_path, "map image")
    except InputError as exc:
        bad("image", f"the image {exc.where}: {exc.message}", exc.fix)
        raise WorldError(path, problems) from None
    occupied_top_down = occupied_pixels(
        pixels, mode, bool(negate), thresholds["occupied_thresh"], thresholds["free_thresh"]
    )
    yaw = float(origin[2]) if len(origin) == 3 else 0.0
    return RosMap(
        occupied=np.flipud(occupied_top_down),
        resolution_m=float(resolution),
        origin=(float(origin[0]), float(origin[1]), yaw),
        image=image,
        mode=mode,
        negate=int(negate),
        occupied_thresh=thresholds["occupied_thresh"],
        free_thresh=thresholds["free_thresh"],
    )


def occupied_pixels(
    pixels: np.ndarray, mode: str, negate: bool, occupied_thresh: float, free_thresh: float
) -> np.ndarray:
    """Bool [row, col] (top row first): True where a pixel is not free (occupied or unknown)."""
    full = float(np.iinfo(pixels.dtype).max) if np.issubdtype(pixels.dtype, np.integer) else 1.0
    alpha_opaque = np.ones(pixels.shape[:2], dtype=bool)
    if pixels.ndim == 3:
        if pixels.shape[2] == 4:
            alpha_opaque = pixels[..., 3] >= full
            if mode != "trinary":
                pixels = pixels[..., :3]
        # map_server averages the colour channels (their order does not matter for a mean) and,
        # in trinary mode, the alpha channel with them, opaque counting as white: nav2 map_io's
        # "to preserve existing behavior, average in alpha with color channels in Trinary mode"
        # (nav2_map_server/src/map_io.cpp, loadMapFromFile, branch humble), as ROS 1 map_server
        # did. A half-transparent white pixel is then free, a transparent black one occupied.
        shade = pixels.astype(np.float64).mean(axis=2) / full
    else:
        shade = pixels.astype(np.float64) / full
    if mode == "raw":
        percent = np.round(shade * 255)
        return ~((percent <= 100) & (percent / 100 < free_thresh))
    probability = shade if negate else 1.0 - shade
    free = probability < free_thresh
    if mode == "scale":
        free &= alpha_opaque  # scale mode reads a transparent pixel as unknown
    return ~free


def _metres(
    text_point: tuple[float, float], origin: tuple[float, float, float], cell_size_m: float
) -> tuple[int, int]:
    # The grid is the map turned by the origin's yaw about the origin (map_server's convention):
    # a map point is turned back by it before the cell is found.
    dx, dy = text_point[0] - origin[0], text_point[1] - origin[1]
    if origin[2]:
        c, s = math.cos(origin[2]), math.sin(origin[2])
        dx, dy = c * dx + s * dy, -s * dx + c * dy
    return (
        math.floor(dx / cell_size_m + _EDGE_EPS),
        math.floor(dy / cell_size_m + _EDGE_EPS),
    )


def import_ros(
    path: str | Path,
    cell_size_m: float | None = None,
    start_m: tuple[float, float] | None = None,
    goal_m: tuple[float, float] | None = None,
    name: str | None = None,
    crop: bool = False,
    robot: RobotSize | None = None,
    made_for_robot: bool = True,
) -> tuple[World, list[str]]:
    """A world from a map_server map, resampled to ``cell_size_m`` (default: its resolution,
    or the size :func:`worlds.occupancy.robot_cell_size` picks for ``robot`` when the world is
    ``made_for_robot``; otherwise ``robot`` only guides the endpoints picked).

    ``start_m`` and ``goal_m`` are positions in metres in the map frame (the frame ROS tools
    give poses in), so the origin is subtracted before finding the cell. ``crop`` first cuts
    the map to the box around its free pixels; the world's origin moves with the cut, so map
    frame positions stay the same. With a ``robot`` the endpoints are cells it fits
    (:func:`worlds.occupancy.build_world`).
    """
    path = str(path)
    ros_map = read_ros_map(path)
    resolution = ros_map.resolution_m
    cell = resolution if cell_size_m is None else cell_size_m
    height_px, width_px = ros_map.occupied.shape
    occupied, (crop_x, crop_y) = crop_to_free(ros_map.occupied) if crop else (ros_map.occupied, (0, 0))
    yaw = ros_map.origin[2]
    shift_x, shift_y = crop_x * resolution, crop_y * resolution  # the crop, along the map's own axes
    origin = (
        ros_map.origin[0] + math.cos(yaw) * shift_x - math.sin(yaw) * shift_y,
        ros_map.origin[1] + math.sin(yaw) * shift_x + math.cos(yaw) * shift_y,
        yaw,
    )
    points = {key: point for key, point in (("start", start_m), ("goal", goal_m)) if point is not None}
    notes = []
    if robot is not None and made_for_robot and cell_size_m is None:
        cell, why = robot_cell_size(
            path,
            occupied,
            resolution,
            robot,
            lambda size: {key: _metres(point, origin, size) for key, point in points.items()},
        )
        notes.append(why)
    check_size(path, occupied, resolution, cell, cropped=crop)
    obstacles = resample_any(occupied, resolution, cell)
    given = {key: f"--{key} {point[0]:g},{point[1]:g} m" for key, point in points.items()}
    cells = {key: _metres(point, origin, cell) for key, point in points.items()}
    if crop:
        notes.append(
            f"cropped to the {occupied.shape[1]}x{occupied.shape[0]} pixels around the free area, "
            f"from pixel [{crop_x}, {crop_y}] (x, y up); the world's origin is {[round(v, 9) for v in origin[:2]]} m"
        )
    if ros_map.origin[2]:
        notes.append(
            f"the origin's yaw {ros_map.origin[2]:g} rad turns the grid in the map frame: --start, --goal and "
            "every output (plan.json, sim.json, trace.csv) are in map coordinates"
        )
    resampled = "" if cell == resolution else f", resampled to {cell:g} m cells"
    if crop:
        metadata_crop = {"crop_px": [crop_x, crop_y, occupied.shape[1], occupied.shape[0]]}
    else:
        metadata_crop = {}
    metadata = {
        "source": path,
        "format": "ros_map_server",
        # The map frame position of the world's bottom-left corner: the map's origin, moved by
        # any crop. ``world export --format ros`` writes it back as the map's origin.
        "origin": [round(v, 9) for v in origin],
        "map_origin": list(ros_map.origin),
        "map_resolution_m": ros_map.resolution_m,
        "map_size_px": [width_px, height_px],
        "image": ros_map.image,
        "mode": ros_map.mode,
        "negate": ros_map.negate,
        "occupied_thresh": ros_map.occupied_thresh,
        "free_thresh": ros_map.free_thresh,
        **metadata_crop,
        **({"imported_for": robot.name} if robot is not None and made_for_robot else {}),
    }
    world, picked = build_world(
        path,
        obstacles,
        cells.get("start"),
        cells.get("goal"),
        given,
        robot=robot,
        robot_strict=made_for_robot,
        name=name or safe_name(Path(path).stem),
        description=f"ROS map {Path(path).name}: {width_px}x{height_px} px at {ros_map.resolution_m:g} m{resampled}",
        cell_size_m=float(cell),
        metadata=metadata,
    )
    return world, notes + picked


def _export_origin(world: World) -> list[float]:
    origin = world.metadata.get("origin")
    if isinstance(origin, list) and len(origin) in (2, 3) and all(_is_number(v) for v in origin):
        return [float(v) for v in origin] + ([0.0] if len(origin) == 2 else [])
    return [0.0, 0.0, 0.0]


def export_ros(world: World, stem: str = "map") -> dict[str, bytes]:
    """The files of a map_server map, ``{stem}.pgm`` (free 254, occupied 0) then ``{stem}.yaml``.

    The resolution is the world's cell size and the origin the one kept in its metadata (from
    an earlier import), else zero, so importing the result gives back the same cells. The
    image comes first so that a caller writing in order never leaves a yaml naming a missing
    image.
    """
    pixels = np.where(np.flipud(world.obstacles), OCCUPIED_PIXEL, FREE_PIXEL).astype(np.uint8)
    ok, encoded = cv2.imencode(".pgm", pixels)
    if not ok:
        raise OSError("opencv could not encode the map as PGM")
    document = {
        "image": f"{stem}.pgm",
        "mode": "trinary",
        "resolution": world.cell_size_m,
        "origin": _export_origin(world),
        "negate": 0,
        "occupied_thresh": DEFAULT_OCCUPIED_THRESH,
        "free_thresh": EXPORT_FREE_THRESH,
    }
    text = yaml.safe_dump(document, sort_keys=False, default_flow_style=None)
    return {f"{stem}.pgm": encoded.tobytes(), f"{stem}.yaml": text.encode("utf-8")}
