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
#: The column ``trace.csv`` adds, after ``clearance``, for a world with moving or unknown bodies
#: (worlds/dynamics.py): the clearance to the nearest of them present (``inf`` while none is).
MOVING_COLUMNS = ("clearance_moving",)


@dataclass(frozen=True, eq=False)
class Trace:
    """Arrays of equal length, one entry per row; ``in_contact`` is not a CSV column.

    ``clearance_moving`` and ``in_contact_moving`` are the moving bodies' (None in a world
    without them); ``moving_hits`` the first contact with one at each collision's onset
    (sim.scene.MovingHit), not per row."""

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
    clearance_moving: np.ndarray | None = None
    in_contact_moving: np.ndarray | None = None
    moving_hits: tuple = ()

    def __post_init__(self):
        lengths = {
            name: len(getattr(self, name))
            for name in (f.name for f in fields(self))
            if name != "moving_hits" and getattr(self, name) is not None
        }
        if len(set(lengths.values())) != 1:
            raise ValueError(f"trace columns differ in length: {lengths}")

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def from_rows(cls, rows: list[dict[str, float]]) -> Trace:
        """Build from dicts holding every TRACE_COLUMNS key plus ``in_contact``."""
        columns = {name: np.array([row[name] for row in rows], dtype=float) for name in TRACE_COLUMNS}
        return cls(**columns, in_contact=np.array([bool(row["in_contact"]) for row in rows], dtype=bool))

    @classmethod
    def recorder(cls, expected_rows: int = 1024) -> TraceRecorder:
        """A :class:`TraceRecorder` to fill row by row, as a run steps."""
        return TraceRecorder(expected_rows)

    @property
    def columns(self) -> tuple[str, ...]:
        """Its CSV columns: TRACE_COLUMNS, and MOVING_COLUMNS in a world with moving bodies."""
        return TRACE_COLUMNS + (MOVING_COLUMNS if self.clearance_moving is not None else ())

    @property
    def xy(self) -> np.ndarray:
        return np.column_stack([self.x, self.y])

    def to_csv(self, frame: Frame | None = None) -> str:
        """CSV text with a header row; ten significant digits (well below the physics' noise).
        Positions and headings are in ``frame`` (worlds/frames.py; default: the grid's
        corner), named in a last column, ``frame_id``."""
        frame = frame or Frame(GRID)
        names = self.columns
        columns = {name: getattr(self, name) for name in names}
        xy = frame.points_out(np.column_stack([self.x, self.y]))
        columns["x"], columns["y"], columns["yaw"] = xy[:, 0], xy[:, 1], frame.yaw_out(self.yaw)
        table = np.column_stack([columns[name] for name in names])
        buffer = io.StringIO()
        np.savetxt(buffer, table, fmt="%.10g", delimiter=",")
        rows = buffer.getvalue().splitlines()
        return ",".join((*names, "frame_id")) + "\n" + "".join(f"{row},{frame.frame_id}\n" for row in rows)


class TraceRecorder:
    """A trace being recorded: one preallocated float64 table (a row per control step, the
    TRACE_COLUMNS in order) and a bool column, doubled when full. A row costs 89 bytes, where a
    dict of numpy floats cost about 850; the values, and so every output, are the same.
    ``expected_rows`` (the run's step limit) sizes the first table, at most ``FIRST_ROWS``."""

    FIRST_ROWS = 1 << 16

    def __init__(self, expected_rows: int = 1024):
        rows = max(1, min(int(expected_rows), self.FIRST_ROWS))
        self._table = np.empty((rows, len(TRACE_COLUMNS)), dtype=float)
        self._contact = np.empty(rows, dtype=bool)
        self._rows = 0

    def __len__(self) -> int:
        return self._rows

    def append(self, values: tuple[float, ...], in_contact: bool) -> None:
        """One row: the TRACE_COLUMNS' values in order, and whether the robot touched anything."""
        if self._rows == len(self._table):
            self._table = np.concatenate([self._table, np.empty_like(self._table)])
            self._contact = np.concatenate([self._contact, np.empty_like(self._contact)])
        self._table[self._rows] = values
        self._contact[self._rows] = in_contact
        self._rows += 1

    def trace(self) -> Trace:
        """The rows so far as a :class:`Trace` (its own arrays: recording may go on)."""
        table = self._table[: self._rows]
        columns = {name: table[:, k].copy() for k, name in enumerate(TRACE_COLUMNS)}
        return Trace(**columns, in_contact=self._contact[: self._rows].copy())
