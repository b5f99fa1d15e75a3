"""The metrics on synthetic traces whose answers are known by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from iqlsim.sim.metrics import (
    clearance_stats,
    count_onsets,
    cross_track_m,
    distance_m,
    distance_to_polyline_m,
    energy_j,
    heading_change_rad,
    torque_abs_integral_nms,
    torque_peak_nm,
    torque_rms_nm,
    trace_metrics,
)
from iqlsim.sim.result import METRIC_KEYS, SimResult
from iqlsim.sim.trace import TRACE_COLUMNS, Trace

DT = 0.1


def times(steps: int) -> np.ndarray:
    return np.arange(steps + 1) * DT


def held(value: float, steps: int) -> np.ndarray:
    """A torque series: 0 in row 0 (before anything is applied), ``value`` over every step."""
    return np.concatenate([[0.0], np.full(steps, value)])


def test_constant_torque_figures():
    t = times(50)  # 5 s
    left, right = held(0.2, 50), held(-0.1, 50)
    rms = torque_rms_nm(t, left, right)
    assert (rms.left, rms.right) == pytest.approx((0.2, 0.1))
    assert rms.total == pytest.approx(math.hypot(0.2, 0.1))
    peak = torque_peak_nm(left, right)
    assert (peak.left, peak.right, peak.total) == pytest.approx((0.2, 0.1, math.hypot(0.2, 0.1)))
    integral = torque_abs_integral_nms(t, left, right)
    assert (integral.left, integral.right, integral.total) == pytest.approx((1.0, 0.5, 1.5))


def test_alternating_torque_has_rms_of_its_amplitude_and_no_cancellation_in_the_integral():
    t = times(40)
    left = np.concatenate([[0.0], np.tile([0.3, -0.3], 20)])
    assert torque_rms_nm(t, left, left).left == pytest.approx(0.3)
    assert torque_abs_integral_nms(t, left, left).left == pytest.approx(0.3 * 4.0)


def test_energy_of_constant_torque_at_constant_speed_is_torque_times_angle():
    t = times(30)  # 3 s at 5 rad/s under 0.2 N m: 3 J per wheel
    speed = np.full(31, 5.0)
    energy = energy_j(t, held(0.2, 30), held(0.2, 30), speed, speed)
    assert (energy.left, energy.total) == pytest.approx((3.0, 6.0))


def test_braking_costs_energy_too():
    t = times(10)
    speed = np.full(11, 4.0)
    assert energy_j(t, held(-0.5, 10), held(0.0, 10), speed, speed).left == pytest.approx(0.5 * 4.0 * 1.0)


def test_energy_uses_the_mean_speed_over_each_step():
    # Speed ramps 0 -> 10 rad/s linearly over 1 s under a constant 0.1 N m: work = 0.1 * 5 rad.
    t = times(10)
    speed = np.linspace(0.0, 10.0, 11)
    assert energy_j(t, held(0.1, 10), held(0.0, 10), speed, speed).left == pytest.approx(0.5)


def test_distance_and_heading_change():
    x = np.array([0.0, 3.0, 3.0])
    y = np.array([0.0, 0.0, 4.0])
    assert distance_m(x, y) == pytest.approx(7.0)
    # Turning from 170 to -170 degrees is 20 degrees, not 340.
    yaw = np.radians([0.0, 90.0, 170.0, -170.0, -170.0])
    assert heading_change_rad(yaw) == pytest.approx(math.radians(190.0))


def test_clearance_stats():
    t = times(4)
    clearance = np.array([0.5, 0.5, 0.1, 0.1, 0.3])
    minimum, mean, near = clearance_stats(t, clearance, margin_m=0.2)
    assert minimum == pytest.approx(0.1)
    assert mean == pytest.approx((0.5 + 0.1 + 0.1 + 0.3) / 4)  # row 0 lasts no time
    assert near == pytest.approx(2 * DT)


@pytest.mark.parametrize(
    ("flags", "onsets"),
    [
        ([], 0),
        ([False, False], 0),
        ([True, True, True], 1),
        ([False, True, True, False, True], 2),
        ([True, False, True], 2),
    ],
)
def test_count_onsets(flags, onsets):
    assert count_onsets(np.array(flags, dtype=bool)) == onsets


def test_distance_to_polyline():
    polyline = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    points = np.array([[1.0, 0.5], [3.0, 1.0], [-1.0, 0.0], [2.0, 3.0], [1.5, 1.5]])
    assert distance_to_polyline_m(points, polyline) == pytest.approx([0.5, 1.0, 1.0, 1.0, 0.5])


def test_cross_track_rms_and_max():
    t = times(3)
    points = np.array([[0.0, 0.0], [1.0, 0.3], [2.0, -0.4], [3.0, 0.0]])
    rms, worst = cross_track_m(t, points, np.array([[0.0, 0.0], [3.0, 0.0]]))
    assert worst == pytest.approx(0.4)
    assert rms == pytest.approx(math.sqrt((0.09 + 0.16 + 0.0) / 3))


def synthetic_trace(steps: int = 20) -> Trace:
    t = times(steps)
    x = np.linspace(0.25, 2.25, steps + 1)
    rows = []
    for k in range(steps + 1):
        rows.append(
            {
                "t": t[k],
                "x": x[k],
                "y": 0.25,
                "yaw": 0.0,
                "v": 1.0,
                "omega": 0.0,
                "wheel_speed_left": 2.0,
                "wheel_speed_right": 2.0,
                "torque_left": 0.0 if k == 0 else 0.1,
                "torque_right": 0.0 if k == 0 else 0.1,
                "clearance": 0.15,
                "in_contact": k in (5, 6),
            }
        )
    return Trace.from_rows(rows)


def test_trace_metrics_and_result_keys():
    trace = synthetic_trace()
    metrics = trace_metrics(
        trace, np.array([[0.25, 0.25], [2.25, 0.25]]), near_obstacle_margin_m=0.2, torque_limit_nm=0.4
    )
    assert metrics.time_s == pytest.approx(2.0)
    assert metrics.torque_limit_used.total == pytest.approx(0.25)  # a 0.1 N m peak of a 0.4 limit
    assert metrics.time_at_torque_limit_s == 0.0
    at_limit = trace_metrics(trace, np.array([[0.25, 0.25], [2.25, 0.25]]), 0.2, torque_limit_nm=0.1)
    assert at_limit.torque_limit_used.total == pytest.approx(1.0)
    assert at_limit.time_at_torque_limit_s == pytest.approx(2.0)  # every step after the first
    assert metrics.distance_m == pytest.approx(2.0)
    assert metrics.energy_j.total == pytest.approx(2 * 0.1 * 2.0 * 2.0)
    assert metrics.collisions == 1
    assert metrics.time_near_obstacle_s == pytest.approx(2.0)
    assert metrics.cross_track_max_m == pytest.approx(0.0, abs=1e-12)
    document = SimResult(reached_goal=True, failure=None, metrics=metrics).to_dict()
    assert tuple(document) == METRIC_KEYS
    assert set(document["torque_rms_nm"]) == {"left", "right", "total"}


def test_a_result_cannot_both_reach_the_goal_and_fail():
    metrics = trace_metrics(synthetic_trace(), np.array([[0.25, 0.25], [2.25, 0.25]]), 0.2, 1.4)
    with pytest.raises(ValueError):
        SimResult(reached_goal=True, failure="collision", metrics=metrics)


def test_trace_csv_has_the_issue_columns_and_one_row_per_step():
    trace = synthetic_trace(7)
    lines = trace.to_csv().splitlines()
    assert lines[0] == ",".join(TRACE_COLUMNS) + ",frame_id"
    assert all(line.endswith(",grid") for line in lines[1:])
    assert TRACE_COLUMNS == (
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
    assert len(lines) == 1 + 8
    assert [float(v) for v in lines[2].split(",")[:2]] == pytest.approx([0.1, trace.x[1]])


def test_trace_csv_in_a_map_frame_is_shifted_and_turned():
    from iqlsim.worlds.frames import Frame

    trace = synthetic_trace(7)
    frame = Frame("map", -10.0, 5.0, math.pi / 2)
    rows = [line.split(",") for line in trace.to_csv(frame).splitlines()[1:]]
    x, y, yaw = (np.array([float(r[i]) for r in rows]) for i in (1, 2, 3))
    assert np.allclose(x, -10.0 - trace.y) and np.allclose(y, 5.0 + trace.x)
    assert np.allclose(np.cos(yaw), np.cos(trace.yaw + math.pi / 2))
    assert {r[-1] for r in rows} == {"map"}
    assert np.allclose(frame.points_in(np.column_stack([x, y])), np.column_stack([trace.x, trace.y]))


def test_distance_to_polyline_is_the_same_in_blocks():
    from iqlsim.sim import metrics

    rng = np.random.default_rng(4)
    points = rng.random((metrics.POLYLINE_CHUNK_POINTS * 2 + 17, 2)) * 10
    polyline = rng.random((30, 2)) * 10
    whole = np.array([metrics.distance_to_polyline_m(p[None], polyline)[0] for p in points[:50]])
    blocked = metrics.distance_to_polyline_m(points, polyline)
    assert blocked.shape == (len(points),)
    np.testing.assert_array_equal(blocked[:50], whole)
