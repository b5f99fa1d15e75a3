"""The time series of one run: one row per control step, in SI units and the world frame.

Row 0 is the state at t = 0, before any torque; row k >= 1 holds the torque the motors applied
during the control step (t[k-1], t[k]] and the state measured at t[k]. The world frame is metres
from the bottom-left corner of the grid, so cell (i, j) has its centre at ((i + .5) c, (j + .5) c).
"""

from __future__ import annotations

import io
from dataclasses import dataclass, fields

import numpy as np

from iqlsim.worlds.frames import GRID, Frame

#: The columns of ``trace.csv``, in order (docs/simulation.md defines each).
TRACE_COLUMNS = (
    "t",
    "x",
    "y",
    "yaw",
    "v",
    "omega",
    "wheel_speed_left",
    "wheel_speed_right",
    "torque_left",
    "torque_right",
    "clearance",
)


@dataclass(frozen=True, eq=False)
class Trace:
    """Arrays of equal length, one entry per row; ``in_contact`` is not a CSV column."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    wheel_speed_left: np.ndarray
    wheel_speed_right: np.ndarray
    torque_left: np.ndarray
    torque_right: np.ndarray
    clearance: np.ndarray
    in_contact: np.ndarray

    def __post_init__(self):
        lengths = {name: len(getattr(self, name)) for name in (f.name for f in fields(self))}
        if len(set(lengths.values())) != 1:
            raise ValueError(f"trace columns differ in length: {lengths}")

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def from_rows(cls, rows: list[dict[str, float]]) -> Trace:
        """Build from dicts holding every TRACE_COLUMNS key plus ``in_contact``."""
        columns = {name: np.array([row[name] for row in rows], dtype=float) for name in TRACE_COLUMNS}
        return cls(**columns, in_contact=np.array([bool(row["in_contact"]) for row in rows], dtype=bool))

    @property
    def xy(self) -> np.ndarray:
        return np.column_stack([self.x, self.y])

    def to_csv(self, frame: Frame | None = None) -> str:
        """CSV text with a header row; ten significant digits (well below the physics' noise).
        Positions and headings are in ``frame`` (worlds/frames.py; default: the grid's
        corner), named in a last column, ``frame_id``."""
        frame = frame or Frame(GRID)
        columns = {name: getattr(self, name) for name in TRACE_COLUMNS}
        xy = frame.points_out(np.column_stack([self.x, self.y]))
        columns["x"], columns["y"], columns["yaw"] = xy[:, 0], xy[:, 1], frame.yaw_out(self.yaw)
        table = np.column_stack([columns[name] for name in TRACE_COLUMNS])
        buffer = io.StringIO()
        np.savetxt(buffer, table, fmt="%.10g", delimiter=",")
        rows = buffer.getvalue().splitlines()
        return (
            ",".join((*TRACE_COLUMNS, "frame_id"))
            + "\n"
            + "".join(f"{row},{frame.frame_id}\n" for row in rows)
        )
