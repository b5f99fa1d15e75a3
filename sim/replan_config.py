"""The options of sensing and online replanning (:mod:`sim.replan`; docs/replanning.md), apart
from the run's machinery so that the command line reads them without numpy or pybullet."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from iqlsim.core.bounds import Bound, field_bound
from iqlsim.core.bounds import option as _opt
from iqlsim.sim.errors import SimError

if TYPE_CHECKING:
    from iqlsim.sim.lidar import LidarConfig

REPLAN_MODES = ("off", "none", "replan")
SAFETY_MODES = ("off", "stop")


class ReplanError(SimError):
    """A sensing or replanning option that cannot be used; the message names it and the fix."""


@dataclass(frozen=True)
class ReplanConfig:
    """Sensing and online replanning (docs/replanning.md)."""

    replan: Literal["off", "none", "replan"] = _opt(
        "off",
        "off: no sensor (the static run); none: sense and record what blocks the way, never replan; "
        "replan: replan from the robot's cell when the belief blocks the way ahead",
    )
    lidar: str = _opt("", "the LiDAR preset (lds01, lds02, lms111, ust10lx, utm30lx; default: the robot's)")
    lidar_seed: int = _opt(
        0,
        "seed of the LiDAR's range noise",
        Bound(0, 2**63 - 1, "numpy's seeds are whole numbers", whole=True),
    )
    lookahead_m: float = _opt(
        2.0,
        "how far along the path ahead a blocked cell triggers a replan (m)",
        Bound(
            0.05, 100.0, "within the sensors' 3.5-30 m reach; a replan needs some path ahead", low_open=False
        ),
    )
    replan_episodes: int = _opt(
        300,
        "a learner's episode budget for each replan (warm-started from its Q-table)",
        Bound(1, 100_000, "a replan is meant to be quick; the first plan has the full budget", whole=True),
    )
    replan_epsilon: float = _opt(
        0.1,
        "a learner's exploration in a replan: constant epsilon (IQL's temperature at temperature_min)",
        Bound(0.0, 1.0, "a probability; the first plan's schedule would start again at 1 and wipe the table"),
    )
    predict_s: float = _opt(
        2.0,
        "block the cells a moving body seen by the LiDAR will sweep within this many seconds "
        "(its velocity tracked between scans; 0: the belief alone, no prediction)",
        Bound(0.0, 30.0, "a few seconds: walkers turn; 30 s of a straight line is a guess"),
    )
    replan_interval_s: float = _opt(
        0.5,
        "the least time between two replans (s)",
        Bound(0.0, 60.0, "a few scans; 0 replans at any scan that triggers"),
    )
    safety: Literal["off", "stop"] = _opt(
        "off", "stop: stop while a return off the map lies ahead within the footprint plus safety_margin_m"
    )
    safety_margin_m: float = _opt(
        0.15,
        "the safety layer's margin beyond the footprint (m)",
        Bound(0.0, 5.0, "stopping distance at the robots' speeds is centimetres; metres would never move"),
    )

    def validate(self) -> ReplanConfig:
        for item in dataclasses.fields(self):
            bound = field_bound(item)
            if bound is not None:
                message = bound.message(f"--{item.name.replace('_', '-')}", getattr(self, item.name))
                if message:
                    raise ReplanError(message)
        if self.replan not in REPLAN_MODES:
            raise ReplanError(f"--replan {self.replan!r}: choose one of {', '.join(REPLAN_MODES)}")
        if self.safety not in SAFETY_MODES:
            raise ReplanError(f"--safety {self.safety!r}: choose one of {', '.join(SAFETY_MODES)}")
        if self.lidar:
            from iqlsim.sim.lidar import resolve_sensor

            try:
                resolve_sensor(self.lidar)
            except SimError as exc:
                raise ReplanError(f"--{exc}") from None
        if self.safety != "off" and self.replan == "off":
            raise ReplanError("--safety stop needs the LiDAR: add --replan none or --replan replan")
        if self.replan == "off":  # an option that would change nothing is a mistake, not a no-op
            default = ReplanConfig()
            given = [
                f.name for f in dataclasses.fields(self) if getattr(self, f.name) != getattr(default, f.name)
            ]
            if given:
                raise ReplanError(
                    f"--{given[0].replace('_', '-')} is an option of sensing: add --replan none or --replan replan"
                )
        return self

    @property
    def sensing(self) -> bool:
        return self.replan != "off"

    def lidar_config(self, robot: str) -> LidarConfig:
        """The sensor: ``lidar``'s preset, or the robot's own (sim.lidar.ROBOT_SENSORS)."""
        from iqlsim.sim.lidar import lidar_for_robot, resolve_sensor

        return resolve_sensor(self.lidar) if self.lidar else lidar_for_robot(robot)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)
