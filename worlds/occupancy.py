"""From a map made of pixels to a planner world: resampling, the size cap, start and goal.

Every importer (ROS map_server, plain PNG, MovingAI) ends here, so the rules are the same for
all of them: a planner cell is occupied if any pixel overlapping it is, a world is at most
``MAX_SIDE_CELLS`` a side, and a missing start or goal is picked far apart in the largest
connected free region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from iqlsim.worlds.check import BOXED_IN_MAX_MOVES
from iqlsim.worlds.cspace import RobotSize, bottleneck, clearance_cells, inflate
from iqlsim.worlds.lattice import free_regions, legal_moves, reachable, step_distances
from iqlsim.worlds.world import MAX_SIDE_CELLS, Problem, World, WorldError

_EPS = 1e-6
"""Tolerance, in pixels, for cell edges that fall on pixel edges up to float rounding."""


def _axis_spans(n_px: int, ratio: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per cell along one axis: first pixel, one past the last pixel, and whether it overhangs."""
    n_cells = max(1, math.ceil(n_px / ratio - _EPS))
    edges = np.arange(n_cells + 1) * ratio
    low = np.floor(edges[:-1] + _EPS).astype(np.int64)
    high = np.ceil(edges[1:] - _EPS).astype(np.int64)
    overhang = high > n_px
    return np.clip(low, 0, n_px), np.clip(high, 0, n_px), overhang


def resample_any(occupied: np.ndarray, resolution_m: float, cell_size_m: float) -> np.ndarray:
    """Occupancy of square cells of ``cell_size_m`` over pixels of ``resolution_m``.

    ``occupied`` is bool [y, x] with y = 0 the bottom row, so cells are counted from the map's
    origin (its bottom-left corner) and the origin stays the world's bottom-left corner. A cell
    is occupied if any pixel overlapping it is; a cell that reaches past the map's edge is
    occupied too, since what lies beyond the map is unknown.
    """
    ratio = cell_size_m / resolution_m
    if abs(ratio - 1.0) < _EPS:
        return occupied.copy()
    rows_low, rows_high, rows_over = _axis_spans(occupied.shape[0], ratio)
    cols_low, cols_high, cols_over = _axis_spans(occupied.shape[1], ratio)
    # Summed-area table: the occupied count of any pixel rectangle in four lookups.
    table = np.zeros((occupied.shape[0] + 1, occupied.shape[1] + 1), dtype=np.int64)
    table[1:, 1:] = occupied.astype(np.int64).cumsum(axis=0).cumsum(axis=1)
    count = (
        table[rows_high[:, None], cols_high[None, :]]
        - table[rows_low[:, None], cols_high[None, :]]
        - table[rows_high[:, None], cols_low[None, :]]
        + table[rows_low[:, None], cols_low[None, :]]
    )
    return (count > 0) | rows_over[:, None] | cols_over[None, :]


def cells_for(n_px: int, resolution_m: float, cell_size_m: float) -> int:
    """How many cells of ``cell_size_m`` cover ``n_px`` pixels of ``resolution_m``."""
    return max(1, math.ceil(n_px * resolution_m / cell_size_m - _EPS))


def smallest_cell_size(width_px: int, height_px: int, resolution_m: float) -> float:
    """The smallest whole multiple of the resolution that fits the map in ``MAX_SIDE_CELLS``."""
    factor = max(1, math.ceil(max(width_px, height_px) / MAX_SIDE_CELLS))
    while cells_for(max(width_px, height_px), resolution_m, factor * resolution_m) > MAX_SIDE_CELLS:
        factor += 1
    return round(factor * resolution_m, 9)


def free_box(occupied: np.ndarray) -> tuple[int, int, int, int] | None:
    """(x, y, width, height) in pixels of the smallest box holding every free pixel."""
    ys, xs = np.nonzero(~occupied)
    if xs.size == 0:
        return None
    return int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)


