"""Which obstacle footprints could hold the nearest obstacle to a point: a bucket grid.

The clearance query (:meth:`sim.scene.Scene.clearance_m`) asks, at every control step, for every
footprint within ``nearest + reach`` of the robot's base point, ``nearest`` being the distance
to the closest footprint. A scan of all footprints costs O(rectangles) per step (5 500 on a
random 256 x 256 world); this index answers from the few rectangles around the point, and gives
exactly the scan's answer (the same indices, the same ``nearest`` bit for bit), because it falls
back to the scan whenever the few cannot prove it. Pure numpy, no physics.
"""

from __future__ import annotations

import math

import numpy as np

# Rectangles are registered in slightly more buckets than they touch, so that rounding in the
# bucket arithmetic can only add candidates, never drop one.
_SLACK_M = 1e-9


def point_rectangle_distances(footprints_m: np.ndarray, x_m: float, y_m: float) -> np.ndarray:
    """Distance in the floor plane from (x, y) to each rectangle row (x0, y0, x1, y1); 0 inside."""
    f = footprints_m
    dx = np.maximum(np.maximum(f[:, 0] - x_m, 0.0), x_m - f[:, 2])
    dy = np.maximum(np.maximum(f[:, 1] - y_m, 0.0), y_m - f[:, 3])
    return np.hypot(dx, dy)


class FootprintIndex:
    """Square buckets of ``bucket_m``; each lists the rectangles that meet its 3 x 3 block.

    A point in bucket (i, j) is at least ``margin`` (its distance to the edge of the 3 x 3
    block around that bucket, at least ``bucket_m``) from any rectangle not listed there. So if
    the listed rectangles hold one within ``nearest`` and ``nearest + reach < margin``, every
    rectangle within ``nearest + reach`` is listed, and the true nearest is among them.
    """

    def __init__(self, footprints_m: np.ndarray, bucket_m: float):
        if bucket_m <= 0:
            raise ValueError(f"bucket_m must be > 0, got {bucket_m}")
        self.footprints_m = np.asarray(footprints_m, dtype=float).reshape(-1, 4)
        self.bucket_m = float(bucket_m)
        f = self.footprints_m
        if len(f) == 0:
            self._origin = (0.0, 0.0)
            self._shape = (0, 0)
            self._buckets: list[np.ndarray] = []
            return
        x_lo, y_lo = float(f[:, 0].min()), float(f[:, 1].min())
        columns = max(1, math.ceil((float(f[:, 2].max()) - x_lo) / bucket_m))
        rows = max(1, math.ceil((float(f[:, 3].max()) - y_lo) / bucket_m))
        self._origin = (x_lo, y_lo)
        self._shape = (rows, columns)
        members: list[list[int]] = [[] for _ in range(rows * columns)]
        for index, (x0, y0, x1, y1) in enumerate(f):
            i0, i1 = self._range(x0 - x_lo, x1 - x_lo, columns)
            j0, j1 = self._range(y0 - y_lo, y1 - y_lo, rows)
            for j in range(j0, j1 + 1):
                row = j * columns
                for i in range(i0, i1 + 1):
                    members[row + i].append(index)
        self._buckets = [np.array(m, dtype=np.intp) for m in members]

    def _range(self, low_m: float, high_m: float, count: int) -> tuple[int, int]:
        """The buckets whose 3 x 3 block meets [low, high] along one axis (a superset)."""
        first = math.floor((low_m - _SLACK_M) / self.bucket_m) - 1
        last = math.floor((high_m + _SLACK_M) / self.bucket_m) + 1
        return max(first, 0), min(last, count - 1)

    def near(self, x_m: float, y_m: float, reach_m: float) -> tuple[np.ndarray, float]:
        """(indices of the footprints within ``nearest + reach_m`` of (x, y), ascending; ``nearest``).

        The same answer as scanning every footprint with :func:`point_rectangle_distances`.
        """
        rows, columns = self._shape
        if rows:
            i = math.floor((x_m - self._origin[0]) / self.bucket_m)
            j = math.floor((y_m - self._origin[1]) / self.bucket_m)
            if 0 <= i < columns and 0 <= j < rows:
                listed = self._buckets[j * columns + i]
                if listed.size:
                    distances = point_rectangle_distances(self.footprints_m[listed], x_m, y_m)
                    nearest = float(distances.min())
                    left = self._origin[0] + (i - 1) * self.bucket_m
                    bottom = self._origin[1] + (j - 1) * self.bucket_m
                    block = 3 * self.bucket_m
                    margin = min(x_m - left, left + block - x_m, y_m - bottom, bottom + block - y_m)
                    if nearest + reach_m < margin - _SLACK_M:
                        return listed[distances <= nearest + reach_m], nearest
        # Off the grid, in an empty stretch, or near a block's edge: scan them all.
        distances = point_rectangle_distances(self.footprints_m, x_m, y_m)
        nearest = float(distances.min()) if distances.size else math.inf
        return np.flatnonzero(distances <= nearest + reach_m), nearest
