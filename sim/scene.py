"""A world file as a pybullet scene: floor, obstacle boxes (runs of cells merged), walled border.

Headless (``DIRECT``), fixed time step and solver iterations, deterministic overlapping pairs;
every call names its client, so several scenes can live in one process.

The obstacle rectangles are grouped into tiles of ``TILE_CELLS`` x ``TILE_CELLS`` cells, each tile
one static rigid body whose compound shape holds its boxes, so that a big world costs the
physics a few bodies rather than thousands: the step time grew with the number of static
bodies (0.058x real time with 12 000 of them), while a compound's boxes are only visited near
the robot. The compound is loaded from a generated URDF, because ``createCollisionShapeArray``
keeps only the first 16 shapes it is given. The clearance is not asked of the tiles: pybullet
measures the chassis against a free-standing box shape of each nearby rectangle, found by
:class:`sim.footprint_index.FootprintIndex` (docs/simulation.md).
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from iqlsim.sim.bullet import BulletClient, pybullet
from iqlsim.sim.config import SimConfig
from iqlsim.sim.footprint_index import FootprintIndex, point_rectangle_distances
from iqlsim.worlds import World

FLOOR_RGBA = (0.86, 0.86, 0.84, 1.0)
OBSTACLE_RGBA = (0.55, 0.36, 0.24, 1.0)
WALL_RGBA = (0.42, 0.42, 0.46, 1.0)
GRAVITY_MPS2 = 9.81
# Collision groups: the robot's wheel spheres meet only the floor (sim/assets/diffdrive.urdf).
# Group 1 is Bullet's default filter group, the one ray tests belong to; no body takes it.
RAY_GROUP, FLOOR_GROUP, OBSTACLE_GROUP, ROBOT_GROUP, WHEEL_GROUP = 1, 2, 4, 8, 16
#: The world's moving and unknown bodies (worlds/dynamics.py): a group of their own, so that their
#: contacts are told apart from the static obstacles' by group as well as by body.
MOVING_GROUP = 32
ALL_GROUPS = RAY_GROUP | FLOOR_GROUP | OBSTACLE_GROUP | ROBOT_GROUP | WHEEL_GROUP | MOVING_GROUP
# Obstacles and walls meet the robot's chassis and caster (and rays) only: static against static
# (the floor, each other) would make Bullet generate a box-on-plane contact for every box at
# every step, and the wheel spheres stick out past the chassis (sim/assets/diffdrive.urdf).
OBSTACLE_MASK = RAY_GROUP | ROBOT_GROUP
#: The moving bodies meet the robot's chassis and the rays too, never the floor, the static
#: obstacles or each other (they are placed, not pushed: docs/simulation.md, Moving obstacles).
MOVING_MASK = RAY_GROUP | ROBOT_GROUP
#: Where a body that is not present (an ``unknown:`` body before it appears) is parked: far below
#: and beside the world, body k a metre further than body k - 1, out of every query's reach.
PARKED_M = (-1000.0, -1000.0, -1000.0)
# pybullet's default filter mode lets a pair collide if *either* side's mask takes the other's
# group; 0 makes it *both*, the meaning the groups above are written for.
FILTER_GROUP_A_MASK_B_AND_GROUP_B_MASK_A = 0
#: Obstacle rectangles are grouped by the tile of this many cells square that holds their centre.
#: Measured on a random 256 x 256 world (5 500 rectangles), CPU time of bare stepSimulation with
#: the robot inside: tiles of 16 cells (257 bodies) 72x real time, 32 (65) 126-138x, 48 (37)
#: 148x, 64 (17) 161-164x, 128 (5) 133x. Fewer, larger tiles cost less to keep in the
#: broadphase but more in the compound's loop over its boxes.
TILE_CELLS = 64
#: Side of the clearance index's buckets, in cells: with 0.5 m cells a 2 m bucket, so the index
#: answers alone wherever an obstacle lies within about 2 m.
BUCKET_CELLS = 4
#: The clearance query reuses the footprint index's candidates while the robot stays this close
#: to the point they were found for (Scene._reused): a control step moves a robot millimetres, so
#: the index is asked again every 15 control steps or so at top speed. Larger, the candidates
#: kept grow (each is measured in Python at every control step); the answer is the full query's
#: whatever this is.
NEAR_SLACK_M = 0.1
# Rounding in the bounds of Scene._reused: a few units in the last place of a metre or so.
_ROUNDING_M = 1e-9


class _NearCache(NamedTuple):
    """The footprint index's candidates around one point, widened by ``2 * NEAR_SLACK_M``: each
    as (x0, y0, x1, y1, its box shape, where the box's centre stands)."""

    x_m: float
    y_m: float
    reach_m: float
    candidates: list[tuple[float, float, float, float, int, list[float]]]


def merge_cells(obstacles: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Obstacle cells ([y, x] mask) as rectangles ``(x0, y0, x1, y1)``, ends exclusive.

    Runs of cells along each row are merged, then runs with the same extent in consecutive rows
    are stacked, so walls and blocks become single boxes. Every obstacle cell is covered once.
    """
    height, width = obstacles.shape
    open_runs: dict[tuple[int, int], int] = {}  # (x0, x1) -> first row y0 of the stack
    rectangles = []
    for y in range(height + 1):
        runs = set()
        if y < height:
            row = obstacles[y]
            x = 0
            while x < width:
                if row[x]:
                    start = x
                    while x < width and row[x]:
                        x += 1
                    runs.add((start, x))
                else:
                    x += 1
        for key in sorted(set(open_runs) - runs):
            rectangles.append((key[0], open_runs.pop(key), key[1], y))
        for key in sorted(runs - set(open_runs)):
            open_runs[key] = y
    return sorted(rectangles, key=lambda r: (r[1], r[0]))


#: Speeds along the contact normal above this (m/s) count as moving into the other: see
#: :attr:`MovingHit.fault`.
FAULT_SPEED_MPS = 0.05


class MovingHit(NamedTuple):
    """A contact (or overlap) between the chassis and a moving body, at one physics step."""

    time_s: float
    #: The body's index in ``world.dynamics.bodies``.
    body: int
    #: The chassis' velocity at the contact point along the normal, towards the body (m/s):
    #: positive when the robot moves into it.
    approach_mps: float
    #: The body's own speed (m/s; 0 for a standing body).
    body_speed_mps: float

    @property
    def fault(self) -> str:
        """``robot`` if the chassis moved into the body at the contact point faster than
        ``FAULT_SPEED_MPS``; else ``body`` if the body was moving (faster than that, any way: a
        walker into a standing or retreating robot, or sweeping past and clipping it); else
        ``robot`` (a standing body is never at fault, even touched by a turning robot's side)."""
        if self.approach_mps > FAULT_SPEED_MPS:
            return "robot"
        return "body" if self.body_speed_mps > FAULT_SPEED_MPS else "robot"


class MovingBodies:
    """The world's moving and unknown bodies (``world.dynamics.bodies``, in their order) as
    kinematic pybullet bodies: massless, so the solver never moves them, and placed at
    ``pose_at(t)`` before every physics step that ends at ``t`` (:meth:`place`), a body that
    is not ``present_at(t)`` parked at ``PARKED_M`` (all are made at the start, the same bodies
    in every run). Their positions are a function of the sim
    clock alone, so a run is as deterministic as a static one."""

    def __init__(self, client: BulletClient, world: World, config: SimConfig):
        self.specs = world.dynamics.bodies
        self._client_id = client._client
        self._reset_pose = pybullet.resetBasePositionAndOrientation
        self._closest_points = pybullet.getClosestPoints
        self._base_velocity = pybullet.getBaseVelocity
        self._base_pose = pybullet.getBasePositionAndOrientation
        # Any body in the world lies within the grid's diagonal of the chassis (plus a margin).
        c = world.cell_size_m
        self._reach_m = math.hypot((world.width + 2) * c, (world.height + 2) * c)
        self.bodies: list[int] = []
        for spec in self.specs:
            shape = spec.shape
            if shape.kind == "cylinder":
                collision = client.createCollisionShape(
                    pybullet.GEOM_CYLINDER, radius=shape.radius_m, height=shape.height_m
                )
            else:
                collision = client.createCollisionShape(
                    pybullet.GEOM_BOX, halfExtents=list(shape.half_extents_m)
                )
            body = client.createMultiBody(
                baseMass=0.0, baseCollisionShapeIndex=collision, basePosition=PARKED_M
            )
            client.changeDynamics(body, -1, lateralFriction=config.obstacle_friction)
            client.setCollisionFilterGroupMask(body, -1, MOVING_GROUP, MOVING_MASK)
            self.bodies.append(body)
        self._index = {body: k for k, body in enumerate(self.bodies)}
        self._present = [False] * len(self.bodies)
        self.place(0.0)

    def place(self, t_s: float) -> None:
        """Every body where it is at sim time ``t_s``, or parked. No velocity is given them: pybullet
        moves a massless body that has one by ``v dt`` within the step, so it would stand a step
        ahead of ``pose_at(t)`` when the contacts and the clearance are measured; still, it is a
        wall that moves, and pushes the robot out of its way by the solver's penetration rule."""
        client_id = self._client_id
        for k, (spec, body) in enumerate(zip(self.specs, self.bodies)):
            present = spec.present_at(t_s)
            self._present[k] = present
            if present:
                pose = spec.pose_at(t_s)
                half = 0.5 * spec.shape.height_m
                self._reset_pose(
                    body,
                    [pose.x_m, pose.y_m, half],
                    [0.0, 0.0, math.sin(0.5 * pose.yaw_rad), math.cos(0.5 * pose.yaw_rad)],
                    physicsClientId=client_id,
                )
            else:
                parked = [PARKED_M[0] - 1.0 * k, PARKED_M[1], PARKED_M[2]]
                self._reset_pose(body, parked, [0.0, 0.0, 0.0, 1.0], physicsClientId=client_id)

    def hit(self, robot_body: int, points, t_s: float, velocity=None) -> MovingHit | None:
        """The first of ``points`` (pybullet contact or closest points of the chassis) that
        touches or enters a moving body, as a :class:`MovingHit` at ``t_s``; None if none does.
        ``velocity`` is the chassis' (linear, angular) velocity as it went to meet the body: the
        last one while nothing touched it (sim.stepper), since by the contact the solver has
        already stopped the chassis against a body that has no velocity of its own, and the
        fault would go to whoever was hit. None: the velocity now."""
        index = self._index
        for point in points:
            if point[2] in index and point[8] <= 0.0:
                k = index[point[2]]
                pose = self.specs[k].pose_at(t_s)
                return MovingHit(
                    t_s,
                    k,
                    self._approach_mps(robot_body, point, velocity),
                    math.hypot(pose.vx_m_s, pose.vy_m_s),
                )
        return None

    def _approach_mps(self, robot_body: int, point, velocity=None) -> float:
        # The chassis' velocity at the contact point (v + omega x r) against the normal on the
        # body, which points from the body to the robot.
        if velocity is None:
            velocity = self._base_velocity(robot_body, physicsClientId=self._client_id)
        (vx, vy, vz), (wx, wy, wz) = velocity
        (px, py, pz), _ = self._base_pose(robot_body, physicsClientId=self._client_id)
        rx, ry, rz = point[5][0] - px, point[5][1] - py, point[5][2] - pz
        ux, uy, uz = vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx
        nx, ny, nz = point[7]
        return -(ux * nx + uy * ny + uz * nz)

    def closest(self, robot_body: int) -> tuple[float, list]:
        """(distance from the chassis to the nearest present body, negative when they
        interpenetrate, or inf if none is present; the closest points found, for :meth:`hit`)."""
        best, found = math.inf, []
        for body, present in zip(self.bodies, self._present):
            if not present:
                continue
            for point in self._closest_points(
                robot_body, body, self._reach_m, linkIndexA=-1, physicsClientId=self._client_id
            ):
                found.append(point)
                if point[8] < best:
                    best = point[8]
        return float(best), found


@dataclass
class Scene:
    """The built scene: the client, the floor, the static obstacle bodies, and every rectangle.

    ``obstacle_bodies`` are the tiles' compound bodies and the border's, for contacts;
    ``footprints_m`` and ``box_shapes`` are the rectangles one by one (border walls last), for
    the clearance.
    """

    client: BulletClient
    world: World
    floor: int
    obstacle_bodies: list[int]
    #: Every obstacle and wall rectangle as rows (x0, y0, x1, y1) in metres, world frame.
    footprints_m: np.ndarray
    #: For each row of ``footprints_m``, a box collision shape of its size (in no body) and
    #: where its centre stands; the clearance query measures the chassis against these.
    box_shapes: list[int]
    box_centres_m: np.ndarray
    #: The world's moving and unknown bodies; None for a static world (nothing is made for it).
    moving: MovingBodies | None = None
    index: FootprintIndex = field(init=False, repr=False)

    def __post_init__(self):
        self._obstacle_set = frozenset(self.obstacle_bodies)
        self.index = FootprintIndex(self.footprints_m, BUCKET_CELLS * self.world.cell_size_m)
        # Asked at every physics or control step: pybullet's own functions with the client's id,
        # positional where they take it (BulletClient's partials merge keywords at every call,
        # which cost the contact check four times what the query does).
        self._client_id = self.client._client
        self._contact_points = pybullet.getContactPoints
        self._closest_points = pybullet.getClosestPoints
        self._centres = self.box_centres_m.tolist()
        #: The last footprint-index answer the clearance query reuses (see ``clearance_m``).
        self._near: _NearCache | None = None

    @property
    def size_m(self) -> tuple[float, float]:
        return self.world.width * self.world.cell_size_m, self.world.height * self.world.cell_size_m

    def centre_distances_m(self, x_m: float, y_m: float) -> np.ndarray:
        """Distance in the floor plane from the point (x, y) to each obstacle footprint."""
        return point_rectangle_distances(self.footprints_m, x_m, y_m)

    def _closest_m(self, robot_body: int, rectangle: int, cap_m: float) -> float:
        """pybullet's distance from the chassis to one rectangle's box, or inf beyond ``cap_m``."""
        best = math.inf
        for point in self._closest_points(
            robot_body,
            -1,
            cap_m,
            linkIndexA=-1,
            collisionShapeB=self.box_shapes[rectangle],
            collisionShapePositionB=self._centres[rectangle],
            physicsClientId=self._client_id,
        ):
            best = min(best, point[8])
        return best

    def clearance_m(self, robot_body: int, x_m: float, y_m: float, robot_reach_m: float) -> float:
        """Distance from the robot's chassis (its outline: wheels and caster lie within it) to
        the nearest obstacle or wall, measured by pybullet (negative when they interpenetrate).

        Only the rectangles that could be nearest are asked: the robot's base point (x, y) lies
        inside its chassis, so the clearance is at most ``d`` = the nearest footprint's distance
        from (x, y), and a rectangle whose footprint is further than ``d + reach`` (``reach``
        being how far the robot's geometry extends from that point) cannot be closer. The
        footprint index finds those without scanning every rectangle, and the query's distance
        cap ``d`` plus a centimetre is then enough to find the true nearest point. Each is asked
        as a box shape of its own, not through the tile's compound body, so pybullet reports
        exactly the chassis-to-box distance it reported when every rectangle was a body.

        The index's answer is reused while the robot stays within ``NEAR_SLACK_M`` of the point
        it was asked for (a control step moves it millimetres), which is the same answer: see
        :meth:`_reused`.
        """
        reused = self._reused(robot_body, x_m, y_m, robot_reach_m)
        return reused if reused is not None else self.queried_clearance_m(robot_body, x_m, y_m, robot_reach_m)

    def queried_clearance_m(self, robot_body: int, x_m: float, y_m: float, robot_reach_m: float) -> float:
        """:meth:`clearance_m` asked afresh of the footprint index, reusing nothing."""
        candidates, nearest = self.index.near(x_m, y_m, robot_reach_m)
        cap = nearest + 0.01
        best = math.inf
        for rectangle in candidates:
            best = min(best, self._closest_m(robot_body, int(rectangle), cap))
        if not math.isfinite(best):
            # Only if the robot has left its chassis' footprint (toppled and flung): ask everyone.
            far = max(self.size_m) * 2
            for rectangle in range(len(self.box_shapes)):
                best = min(best, self._closest_m(robot_body, rectangle, far))
        return float(best)

    def _reused(self, robot_body: int, x_m: float, y_m: float, reach_m: float) -> float | None:
        """The clearance from the candidates of a nearby earlier point, or None to ask afresh.

        At a point ``p0`` the index is asked for every rectangle within ``n0 + reach + 2 s``
        (``n0`` the nearest footprint's distance from ``p0``, ``s`` = ``NEAR_SLACK_M``). At a
        point ``p`` within ``delta <= s`` of ``p0`` a footprint's distance differs from its
        distance at ``p0`` by at most ``delta`` (it is 1-Lipschitz), so the nearest footprint at
        ``p`` and every rectangle within ``n + reach`` of ``p`` (``n`` the nearest's distance,
        at most ``n0 + delta``) are among those candidates. Their footprint distances from ``p``
        are measured here as the index measures them (the same formula in Python floats, so
        ``n`` to a few units in the last place), and pybullet is asked for those within
        ``n + reach``, with the cap ``n`` plus a centimetre: the full query's rectangles and cap,
        up to rounding, which the bounds below absorb. pybullet's distance to a box does not
        depend on the cap (it only filters), so the smallest distance found, once it is below
        ``n`` (the chassis is nearer than its base point, by its own size, to any wall), is the
        full query's answer, bit for bit: its box lies within ``n + reach`` of ``p`` (the chassis
        lies within ``reach`` of its base point, which the full query assumes too) and within
        its cap, and a rectangle asked here beyond the full query's (by rounding) lies at least
        ``n`` from the chassis, further than that answer. Otherwise (a robot flung or toppled)
        the full query runs. ``tests/test_sim_speedups.py`` holds the two equal along random walks.
        """
        near = self._near
        if (
            near is None
            or near.reach_m != reach_m
            or not math.hypot(x_m - near.x_m, y_m - near.y_m) <= NEAR_SLACK_M  # (a NaN too)
        ):
            candidates, _ = self.index.near(x_m, y_m, reach_m + 2 * NEAR_SLACK_M + _ROUNDING_M)
            footprints, shapes, centres = self.footprints_m, self.box_shapes, self._centres
            near = self._near = _NearCache(
                x_m,
                y_m,
                reach_m,
                [(*footprints[r].tolist(), shapes[r], centres[r]) for r in candidates.tolist()],
            )
        # sim.footprint_index.point_rectangle_distances for each candidate, in Python floats.
        distances = []
        nearest = math.inf
        for x0, y0, x1, y1, _, _ in near.candidates:
            distance = math.hypot(max(max(x0 - x_m, 0.0), x_m - x1), max(max(y0 - y_m, 0.0), y_m - y1))
            distances.append(distance)
            if distance < nearest:
                nearest = distance
        within = nearest + reach_m + _ROUNDING_M
        cap = nearest + 0.01 + _ROUNDING_M
        # _closest_m for each candidate within reach, written out (asked at every control step).
        best = math.inf
        closest_points, client_id = self._closest_points, self._client_id
        for (_, _, _, _, shape, centre), distance in zip(near.candidates, distances):
            if not distance <= within:
                continue
            for point in closest_points(
                robot_body,
                -1,
                cap,
                linkIndexA=-1,
                collisionShapeB=shape,
                collisionShapePositionB=centre,
                physicsClientId=client_id,
            ):
                found = point[8]
                if found < best:  # (min's rule: the first of equals, a NaN never)
                    best = found
        if best <= nearest - _ROUNDING_M:
            return float(best)
        return None

    def chassis_contacts(self, robot_body: int) -> Callable[[], tuple]:
        """A call, without arguments, that returns the contacts the last physics step left on
        the robot's chassis (:meth:`touching_obstacle` says which touch an obstacle)."""
        # (bodyA, bodyB -1: any body, linkIndexA -1: the base link, linkIndexB -2: any link)
        return functools.partial(self._contact_points, robot_body, -1, -1, -2, self._client_id)

    def touching_obstacle(self, robot_body: int) -> bool:
        """True if the last physics step left any contact between the robot and an obstacle.

        The chassis' contacts are the ones asked for: the wheel spheres never meet obstacles
        (collision groups), and the caster lies inside the chassis' outline, so a full-height box
        touching it would already be inside the chassis. Leaving out the wheels' and caster's
        floor contacts (8 points) makes the query three times cheaper, at every physics step.
        """
        # (bodyA, bodyB -1: any body, linkIndexA -1: the base link, linkIndexB -2: any link)
        points = self._contact_points(robot_body, -1, -1, -2, self._client_id)
        if not points:  # nearly always: the chassis rides above the floor
            return False
        obstacles = self._obstacle_set
        return any(point[2] in obstacles and point[8] <= 0.0 for point in points)


def _floats(*values: float) -> str:
    # repr round-trips a double exactly, so the loaded boxes are exactly the rectangles.
    return " ".join(repr(float(v)) for v in values)


def compound_urdf(name: str, footprints_m, height_m: float, rgba) -> str:
    """A URDF of one massless link whose collision and visual shapes are one box per rectangle."""
    parts = [
        '<?xml version="1.0"?>',
        f'<robot name="{name}">',
        f'  <material name="{name}"><color rgba="{_floats(*rgba)}"/></material>',
        f'  <link name="{name}">',
        '    <inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/></inertial>',
    ]
    for x0, y0, x1, y1 in footprints_m:
        box = (
            f'<origin xyz="{_floats((x0 + x1) / 2, (y0 + y1) / 2, height_m / 2)}"/>'
            f'<geometry><box size="{_floats(x1 - x0, y1 - y0, height_m)}"/></geometry>'
        )
        parts.append(f"    <collision>{box}</collision>")
        parts.append(f'    <visual>{box}<material name="{name}"/></visual>')
    parts += ["  </link>", "</robot>", ""]
    return "\n".join(parts)


@contextlib.contextmanager
def urdf_file(text: str, prefix: str) -> Iterator[str]:
    """``text`` written to a URDF file of its own in the temporary directory, removed after use
    (a file rather than a folder of its own: removing a folder cost about a millisecond, at
    every run)."""
    handle, path = tempfile.mkstemp(prefix=prefix, suffix=".urdf")
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as file:
            file.write(text)
        yield path
    finally:
        os.unlink(path)


def _static_compound(
    client: BulletClient, name: str, footprints_m, rgba, config: SimConfig, visual_shapes: bool
) -> int:
    text = compound_urdf(name, footprints_m, config.obstacle_height_m, rgba)
    # Maximal coordinates make it a static rigid body, which costs the step less than a
    # fixed-base multibody (measured: 100x against 59x real time with 64 tiles of 32 cells).
    with urdf_file(text, f"iqlsim-{name}-") as path:
        body = client.loadURDF(
            path, useFixedBase=True, useMaximalCoordinates=True, flags=visual_flags(visual_shapes)
        )
    client.changeDynamics(body, -1, lateralFriction=config.obstacle_friction)
    client.setCollisionFilterGroupMask(body, -1, OBSTACLE_GROUP, OBSTACLE_MASK)
    return body


def tiles(rectangles: list[tuple[int, int, int, int]], tile_cells: int = TILE_CELLS) -> list[list[int]]:
    """Indices of ``rectangles`` (cells, ends exclusive) grouped by the tile holding their centre,
    tiles in row-major order from the bottom-left, rectangles in their given order."""
    groups: dict[tuple[int, int], list[int]] = {}
    for index, (x0, y0, x1, y1) in enumerate(rectangles):
        key = ((y0 + y1) // 2 // tile_cells, (x0 + x1) // 2 // tile_cells)
        groups.setdefault(key, []).append(index)
    return [groups[key] for key in sorted(groups)]


def visual_flags(visual_shapes: bool) -> int:
    """loadURDF's flags for a body with or without its visual shapes: the physics never reads
    them (only a camera does), and making them costs about half of a URDF's load."""
    return 0 if visual_shapes else pybullet.URDF_IGNORE_VISUAL_SHAPES


def build_scene(client: BulletClient, world: World, config: SimConfig, visual_shapes: bool = True) -> Scene:
    """Reset ``client``'s simulation and build ``world`` in it with ``config``'s physics settings
    (without the visual shapes a camera would see, when ``visual_shapes`` is False: the same
    physics, bit for bit)."""
    client.resetSimulation()
    client.setGravity(0.0, 0.0, -GRAVITY_MPS2)
    client.setPhysicsEngineParameter(
        fixedTimeStep=config.physics_dt_s,
        numSolverIterations=config.solver_iterations,
        numSubSteps=0,
        deterministicOverlappingPairs=1,
        collisionFilterMode=FILTER_GROUP_A_MASK_B_AND_GROUP_B_MASK_A,
        # pybullet keeps every file it loaded, by name, for the client's life (through
        # resetSimulation too) and serves a later file of the same name from memory: a leased
        # client (lease_client) would hold every run's URDFs and could load a stale one.
        enableFileCaching=0,
    )
    c = world.cell_size_m
    width_m, height_m = world.width * c, world.height * c
    floor = client.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=client.createCollisionShape(pybullet.GEOM_PLANE),
        baseVisualShapeIndex=client.createVisualShape(
            pybullet.GEOM_BOX,
            halfExtents=[width_m / 2 + c, height_m / 2 + c, 0.0005],
            rgbaColor=list(FLOOR_RGBA),
        )
        if visual_shapes
        else -1,
        basePosition=[width_m / 2, height_m / 2, 0.0],
    )
    client.changeDynamics(floor, -1, lateralFriction=config.floor_friction)
    client.setCollisionFilterGroupMask(floor, -1, FLOOR_GROUP, ALL_GROUPS)

    rectangles = merge_cells(world.obstacles)
    footprints = [(x0 * c, y0 * c, x1 * c, y1 * c) for x0, y0, x1, y1 in rectangles]
    # The border: the cells just outside the grid are walls, one cell thick, corners included.
    walls = [
        (-c, -c, 0.0, height_m + c),
        (width_m, -c, width_m + c, height_m + c),
        (0.0, -c, width_m, 0.0),
        (0.0, height_m, width_m, height_m + c),
    ]
    bodies = []
    for number, members in enumerate(tiles(rectangles)):
        tile = [footprints[i] for i in members]
        bodies.append(_static_compound(client, f"tile{number}", tile, OBSTACLE_RGBA, config, visual_shapes))
    bodies.append(_static_compound(client, "border", walls, WALL_RGBA, config, visual_shapes))

    all_footprints = np.array(footprints + walls, dtype=float).reshape(-1, 4)
    half_height = config.obstacle_height_m / 2
    shape_of_size: dict[tuple[float, float], int] = {}
    box_shapes = []
    for x0, y0, x1, y1 in all_footprints:
        size = (float(x1 - x0), float(y1 - y0))
        if size not in shape_of_size:
            shape_of_size[size] = client.createCollisionShape(
                pybullet.GEOM_BOX, halfExtents=[size[0] / 2, size[1] / 2, half_height]
            )
        box_shapes.append(shape_of_size[size])
    centres = np.column_stack(
        [
            (all_footprints[:, 0] + all_footprints[:, 2]) / 2,
            (all_footprints[:, 1] + all_footprints[:, 3]) / 2,
            np.full(len(all_footprints), half_height),
        ]
    )
    return Scene(
        client=client,
        world=world,
        floor=floor,
        obstacle_bodies=bodies,
        footprints_m=all_footprints,
        box_shapes=box_shapes,
        box_centres_m=centres,
        # Made last, so that a static world's scene is the one it always was, body for body.
        moving=None if world.dynamics.empty else MovingBodies(client, world, config),
    )


def connect() -> BulletClient:
    """A new headless physics client of its own.

    pybullet's C code prints "argv[0]=" on standard output at every connection, which would
    interleave with a command's own output; it is sent to /dev/null at the file-descriptor
    level for the moment of connecting.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            client = BulletClient(connection_mode=pybullet.DIRECT)
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return client


#: Idle clients kept for :func:`lease_client` (per process): connecting costs about 20 ms of CPU and
#: disconnecting 3.5 ms, a fifth of a short run's physics, while an empty client costs nothing to keep.
IDLE_CLIENTS = 4
_idle: list[BulletClient] = []
_idle_pid = os.getpid()
_idle_lock = threading.Lock()


def lease_client() -> BulletClient:
    """A headless physics client holding an empty world: one :func:`release_client` handed back,
    reset, else a new one (:func:`connect`). A scene is built on it with :func:`build_scene`,
    which resets the simulation and sets every physics parameter the run uses, so a run on a
    leased client is the run on a fresh one, bit for bit (``tests/test_sim_speedups.py``)."""
    global _idle_pid
    with _idle_lock:
        if _idle_pid != os.getpid():  # a forked child: its parent's clients stay the parent's
            _idle.clear()
            _idle_pid = os.getpid()
        if _idle:
            return _idle.pop()
    return connect()


def release_client(client: BulletClient) -> None:
    """Hand ``client`` back for :func:`lease_client`: its world is reset (the memory of the scene
    freed) and it is kept if fewer than ``IDLE_CLIENTS`` are idle, else disconnected. A client
    already disconnected is dropped."""
    if not client.isConnected():
        return
    client.resetSimulation()
    with _idle_lock:
        if _idle_pid == os.getpid() and len(_idle) < IDLE_CLIENTS:
            _idle.append(client)
            return
    client.disconnect()
