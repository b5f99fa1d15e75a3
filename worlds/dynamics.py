"""Moving and unknown obstacles: what a world file declares, and where each body is at time t.

The planner plans on the static grid (:class:`worlds.world.World` stays what it is for it);
what moves, or stands where the planner's map shows free space, is ``world.dynamics``, a
:class:`Dynamics` that is empty for every world without the keys below. Three keys declare it:

- ``moving:`` obstacles that follow a path (cells or metres in the world's frame) at a constant
  speed from a start time, ``once`` (then stand at its end), ``loop`` (back to the first point
  along a closing leg) or ``pingpong`` (back along the path);
- ``walkers:`` groups of seeded random walkers (count, speed, region, seed), expanded here into
  ordinary moving obstacles: a walk cell to cell over the lattice's legal moves, drawn from
  ``numpy.random.default_rng([seed, group index])``, so the same file gives the same walkers bit
  for bit;
- ``unknown:`` standing obstacles absent from the planner's map (a closed door, a parked cart),
  there from ``appears_at`` seconds on.

Every key of an entry is declared once, as a field of :class:`MovingSpec`, :class:`WalkerSpec`
or :class:`UnknownSpec` carrying a :class:`Key` (its kind, its range as a
:class:`core.bounds.Bound`, its meaning): the reader below checks a file against those
declarations and :mod:`worlds.schema` writes the JSON Schema from the same ones.

What the simulator asks: ``world.dynamics.bodies[k]`` is obstacle k; ``.shape`` what it is
(a box's length along its heading and width, a cylinder's radius; the height) and
``.pose_at(t)`` where it is at sim time ``t`` (centre, heading, velocity), ``.present_at(t)``
whether it is there yet; ``.footprint_at(t)`` its outline on the floor. All of them are pure,
deterministic functions of their declaration and ``t`` (plain float arithmetic).
"""

from __future__ import annotations

import dataclasses
import math
import re
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

from iqlsim.core.bounds import Bound, shown_value
from iqlsim.core.text import shown
from iqlsim.worlds.limits import (
    MAX_BODIES,
    MAX_ENTRIES,
    MAX_PATH_POINTS,
    OBSTACLE_HEIGHT,
    OBSTACLE_SIZE,
    OBSTACLE_SPEED,
    OBSTACLE_TIME,
    OBSTACLE_YAW,
    WALKER_COUNT,
    WALKER_SEED,
    WALKER_STEPS,
)

BOX, CYLINDER = "box", "cylinder"
SHAPES = (BOX, CYLINDER)
ONCE, LOOP, PINGPONG = "once", "loop", "pingpong"
MODES = (ONCE, LOOP, PINGPONG)
WALKER_MODES = (PINGPONG, ONCE)
"""A walker's path is a walk over neighbouring cells: ``loop``'s closing leg from its last cell
straight back to its first could cross a wall, so walkers go back and forth, or once."""

PERSON_RADIUS_M = 0.25
"""A person's footprint, about 0.5 m across at the shoulders: the default cylinder."""
PERSON_HEIGHT_M = 1.7
STANDING_HEIGHT_M = 1.0
"""An unknown obstacle's default height (a cart, a door's lower part: above any 2D LiDAR)."""

WALKER_PERSISTENCE = 0.7
"""Chance that a walker keeps its direction at a cell where it may: people walk straight
rather than turning at every cell."""
EDGE_M = 1e-9
"""A leg that only grazes an obstacle cell's edge or corner does not pass through it."""
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


# -- declarations -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Key:
    """One key of an entry: the kind of value, its range and what it means (reader and schema)."""

    kind: str
    """``number``, ``integer``, ``choice``, ``name``, ``point`` ([x, y]), ``points`` (a path),
    ``pair`` ([a, b], each in ``bound``) or ``region`` ([[x0, y0], [x1, y1]] whole cells)."""
    doc: str
    bound: Bound | None = None
    choices: tuple[str, ...] = ()
    unit: str = ""


def _key(default: Any = dataclasses.MISSING, **key: Any) -> Any:
    return field(default=default, metadata={"key": Key(**key)})


def declared_keys(spec: type) -> list[tuple[str, Key, Any]]:
    """(yaml key, declaration, default or MISSING) of every key of an entry, in order."""
    return [(item.name, item.metadata["key"], item.default) for item in dataclasses.fields(spec)]


# The shape's four keys, the same in every entry (a field is made afresh for each class).
def _shape_key(default: str) -> Any:
    return _key(default, kind="choice", doc="the body's shape", choices=SHAPES)


def _radius_key() -> Any:
    return _key(
        None,
        kind="number",
        doc=f"a cylinder's radius (default {PERSON_RADIUS_M})",
        bound=OBSTACLE_SIZE,
        unit="m",
    )


def _size_key() -> Any:
    return _key(
        None,
        kind="pair",
        doc="a box's [length, width], its length along its heading",
        bound=OBSTACLE_SIZE,
        unit="m",
    )


def _height_key(default: float) -> Any:
    return _key(default, kind="number", doc="the body's height", bound=OBSTACLE_HEIGHT, unit="m")


