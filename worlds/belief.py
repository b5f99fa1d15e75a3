"""What the robot has seen: an occupancy belief over the world's grid, built from LiDAR scans.

It starts from the map the robot was given and folds in scans as Nav2's obstacle layer and
OctoMap do: every cell a beam passes through is *cleared*, the cell its return lies in is
*marked*. :meth:`Belief.snapshot` gives the belief thresholded as a :class:`World` the planner
plans on like any other (and, for a robot's clearance, its configuration space by
:func:`worlds.cspace.inflate`, as the static pipeline inflates a map), with the cells that
changed since the last snapshot: what a "did the belief change on the path ahead" trigger asks.

**Evidence, in whole log-odds units** (a hit/miss count with weights, clamped). Each cell holds
an integer; the map's obstacles start at ``+prior_weight``, its free cells at ``-prior_weight``;
within one scan each cell is updated at most once (a cell some beam's return lies in is a hit,
even if other beams pass through it, as OctoMap's scan insertion does): a hit adds
``hit_weight``, a miss subtracts ``miss_weight``, and the sum is clamped to ``+-clamp`` so that
what changes (a door, a walker) can be unlearned in a few scans. A cell is occupied when its
evidence is above 0. Why counts and not a last-scan-wins mark (Nav2's obstacle layer): a beam's
noise or a ray grazing a corner can miss a wall cell once, and a single miss must not open a wall
the map and every earlier scan saw; why whole numbers and not floating log-odds: the same scans
give the same belief bit for bit in any order of arithmetic, and the defaults read as rules (a
free cell seen occupied once is occupied; a mapped wall needs two scans seeing through it).

**The return's cell.** A return lies *on* a surface, and a grid world's walls stand exactly on
cell boundaries, so with range noise half the returns off a wall's face would fall in the free
cell in front of it. A return is taken to lie within ``surface_tolerance_m`` of its measured
range: clearing stops that far short of it, and the mark goes, among the cells the beam passes
within that window, to the first the belief already holds occupied (a mapped wall keeps its
marks, even at its corners, where the point beyond a return can leave the wall's square), else
to the cell ``surface_tolerance_m`` beyond the return along the beam (inside the material). With
a tolerance a few times the range noise's sd, noise neither marks the free cell in front of a
wall nor clears the wall. At a *new* obstacle's corner a return may first mark the cell beside
it; once a face-on return has marked the obstacle, its corner returns go to it and the cell
beside is cleared by the beams passing through (self-correcting within a few scans, tested).

**Ray traversal** is exact (every cell the segment passes through with a positive length, as
Amanatides and Woo's walk finds them; a segment through a grid corner does not touch the two
diagonal cells), vectorised in numpy over the beams: the segment's crossings of the grid's lines,
sorted, and the cell at the midpoint of each piece. Beams are clipped to the grid first (cells
outside it are the border walls, never part of the belief). Inputs are plain numpy arrays in
metres in the world's grid frame (cell ``(x, y)`` spans ``[x c, (x + 1) c] x [y c, (y + 1) c]``),
so this module knows nothing of pybullet (the layering rule: ``worlds`` imports only ``core``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from iqlsim.core.bounds import Bound, field_bound
from iqlsim.core.bounds import option as _opt
from iqlsim.worlds.cspace import inflate
from iqlsim.worlds.dynamics import NO_DYNAMICS
from iqlsim.worlds.world import World

#: Beams traversed together: bounds the traversal's arrays at this many beams times the grid's
#: width plus height (2,048 x 512 crossings at most).
CHUNK_BEAMS = 2048
_MIN_PIECE = 1e-12  # a piece of a segment shorter than this (in its parameter) is a corner touch


class BeliefError(ValueError):
    """A belief option or a scan that cannot be folded in; the message says which and why."""


_WEIGHT_WHY = "whole log-odds units; the defaults are 1 to 4"


@dataclass(frozen=True)
class BeliefConfig:
    """How scans become evidence (module docstring)."""

    hit_weight: int = _opt(3, "evidence a return adds to its cell", Bound(1, 100, _WEIGHT_WHY, whole=True))
    miss_weight: int = _opt(
        1, "evidence a beam passing through takes from a cell", Bound(1, 100, _WEIGHT_WHY, whole=True)
    )
    prior_weight: int = _opt(
        2, "evidence the given map starts each cell with (0: none)", Bound(0, 100, _WEIGHT_WHY, whole=True)
    )
    clamp: int = _opt(
        4,
        "evidence is held within +-clamp (and at least prior_weight)",
        Bound(1, 100, _WEIGHT_WHY, whole=True),
    )
    surface_tolerance_m: float = _opt(
        0.05,
        "returns are taken to lie within this of the measured range: marked beyond, cleared short (m)",
        Bound(0.0, 1.0, "a few times the range noise's sd (the presets' are 1 to 12 mm)"),
    )

    def validate(self) -> BeliefConfig:
        for item in dataclasses.fields(self):
            message = field_bound(item).message(item.name, getattr(self, item.name))
            if message:
                raise BeliefError(f"belief {message}")
        if self.clamp < self.prior_weight:
            raise BeliefError(
                f"belief clamp {self.clamp} is below prior_weight {self.prior_weight} (raise clamp)"
            )
        return self


@dataclass(frozen=True, eq=False)
class BeliefSnapshot:
    """The belief at one moment, and what changed since the snapshot before it."""

    #: The belief thresholded: the given world with its obstacles as seen (start as asked), and
    #: no moving or unknown obstacles (those are the physics' truth, not the robot's belief).
    world: World
    #: Which cells changed occupancy since the last snapshot (the first: since the given map),
    #: as (x, y) cells.
    changed: frozenset[tuple[int, int]]
    #: The configuration space for the robot's clearance ([y, x], True where the robot's centre
    #: may not go), and its cells that changed; None and empty without a clearance.
    blocked: np.ndarray | None
    blocked_changed: frozenset[tuple[int, int]]

    def changed_on(self, cells) -> bool:
        """Whether any of ``cells`` ((x, y) pairs: the path ahead) changed for the robot (its
        configuration space when it has one, else the sensed occupancy)."""
        changed = self.blocked_changed if self.blocked is not None else self.changed
        return any((int(x), int(y)) in changed for x, y in cells)

    def planning_world(self) -> World:
        """The configuration space as a :class:`World`, as ``sim.fit.robot_world`` gives the
        static pipeline (without its refusal: a walker may close every way for a while)."""
        if self.blocked is None:
            return self.world
        metadata = dict(self.world.metadata)
        metadata["configuration_space"] = {
            "inflated_cells": int((self.blocked & ~self.world.obstacles).sum())
        }
        return dataclasses.replace(self.world, obstacles=self.blocked, metadata=metadata)


def _cells(mask: np.ndarray) -> frozenset[tuple[int, int]]:
    ys, xs = np.nonzero(mask)
    return frozenset(zip(xs.tolist(), ys.tolist(), strict=True))


def _clip_to_box(starts: np.ndarray, ends: np.ndarray, width: float, height: float):
    """Segments ``starts -> ends`` (N, 2) cut to the box [0, width] x [0, height] (Liang-Barsky):
    the cut starts and ends, and which segments meet the box at all."""
    d = ends - starts
    low, high = np.zeros(len(d)), np.ones(len(d))
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, size in ((0, width), (1, height)):
            s, v = starts[:, axis], d[:, axis]
            t0, t1 = (0.0 - s) / v, (size - s) / v
            parallel = v == 0
            inside = (s >= 0) & (s <= size)
            enter = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1))
            leave = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1))
            low, high = np.maximum(low, enter), np.minimum(high, leave)
    meets = low < high
    low, high = np.where(meets, low, 0.0), np.where(meets, high, 0.0)  # (no inf * 0 for the rest)
    return starts + low[:, None] * d, starts + high[:, None] * d, meets


def _pieces(starts: np.ndarray, ends: np.ndarray, shape):
    """The pieces segments ``starts -> ends`` (N, 2, in cells) cut into at the grid's lines,
    within the grid of ``shape`` = (height, width): each piece's segment, its parameter's
    midpoint along the segment, and its cell (x, y); pieces of zero length (a corner touch) left
    out."""
    height, width = shape
    o, e, meets = _clip_to_box(starts, ends, float(width), float(height))
    o, e, beams = o[meets], e[meets], np.nonzero(meets)[0]
    empty = np.zeros(0, dtype=np.int64)
    if not len(o):
        return empty, np.zeros(0), empty, empty
    d = e - o
    pieces = [np.zeros((len(o), 1)), np.ones((len(o), 1))]
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in (0, 1):
            first_line, last_line = np.floor(o[:, axis]), np.floor(e[:, axis])
            count = np.abs(last_line - first_line).astype(np.int64)
            step = np.arange(int(count.max()))
            forward = d[:, axis] > 0
            # The grid lines crossed, in order: first_line + 1, + 2, ... going up; first_line,
            # - 1, ... going down.
            lines = np.where(forward[:, None], first_line[:, None] + 1 + step, first_line[:, None] - step)
            t = (lines - o[:, axis, None]) / d[:, axis, None]
            pieces.append(np.where(step[None, :] < count[:, None], t, np.inf))
        t = np.sort(np.concatenate(pieces, axis=1), axis=1)
        t0, t1 = t[:, :-1], t[:, 1:]
        real = np.isfinite(t1) & (t1 - t0 > _MIN_PIECE) & (t1 <= 1.0)
    segment, piece = np.nonzero(real)
    middle = (t0[segment, piece] + t1[segment, piece]) / 2
    xs = np.floor(o[segment, 0] + middle * d[segment, 0]).astype(np.int64)
    ys = np.floor(o[segment, 1] + middle * d[segment, 1]).astype(np.int64)
    inside = (xs >= 0) & (xs < width) & (ys >= 0) & (ys < height)
    return beams[segment[inside]], middle[inside], xs[inside], ys[inside]


def traversed_cells(starts_m: np.ndarray, ends_m: np.ndarray, cell_size_m: float, shape) -> np.ndarray:
    """Every grid cell (flat index ``y * width + x``, sorted, once each) that a segment
    ``starts_m[i] -> ends_m[i]`` passes through with a positive length, within the grid of
    ``shape`` = (height, width)."""
    width = shape[1]
    found = [np.zeros(0, dtype=np.int64)]
    for first in range(0, len(starts_m), CHUNK_BEAMS):
        chunk = slice(first, first + CHUNK_BEAMS)
        _, _, xs, ys = _pieces(starts_m[chunk] / cell_size_m, ends_m[chunk] / cell_size_m, shape)
        found.append(ys * width + xs)
    return np.unique(np.concatenate(found))


def return_cells(points_m: np.ndarray, units: np.ndarray, tolerance_m: float, cell_size_m: float, occupied):
    """The cell each return marks (flat index, -1 outside the grid): along the beam within
    ``tolerance_m`` either side of the return, the first cell the belief already holds occupied
    (a wall the map has: noise cannot move its mark into the free cell in front, nor past a
    corner into the cell beside it), else the cell ``tolerance_m`` beyond the return, inside the
    surface it came from."""
    height, width = occupied.shape
    beyond = (points_m + tolerance_m * units) / cell_size_m
    xs, ys = np.floor(beyond[:, 0]).astype(np.int64), np.floor(beyond[:, 1]).astype(np.int64)
    inside = (xs >= 0) & (xs < width) & (ys >= 0) & (ys < height)
    cells = np.where(inside, ys * width + xs, -1)
    if tolerance_m > 0 and len(points_m):
        for first in range(0, len(points_m), CHUNK_BEAMS):
            chunk = slice(first, first + CHUNK_BEAMS)
            p, u = points_m[chunk], units[chunk]
            beam, middle, px, py = _pieces(
                (p - tolerance_m * u) / cell_size_m, (p + tolerance_m * u) / cell_size_m, occupied.shape
            )
            known = occupied[py, px]
            beam, middle, flat = beam[known], middle[known], (py * width + px)[known]
            order = np.lexsort((middle, beam))  # along each beam, nearest the sensor first
            beam, flat = beam[order], flat[order]
            first_of_beam = np.ones(len(beam), dtype=bool)
            first_of_beam[1:] = beam[1:] != beam[:-1]
            cells[first + beam[first_of_beam]] = flat[first_of_beam]
    return cells


class Belief:
    """The occupancy belief of one robot over one world (module docstring).

    ``clearance_m``: the robot's clearance (footprint radius plus margin, ``clearance_needed_m``)
    for the configuration space of :meth:`snapshot`; None for the sensed occupancy alone.
    """

    def __init__(self, world: World, clearance_m: float | None = None, config: BeliefConfig | None = None):
        self.config = (config or BeliefConfig()).validate()
        if clearance_m is not None and not (np.isfinite(clearance_m) and clearance_m >= 0):
            raise BeliefError(f"belief clearance_m {clearance_m!r} must be a finite number of metres >= 0")
        self.prior = world
        self.clearance_m = clearance_m
        prior = self.config.prior_weight
        self.evidence = np.where(world.obstacles, prior, -prior).astype(np.int16)
        self.scans = 0
        self._reported = world.obstacles.copy()
        self._reported_blocked = self._blocked(self._reported)

    @property
    def occupied(self) -> np.ndarray:
        """[y, x]: the cells the belief holds occupied now."""
        return self.evidence > 0

    def _blocked(self, occupied: np.ndarray) -> np.ndarray | None:
        if self.clearance_m is None:
            return None
        return inflate(occupied, self.prior.cell_size_m, self.clearance_m)

    def fold_scan(self, origin_m, ends_m, hit) -> None:
        """Fold in one scan: the sensor at ``origin_m`` (x, y), each beam's end ``ends_m[i]``
        (its return where ``hit[i]``, else where its free space ends: ``range_max`` along it, or
        the sensor itself for a return too close to measure), metres in the world's grid frame
        (``sim.lidar.Scan.beam_ends_m`` and ``Scan.hit`` give them)."""
        origin = np.asarray(origin_m, dtype=np.float64)
        ends = np.asarray(ends_m, dtype=np.float64)
        hit = np.asarray(hit)
        if origin.shape != (2,) or ends.ndim != 2 or ends.shape[1] != 2 or hit.shape != (len(ends),):
            raise BeliefError(
                f"a scan is an origin (2,), beam ends (N, 2) and hits (N,); got {origin.shape}, "
                f"{ends.shape} and {hit.shape}"
            )
        if hit.dtype != bool:
            raise BeliefError(f"hits must be booleans, got {hit.dtype}")
        if not (np.isfinite(origin).all() and np.isfinite(ends).all()):
            raise BeliefError(
                "a scan's origin and beam ends must be finite (beams without a return end at range_max)"
            )
        world, tol = self.prior, self.config.surface_tolerance_m
        c, (height, width) = world.cell_size_m, world.obstacles.shape
        offset = ends - origin
        length = np.hypot(offset[:, 0], offset[:, 1])
        unit = np.divide(offset, length[:, None], out=np.zeros_like(offset), where=length[:, None] > 0)
        # Clearing: to the end of free space, or short of a return by the tolerance.
        clear_to = np.where(hit, np.maximum(length - tol, 0.0), length)
        clearing = clear_to > 0
        starts = np.broadcast_to(origin, ends.shape)[clearing]
        free = traversed_cells(starts, starts + clear_to[clearing, None] * unit[clearing], c, (height, width))
        # Marking: the cell each return lies in (return_cells: judged against the belief before
        # this scan, so the order of the beams does not matter).
        marked = return_cells(ends[hit], unit[hit], tol, c, self.occupied)
        marked = np.unique(marked[marked >= 0])
        free = np.setdiff1d(free, marked, assume_unique=True)
        flat = self.evidence.reshape(-1)
        config = self.config
        flat[free] = np.maximum(flat[free] - config.miss_weight, -config.clamp)
        flat[marked] = np.minimum(flat[marked] + config.hit_weight, config.clamp)
        self.scans += 1

    def snapshot(self, start: tuple[int, int] | None = None) -> BeliefSnapshot:
        """The belief now as a :class:`World` (the given world's name, goal and cell size; the
        start ``start`` if given, e.g. the robot's cell for a replan), with the cells changed
        since the last snapshot, which this one becomes."""
        occupied = self.occupied
        changed = _cells(occupied != self._reported)
        blocked = self._blocked(occupied)
        blocked_changed = frozenset() if blocked is None else _cells(blocked != self._reported_blocked)
        self._reported, self._reported_blocked = occupied, blocked
        metadata = dict(self.prior.metadata)
        metadata["belief"] = {
            "scans": self.scans,
            "occupied_cells": int(occupied.sum()),
            "seen_occupied_not_in_map": int((occupied & ~self.prior.obstacles).sum()),
            "seen_free_in_map": int((~occupied & self.prior.obstacles).sum()),
        }
        # What the robot believes is static occupancy: the world file's moving and unknown
        # obstacles (the physics' truth) are not part of it.
        world = dataclasses.replace(
            self.prior,
            obstacles=occupied.copy(),
            start=self.prior.start if start is None else (int(start[0]), int(start[1])),
            metadata=metadata,
            dynamics=NO_DYNAMICS,
        )
        return BeliefSnapshot(world, changed, blocked, blocked_changed)
