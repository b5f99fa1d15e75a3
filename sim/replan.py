"""Online replanning: the robot senses with its LiDAR, keeps an occupancy belief, and replans
from where it is when the belief closes the way ahead (issue 23; docs/replanning.md).

At every scan (the sensor's own rate, :class:`sim.lidar.Lidar`), the run folds the scan into
the belief (:class:`worlds.belief.Belief`, which starts from the map the robot was given and
inflates what it holds occupied by the robot's clearance). The *trigger* is the way ahead: the
path still to drive, sampled every half cell up to ``lookahead_m`` from the robot, crossing a
cell the belief's configuration space blocks (the robot's own cell aside: nothing can be
planned round from inside it). The *replan* starts from the robot's cell (or, when that is
blocked, the free neighbour nearest the robot) on the belief:

* an exact reference (``shortest``, ``optimal``) is solved again on the belief: the classical
  baseline, a fresh search every time;
* a learner (CQL, SARSA, NNQL, IQL and the ablations) trains on the belief from its current
  Q-table (the warm start a tabular learner has), at most ``replan_episodes`` episodes, with
  its own stop rule, its seed and its protocol; the first plan is its ordinary training, the
  same as ``iqlsim plan`` makes.

When a replan gives no path (or the robot's cell and its neighbours, or the goal, are blocked),
the robot *holds* where it is (recorded) rather than drive on into what it sees, and tries again
once ``replan_interval_s`` has passed; it goes on when a replan gives a path or the way clears.

Modes: ``off`` (no sensor: the static pipeline), ``none`` (the sensor and the belief run and
every trigger is recorded, but the plan never changes: the contrast) and ``replan``. A safety
layer (``safety stop``) holds the robot still while a return that is not a wall of the map lies
ahead within its footprint plus ``safety_margin_m``, so "it stopped in time" is told apart from
"the plan avoided it" (each stop is recorded).

Everything is deterministic (the scans' noise is drawn from a generator seeded with the run's
``lidar_seed``) but the planning's wall time, which is kept apart (:attr:`Sensing.wall_ms`),
so that sim.json stays the same bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from iqlsim.core.bounds import Bound, field_bound
from iqlsim.core.bounds import option as _opt
from iqlsim.sim.errors import SimError
from iqlsim.sim.lidar import Lidar, LidarConfig, lidar_for_robot, resolve_sensor
from iqlsim.worlds import World
from iqlsim.worlds.belief import Belief

REPLAN_MODES = ("off", "none", "replan")
SAFETY_MODES = ("off", "stop")
#: The forward cone the safety layer watches, either side of the heading (radians).
SAFETY_HALF_ANGLE_RAD = math.radians(60.0)
#: A return this far beyond its range (plus four of the noise's sd: a range read short) is looked
#: up in the map: within a wall of the given map, it is that wall (the plan keeps its clearance
#: from those), not something new ahead.
WALL_PROBE_M = 0.02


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
        0, "seed of the LiDAR's range noise", Bound(0, 2**63 - 1, "numpy's seeds are whole numbers", whole=True)
    )
    lookahead_m: float = _opt(
        2.0,
        "how far along the path ahead a blocked cell triggers a replan (m)",
        Bound(0.05, 100.0, "within the sensors' 3.5-30 m reach; a replan needs some path ahead", low_open=False),
    )
    replan_episodes: int = _opt(
        300,
        "a learner's episode budget for each replan (warm-started from its Q-table)",
        Bound(1, 100_000, "a replan is meant to be quick; the first plan has the full budget", whole=True),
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
            try:
                resolve_sensor(self.lidar)
            except SimError as exc:
                raise ReplanError(f"--{exc}") from None
        if self.safety != "off" and self.replan == "off":
            raise ReplanError("--safety needs the LiDAR: give --replan none or --replan replan with it")
        return self

    @property
    def sensing(self) -> bool:
        return self.replan != "off"

    def lidar_config(self, robot: str) -> LidarConfig:
        return resolve_sensor(self.lidar) if self.lidar else lidar_for_robot(robot)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# -- planners that plan again --------------------------------------------------------------------
@dataclass(frozen=True)
class Replanned:
    """What one planning call gave: the cells (None: no path) and the work it took."""

    cells: tuple[tuple[int, int], ...] | None
    episodes: int = 0
    steps: int = 0


class ReferencePlanner:
    """An exact reference, solved again from scratch on every belief."""

    def __init__(self, algo: str, planner_config):
        self.algo, self.config = algo, planner_config.validate()

    def plan(self, world: World) -> Replanned:
        from iqlsim.planner.model import build_model
        from iqlsim.planner.reference import reference_path

        cells = reference_path(build_model(world, self.config), self.algo)
        return Replanned(tuple(cells) or None)


class LearnerPlanner:
    """A learner that keeps its Q-table between plans: the first trains as ``iqlsim plan`` does,
    each later one trains on the new map from the table it has, within ``episodes``."""

    def __init__(self, algo: str, seed: int, planner_config, episodes: int):
        self.algo, self.seed, self.config = algo, seed, planner_config.validate()
        self.episodes = episodes
        self.q: np.ndarray | None = None

    def plan(self, world: World) -> Replanned:
        from iqlsim.planner.model import build_model
        from iqlsim.planner.train import RunSpec, train_run_with_q

        config = self.config
        if self.q is not None:
            config = dataclasses.replace(config, max_episodes=self.episodes)
        result, self.q = train_run_with_q(
            RunSpec(build_model(world, config), self.algo, self.seed), initial_q=self.q
        )
        return Replanned(result.path_cells, result.episodes_trained, result.total_steps)


def online_planner(algo: str, seed: int, planner_config, episodes: int):
    from iqlsim.planner.config import REFERENCES
    from iqlsim.planner.plan import check_algorithm

    check_algorithm(algo)
    if algo in REFERENCES:
        return ReferencePlanner(algo, planner_config)
    return LearnerPlanner(algo, seed, planner_config, episodes)


# -- the run's sensing ---------------------------------------------------------------------------
def _cell(world: World, x_m: float, y_m: float) -> tuple[int, int]:
    c = world.cell_size_m
    x = min(max(int(math.floor(x_m / c)), 0), world.width - 1)
    y = min(max(int(math.floor(y_m / c)), 0), world.height - 1)
    return x, y


def cells_ahead(world: World, x_m: float, y_m: float, ahead, lookahead_m: float) -> list[tuple[int, int]]:
    """The cells the path ahead crosses within ``lookahead_m`` of driving: from the robot's
    position through the waypoints ``ahead`` (metres), sampled every half cell, in order."""
    step = world.cell_size_m / 2
    cells: list[tuple[int, int]] = []
    travelled, px, py = 0.0, x_m, y_m
    for wx, wy in ahead:
        length = math.hypot(wx - px, wy - py)
        n = max(1, math.ceil(length / step))
        for k in range(1, n + 1):
            if travelled + length * k / n > lookahead_m:
                return cells
            cell = _cell(world, px + (wx - px) * k / n, py + (wy - py) * k / n)
            if not cells or cells[-1] != cell:
                cells.append(cell)
        travelled += length
        px, py = wx, wy
    return cells


def _deviation_m(world: World, new_m: np.ndarray, old_m: np.ndarray) -> float:
    """How far the path moved: the farthest a point of the new path lies from the old path's
    waypoints still ahead (metres; 0 when the new path keeps to the old one)."""
    if len(old_m) == 0 or len(new_m) == 0:
        return 0.0
    distances = np.hypot(new_m[:, None, 0] - old_m[None, :, 0], new_m[:, None, 1] - old_m[None, :, 1])
    return float(distances.min(axis=1).max())


def _length_m(points: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(points, axis=0).T))) if len(points) > 1 else 0.0


class Sensing:
    """The LiDAR, the belief, the safety layer and the replanner of one run (module docstring).

    ``world`` is the world the robot was given (its map: the belief's prior; the physics' moving
    and unknown bodies are not in it), ``planner`` an :func:`online_planner` (None: ``none``
    mode needs none)."""

    def __init__(self, world: World, sim_config, config: ReplanConfig, planner=None):
        self.config = config.validate()
        if config.replan == "replan" and planner is None:
            raise ReplanError("--replan replan needs a planner (the run's --algo)")
        self.world, self.sim_config, self.planner = world, sim_config, planner
        self.lidar_config = config.lidar_config(sim_config.robot)
        self.belief = Belief(world, clearance_m=sim_config.clearance_needed_m)
        self.lidar: Lidar | None = None
        self.scan_times: list[float] = []
        self.scan_ranges: list[np.ndarray] = []
        self.last_hits: np.ndarray | None = None
        self.replans: list[dict] = []
        self.triggers: list[dict] = []  # what blocked the way, in every mode
        self.stops: list[dict] = []
        self.holds: list[dict] = []  # the replanner holding the robot: the way closed, no new path
        self.paths: list[np.ndarray] = []  # each new path's waypoints (metres)
        self.wall_ms: list[float] = []  # each replan's planning wall time (machine-dependent)
        self._last_replan_s = -math.inf
        self._stopped_since: float | None = None
        self._held = False
        self._blocked_before = False

    def attach(self, env) -> None:
        """Put the sensor on the env's robot (after its reset: the scene exists)."""
        rng = np.random.default_rng(self.config.lidar_seed)
        self.lidar = Lidar(
            env._stepper.client,
            self.lidar_config,
            obstacle_height_m=self.sim_config.obstacle_height_m,
            rng=rng,
        )

    def step(self, env, follower, measurement) -> None:
        """After a control step: scan if one is due, fold it in, hold or release the safety
        stop, and replan if the way ahead is blocked."""
        t = measurement.time_s
        if not self.lidar.due(t):
            return
        state = measurement.state
        scan = self.lidar.scan(state.x_m, state.y_m, state.yaw_rad, t)
        self.scan_times.append(t)
        self.scan_ranges.append(scan.ranges_m)
        hit = scan.hit
        points = scan.points_m()[hit]
        self.last_hits = points
        self.belief.fold_scan(scan.origin_m, scan.beam_ends_m(), hit)
        if self.config.safety == "stop":
            self._safety(follower, state, points, scan.directions()[hit], t)
        snapshot = self.belief.snapshot()
        blocked = snapshot.blocked
        here = _cell(self.world, state.x_m, state.y_m)
        ahead = [cell for cell in cells_ahead(self.world, state.x_m, state.y_m, env.path_ahead, self.config.lookahead_m) if cell != here]
        closed = next((cell for cell in ahead if blocked[cell[1], cell[0]]), None)
        if closed is None:
            self._blocked_before = False
            self._hold(follower, False, t)
            return
        if not self._blocked_before:
            self.triggers.append({"t_s": t, "x_m": state.x_m, "y_m": state.y_m, "cell": list(closed)})
        self._blocked_before = True
        if self.config.replan != "replan" or t - self._last_replan_s < self.config.replan_interval_s:
            return
        replanned = self._replan(env, snapshot, state, here, closed, t)
        # No way round (yet): wait where it is rather than drive into what it sees, and try
        # again at the next scan the interval allows.
        self._hold(follower, not replanned, t)

    def _safety(self, follower, state, points, directions, t: float) -> None:
        """Stop while a return that is not a wall of the map lies in the forward cone within the
        footprint plus the margin; go on once a scan shows none."""
        reach = self.sim_config.footprint_radius_m + self.config.safety_margin_m
        near = False
        if len(points):
            dx, dy = points[:, 0] - state.x_m, points[:, 1] - state.y_m
            distance = np.hypot(dx, dy)
            bearing = np.arctan2(dy, dx) - state.yaw_rad
            bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
            close = (distance <= reach) & (np.abs(bearing) <= SAFETY_HALF_ANGLE_RAD)
            if close.any():
                beyond = WALL_PROBE_M + 4 * self.lidar_config.noise_sd_m
                probe = points[close] + beyond * directions[close]
                c = self.world.cell_size_m
                xs = np.clip(np.floor(probe[:, 0] / c).astype(int), 0, self.world.width - 1)
                ys = np.clip(np.floor(probe[:, 1] / c).astype(int), 0, self.world.height - 1)
                near = bool((~self.world.obstacles[ys, xs]).any())
        if near and self._stopped_since is None:
            self._stopped_since = t
            self.stops.append({"t_s": t, "x_m": state.x_m, "y_m": state.y_m, "until_s": None})
        elif not near and self._stopped_since is not None:
            self._stopped_since = None
            self.stops[-1]["until_s"] = t
        self._set_speed(follower)

    def _hold(self, follower, hold: bool, t: float) -> None:
        if hold and not self._held:
            self.holds.append({"t_s": t, "until_s": None})
        elif not hold and self._held:
            self.holds[-1]["until_s"] = t
        self._held = hold
        self._set_speed(follower)

    def _set_speed(self, follower) -> None:
        follower.speed_scale = 0.0 if (self._held or self._stopped_since is not None) else 1.0

    def _replan(self, env, snapshot, state, here, closed, t: float) -> bool:
        """Plan from the robot's cell on the belief; whether it gave the robot a new path."""
        self._last_replan_s = t
        blocked = snapshot.blocked
        goal = self.world.goal
        record = {"t_s": t, "x_m": state.x_m, "y_m": state.y_m, "trigger_cell": list(closed), "from_cell": None}
        start = self._start_cell(blocked, here, state)
        if blocked[goal[1], goal[0]]:
            outcome = "goal_blocked"
        elif start is None:
            outcome = "start_blocked"
        else:
            record["from_cell"] = list(start)
            world = dataclasses.replace(snapshot.planning_world(), start=start)
            began = time.perf_counter()
            planned = self.planner.plan(world)
            self.wall_ms.append((time.perf_counter() - began) * 1000.0)
            record["episodes"], record["steps"] = planned.episodes, planned.steps
            if planned.cells is None or len(planned.cells) < 2:
                outcome = "no_path"
            else:
                old = np.asarray(env.path_ahead, dtype=float)
                centres = np.array([self.world.cell_centre_m(x, y) for x, y in planned.cells], dtype=float)
                here_m = np.array([[state.x_m, state.y_m]])
                # From where the robot is: the start cell's centre is behind it or beside it.
                new = np.vstack([here_m, centres[1:] if start == here else centres])
                record["moved_m"] = _deviation_m(self.world, new[1:], old)
                record["length_change_m"] = _length_m(new) - _length_m(np.vstack([here_m, old]))
                record["cells"] = len(planned.cells)
                env.replace_path(new)
                self.paths.append(new)
                outcome = "replanned"
        record["outcome"] = outcome
        self.replans.append(record)
        return outcome == "replanned"

    def _start_cell(self, blocked, here, state):
        if not blocked[here[1], here[0]]:
            return here
        x0, y0 = here
        options = []
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                x, y = x0 + dx, y0 + dy
                if (dx or dy) and 0 <= x < self.world.width and 0 <= y < self.world.height and not blocked[y, x]:
                    cx, cy = self.world.cell_centre_m(x, y)
                    options.append((math.hypot(cx - state.x_m, cy - state.y_m), y, x))
        if not options:
            return None
        _, y, x = min(options)
        return x, y

    def document(self) -> dict:
        """sim.json's ``sensing`` object: the options, the sensor, and every trigger, replan and
        stop (deterministic: the wall times are :attr:`wall_ms`, apart)."""
        outcomes = [r["outcome"] for r in self.replans]
        return {
            "config": self.config.to_dict(),
            "lidar": dataclasses.asdict(self.lidar_config),
            "scans": len(self.scan_times),
            "triggers": self.triggers,
            "replans": self.replans,
            "replanned": outcomes.count("replanned"),
            "stops": self.stops,
            "holds": self.holds,
        }