@dataclass(frozen=True)
class MovingSpec:
    """An entry of ``moving:``: a body that follows a path at a constant speed."""

    speed: float = _key(kind="number", doc="its speed along the path", bound=OBSTACLE_SPEED, unit="m/s")
    path: tuple[tuple[float, float], ...] | None = _key(
        None, kind="points", doc="cells [x, y] (a cell's number is its centre), at least two; or path_m"
    )
    path_m: tuple[tuple[float, float], ...] | None = _key(
        None, kind="points", doc="metres [x, y] in the world's frame, at least two; or path", unit="m"
    )
    mode: str = _key(
        ONCE,
        kind="choice",
        doc="once: stop at the end; loop: back to the first point and round again; pingpong: back along the path",
        choices=MODES,
    )
    start_time: float = _key(
        0.0,
        kind="number",
        doc="the time it sets off (until then it stands at its first point)",
        bound=OBSTACLE_TIME,
        unit="s",
    )
    name: str = _key(
        "", kind="name", doc="its name in traces and reports (default moving_N, N its place in the list)"
    )
    shape: str = _shape_key(CYLINDER)
    radius: float | None = _radius_key()
    size: tuple[float, float] | None = _size_key()
    height: float = _height_key(PERSON_HEIGHT_M)


@dataclass(frozen=True)
class WalkerSpec:
    """An entry of ``walkers:``: ``count`` seeded random walkers in a region of cells."""

    count: int = _key(kind="integer", doc="the number of walkers in the group", bound=WALKER_COUNT)
    speed: float = _key(
        kind="number", doc="each walker's speed along its walk", bound=OBSTACLE_SPEED, unit="m/s"
    )
    seed: int = _key(
        0, kind="integer", doc="the seed of the walks (with the group's place in the list)", bound=WALKER_SEED
    )
    region: tuple[tuple[int, int], tuple[int, int]] | None = _key(
        None,
        kind="region",
        doc="the cells [[x0, y0], [x1, y1]] (corners, inclusive) they walk in; default all",
    )
    steps: int = _key(
        20, kind="integer", doc="the number of cell-to-cell moves of each walk", bound=WALKER_STEPS
    )
    mode: str = _key(
        PINGPONG, kind="choice", doc="pingpong: back along the walk; once: stop", choices=WALKER_MODES
    )
    start_time: float = _key(0.0, kind="number", doc="the time they set off", bound=OBSTACLE_TIME, unit="s")
    name: str = _key("", kind="name", doc="the walkers' names are NAME_K (default walkers_G_K, from 1)")
    shape: str = _shape_key(CYLINDER)
    radius: float | None = _radius_key()
    size: tuple[float, float] | None = _size_key()
    height: float = _height_key(PERSON_HEIGHT_M)


@dataclass(frozen=True)
class UnknownSpec:
    """An entry of ``unknown:``: a standing body the planner's map does not show."""

    at: tuple[float, float] | None = _key(None, kind="point", doc="its centre, a cell [x, y]; or at_m")
    at_m: tuple[float, float] | None = _key(
        None, kind="point", doc="its centre in metres [x, y] in the world's frame; or at", unit="m"
    )
    yaw: float = _key(
        0.0, kind="number", doc="a box's heading in the world's frame", bound=OBSTACLE_YAW, unit="rad"
    )
    appears_at: float = _key(
        0.0,
        kind="number",
        doc="the time it is there from (0: from the start, only not in the planner's map)",
        bound=OBSTACLE_TIME,
        unit="s",
    )
    name: str = _key(
        "", kind="name", doc="its name in traces and reports (default unknown_N, N its place in the list)"
    )
    shape: str = _shape_key(BOX)
    radius: float | None = _radius_key()
    size: tuple[float, float] | None = _size_key()
    height: float = _height_key(STANDING_HEIGHT_M)


ENTRY_SPECS: dict[str, type] = {"moving": MovingSpec, "walkers": WalkerSpec, "unknown": UnknownSpec}
"""The world file's dynamic keys and the declaration of one entry of each."""
DYNAMIC_KEYS = tuple(ENTRY_SPECS)


# -- what the simulator asks ------------------------------------------------------------------
@dataclass(frozen=True)
class Shape:
    """A body's shape: a box ``length_m`` along its heading by ``width_m``, or a cylinder of
    diameter ``length_m`` (= ``width_m``); ``height_m`` tall, standing on the floor."""

    kind: str
    length_m: float
    width_m: float
    height_m: float

    @property
    def radius_m(self) -> float:
        """A cylinder's radius (a box's: half its length)."""
        return 0.5 * self.length_m

    @property
    def half_extents_m(self) -> tuple[float, float, float]:
        """Half the box around the body, along its heading, across and up (pybullet's box)."""
        return (0.5 * self.length_m, 0.5 * self.width_m, 0.5 * self.height_m)

    @property
    def bounding_radius_m(self) -> float:
        """The radius of the smallest circle around its footprint, whatever its heading."""
        if self.kind == CYLINDER:
            return self.radius_m
        return math.hypot(0.5 * self.length_m, 0.5 * self.width_m)


@dataclass(frozen=True)
class Pose:
    """Where a body is: its centre (metres from the grid's corner), heading, velocity."""

    x_m: float
    y_m: float
    yaw_rad: float
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0


