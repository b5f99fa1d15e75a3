"""The metrics of one run, computed from its trace: pure numpy, no physics.

Conventions (docs/simulation.md): the torque of row k >= 1 is held over the control step
(t[k-1], t[k]], so time integrals of torque are exact sums. Per-wheel figures come with a
``total``: for RMS and peak the Euclidean norm of the two wheel torques (the size of the torque
vector the base applies), for the abs-integral and the energy the sum of the two wheels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iqlsim.sim.kinematics import wrap_angle
from iqlsim.sim.trace import Trace


@dataclass(frozen=True)
class PerWheel:
    """One figure for each driven wheel and for the pair."""

    left: float
    right: float
    total: float

    def to_dict(self) -> dict[str, float]:
        return {"left": self.left, "right": self.right, "total": self.total}


def step_durations_s(t: np.ndarray) -> np.ndarray:
    """Duration of each row's control step; row 0 (the initial state) lasts no time."""
    return np.concatenate([[0.0], np.diff(np.asarray(t, dtype=float))])


def _time_mean(values: np.ndarray, dt: np.ndarray) -> float:
    duration = float(dt.sum())
    if duration <= 0:
        return float(values[0]) if len(values) else 0.0
    return float(np.sum(values * dt) / duration)


def torque_rms_nm(t: np.ndarray, left: np.ndarray, right: np.ndarray) -> PerWheel:
    """sqrt of the time mean of tau^2 per wheel; total: of tau_left^2 + tau_right^2."""
    dt = step_durations_s(t)
    rms_left = np.sqrt(_time_mean(np.square(left), dt))
    rms_right = np.sqrt(_time_mean(np.square(right), dt))
    return PerWheel(float(rms_left), float(rms_right), float(np.hypot(rms_left, rms_right)))


def torque_peak_nm(left: np.ndarray, right: np.ndarray) -> PerWheel:
    """Largest |tau| per wheel; total: largest norm of the (left, right) torque pair."""
    if len(left) <= 1:
        return PerWheel(0.0, 0.0, 0.0)
    left, right = np.abs(left[1:]), np.abs(right[1:])
    return PerWheel(float(left.max()), float(right.max()), float(np.hypot(left, right).max()))


def torque_limit_used(peak: PerWheel, limit_nm: float) -> PerWheel:
    """The peak |tau| of each wheel as a fraction of the motor's limit; total: the larger."""
    left, right = peak.left / limit_nm, peak.right / limit_nm
    return PerWheel(left, right, max(left, right))


#: A torque this close to the limit counts as saturated (the stepper clips at the limit).
SATURATION = 0.999


def time_at_torque_limit_s(t: np.ndarray, left: np.ndarray, right: np.ndarray, limit_nm: float) -> float:
    """How long either wheel's motor was held at its torque limit (each row's torque is held
    over the step that ends at it)."""
    dt = step_durations_s(t)
    saturated = np.maximum(np.abs(left), np.abs(right)) >= SATURATION * limit_nm
    return float(np.sum(dt[saturated]))


def torque_abs_integral_nms(t: np.ndarray, left: np.ndarray, right: np.ndarray) -> PerWheel:
    """Integral of |tau| dt per wheel (exact for torque held over each step); total: the sum."""
    dt = step_durations_s(t)
    a, b = float(np.sum(np.abs(left) * dt)), float(np.sum(np.abs(right) * dt))
    return PerWheel(a, b, a + b)


def energy_j(
    t: np.ndarray,
    torque_left: np.ndarray,
    torque_right: np.ndarray,
    speed_left: np.ndarray,
    speed_right: np.ndarray,
) -> PerWheel:
    """Integral of |tau * omega| dt per wheel; total: the sum of both wheels.

    The torque is constant over a step and the wheel speed is known at both ends of it, so the
    wheel turns by (omega[k-1] + omega[k]) / 2 * dt (trapezoid; exact when the speed changes
    linearly within the step) and the motor does |tau| times that angle of work. Braking work
    counts too: a motor spends energy to slow a wheel just as to speed it up.
    """

    def one(torque, speed):
        dt = step_durations_s(t)
        mean_speed = np.concatenate([[0.0], (speed[:-1] + speed[1:]) / 2])
        return float(np.sum(np.abs(torque * mean_speed) * dt))

    a, b = (
        one(np.asarray(torque_left), np.asarray(speed_left)),
        one(np.asarray(torque_right), np.asarray(speed_right)),
    )
    return PerWheel(a, b, a + b)


def distance_m(x: np.ndarray, y: np.ndarray) -> float:
    """Length of the driven path."""
    return float(np.sum(np.hypot(np.diff(x), np.diff(y))))


def heading_change_rad(yaw: np.ndarray) -> float:
    """Total absolute turning: the sum of |yaw change| over the steps (wrapped)."""
    return float(np.sum(np.abs(wrap_angle(np.diff(np.asarray(yaw, dtype=float))))))


