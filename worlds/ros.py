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

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from iqlsim.worlds.cspace import RobotSize, bottleneck, clearance_cells
from iqlsim.worlds.frames import MAP, Frame
from iqlsim.worlds.inputs import InputError, load_yaml, read_image, read_text, shown
from iqlsim.worlds.occupancy import (
    build_world,
    cells_for,
    check_size,
    resample_any,
    robot_cell_size,
    smallest_cell_size,
)
from iqlsim.worlds.world import CELL_SIZE_RANGE_M, MAX_SIDE_CELLS, Problem, World, WorldError, safe_name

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
    known: np.ndarray | None = None
    """Bool [y, x] like ``occupied``: True where the map knows the pixel (free or occupied,
    map_server's 0 to 100), False where it is unknown (-1)."""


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
    free_top_down, known_top_down = classify_pixels(
        pixels, mode, bool(negate), thresholds["occupied_thresh"], thresholds["free_thresh"]
    )
    yaw = float(origin[2]) if len(origin) == 3 else 0.0
    return RosMap(
        occupied=np.flipud(~free_top_down),
        resolution_m=float(resolution),
        origin=(float(origin[0]), float(origin[1]), yaw),
        image=image,
        mode=mode,
        negate=int(negate),
        occupied_thresh=thresholds["occupied_thresh"],
        free_thresh=thresholds["free_thresh"],
        known=np.flipud(known_top_down),
    )


def occupied_pixels(
    pixels: np.ndarray, mode: str, negate: bool, occupied_thresh: float, free_thresh: float
) -> np.ndarray:
    """Bool [row, col] (top row first): True where a pixel is not free (occupied or unknown)."""
    return ~classify_pixels(pixels, mode, negate, occupied_thresh, free_thresh)[0]


def classify_pixels(
    pixels: np.ndarray, mode: str, negate: bool, occupied_thresh: float, free_thresh: float
) -> tuple[np.ndarray, np.ndarray]:
    """Bool [row, col] arrays (top row first): which pixels are free, and which are known (free,
    occupied or, in ``scale`` mode, in between: anything but map_server's unknown -1)."""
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
        known = percent <= 100
        return known & (percent / 100 < free_thresh), known
    probability = shade if negate else 1.0 - shade
    free = probability < free_thresh
    if mode == "scale":
        free &= alpha_opaque  # scale mode reads a transparent pixel as unknown
        return free, alpha_opaque.copy()
    return free, free | (probability > occupied_thresh)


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


CROP_MARGIN_M = 0.5
"""How much unknown space the default crop keeps around the map's known area (free and occupied
pixels), each side: enough to show the outer walls whole with a little of the unknown beyond,
so the picture frames the map, without the large unknown field SLAM maps are mostly made of.
The cut falls on the uncropped map's cell lines (:func:`_on_cell_lines`), so at the same cell
size the cells are the same either way, and planning is too: the unknown is obstacle, and so is
the outside of the grid."""


def known_box(known: np.ndarray, resolution_m: float) -> tuple[int, int, int, int] | None:
    """(x, y, width, height) in pixels (y up) of the box around the known pixels grown by
    :data:`CROP_MARGIN_M` each side and clipped to the map; None if the map knows no pixel."""
    ys, xs = np.nonzero(known)
    if xs.size == 0:
        return None
    margin = math.ceil(CROP_MARGIN_M / resolution_m - 1e-9)
    height, width = known.shape
    x0, y0 = max(0, int(xs.min()) - margin), max(0, int(ys.min()) - margin)
    x1, y1 = min(width, int(xs.max()) + 1 + margin), min(height, int(ys.max()) + 1 + margin)
    return x0, y0, x1 - x0, y1 - y0


