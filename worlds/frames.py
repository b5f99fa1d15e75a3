"""The frame a world's outputs are given in: ``grid`` for native worlds, ``map`` for ROS imports.

Inside the tool everything is measured from the grid's bottom-left corner (x east, y north, in
metres): planning, physics, pictures. What a user reads is in the world's own frame:

- a native world (a world file written by hand, ``world new``, a MovingAI import): the frame
  ``grid``, the grid's corner itself;
- a world imported from a ROS map_server map: the frame ``map``, the map's own coordinates.
  ``world import`` records where the grid's corner lies in it (``metadata.origin``: the
  map's ``origin`` moved by any crop, ``[x, y, yaw]``). A point of the grid is
  ``origin + R(yaw) p`` in the map, and a heading ``yaw`` more, as map_server defines the origin:
  the pose of the map's lower-left pixel.

Every output that holds coordinates (``plan.json``, ``sim.json``, ``trace.csv``) records its
frame (``frame`` in the JSON files, a ``frame_id`` column in the CSV).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from iqlsim.worlds.world import World

GRID, MAP = "grid", "map"


@dataclass(frozen=True)
class Frame:
    """Where the grid's bottom-left corner sits in the output frame, and the frame's name."""

    frame_id: str
    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0

    def to_dict(self) -> dict:
        return {
            "frame_id": self.frame_id,
            "grid_origin": [self.x_m, self.y_m, self.yaw_rad],
            "about": "coordinates in metres in this frame; grid_origin is the pose of the grid's "
            "bottom-left corner in it (docs/worlds.md, Frames)",
        }

    def points_out(self, points: np.ndarray) -> np.ndarray:
        """Grid-corner points [N, 2] in this frame."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if self.yaw_rad == 0.0:  # (exactly the shift: no rounding from a rotation by 0)
            return points + (self.x_m, self.y_m)
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        x, y = points[:, 0], points[:, 1]
        return np.column_stack([self.x_m + c * x - s * y, self.y_m + s * x + c * y])

    def points_in(self, points: np.ndarray) -> np.ndarray:
        """Points [N, 2] of this frame back to the grid's corner."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if self.yaw_rad == 0.0:
            return points - (self.x_m, self.y_m)
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        x, y = points[:, 0] - self.x_m, points[:, 1] - self.y_m
        return np.column_stack([c * x + s * y, -s * x + c * y])

    def yaw_out(self, yaw: np.ndarray) -> np.ndarray:
        """Headings measured in the grid, in this frame (wrapped to (-pi, pi])."""
        if self.yaw_rad == 0.0:
            return np.asarray(yaw, dtype=float)
        turned = np.asarray(yaw, dtype=float) + self.yaw_rad
        return np.arctan2(np.sin(turned), np.cos(turned))


def world_frame(world: World) -> Frame:
    """The output frame of ``world``: ``map`` for a ROS import (from its metadata), else ``grid``."""
    metadata = world.metadata or {}
    origin = metadata.get("origin")
    if metadata.get("format") == "ros_map_server" and _is_pose(origin):
        x, y, *rest = (float(v) for v in origin)
        return Frame(MAP, x, y, rest[0] if rest else 0.0)
    return Frame(GRID)


def _is_pose(value) -> bool:
    return (
        isinstance(value, list)
        and len(value) in (2, 3)
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    )