@dataclass(frozen=True)
class Footprint:
    """A body's outline on the floor at one time: its shape at a pose."""

    shape: Shape
    x_m: float
    y_m: float
    yaw_rad: float

    def overlaps_rect(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """True if the footprint and the open rectangle [x0, x1] x [y0, y1] share area
        (touching along an edge is not overlapping)."""
        if self.shape.kind == CYLINDER:
            nearest_x = min(max(self.x_m, x0), x1)
            nearest_y = min(max(self.y_m, y0), y1)
            return math.hypot(self.x_m - nearest_x, self.y_m - nearest_y) < self.shape.radius_m
        # Separating axes of a rectangle turned by yaw and an axis-aligned one: the four normals.
        corners = self.polygon()
        if corners[:, 0].max() <= x0 or corners[:, 0].min() >= x1:
            return False
        if corners[:, 1].max() <= y0 or corners[:, 1].min() >= y1:
            return False
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        rect = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        half_l, half_w, _ = self.shape.half_extents_m
        for axis, half in (((c, s), half_l), ((-s, c), half_w)):
            centre = self.x_m * axis[0] + self.y_m * axis[1]
            projected = rect @ np.array(axis)
            if projected.max() <= centre - half or projected.min() >= centre + half:
                return False
        return True

    def polygon(self, segments: int = 24) -> np.ndarray:
        """The outline as [N, 2] points (a box's 4 corners, a cylinder's ``segments``)."""
        if self.shape.kind == CYLINDER:
            angles = np.arange(segments) * (2 * math.pi / segments)
            r = self.shape.radius_m
            return np.column_stack([self.x_m + r * np.cos(angles), self.y_m + r * np.sin(angles)])
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        half_l, half_w, _ = self.shape.half_extents_m
        local = np.array([[half_l, half_w], [-half_l, half_w], [-half_l, -half_w], [half_l, -half_w]])
        return np.column_stack(
            [self.x_m + c * local[:, 0] - s * local[:, 1], self.y_m + s * local[:, 0] + c * local[:, 1]]
        )


@dataclass(frozen=True)
class MovingObstacle:
    """A body on a path at a constant speed (a ``moving:`` entry, or one expanded walker).

    ``path_m`` is in metres from the grid's corner (the tool's inside frame). It stands at its
    first point until ``start_time_s``, then travels ``speed_m_s`` along the legs: ``once`` it
    stops at the last point; ``loop`` it goes on from the last point back to the first;
    ``pingpong`` it turns back at each end. A box's heading is its leg's direction.
    """

    name: str
    shape: Shape
    path_m: tuple[tuple[float, float], ...]
    speed_m_s: float
    start_time_s: float = 0.0
    mode: str = ONCE
    kind: str = "moving"
    _cumulative_m: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _legs: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self):
        if len(self.path_m) < 2:
            raise ValueError(f"{self.name}: a path needs at least two points")
        if not self.speed_m_s > 0:
            raise ValueError(f"{self.name}: the speed must be positive")
        cumulative = [0.0]
        for (ax, ay), (bx, by) in self.legs():
            cumulative.append(cumulative[-1] + math.hypot(bx - ax, by - ay))
        if any(b <= a for a, b in zip(cumulative, cumulative[1:], strict=False)):
            raise ValueError(f"{self.name}: two consecutive path points are the same")
        object.__setattr__(self, "_cumulative_m", tuple(cumulative))
        object.__setattr__(self, "_legs", tuple(self.legs()))  # pose_at runs at every physics step

    def legs(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """The straight legs it travels, in order (``loop``'s closing leg last)."""
        points = list(self.path_m) + ([self.path_m[0]] if self.mode == LOOP else [])
        return list(zip(points, points[1:], strict=False))

    @property
    def length_m(self) -> float:
        """Length of the path one way (with ``loop``'s closing leg)."""
        return self._cumulative_m[-1]

    def present_at(self, t_s: float) -> bool:
        return True

    def pose_at(self, t_s: float) -> Pose:
        """Centre, heading and velocity at sim time ``t_s`` (seconds)."""
        travelled = self.speed_m_s * max(0.0, t_s - self.start_time_s)
        length = self.length_m
        backwards = False
        moving = t_s > self.start_time_s
        if self.mode == ONCE:
            moving = moving and travelled < length
            arc = min(travelled, length)
        elif self.mode == LOOP:
            arc = math.fmod(travelled, length)
        else:
            arc = math.fmod(travelled, 2.0 * length)
            if arc > length:
                arc, backwards = 2.0 * length - arc, True
        legs = self._legs
        leg = min(max(bisect_right(self._cumulative_m, arc) - 1, 0), len(legs) - 1)
        (ax, ay), (bx, by) = legs[leg]
        leg_length = self._cumulative_m[leg + 1] - self._cumulative_m[leg]
        fraction = (arc - self._cumulative_m[leg]) / leg_length
        ux, uy = (bx - ax) / leg_length, (by - ay) / leg_length
        if backwards:
            ux, uy = -ux, -uy
        speed = self.speed_m_s if moving else 0.0
        return Pose(
            ax + fraction * (bx - ax), ay + fraction * (by - ay), math.atan2(uy, ux), speed * ux, speed * uy
        )

    def footprint_at(self, t_s: float) -> Footprint:
        pose = self.pose_at(t_s)
        return Footprint(self.shape, pose.x_m, pose.y_m, pose.yaw_rad)


@dataclass(frozen=True)
class UnknownObstacle:
    """A standing body absent from the planner's map, there from ``appears_at_s`` on."""

    name: str
    shape: Shape
    x_m: float
    y_m: float
    yaw_rad: float = 0.0
    appears_at_s: float = 0.0
    kind: str = "unknown"

    def present_at(self, t_s: float) -> bool:
        return t_s >= self.appears_at_s

    def pose_at(self, t_s: float) -> Pose:
        return Pose(self.x_m, self.y_m, self.yaw_rad)

    def footprint_at(self, t_s: float) -> Footprint:
        return Footprint(self.shape, self.x_m, self.y_m, self.yaw_rad)


Body = MovingObstacle | UnknownObstacle


@dataclass(frozen=True)
class Dynamics:
    """A world's moving and unknown obstacles: the declarations as written (for writing the
    world back) and the bodies they make, in a fixed order (``moving:``, then the walkers group
    by group, then ``unknown:``), so that obstacle k is the same body in every run."""

    moving: tuple[MovingSpec, ...] = ()
    walkers: tuple[WalkerSpec, ...] = ()
    unknown: tuple[UnknownSpec, ...] = ()
    bodies: tuple[Body, ...] = ()

    @property
    def empty(self) -> bool:
        return not self.bodies

    def footprints_at(self, t_s: float) -> list[Footprint]:
        """The outlines of the bodies present at ``t_s``."""
        return [body.footprint_at(t_s) for body in self.bodies if body.present_at(t_s)]

    def occupied_cells(self, t_s: float, shape_yx: tuple[int, int], cell_size_m: float) -> np.ndarray:
        """Boolean [y, x]: the cells some body present at ``t_s`` overlaps."""
        occupied = np.zeros(shape_yx, dtype=bool)
        for footprint in self.footprints_at(t_s):
            for x, y in _cells_touched(footprint, shape_yx, cell_size_m):
                occupied[y, x] = True
        return occupied

    def document(self) -> dict[str, list[dict[str, Any]]]:
        """The declarations as world-file keys (what :func:`parse_dynamics` reads back)."""
        doc = {}
        for key, specs in (("moving", self.moving), ("walkers", self.walkers), ("unknown", self.unknown)):
            if specs:
                doc[key] = [_spec_document(spec) for spec in specs]
        return doc

    def to_yaml(self) -> str:
        """The keys as YAML text to follow a world file's other keys ("" when empty)."""
        doc = self.document()
        return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, allow_unicode=True) if doc else ""