def _on_cell_lines(box, pixels_per_cell: float, width_px: int, height_px: int) -> tuple[int, int, int, int]:
    """``box`` (x, y, width, height in pixels) grown to the lines of cells ``pixels_per_cell``
    pixels wide counted from the map's corner, when a cell is a whole number of pixels (cells of
    a fractional number of pixels have no common lines with any cut), and clipped to the map."""
    step = round(pixels_per_cell)
    if step <= 1 or abs(pixels_per_cell - step) > 1e-9:
        return box
    x, y, w, h = box
    x0, y0 = x // step * step, y // step * step
    x1, y1 = min(width_px, -(-(x + w) // step) * step), min(height_px, -(-(y + h) // step) * step)
    return x0, y0, x1 - x0, y1 - y0


def _cropped(ros_map, box) -> tuple[np.ndarray, int, int, tuple[float, float, float], Frame]:
    """The map's occupancy cut to ``box`` (None: the whole map), the cut's corner in pixels, and
    the world's origin and frame: the map's origin moved by the cut along the map's own axes."""
    if box is None:
        occupied, crop_x, crop_y = ros_map.occupied, 0, 0
    else:
        crop_x, crop_y, crop_w, crop_h = box
        occupied = ros_map.occupied[crop_y : crop_y + crop_h, crop_x : crop_x + crop_w].copy()
    yaw = ros_map.origin[2]
    shift_x, shift_y = crop_x * ros_map.resolution_m, crop_y * ros_map.resolution_m
    origin = (
        ros_map.origin[0] + math.cos(yaw) * shift_x - math.sin(yaw) * shift_y,
        ros_map.origin[1] + math.sin(yaw) * shift_x + math.cos(yaw) * shift_y,
        yaw,
    )
    return occupied, crop_x, crop_y, origin, Frame(MAP, *(round(v, 9) for v in origin))


def _shown_m(point) -> str:
    """A map-frame position as messages write it: ``(1.1, -0.45) m``."""
    return f"({float(point[0]):.6g}, {float(point[1]):.6g}) m"


def _to_map(frame: Frame, grid_point) -> tuple[float, float]:
    x, y = frame.points_out(np.array([grid_point], dtype=float))[0]
    return float(round(x, 9)), float(round(y, 9))


def _cell_centre_m(frame: Frame, cell: tuple[int, int], cell_size_m: float) -> tuple[float, float]:
    return _to_map(frame, ((cell[0] + 0.5) * cell_size_m, (cell[1] + 0.5) * cell_size_m))


def _check_points_on_map(path: str, ros_map: RosMap, points: dict) -> None:
    """A given start or goal lies on the map, on a free pixel: else one line in map metres."""
    height, width = ros_map.occupied.shape
    for key, point in points.items():
        px, py = _metres(point, ros_map.origin, ros_map.resolution_m)
        where = f"the {key} {_shown_m(point)}"
        if not (0 <= px < width and 0 <= py < height):
            turned = f", turned by {ros_map.origin[2]:g} rad" if ros_map.origin[2] else ""
            corner = _shown_m(ros_map.origin[:2])
            size = f"{width * ros_map.resolution_m:g} x {height * ros_map.resolution_m:g} m"
            raise WorldError.single(
                path,
                None,
                None,
                f"{where} is off the map, which is {size} from its origin {corner}{turned} in frame 'map'",
                f"give a {key} inside the map, in map-frame metres as RViz shows them",
            )
        if ros_map.occupied[py, px]:
            if _inside_an_obstacle(ros_map, px, py):
                what = "inside an obstacle"
            else:
                what = (
                    "in unknown space, outside the area the map knows (the planner takes it for an obstacle)"
                )
            raise WorldError.single(
                path,
                None,
                None,
                f"{where} is {what}",
                f"give a {key} in free space, or leave it out to have one picked",
            )


def _inside_an_obstacle(ros_map: RosMap, px: int, py: int) -> bool:
    """Whether the non-free pixel (px, py) is part of an obstacle: occupied, or unknown space
    that occupied pixels enclose (SLAM marks a pillar's outline, and its inside stays unknown),
    rather than unknown space reaching the map's edge, which is the area no scan saw."""
    if ros_map.known is None or ros_map.known[py, px]:
        return True
    _, labels = cv2.connectedComponents((~ros_map.known).astype(np.uint8), connectivity=4)
    region = labels[py, px]
    edges = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    return not bool((edges == region).any())


def _check_robot_room(
    path: str,
    obstacles: np.ndarray,
    cell_size_m: float,
    frame: Frame,
    points: dict,
    cells: dict,
    robot: RobotSize,
    grid: str,
) -> None:
    """A given start or goal leaves ``robot`` room, and the two are connected for it, on the grid
    of ``obstacles`` (``grid`` says which, for the message): else one line in map metres."""
    clearance = clearance_cells(obstacles)
    for key, cell in cells.items():
        room = clearance[cell[1], cell[0]] * cell_size_m
        if room < robot.clearance_m - 1e-9:
            raise WorldError.single(
                path,
                None,
                None,
                f"the {key} {_shown_m(points[key])} is {room:.3g} m from an obstacle{grid}; {robot.name} needs "
                f"{robot.clearance_m:.3g} m",
                f"give a {key} further from the walls, or leave it out to have one picked",
            )
    if len(cells) == 2:
        way = bottleneck(clearance, cells["start"], cells["goal"])
        if way.clearance_cells * cell_size_m < robot.clearance_m - 1e-9:
            narrowest = _cell_centre_m(frame, way.cell, cell_size_m)
            raise WorldError.single(
                path,
                None,
                None,
                f"{robot.name} needs {robot.clearance_m:.3g} m from obstacles, but the widest way from the start "
                f"{_shown_m(points['start'])} to the goal {_shown_m(points['goal'])} narrows to "
                f"{way.clearance_cells * cell_size_m:.3g} m at {_shown_m(narrowest)}{grid}",
                "give endpoints in the same open area, or a smaller --robot",
            )


_CELL = re.compile(r"cell \[(-?\d+), (-?\d+)\]")


def _cells_to_metres(exc: WorldError, frame: Frame, cell_size_m: float) -> WorldError:
    """``exc`` with every ``cell [x, y]`` of the grid of ``cell_size_m`` named by its centre in
    the map frame: a ROS user reads positions in map metres, never in the tool's cells."""

    def metres(match: re.Match) -> str:
        return "cell at " + _shown_m(_cell_centre_m(frame, (int(match[1]), int(match[2])), cell_size_m))

    return WorldError(
        exc.path,
        [
            dataclasses.replace(p, message=_CELL.sub(metres, p.message), fix=_CELL.sub(metres, p.fix))
            for p in exc.problems
        ],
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
    give poses in), so the origin is subtracted before finding the cell; every message about
    them names map-frame metres. ``crop`` first cuts the map to the box around its known
    pixels plus :data:`CROP_MARGIN_M` (``world import`` does by default; its ``--no-crop``
    keeps the whole map); the world's origin moves with the cut, so map frame positions stay
    the same. With a ``robot`` the endpoints are cells it fits
    (:func:`worlds.occupancy.build_world`).
    """
    path = str(path)
    ros_map = read_ros_map(path)
    resolution = ros_map.resolution_m
    cell = resolution if cell_size_m is None else cell_size_m
    height_px, width_px = ros_map.occupied.shape
    box = known_box(ros_map.known, resolution) if ros_map.known is not None else None
    whole = box is None or box == (0, 0, width_px, height_px)
    occupied, crop_x, crop_y, origin, frame = _cropped(ros_map, box if crop and not whole else None)
    points = {key: point for key, point in (("start", start_m), ("goal", goal_m)) if point is not None}
    _check_points_on_map(path, ros_map, points)
    notes = []
    strict_robot = robot is not None and made_for_robot
    if strict_robot and cell_size_m is None:
        try:
            # Each candidate judged on the crop it would get (cut on its own cell lines).
            def cut(size: float):
                return _cropped(ros_map, _on_cell_lines(box, size / resolution, width_px, height_px))

            def cells_at(size: float):
                at = cut(size)[3] if crop and not whole else origin
                return {key: _metres(point, at, size) for key, point in points.items()}

            cell, why = robot_cell_size(
                path,
                occupied,
                resolution,
                robot,
                cells_at,
                (lambda factor: cut(factor * resolution)[0]) if crop and not whole else None,
            )
        except WorldError as exc:
            # No cell size leaves the robot room: say where on the finest grid, the map's own
            # pixels, if the trouble shows there (a start or goal too near a wall, or a narrow
            # way between them), else what robot_cell_size found, in metres.
            pixels = {key: _metres(point, origin, resolution) for key, point in points.items()}
            _check_robot_room(
                path,
                occupied,
                resolution,
                frame,
                points,
                pixels,
                robot,
                f" (on the map's own {resolution:g} m pixels)",
            )
            finest = max(1, round(smallest_cell_size(*occupied.shape[::-1], resolution) / resolution))
            raise _cells_to_metres(exc, frame, round(finest * resolution, 9)) from None
        notes.append(why)
    if crop and not whole:
        # Cut on the uncropped map's cell lines, so that the cells are the --no-crop import's own
        # (a cut at an odd pixel would shift every 2-pixel cell by half a cell).
        box = _on_cell_lines(box, cell / resolution, width_px, height_px)
        occupied, crop_x, crop_y, origin, frame = _cropped(ros_map, box)
    _check_size(path, ros_map, occupied, cell, crop, box, whole)
    obstacles = resample_any(occupied, resolution, cell)
    given = {key: f"--{key} {point[0]:g},{point[1]:g} m" for key, point in points.items()}
    cells = {key: _metres(point, origin, cell) for key, point in points.items()}
    for key, at in cells.items():
        if obstacles[at[1], at[0]]:
            centre = _cell_centre_m(frame, at, cell)
            raise WorldError.single(
                path,
                None,
                None,
                f"the {key} {_shown_m(points[key])} is free on the map, but an obstacle overlaps the {cell:g} m cell "
                f"around it (centre {_shown_m(centre)})",
                f"give a {key} further from the obstacle, or a finer --cell-size",
            )
    if strict_robot:
        _check_robot_room(path, obstacles, cell, frame, points, cells, robot, f" with {cell:g} m cells")
    for key, at in cells.items():
        centre = _cell_centre_m(frame, at, cell)
        if math.dist(centre, points[key]) > 1e-9:
            notes.append(
                f"the {key} {_shown_m(points[key])} is moved to {_shown_m(centre)}, the centre of its {cell:g} m "
                "cell (plans go from cell centre to cell centre)"
            )
    if crop and not whole:
        notes.append(
            f"cropped to the {occupied.shape[1]}x{occupied.shape[0]} pixels of the map's known area plus "
            f"{CROP_MARGIN_M:g} m (of {width_px}x{height_px}, {1 - ros_map.known.mean():.0%} unknown), from pixel "
            f"[{crop_x}, {crop_y}] (x, y up); the world's origin is {_shown_m(origin[:2])}; --no-crop keeps the whole map"
        )
    if ros_map.origin[2]:
        notes.append(
            f"the origin's yaw {ros_map.origin[2]:g} rad turns the grid in the map frame: --start, --goal and "
            "every output (plan.json, sim.json, trace.csv) are in map coordinates"
        )
    resampled = "" if cell == resolution else f", resampled to {cell:g} m cells"
    if crop and not whole:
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
    try:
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
    except WorldError as exc:
        raise _cells_to_metres(exc, frame, cell) from None
    return world, notes + [_picked_in_metres(note, frame, world) for note in picked]


_PICKED = re.compile(r"(the start |the goal |from )\[(-?\d+), (-?\d+)\]")


def _picked_in_metres(note: str, frame: Frame, world: World) -> str:
    """The importer's note on the endpoints it picked, naming them in map metres (their cells'
    centres) where it names cells."""

    def metres(match: re.Match) -> str:
        centre = _cell_centre_m(frame, (int(match[2]), int(match[3])), world.cell_size_m)
        return f"{match[1]}{_shown_m(centre)}"

    return _PICKED.sub(metres, note).replace("([x, y] cells, ", "(")


def _check_size(
    path: str,
    ros_map: RosMap,
    occupied: np.ndarray,
    cell_size_m: float,
    crop: bool,
    box: tuple[int, int, int, int] | None,
    whole: bool,
) -> None:
    """:func:`worlds.occupancy.check_size`, its fix naming the crop as ``world import`` offers it
    (the default; ``--no-crop`` turns it off) where the crop would make the map fit."""
    try:
        check_size(path, occupied, ros_map.resolution_m, cell_size_m, cropped=True)
    except WorldError as exc:
        problem = exc.problems[0]
        fits = (
            not crop
            and not whole
            and max(cells_for(n, ros_map.resolution_m, cell_size_m) for n in box[2:]) <= MAX_SIDE_CELLS
        )
        if not fits:
            raise
        fix = (
            f"leave out --no-crop: the crop to the map's known area plus {CROP_MARGIN_M:g} m keeps "
            f"{box[2]}x{box[3]} pixels; or {problem.fix}"
        )
        raise WorldError.single(path, None, None, problem.message, fix) from None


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