def clearance_stats(t: np.ndarray, clearance: np.ndarray, margin_m: float) -> tuple[float, float, float]:
    """(min, time mean, time below ``margin_m``) of the clearance series."""
    dt = step_durations_s(t)
    return (
        float(np.min(clearance)),
        _time_mean(np.asarray(clearance, dtype=float), dt),
        float(np.sum(dt[np.asarray(clearance) < margin_m])),
    )


def count_onsets(flags: np.ndarray) -> int:
    """Number of separate runs of True: each contact counts once, however long it lasts."""
    flags = np.asarray(flags, dtype=bool)
    if not len(flags):
        return 0
    return int(flags[0]) + int(np.sum(flags[1:] & ~flags[:-1]))


POLYLINE_CHUNK_POINTS = 64
"""Points per block in :func:`distance_to_polyline_m`."""
POLYLINE_CHUNK_SEGMENTS = 256
"""Segments per block in :func:`distance_to_polyline_m`. A block against a block is at most
64 x 256 point-segment pairs (about 2 MB of temporaries), so the working set is the polyline's
segments and their boxes (about 40 bytes a pose: 38 MiB for a million) and a few MB, whatever
the trace's length: never a samples x poses array (50,000 poses once took 4.2 GB)."""


def _box_gap_m(points: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """(P, B): each point's distance to each axis-aligned box (0 inside it)."""
    gap = np.maximum(np.maximum(low[None] - points[:, None], points[:, None] - high[None]), 0.0)
    return np.hypot(gap[..., 0], gap[..., 1])


def _segment_distances_m(
    points: np.ndarray, start: np.ndarray, seg: np.ndarray, seg_len2: np.ndarray
) -> np.ndarray:
    """(P, S): each point's distance to each segment (the nearest point of it)."""
    rel = points[:, None, :] - start[None, :, :]
    along = np.clip(np.sum(rel * seg[None], axis=2) / seg_len2[None], 0.0, 1.0)
    nearest = start[None] + along[..., None] * seg[None]
    return np.hypot(*(points[:, None, :] - nearest).transpose(2, 0, 1))


def distance_to_polyline_m(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """For each point (N, 2), the distance to the nearest point of the polyline (M, 2).

    In bounded memory whatever N and M: blocks of points against blocks of segments, the
    segment blocks nearest a point block first (by their bounding boxes), each against the
    points its box is not farther from than the nearest segment found for them so far. Every distance that is computed is computed as one point against one segment, and
    a skipped segment cannot be the nearest (with a margin above rounding), so the result is
    the minimum over all segments, bit for bit.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    polyline = np.asarray(polyline, dtype=float).reshape(-1, 2)
    if len(polyline) == 1:
        return np.hypot(*(points - polyline[0]).T)
    start, end = polyline[:-1], polyline[1:]
    seg = end - start
    seg_len2 = np.maximum(np.sum(seg * seg, axis=1), 1e-300)
    edges = np.arange(0, len(seg), POLYLINE_CHUNK_SEGMENTS)
    low = np.minimum.reduceat(np.minimum(start, end), edges, axis=0)
    high = np.maximum.reduceat(np.maximum(start, end), edges, axis=0)
    # A box's distance and a segment's, computed in floats, may each be a few units in the last
    # place of the coordinates off: a block is skipped only when its box is farther than this.
    scale = max(float(np.max(np.abs(polyline), initial=0.0)), float(np.max(np.abs(points), initial=0.0)))
    margin = 1e-9 + 1e-12 * scale
    result = np.empty(len(points))
    for i in range(0, len(points), POLYLINE_CHUNK_POINTS):
        block = points[i : i + POLYLINE_CHUNK_POINTS]
        gaps = _box_gap_m(block, low, high)
        nearest_first = np.argsort(gaps.min(axis=0), kind="stable")
        best = np.full(len(block), np.inf)
        for b in nearest_first:
            near = gaps[:, b] <= best + margin
            if not near.any():
                if gaps[:, b].min() > best.max() + margin:
                    break  # (the boxes after it are farther still, from every point)
                continue
            lo = int(edges[b])
            hi = lo + POLYLINE_CHUNK_SEGMENTS
            distances = _segment_distances_m(block[near], start[lo:hi], seg[lo:hi], seg_len2[lo:hi])
            best[near] = np.minimum(best[near], distances.min(axis=1))
        result[i : i + POLYLINE_CHUNK_POINTS] = best
    return result


def cross_track_m(t: np.ndarray, points: np.ndarray, polyline: np.ndarray) -> tuple[float, float]:
    """(time RMS, max) distance of the driven path from the planned polyline."""
    distances = distance_to_polyline_m(points, polyline)
    dt = step_durations_s(t)
    return float(np.sqrt(_time_mean(distances**2, dt))), float(np.max(distances))


@dataclass(frozen=True)
class TraceMetrics:
    """Every figure of ``sim.json`` that is measured from the trace."""

    time_s: float
    distance_m: float
    torque_rms_nm: PerWheel
    torque_peak_nm: PerWheel
    torque_limit_used: PerWheel
    time_at_torque_limit_s: float
    torque_abs_integral_nms: PerWheel
    energy_j: PerWheel
    min_clearance_m: float
    mean_clearance_m: float
    time_near_obstacle_s: float
    collisions: int
    cross_track_rms_m: float
    cross_track_max_m: float
    heading_change_rad: float
    #: The moving and unknown bodies' figures (docs/simulation.md, Moving obstacles); None in a
    #: world without them, whose sim.json has none of their keys.
    moving: MovingMetrics | None = None


@dataclass(frozen=True)
class MovingCollision:
    """One collision with a moving body: when it began, which body, and whose fault it was."""

    time_s: float
    body: str
    kind: str
    fault: str
    approach_mps: float
    body_speed_mps: float

    def to_dict(self) -> dict:
        return {
            "time_s": self.time_s,
            "body": self.body,
            "kind": self.kind,
            "fault": self.fault,
            "approach_mps": self.approach_mps,
            "body_speed_mps": self.body_speed_mps,
        }


@dataclass(frozen=True)
class MovingMetrics:
    """The figures against the moving and unknown bodies, apart from the walls'. The clearance
    is over the rows where some body is present (None if none ever is)."""

    min_clearance_moving_m: float | None
    mean_clearance_moving_m: float | None
    time_near_moving_s: float
    collisions_moving: int
    collisions_moving_robot_fault: int
    collisions_moving_body_fault: int
    moving_collisions: tuple[MovingCollision, ...]


def moving_metrics(trace: Trace, margin_m: float, bodies) -> MovingMetrics:
    """The :class:`MovingMetrics` of a trace with moving columns; ``bodies`` are the world's
    ``dynamics.bodies`` (for the names and kinds of the bodies hit)."""
    clearance = np.asarray(trace.clearance_moving, dtype=float)
    dt = step_durations_s(trace.t)
    present = np.isfinite(clearance)
    low = mean = None
    if present.any():
        low = float(np.min(clearance[present]))
        mean = _time_mean(clearance[present], dt[present])
    collisions = tuple(
        MovingCollision(
            time_s=float(hit.time_s),
            body=bodies[hit.body].name,
            kind=bodies[hit.body].kind,
            fault=hit.fault,
            approach_mps=float(hit.approach_mps),
            body_speed_mps=float(hit.body_speed_mps),
        )
        for hit in trace.moving_hits
    )
    by_robot = sum(c.fault == "robot" for c in collisions)
    return MovingMetrics(
        min_clearance_moving_m=low,
        mean_clearance_moving_m=mean,
        time_near_moving_s=float(np.sum(dt[present & (clearance < margin_m)])),
        collisions_moving=count_onsets(trace.in_contact_moving),
        collisions_moving_robot_fault=by_robot,
        collisions_moving_body_fault=len(collisions) - by_robot,
        moving_collisions=collisions,
    )


def trace_metrics(
    trace: Trace,
    planned_m: np.ndarray,
    near_obstacle_margin_m: float,
    torque_limit_nm: float,
    bodies=(),
) -> TraceMetrics:
    """All trace figures of one run against its planned polyline (metres, world frame), with
    the torques also against the motors' limit, and against the world's moving ``bodies``
    when the trace has their columns."""
    min_clearance, mean_clearance, near_s = clearance_stats(trace.t, trace.clearance, near_obstacle_margin_m)
    rms_cross, max_cross = cross_track_m(trace.t, trace.xy, planned_m)
    peak = torque_peak_nm(trace.torque_left, trace.torque_right)
    return TraceMetrics(
        time_s=float(trace.t[-1] - trace.t[0]),
        distance_m=distance_m(trace.x, trace.y),
        torque_rms_nm=torque_rms_nm(trace.t, trace.torque_left, trace.torque_right),
        torque_peak_nm=peak,
        torque_limit_used=torque_limit_used(peak, torque_limit_nm),
        time_at_torque_limit_s=time_at_torque_limit_s(
            trace.t, trace.torque_left, trace.torque_right, torque_limit_nm
        ),
        torque_abs_integral_nms=torque_abs_integral_nms(trace.t, trace.torque_left, trace.torque_right),
        energy_j=energy_j(
            trace.t, trace.torque_left, trace.torque_right, trace.wheel_speed_left, trace.wheel_speed_right
        ),
        min_clearance_m=min_clearance,
        mean_clearance_m=mean_clearance,
        time_near_obstacle_s=near_s,
        collisions=count_onsets(trace.in_contact),
        cross_track_rms_m=rms_cross,
        cross_track_max_m=max_cross,
        heading_change_rad=heading_change_rad(trace.yaw),
        moving=None
        if trace.clearance_moving is None
        else moving_metrics(trace, near_obstacle_margin_m, bodies),
    )