def crop_to_free(occupied: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
    """``occupied`` [y, x] cut to :func:`free_box`, and the box's bottom-left pixel (x, y).

    Maps from SLAM are mostly unknown space around the area the robot saw; cutting it away
    keeps the world small without losing a single free pixel.
    """
    box = free_box(occupied)
    if box is None:
        return occupied, (0, 0)
    x, y, width, height = box
    return occupied[y : y + height, x : x + width].copy(), (x, y)


def check_size(
    path: str,
    occupied: np.ndarray,
    resolution_m: float,
    cell_size_m: float,
    cropped: bool,
    resolution_option: bool = False,
) -> None:
    """Raise a :class:`WorldError` suggesting ``--cell-size`` (or ``--crop``) for a too-big world.

    ``resolution_option``: the map's resolution is not its own but ``--resolution``'s, which was
    not given (a plain image: a pixel is a cell of ``--cell-size``); then a larger ``--cell-size``
    alone only makes the pixels larger too, and the fix names both options.
    """
    height_px, width_px = occupied.shape
    width = cells_for(width_px, resolution_m, cell_size_m)
    height = cells_for(height_px, resolution_m, cell_size_m)
    if width <= MAX_SIDE_CELLS and height <= MAX_SIDE_CELLS:
        return
    suggested = smallest_cell_size(width_px, height_px, resolution_m)
    gives = f"{cells_for(width_px, resolution_m, suggested)}x{cells_for(height_px, resolution_m, suggested)} cells"
    fix = (
        f"a pixel is one cell unless --resolution says what a pixel measures: give --resolution "
        f"{resolution_m:g} --cell-size {suggested:g} or larger; {suggested:g} gives {gives}"
        if resolution_option
        else f"resample it with --cell-size {suggested:g} or larger; {suggested:g} gives {gives}"
    )
    box = None if cropped else free_box(occupied)
    if (
        box is not None
        and max(cells_for(box[2], resolution_m, cell_size_m), cells_for(box[3], resolution_m, cell_size_m))
        <= MAX_SIDE_CELLS
    ):
        fix = f"add --crop to keep only the {box[2]}x{box[3]} pixels around the free area, or " + fix
    raise WorldError.single(
        path,
        None,
        None,
        f"the map would be {width}x{height} cells of {cell_size_m:g} m, more than the "
        f"{MAX_SIDE_CELLS} cells a side a world may have",
        fix,
    )


KEEP_AREA = 0.8
"""``world import --robot`` takes the coarsest cells that keep this share of the free area the
best candidate leaves the robot."""


def robot_cell_size(
    path: str,
    occupied: np.ndarray,
    resolution_m: float,
    robot: RobotSize,
    cells_at=None,
    occupied_at=None,
) -> tuple[float, str]:
    """The cell size ``world import --robot`` picks for a map of pixels, and a note saying why.

    Candidates are whole multiples of the map's resolution, from the smallest that fits the
    size cap up to the robot's footprint radius (coarser cells than that lose passages the
    robot fits: a passage loses up to half a cell to where the cells' centres fall). Each is
    judged by the largest connected area the robot fits in its configuration space; the
    coarsest that keeps ``KEEP_AREA`` of the best wins, since fewer cells train faster.
    ``cells_at(cell_size)`` gives the user's own start and goal cells, if any: a candidate
    must keep both where the robot fits, connected. ``occupied_at(factor)``, if given, is the
    map's pixels to judge cells of ``factor`` pixels on (a crop cut on those cells' lines:
    ``worlds.ros``), else ``occupied`` for every candidate.
    """
    height_px, width_px = occupied.shape
    smallest = max(1, round(smallest_cell_size(width_px, height_px, resolution_m) / resolution_m))
    largest = max(smallest, math.floor(robot.footprint_radius_m / resolution_m + 1e-9))
    areas = {}
    for factor in range(smallest, largest + 1):
        cell = round(factor * resolution_m, 9)
        pixels = occupied if occupied_at is None else occupied_at(factor)
        space = inflate(resample_any(pixels, resolution_m, cell), cell, robot.clearance_m)
        count, labels = free_regions(space)
        if count == 0:
            areas[cell] = 0.0
            continue
        wanted = cells_at(cell) if cells_at is not None else {}
        if wanted:
            picked = [
                labels[y, x] if 0 <= x < space.shape[1] and 0 <= y < space.shape[0] else 0
                for x, y in wanted.values()
            ]
            if 0 in picked or len(set(picked)) > 1:
                areas[cell] = 0.0
                continue
            region = picked[0]
        else:
            region = int(np.argmax(np.bincount(labels.reshape(-1))[1:])) + 1
        areas[cell] = float((labels == region).sum()) * cell * cell
    best = max(areas.values())
    if best == 0.0:
        finest = min(areas)
        wanted = cells_at(finest) if cells_at is not None else {}
        obstacles = resample_any(occupied, resolution_m, finest)
        height, width = obstacles.shape
        inside = all(0 <= x < width and 0 <= y < height for x, y in wanted.values())
        if len(wanted) == 2 and inside:
            way = bottleneck(clearance_cells(obstacles), wanted["start"], wanted["goal"])
            what = (
                f"the widest way from the given start to the goal narrows to {way.clearance_cells * finest:.3g} m "
                f"at cell {list(way.cell)} of the {finest:g} m grid"
            )
        else:
            what = "no two connected cells leave it that much room"
        raise WorldError.single(
            path,
            None,
            None,
            f"{robot.name} needs {robot.clearance_m:.3g} m from obstacles, but {what} (tried cells of "
            f"{finest:g} to {max(areas):g} m)",
            "give endpoints in the same open area, or a smaller --robot",
        )
    chosen = max(cell for cell, area in areas.items() if area >= KEEP_AREA * best)
    note = (
        f"chose {chosen:g} m cells for {robot.name}: the coarsest multiple of the map's {resolution_m:g} m pixels "
        f"up to its footprint radius ({robot.footprint_radius_m:.3g} m) that leaves it at least "
        f"{KEEP_AREA:.0%} of the best free area ({areas[chosen]:.3g} of {best:.3g} m^2 where it fits)"
    )
    return chosen, note


@dataclass(frozen=True)
class Endpoints:
    """A start and a goal, with a sentence saying how each was chosen (for the user)."""

    start: tuple[int, int]
    goal: tuple[int, int]
    note: str | None


def _farthest(obstacles: np.ndarray, origin: tuple[int, int]) -> tuple[tuple[int, int], int]:
    """The reachable cell most moves from ``origin``, preferring cells that are not boxed in.

    The far ends of a scanned map's free area are often one-pixel nooks with a single legal
    move (what ``check_world`` warns about), so cells with more than ``BOXED_IN_MAX_MOVES``
    legal moves are preferred where any are reachable. On an 8-connected lattice many cells
    tie on moves (a whole column of a room is five moves away); the tie goes to the one
    farthest in a straight line, then to the first in [y, x] order, so the choice is
    deterministic and looks "far apart" to a person.
    """
    distance = step_distances(obstacles, origin)
    roomy = (distance >= 0) & (legal_moves(obstacles).sum(axis=0) > BOXED_IN_MAX_MOVES)
    candidates = np.where(roomy, distance, -1) if roomy.any() else distance
    ys, xs = np.nonzero(candidates == candidates.max())
    straight = np.hypot(xs - origin[0], ys - origin[1])
    best = int(np.flatnonzero(straight == straight.max())[0])  # nonzero lists cells in [y, x] order
    x, y = int(xs[best]), int(ys[best])
    return (x, y), int(distance[y, x])


def choose_endpoints(
    path: str,
    obstacles: np.ndarray,
    start: tuple[int, int] | None,
    goal: tuple[int, int] | None,
    robot: str | None = None,
) -> Endpoints:
    """Fill in a missing start or goal: far apart, in the largest connected free region.

    With neither given, a double sweep (the farthest cell from the region's first cell, then
    the farthest from that) finds two cells close to the region's longest shortest path. With
    one given, the other is the cell farthest from it. ``obstacles`` is the robot's
    configuration space when there is a ``robot`` (named in the notes), so both are cells the
    robot fits, never a gap narrower than it.
    """
    if start is not None and goal is not None:
        return Endpoints(start, goal, None)
    if start is not None or goal is not None:
        given = start if start is not None else goal
        other, moves = _farthest(obstacles, given)
        if moves == 0:
            raise WorldError.single(
                path,
                None,
                None,
                f"no free cell can be reached from {list(given)}",
                "give both --start and --goal",
            )
        which = "goal" if start is not None else "start"
        fits = "" if robot is None else f" where {robot} fits"
        note = f"picked the {which} {list(other)}, the cell{fits} farthest ({moves} moves) from {list(given)}"
        return Endpoints(given, other, note) if start is not None else Endpoints(other, given, note)
    count, labels = free_regions(obstacles)
    if count == 0:
        raise WorldError.single(
            path, None, None, "the map has no free cell", "check the map's thresholds and negate"
        )
    sizes = np.bincount(labels.reshape(-1), minlength=count + 1)[1:]
    region = int(np.argmax(sizes)) + 1  # labels follow [y, x] raster order: deterministic ties
    if sizes[region - 1] < 2:
        raise WorldError.single(
            path, None, None, "no two free cells are connected", "check the map's thresholds and negate"
        )
    first = int(np.flatnonzero(labels.reshape(-1) == region)[0])
    seed = (first % obstacles.shape[1], first // obstacles.shape[1])
    picked_start, _ = _farthest(obstacles, seed)
    picked_goal, moves = _farthest(obstacles, picked_start)
    fits = "" if robot is None else f" where {robot} fits"
    note = (
        f"picked the start {list(picked_start)} and the goal {list(picked_goal)} ([x, y] cells, "
        f"{moves} moves apart) in the largest of {count} free regions{fits} ({int(sizes[region - 1])} cells)"
    )
    return Endpoints(picked_start, picked_goal, note)


def _check_robot_endpoints(path, obstacles, cell_size_m, robot, start, goal, given) -> None:
    """A given start or goal must be a cell the robot fits, and the two connected for it."""
    clearance = clearance_cells(obstacles) * cell_size_m
    for key, point in (("start", start), ("goal", goal)):
        if point is not None and clearance[point[1], point[0]] < robot.clearance_m - 1e-9:
            raise WorldError.single(
                path,
                None,
                None,
                f"{given[key]} is cell {list(point)}, {clearance[point[1], point[0]]:.3g} m from an obstacle; "
                f"{robot.name} needs {robot.clearance_m:.3g} m",
                f"give a {key} further from the walls, or leave it out to have one picked",
            )
    if start is not None and goal is not None:
        way = bottleneck(clearance_cells(obstacles), start, goal)
        if way.clearance_cells * cell_size_m < robot.clearance_m - 1e-9:
            raise WorldError.single(
                path,
                None,
                None,
                f"{robot.name} needs {robot.clearance_m:.3g} m from obstacles, but the widest way from "
                f"{given['start']} to {given['goal']} narrows to {way.clearance_cells * cell_size_m:.3g} m at "
                f"cell {list(way.cell)} with {cell_size_m:g} m cells",
                "give endpoints in the same open area, a finer --cell-size, or a smaller --robot",
            )


def build_world(
    path: str,
    obstacles: np.ndarray,
    start: tuple[int, int] | None,
    goal: tuple[int, int] | None,
    given: dict[str, str],
    robot: RobotSize | None = None,
    robot_strict: bool = True,
    **fields,
) -> tuple[World, list[str]]:
    """The imported :class:`World` and notes for the user, or a :class:`WorldError`.

    ``start`` and ``goal`` are cells (None to pick one); ``given`` says how the user wrote each
    (for example ``"--start 1.5,2 m"``) so that errors name what the user typed. With a
    ``robot``, picked endpoints are cells it fits (worlds/cspace.py) and, ``robot_strict``, given
    ones must be; not strict, the robot only guides the picking, and where it fits nowhere
    the endpoints are picked on the grid as drawn.
    ``fields`` are the remaining :class:`World` fields (name, description, cell_size_m, metadata).
    """
    height, width = obstacles.shape
    problems = []
    for key, point in (("start", start), ("goal", goal)):
        if point is None:
            continue
        x, y = point
        if not (0 <= x < width and 0 <= y < height):
            problems.append(
                (
                    f"{given[key]} is cell {list(point)}, off the {width}x{height} world",
                    f"give a {key} inside the map",
                )
            )
        elif obstacles[y, x]:
            problems.append(
                (f"{given[key]} is cell {list(point)}, which is an obstacle", f"give a {key} on a free cell")
            )
    if start is not None and start == goal:
        problems.append(
            (f"{given['start']} and {given['goal']} are the same cell {list(start)}", "move the goal")
        )
    if problems:
        raise WorldError(path, [Problem(None, None, message, fix) for message, fix in problems])
    space, fitting = obstacles, None
    if robot is not None:
        inflated = inflate(obstacles, fields["cell_size_m"], robot.clearance_m)
        if robot_strict:
            _check_robot_endpoints(path, obstacles, fields["cell_size_m"], robot, start, goal, given)
        given_fit = all(p is None or not inflated[p[1], p[0]] for p in (start, goal))
        if robot_strict or (
            given_fit and np.bincount(free_regions(inflated)[1].reshape(-1))[1:].max(initial=0) >= 2
        ):
            space, fitting = inflated, robot.name
    endpoints = choose_endpoints(path, space, start, goal, fitting)
    if not reachable(obstacles, endpoints.start)[endpoints.goal[1], endpoints.goal[0]]:
        raise WorldError.single(
            path,
            None,
            None,
            f"the goal {list(endpoints.goal)} cannot be reached from the start {list(endpoints.start)}",
            "pick both in the same free region (diagonal moves may not cut corners), or leave one out to have it picked",
        )
    world = World(obstacles=obstacles, start=endpoints.start, goal=endpoints.goal, source=path, **fields)
    return world, [endpoints.note] if endpoints.note else []
