"""SimResult: what one physics run measured, as a value with stable JSON keys."""

from __future__ import annotations

from dataclasses import dataclass

from iqlsim.sim.metrics import PerWheel, TraceMetrics

#: Why a run ended short of the goal (``failure`` is None when it reached it).
FAILURES = ("collision", "stuck", "timeout", "wall_clock", "plan_incomplete")

#: The metric keys of ``sim.json``, in the order docs/simulation.md defines them.
METRIC_KEYS = (
    "reached_goal",
    "failure",
    "time_s",
    "distance_m",
    "torque_rms_nm",
    "torque_peak_nm",
    "torque_limit_used",
    "time_at_torque_limit_s",
    "torque_abs_integral_nms",
    "energy_j",
    "min_clearance_m",
    "mean_clearance_m",
    "time_near_obstacle_s",
    "collisions",
    "cross_track_rms_m",
    "cross_track_max_m",
    "heading_change_rad",
)
#: The keys ``sim.json`` adds for a world with moving or unknown bodies (and only there, so a
#: static world's sim.json is what it always was): docs/simulation.md, Moving obstacles.
MOVING_METRIC_KEYS = (
    "min_clearance_moving_m",
    "mean_clearance_moving_m",
    "time_near_moving_s",
    "collisions_moving",
    "collisions_moving_robot_fault",
    "collisions_moving_body_fault",
    "moving_collisions",
)


@dataclass(frozen=True)
class SimResult:
    """The outcome of one run: whether and why it ended, and every measured figure."""

    reached_goal: bool
    failure: str | None
    metrics: TraceMetrics

    def __post_init__(self):
        if self.failure is not None and self.failure not in FAILURES:
            raise ValueError(f"unknown failure {self.failure!r}")
        if self.reached_goal and self.failure is not None:
            raise ValueError("a run that reached the goal has no failure")

    def to_dict(self) -> dict:
        """The ``sim.json`` metric keys (per-wheel figures as {left, right, total})."""
        out: dict = {"reached_goal": self.reached_goal, "failure": self.failure}
        for key in METRIC_KEYS[2:]:
            value = getattr(self.metrics, key)
            out[key] = value.to_dict() if isinstance(value, PerWheel) else value
        moving = self.metrics.moving
        if moving is not None:
            for key in MOVING_METRIC_KEYS:
                out[key] = getattr(moving, key)
            out["moving_collisions"] = [collision.to_dict() for collision in moving.moving_collisions]
        return out