NO_DYNAMICS = Dynamics()


class _Dumper(yaml.SafeDumper):
    """Writes a list of numbers on one line (``[9.5, 0]``), as a person writes a point."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(not isinstance(item, (list, dict)) for item in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


def _spec_document(spec) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, _, default in declared_keys(type(spec)):
        value = getattr(spec, name)
        if value is None or (default is not dataclasses.MISSING and value == default):
            continue
        out[name] = (
            [list(p) for p in value]
            if name in ("path", "path_m", "region")
            else (list(value) if isinstance(value, tuple) else value)
        )
    return out


def _cells_touched(footprint: Footprint, shape_yx: tuple[int, int], cell_size_m: float):
    height, width = shape_yx
    reach = footprint.shape.bounding_radius_m
    x_lo = max(0, math.floor((footprint.x_m - reach) / cell_size_m))
    x_hi = min(width - 1, math.floor((footprint.x_m + reach) / cell_size_m))
    y_lo = max(0, math.floor((footprint.y_m - reach) / cell_size_m))
    y_hi = min(height - 1, math.floor((footprint.y_m + reach) / cell_size_m))
    for y in range(y_lo, y_hi + 1):
        for x in range(x_lo, x_hi + 1):
            if footprint.overlaps_rect(
                x * cell_size_m, y * cell_size_m, (x + 1) * cell_size_m, (y + 1) * cell_size_m
            ):
                yield x, y


def leg_blocked_cell(
    a_m: tuple[float, float], b_m: tuple[float, float], obstacles: np.ndarray, cell_size_m: float
) -> tuple[int, int] | None:
    """The first obstacle cell (from ``a_m``) whose inside the straight leg a -> b crosses, or None."""
    height, width = obstacles.shape
    (ax, ay), (bx, by) = a_m, b_m
    x_lo, x_hi = sorted((ax, bx))
    y_lo, y_hi = sorted((ay, by))
    xs = range(max(0, math.floor(x_lo / cell_size_m)), min(width - 1, math.floor(x_hi / cell_size_m)) + 1)
    ys = range(max(0, math.floor(y_lo / cell_size_m)), min(height - 1, math.floor(y_hi / cell_size_m)) + 1)
    first: tuple[float, tuple[int, int]] | None = None
    for y in ys:
        for x in xs:
            if not obstacles[y, x]:
                continue
            entry = _clip(
                ax,
                ay,
                bx,
                by,
                x * cell_size_m + EDGE_M,
                y * cell_size_m + EDGE_M,
                (x + 1) * cell_size_m - EDGE_M,
                (y + 1) * cell_size_m - EDGE_M,
            )
            if entry is not None and (first is None or entry < first[0]):
                first = (entry, (x, y))
    return None if first is None else first[1]


def _clip(ax, ay, bx, by, x0, y0, x1, y1) -> float | None:
    """Liang-Barsky: the fraction along a -> b where it enters the box, None if it misses it."""
    t0, t1 = 0.0, 1.0
    dx, dy = bx - ax, by - ay
    for p, q in ((-dx, ax - x0), (dx, x1 - ax), (-dy, ay - y0), (dy, y1 - ay)):
        if p == 0:
            if q < 0:
                return None
            continue
        r = q / p
        if p < 0:
            t0 = max(t0, r)
        else:
            t1 = min(t1, r)
        if t0 > t1:
            return None
    return t0


# -- walkers ----------------------------------------------------------------------------------
def expand_walkers(
    spec: WalkerSpec,
    group: int,
    obstacles: np.ndarray,
    cell_size_m: float,
    start: tuple[int, int],
    goal: tuple[int, int],
) -> tuple[MovingObstacle, ...]:
    """The walkers of group ``group`` (its place in ``walkers:``) as moving obstacles.

    Each starts on its own free cell of the region whose footprint leaves the start and the goal
    cells clear (drawn without replacement), then walks ``spec.steps`` legal moves (the
    lattice's: no corner cutting) inside the region, keeping its direction with probability
    ``WALKER_PERSISTENCE`` where it may and never turning straight back unless cornered.
    Raises ValueError (with the reason) if the region has too few cells for them.
    """
    from iqlsim.worlds.lattice import MOVES, legal_moves  # lattice imports nothing of worlds

    rng = np.random.default_rng([spec.seed, group])
    height, width = obstacles.shape
    (x0, y0), (x1, y1) = spec.region or ((0, 0), (width - 1, height - 1))
    shape = _shape(spec)
    legal = legal_moves(obstacles)
    inside = np.zeros(obstacles.shape, dtype=bool)
    inside[y0 : y1 + 1, x0 : x1 + 1] = True

    def options(x: int, y: int) -> list[int]:
        return [a for a, (dx, dy) in enumerate(MOVES) if legal[a, y, x] and inside[y + dy, x + dx]]

    def clear(x: int, y: int) -> bool:
        footprint = Footprint(shape, (x + 0.5) * cell_size_m, (y + 0.5) * cell_size_m, 0.0)
        return not any(_covers_cell(footprint, cell, cell_size_m) for cell in (start, goal))

    candidates = [
        (x, y)
        for y in range(y0, y1 + 1)
        for x in range(x0, x1 + 1)
        if not obstacles[y, x] and clear(x, y) and options(x, y)
    ]
    if len(candidates) < spec.count:
        raise ValueError(
            f"the region has {len(candidates)} free cell(s) a walker can set off from (clear of the start "
            f"and goal cells, with a move inside the region), fewer than its {spec.count} walkers"
        )
    firsts = rng.choice(len(candidates), size=spec.count, replace=False)
    prefix = spec.name or f"walkers_{group + 1}"
    walkers = []
    for k, index in enumerate(firsts.tolist()):
        x, y = candidates[index]
        cells = [(x, y)]
        direction = None
        for _ in range(spec.steps):
            moves = options(x, y)
            if direction in moves and rng.random() < WALKER_PERSISTENCE:
                chosen = direction
            else:
                back = None if direction is None else (direction + 4) % 8
                turns = [a for a in moves if a != back] or moves
                chosen = turns[int(rng.integers(len(turns)))]
            dx, dy = MOVES[chosen]
            x, y, direction = x + dx, y + dy, chosen
            cells.append((x, y))
        walkers.append(
            MovingObstacle(
                name=f"{prefix}_{k + 1}",
                shape=shape,
                path_m=tuple(
                    ((cx + 0.5) * cell_size_m, (cy + 0.5) * cell_size_m) for cx, cy in _corners(cells)
                ),
                speed_m_s=spec.speed,
                start_time_s=spec.start_time,
                mode=spec.mode,
            )
        )
    return tuple(walkers)


def _corners(cells: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The walk's cells where it turns (straight runs are one leg), with its ends."""
    kept = [cells[0]]
    for before, here, after in zip(cells, cells[1:], cells[2:], strict=False):
        if (here[0] - before[0], here[1] - before[1]) != (after[0] - here[0], after[1] - here[1]):
            kept.append(here)
    kept.append(cells[-1])
    return kept


def _covers_cell(footprint: Footprint, cell: tuple[int, int], cell_size_m: float) -> bool:
    x, y = cell
    return footprint.overlaps_rect(
        x * cell_size_m, y * cell_size_m, (x + 1) * cell_size_m, (y + 1) * cell_size_m
    )


def _shape(spec) -> Shape:
    if spec.shape == CYLINDER:
        radius = PERSON_RADIUS_M if spec.radius is None else spec.radius
        return Shape(CYLINDER, 2.0 * radius, 2.0 * radius, spec.height)
    length, width = spec.size
    return Shape(BOX, length, width, spec.height)


# -- reading a world file's dynamic keys ------------------------------------------------------
Report = Callable[[int | None, int | None, str, str], None]


def _mark(node: yaml.Node | None) -> tuple[int | None, int | None]:
    if node is None:
        return None, None
    return node.start_mark.line + 1, node.start_mark.column + 1


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _fix(key: Key, with_range: bool = True) -> str:
    """What a refused value should be: the key's meaning, unit and (unless the message gave it)
    its range."""
    unit = f", in {key.unit}" if key.unit else ""
    bound = f", {key.bound.interval()}" if key.bound is not None and with_range else ""
    return f"give {key.doc}{unit}{bound}"


class _EntryReader:
    """Reads one entry (a mapping) against its spec's declarations, reporting each problem."""

    def __init__(self, report: Report, label: str, node: yaml.Node):
        self.report, self.label, self.node = report, label, node
        self.ok = True

    def problem(self, node: yaml.Node | None, message: str, fix: str) -> None:
        line, col = _mark(node if node is not None else self.node)
        self.report(line, col, f"{self.label}: {message}", fix)
        self.ok = False

    def read(self, spec: type, data: dict) -> tuple[dict[str, Any], dict[str, yaml.Node]]:
        """The entry's checked values and the node of each key written."""
        keys = {name: (key, default) for name, key, default in declared_keys(spec)}
        values: dict[str, Any] = {}
        nodes: dict[str, yaml.Node] = {}
        for key_node, value_node in self.node.value:
            name = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
            if name not in keys:
                self.problem(key_node, f"unknown key {shown(name, 40)}", "its keys are " + ", ".join(keys))
            elif name in nodes:
                self.problem(key_node, f"duplicate key {name!r}", "give each key once")
            else:
                nodes[name] = value_node
                checked = self._value(name, keys[name][0], data.get(name), value_node)
                if checked is not None:
                    values[name] = checked
        for name, (key, default) in keys.items():
            if default is dataclasses.MISSING and name not in nodes:
                self.problem(None, f"missing '{name}'", f"add '{name}:', {key.doc}")
        return values, nodes

    def _value(self, name: str, key: Key, value: Any, node: yaml.Node) -> Any:
        unit = f" {key.unit}" if key.unit else ""
        if key.kind in ("number", "integer"):
            whole = key.kind == "integer"
            if not _is_number(value) or (whole and not isinstance(value, int)):
                what = "a whole number" if whole else "a number"
                self.problem(node, f"'{name}' must be {what}, got {shown(value)}", _fix(key))
                return None
            problem = key.bound.problem(value)
            if problem is not None:
                self.problem(node, f"'{name}' {shown_value(value)}{unit} {problem}", _fix(key, False))
                return None
            return int(value) if whole else float(value)
        if key.kind == "choice":
            if value not in key.choices:
                self.problem(
                    node, f"'{name}' must be one of {', '.join(key.choices)}, got {shown(value)}", key.doc
                )
                return None
            return value
        if key.kind == "name":
            if not isinstance(value, str) or not NAME.fullmatch(value) or ".." in value:
                fix = "use up to 64 letters, digits, '_', '-' or '.'"
                self.problem(node, f"'{name}' {shown(value)} is not a plain name", fix)
                return None
            return value
        if key.kind in ("point", "pair"):
            return self._pair(name, value, node, key)
        if key.kind == "points":
            if not isinstance(value, list) or len(value) < 2:
                fix = f"write e.g. '{name}: [[2, 3], [2, 12]]'"
                self.problem(
                    node, f"'{name}' must be a list of at least two [x, y] points, got {shown(value)}", fix
                )
                return None
            if len(value) > MAX_PATH_POINTS:
                fix = "simplify the path: a straight run needs only its ends"
                self.problem(node, f"'{name}' has {len(value):,} points, more than {MAX_PATH_POINTS:,}", fix)
                return None
            points = [self._pair(name, v, n, key) for v, n in zip(value, node.value, strict=True)]
            return None if any(p is None for p in points) else tuple(points)
        if key.kind == "region":
            if not (
                isinstance(value, list)
                and len(value) == 2
                and all(
                    isinstance(c, list)
                    and len(c) == 2
                    and all(isinstance(v, int) and not isinstance(v, bool) for v in c)
                    for c in value
                )
            ):
                fix = "write its corner cells, e.g. 'region: [[0, 0], [9, 19]]'"
                self.problem(
                    node, f"'{name}' must be two corner cells [[x0, y0], [x1, y1]], got {shown(value)}", fix
                )
                return None
            (x0, y0), (x1, y1) = value
            if x0 > x1 or y0 > y1:
                fix = "give the bottom-left corner first, then the top-right"
                self.problem(node, f"'{name}' {shown(value)} has its corners the wrong way round", fix)
                return None
            return ((x0, y0), (x1, y1))
        raise AssertionError(key.kind)

    def _pair(self, name: str, value: Any, node: yaml.Node, key: Key) -> tuple[float, float] | None:
        example = "[length, width]" if key.kind == "pair" else "[x, y]"
        if not isinstance(value, list) or len(value) != 2 or not all(_is_number(v) for v in value):
            what = "each point of " if key.kind == "points" else ""
            fix = (
                "write e.g. 'size: [0.5, 1.0]' in metres"
                if key.kind == "pair"
                else "write two numbers, e.g. [2, 3]"
            )
            self.problem(node, f"{what}'{name}' must be {example}, two numbers, got {shown(value)}", fix)
            return None
        if not all(math.isfinite(v) for v in value):
            self.problem(node, f"'{name}' {shown(value)} must be finite", "write finite numbers")
            return None
        for v in value if key.bound is not None else ():
            problem = key.bound.problem(v)
            if problem is not None:
                self.problem(node, f"'{name}' {shown_value(v)} {key.unit} {problem}", _fix(key))
                return None
        return (value[0], value[1])  # as written: a cell 4 stays 4 when the world is written back


@dataclass
class _Place:
    """What the dynamic keys are checked against: the static world as far as it was read."""

    obstacles: np.ndarray | None
    start: tuple[int, int] | None
    goal: tuple[int, int] | None
    cell_size_m: float
    to_grid: Callable[[tuple[float, float]], tuple[float, float]]
    """A point in metres in the world's frame to metres from the grid's corner."""
    yaw_to_grid: float


def _world_frame_of(metadata: dict) -> tuple[Callable[[tuple[float, float]], tuple[float, float]], float]:
    """The world's frame (worlds.frames): ``path_m`` and ``at_m`` are written in it."""
    from types import SimpleNamespace

    from iqlsim.worlds.frames import world_frame  # frames builds on world, which imports this module

    frame = world_frame(SimpleNamespace(metadata=metadata))

    def to_grid(point: tuple[float, float]) -> tuple[float, float]:
        x, y = frame.points_in([point])[0]
        return (float(x), float(y))

    return to_grid, -frame.yaw_rad


def parse_dynamics(
    data: dict[str, Any],
    nodes: dict[str, yaml.Node],
    report: Report,
    *,
    obstacles: np.ndarray | None,
    start: tuple[int, int] | None,
    goal: tuple[int, int] | None,
    cell_size_m: float,
    metadata: dict[str, Any],
) -> Dynamics:
    """The world file's ``moving:``, ``walkers:`` and ``unknown:`` keys, every problem sent to
    ``report(line, col, message, fix)``. ``obstacles``, ``start`` and ``goal`` are None where
    the static world could not be read: the checks that need them are then left out."""
    if not any(key in data for key in DYNAMIC_KEYS):
        return NO_DYNAMICS
    to_grid, yaw_to_grid = _world_frame_of(metadata if isinstance(metadata, dict) else {})
    place = _Place(obstacles, start, goal, cell_size_m, to_grid, yaw_to_grid)
    read: dict[str, list[tuple[Any, _EntryReader, dict[str, yaml.Node]]]] = {}
    for key, spec_type in ENTRY_SPECS.items():
        read[key] = []
        if key not in data:
            continue
        value, node = data[key], nodes[key]
        line, col = _mark(node)
        if value is None:
            continue
        if not isinstance(value, list) or not isinstance(node, yaml.SequenceNode):
            report(
                line,
                col,
                f"'{key}' must be a list of entries, got {type(value).__name__}",
                f"write '{key}:' then '- ' entries",
            )
            continue
        if len(value) > MAX_ENTRIES:
            report(
                line,
                col,
                f"'{key}' has {len(value):,} entries, more than {MAX_ENTRIES}",
                "split the scenario",
            )
            continue
        for index, (item, item_node) in enumerate(zip(value, node.value, strict=True)):
            reader = _EntryReader(report, f"{key} {index + 1}", item_node)
            if not isinstance(item, dict) or not isinstance(item_node, yaml.MappingNode):
                reader.problem(
                    item_node,
                    f"an entry must be a mapping of keys, got {shown(item)}",
                    "write 'key: value' lines under '- '",
                )
                continue
            values, value_nodes = reader.read(spec_type, item)
            spec = _spec(spec_type, values, value_nodes, reader) if reader.ok else None
            if spec is not None:
                read[key].append((index, spec, reader, value_nodes))
    bodies: list[tuple[Body, _EntryReader, dict[str, yaml.Node]]] = []
    for index, spec, reader, value_nodes in read["moving"]:
        body = _moving_body(spec, index, reader, value_nodes, place)
        if body is not None:
            bodies.append((body, reader, value_nodes))
    for group, spec, reader, value_nodes in read["walkers"]:
        for body in _walker_bodies(spec, group, reader, value_nodes, place):
            bodies.append((body, reader, value_nodes))
    for index, spec, reader, value_nodes in read["unknown"]:
        body = _unknown_body(spec, index, reader, value_nodes, place)
        if body is not None:
            bodies.append((body, reader, value_nodes))
    if len(bodies) > MAX_BODIES:
        line, col = _mark(next(nodes[k] for k in DYNAMIC_KEYS if k in nodes))
        report(
            line,
            col,
            f"{len(bodies):,} moving and unknown obstacles, more than {MAX_BODIES}",
            "use fewer walkers",
        )
    seen: dict[str, str] = {}
    for body, reader, value_nodes in bodies:
        if body.name in seen:
            reader.problem(
                value_nodes.get("name"),
                f"the name {body.name!r} is taken by {seen[body.name]}",
                "give each obstacle its own name",
            )
        seen.setdefault(body.name, reader.label)
        _check_endpoints(body, reader, value_nodes, place)
    return Dynamics(
        moving=tuple(spec for _, spec, _, _ in read["moving"]),
        walkers=tuple(spec for _, spec, _, _ in read["walkers"]),
        unknown=tuple(spec for _, spec, _, _ in read["unknown"]),
        bodies=tuple(body for body, _, _ in bodies),
    )


def _spec(spec_type: type, values: dict[str, Any], nodes: dict[str, yaml.Node], reader: _EntryReader):
    """The entry's spec, once the keys that go together are checked together."""
    shape = values.get("shape", dict((n, d) for n, _, d in declared_keys(spec_type))["shape"])
    if shape == CYLINDER and "size" in nodes:
        reader.problem(
            nodes["size"], "a cylinder has a 'radius', not a 'size'", "write 'radius:' or 'shape: box'"
        )
    if shape == BOX:
        if "radius" in nodes:
            reader.problem(
                nodes["radius"],
                "a box has a 'size', not a 'radius'",
                "write 'size: [length, width]' or 'shape: cylinder'",
            )
        if "size" not in nodes:
            reader.problem(None, "a box needs its 'size'", "add 'size: [length, width]' in metres")
    for one, other in (("path", "path_m"), ("at", "at_m")):
        fields = {item.name for item in dataclasses.fields(spec_type)}
        if one in fields:
            if one in nodes and other in nodes:
                reader.problem(
                    nodes[other], f"give '{one}' (cells) or '{other}' (metres), not both", "keep one of them"
                )
            elif one not in nodes and other not in nodes:
                reader.problem(None, f"missing '{one}' (cells) or '{other}' (metres)", f"add '{one}:'")
    return spec_type(**values) if reader.ok else None


def _cell_point(place: _Place, point: tuple[float, float]) -> tuple[float, float]:
    return ((point[0] + 0.5) * place.cell_size_m, (point[1] + 0.5) * place.cell_size_m)


def _on_grid(place: _Place, point_m: tuple[float, float]) -> bool:
    if place.obstacles is None:
        return True
    height, width = place.obstacles.shape
    return 0.0 <= point_m[0] <= width * place.cell_size_m and 0.0 <= point_m[1] <= height * place.cell_size_m


def _moving_body(
    spec: MovingSpec, index: int, reader: _EntryReader, nodes, place: _Place
) -> MovingObstacle | None:
    key = "path" if spec.path is not None else "path_m"
    written = spec.path if spec.path is not None else spec.path_m
    points = [_cell_point(place, p) if key == "path" else place.to_grid(p) for p in written]
    point_nodes = nodes[key].value
    for point, node, text in zip(points, point_nodes, written, strict=True):
        if not _on_grid(place, point):
            reader.problem(
                node,
                f"the point {list(text)} is off the grid",
                "keep every point on the grid: a cell's number is its centre, metres are in the world's frame",
            )
            return None
    for k in range(1, len(points)):
        if points[k] == points[k - 1]:
            reader.problem(
                point_nodes[k],
                f"the point {list(written[k])} repeats the one before",
                "leave out the repeated point",
            )
            return None
    if spec.mode == LOOP and points[0] == points[-1]:
        reader.problem(
            point_nodes[-1],
            "a loop closes by itself: the last point repeats the first",
            "leave out the last point",
        )
        return None
    body = MovingObstacle(
        name=spec.name or f"moving_{index + 1}",
        shape=_shape(spec),
        path_m=tuple(points),
        speed_m_s=spec.speed,
        start_time_s=spec.start_time,
        mode=spec.mode,
    )
    if place.obstacles is not None:
        for leg, (a, b) in enumerate(body.legs()):
            cell = leg_blocked_cell(a, b, place.obstacles, place.cell_size_m)
            if cell is not None:
                node = point_nodes[(leg + 1) % len(point_nodes)]
                closing = " (the loop's closing leg)" if leg == len(points) - 1 else ""
                fix = "route it round the walls, or make a standing body an 'unknown:' entry"
                reader.problem(
                    node,
                    f"the path passes through the obstacle cell {list(cell)} on its way to this point{closing}",
                    fix,
                )
                return None
    return body


def _walker_bodies(
    spec: WalkerSpec, group: int, reader: _EntryReader, nodes, place: _Place
) -> tuple[MovingObstacle, ...]:
    if place.obstacles is None or place.start is None or place.goal is None:
        return ()
    height, width = place.obstacles.shape
    if spec.region is not None:
        (x0, y0), (x1, y1) = spec.region
        if x0 < 0 or y0 < 0 or x1 >= width or y1 >= height:
            fix = f"use 0 <= x < {width} and 0 <= y < {height}"
            reader.problem(
                nodes["region"],
                f"'region' {[list(spec.region[0]), list(spec.region[1])]} is off the {width}x{height} grid",
                fix,
            )
            return ()
    try:
        return expand_walkers(spec, group, place.obstacles, place.cell_size_m, place.start, place.goal)
    except ValueError as exc:
        reader.problem(
            nodes.get("region", nodes.get("count")), str(exc), "widen the region or give fewer walkers"
        )
        return ()


def _unknown_body(
    spec: UnknownSpec, index: int, reader: _EntryReader, nodes, place: _Place
) -> UnknownObstacle | None:
    key = "at" if spec.at is not None else "at_m"
    centre = _cell_point(place, spec.at) if key == "at" else place.to_grid(spec.at_m)
    if not _on_grid(place, centre):
        reader.problem(
            nodes[key], f"'{key}' {list(getattr(spec, key))} is off the grid", "put its centre on the grid"
        )
        return None
    yaw = spec.yaw + (place.yaw_to_grid if key == "at_m" else 0.0)
    return UnknownObstacle(
        name=spec.name or f"unknown_{index + 1}",
        shape=_shape(spec),
        x_m=centre[0],
        y_m=centre[1],
        yaw_rad=yaw if spec.shape == BOX else 0.0,
        appears_at_s=spec.appears_at,
    )


def _check_endpoints(body: Body, reader: _EntryReader, nodes, place: _Place) -> None:
    """A body on the start when the robot sets off, one that stands on the goal for good."""
    cell_size = place.cell_size_m
    if (
        place.start is not None
        and body.present_at(0.0)
        and _covers_cell(body.footprint_at(0.0), place.start, cell_size)
    ):
        where = "is on" if body.kind == "unknown" else "sets off on"
        reader.problem(
            nodes.get("at", nodes.get("at_m", nodes.get("path", nodes.get("path_m")))),
            f"{body.name} {where} the start {list(place.start)} at t = 0 s",
            "move it off the start cell: the robot would begin inside it",
        )
    if (
        place.start is not None
        and body.kind == "unknown"
        and not body.present_at(0.0)
        and _covers_cell(body.footprint_at(0.0), place.start, cell_size)
    ):
        reader.problem(
            nodes.get("at", nodes.get("at_m")),
            f"{body.name} would appear on the start {list(place.start)}",
            "move it off the start cell",
        )
    if place.goal is None:
        return
    if body.kind == "unknown":
        stands = body.footprint_at(0.0)
    elif body.mode == ONCE:
        stands = body.footprint_at(body.start_time_s + body.length_m / body.speed_m_s + 1.0)
    else:
        return
    if _covers_cell(stands, place.goal, cell_size):
        reader.problem(
            nodes.get("at", nodes.get("at_m", nodes.get("path", nodes.get("path_m", nodes.get("region"))))),
            f"{body.name} stands on the goal {list(place.goal)} for good: the robot could never arrive",
            "move it off the goal cell",
        )
