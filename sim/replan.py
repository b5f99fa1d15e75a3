"""Online replanning: the robot senses with its LiDAR, keeps an occupancy belief, and replans
from where it is when the belief closes the way ahead (issue 23; docs/replanning.md).

At every scan (the sensor's own rate, :class:`sim.lidar.Lidar`), the run folds the scan into
the belief (:class:`worlds.belief.Belief`, which starts from the map the robot was given and
inflates what it holds occupied by the robot's clearance). The *trigger* is the way ahead: the
path still to drive, sampled every half cell up to ``lookahead_m`` from the robot, crossing a
cell the belief's configuration space blocks (the robot's own cell aside: nothing can be
planned round from inside it). The *replan* starts from the robot's cell (or, when that is
blocked, the free neighbour nearest the robot) on the belief, with the planner it was given
(an object whose ``plan(world)`` gives a :class:`Replanned`: :mod:`iqlsim.replan` has them,
since sim/ does not import the planner):

* an exact reference (``shortest``, ``optimal``) is solved again on the belief: the classical
  baseline, a fresh search every time;
* a learner (CQL, SARSA, NNQL, IQL and the ablations) trains on the belief from its current
  Q-table (the warm start a tabular learner has), at most ``replan_episodes`` episodes at a
  constant ``replan_epsilon``, with its own stop rule and seed; the first plan is its ordinary
  training, the same as ``iqlsim plan`` makes.

With ``predict_s`` above 0, a :class:`Tracker` follows the returns off the map's walls from scan
to scan and blocks the cells a moving cluster sweeps within that time: they trigger and bound a
replan too, and a sweep across a way that is still open makes the robot *yield* (wait) until it
has passed.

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

import numpy as np

from iqlsim.sim.controller import suffix_lengths_m
from iqlsim.sim.lidar import Lidar
from iqlsim.sim.replan_config import REPLAN_MODES, SAFETY_MODES, ReplanConfig, ReplanError
from iqlsim.worlds import World
from iqlsim.worlds.belief import Belief

__all__ = [
    "REPLAN_MODES",
    "SAFETY_MODES",
    "ReplanConfig",
    "ReplanError",
    "Replanned",
    "Sensing",
    "cells_ahead",
]

#: The forward cone the safety layer watches, either side of the heading (radians).
SAFETY_HALF_ANGLE_RAD = math.radians(60.0)
#: A return within this of a wall of the given map (plus four of the noise's sd: a range read
#: short) is that wall, which the plan keeps its clearance from, not something new ahead.
WALL_PROBE_M = 0.02


# -- what a planner gives back -----------------------------------------------------------------
@dataclass(frozen=True)
class Replanned:
    """What one planning call gave: the cells (None: no path) and the work it took."""

    cells: tuple[tuple[int, int], ...] | None
    episodes: int = 0
    steps: int = 0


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
            # (The first sample always counts: a lookahead shorter than half a cell still looks
            # at the next cell.)
            if travelled + length * k / n > lookahead_m and cells:
                return cells
            cell = _cell(world, px + (wx - px) * k / n, py + (wy - py) * k / n)
            if not cells or cells[-1] != cell:
                cells.append(cell)
        travelled += length
        px, py = wx, wy
    return cells


def wall_distance_m(world: World, points: np.ndarray) -> np.ndarray:
    """Each point's distance (m) to the given map's walls: its obstacle cells and the border
    round the grid (0 inside either), counting the obstacle cells within two cells of it (the
    callers ask whether a return lies within centimetres of a wall)."""
    c, (height, width) = world.cell_size_m, world.obstacles.shape
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    px, py = points[:, 0:1], points[:, 1:2]
    out = np.minimum.reduce([px[:, 0], width * c - px[:, 0], py[:, 0], height * c - py[:, 0]]).clip(min=0.0)
    if not len(points):
        return out
    offsets = np.arange(-2, 3)
    xs = np.floor(px / c).astype(np.int64) + np.repeat(offsets, 5)[None, :]  # the 5 x 5 cells round it
    ys = np.floor(py / c).astype(np.int64) + np.tile(offsets, 5)[None, :]
    inside = (xs >= 0) & (xs < width) & (ys >= 0) & (ys < height)
    wall = np.zeros(xs.shape, dtype=bool)
    wall[inside] = world.obstacles[ys[inside], xs[inside]]
    dx = np.maximum(np.maximum(xs * c - px, 0.0), px - (xs + 1) * c)
    dy = np.maximum(np.maximum(ys * c - py, 0.0), py - (ys + 1) * c)
    near = np.where(wall, np.hypot(dx, dy), np.inf).min(axis=1)
    return np.minimum(out, near)


#: A tracked cluster of returns slower than this is standing: the centroid of the returns off a
#: standing body shifts as the robot's view of it changes.
MOVING_SPEED_MPS = 0.15
#: How long the way ahead must stay clear of every sweep before a yielding robot goes on.
YIELD_CLEAR_S = 1.0
#: The fastest a body may move (worlds.limits.OBSTACLE_SPEED's top): a cluster farther from every
#: cluster of the scan before than this speed allows is a new one.
GATE_SPEED_MPS = 5.0


class Tracker:
    """Where the bodies the map does not show are going: the returns off the map's walls are
    clustered by cell (8-connected), each cluster matched to the nearest of the scan before
    within what the fastest body could move, and its velocity is the centroid's shift per second,
    smoothed over scans (half the new estimate). :meth:`predicted` blocks the cells a moving
    cluster sweeps within ``horizon_s``, inflated by its size and the robot's clearance: a
    time-inflated costmap, so that a replan goes behind a walker rather than into its way."""

    def __init__(self, world: World, clearance_m: float, horizon_s: float):
        self.world, self.clearance_m, self.horizon_s = world, clearance_m, horizon_s
        self.tracks: list[dict] = []  # each: centre (x, y), velocity (vx, vy), radius, time
        c = world.cell_size_m
        ys, xs = np.mgrid[0 : world.height, 0 : world.width]
        self._centres_x, self._centres_y = (xs + 0.5) * c, (ys + 0.5) * c

    def _clusters(self, points: np.ndarray) -> list[tuple[np.ndarray, float]]:
        c = self.world.cell_size_m
        cells = {}
        for k, (x, y) in enumerate(np.floor(points / c).astype(np.int64).tolist()):
            cells.setdefault((x, y), []).append(k)
        clusters, seen = [], set()
        for cell in sorted(cells):
            if cell in seen:
                continue
            members, todo = [], [cell]
            seen.add(cell)
            while todo:
                x, y = todo.pop()
                members.extend(cells[(x, y)])
                for dx in (-1, 0, 1):
                    for dy in (-1, 0, 1):
                        other = (x + dx, y + dy)
                        if other in cells and other not in seen:
                            seen.add(other)
                            todo.append(other)
            mine = points[sorted(members)]
            centre = mine.mean(axis=0)
            spread = float(np.hypot(*(mine - centre).T).max()) if len(mine) > 1 else 0.0
            clusters.append((centre, spread + c / 2))  # (the far side is not seen)
        return clusters

    def update(self, t: float, points: np.ndarray) -> None:
        """Fold in one scan's returns off the map's walls (world frame, (M, 2))."""
        clusters = self._clusters(np.asarray(points, dtype=float).reshape(-1, 2))
        before, tracks = self.tracks, []
        used: set[int] = set()
        for centre, radius in clusters:
            best, best_d = None, np.inf
            for k, track in enumerate(before):
                if k in used:
                    continue
                d = float(np.hypot(*(centre - track["centre"])))
                gate = GATE_SPEED_MPS * (t - track["t"]) + self.world.cell_size_m
                if d <= gate and d < best_d:
                    best, best_d = k, d
            velocity = np.zeros(2)
            if best is not None:
                used.add(best)
                old = before[best]
                dt = t - old["t"]
                raw = (centre - old["centre"]) / dt if dt > 0 else np.zeros(2)
                velocity = raw if old["scans"] == 1 else 0.5 * old["velocity"] + 0.5 * raw
            scans = 1 if best is None else before[best]["scans"] + 1
            tracks.append({"centre": centre, "velocity": velocity, "radius": radius, "t": t, "scans": scans})
        self.tracks = tracks

    def predicted(self) -> np.ndarray:
        """[y, x]: the cells the moving clusters sweep within the horizon (their own cells are the
        belief's), each inflated by its radius and the robot's clearance."""
        mask = np.zeros(self.world.obstacles.shape, dtype=bool)
        step = self.world.cell_size_m / 2
        for track in self.tracks:
            speed = float(np.hypot(*track["velocity"]))
            if speed < MOVING_SPEED_MPS:
                continue
            reach = track["radius"] + self.clearance_m
            n = max(1, math.ceil(speed * self.horizon_s / step))
            for k in range(n + 1):
                x, y = track["centre"] + track["velocity"] * (self.horizon_s * k / n)
                mask |= np.hypot(self._centres_x - x, self._centres_y - y) < reach
        return mask


def _deviation_m(new_m: np.ndarray, old_m: np.ndarray) -> float:
    """How far the path moved: the farthest a point of the new path lies from the old path's
    waypoints still ahead (metres; 0 when the new path keeps to the old one)."""
    if len(old_m) == 0 or len(new_m) == 0:
        return 0.0
    distances = np.hypot(new_m[:, None, 0] - old_m[None, :, 0], new_m[:, None, 1] - old_m[None, :, 1])
    return float(distances.min(axis=1).max())


class Sensing:
    """The LiDAR, the belief, the safety layer and the replanner of one run (module docstring).

    ``world`` is the world the robot was given (its map: the belief's prior; the physics' moving
    and unknown bodies are not in it), ``planner`` an :func:`online_planner` (None: ``none``
    mode needs none)."""

    def __init__(self, world: World, sim_config, config: ReplanConfig, planner=None):
        self.config = config.validate()
        if not config.sensing:
            raise ReplanError("sensing needs --replan none or --replan replan (off has no sensor)")
        if config.replan == "replan" and planner is None:
            raise ReplanError("--replan replan needs a planner (the run's --algo)")
        self.world, self.sim_config, self.planner = world, sim_config, planner
        self.lidar_config = config.lidar_config(sim_config.robot)
        #: A return within this of the given map's walls is that wall (WALL_PROBE_M).
        self._wall_gap_m = WALL_PROBE_M + 4 * self.lidar_config.noise_sd_m
        self.belief = Belief(world, clearance_m=sim_config.clearance_needed_m)
        self.tracker = (
            Tracker(world, sim_config.clearance_needed_m, config.predict_s) if config.predict_s > 0 else None
        )
        self.lidar: Lidar | None = None
        self.scan_times: list[float] = []
        self.scan_ranges: list[np.ndarray] = []
        self.scan_poses: list[tuple[float, float, float]] = []  # each scan's sensor x, y and heading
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
        self._yielding = False
        self._clear_since: float | None = None
        self.yields: list[dict] = []  # waits for a walker to cross the way ahead (predict_s)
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
        self.scan_poses.append((*scan.origin_m, scan.yaw_rad))
        hit = scan.hit
        points = scan.points_m()[hit]
        self.last_hits = points
        self.belief.fold_scan(scan.origin_m, scan.beam_ends_m(), hit)
        if self.config.safety == "stop":
            self._safety(follower, state, points, scan.directions()[hit], t)
        snapshot = self.belief.snapshot()
        blocked = snapshot.blocked
        predicted = None
        if self.tracker is not None:
            self.tracker.update(t, points[wall_distance_m(self.world, points) > self._wall_gap_m])
            predicted = self.tracker.predicted()
        here = _cell(self.world, state.x_m, state.y_m)
        ahead = [
            cell
            for cell in cells_ahead(self.world, state.x_m, state.y_m, env.path_ahead, self.config.lookahead_m)
            if cell != here
        ]
        closed = next((cell for cell in ahead if blocked[cell[1], cell[0]]), None)
        # A walker about to cross the way ahead (its sweep there, the way itself still open):
        # the robot yields, waiting where it is, unless it already stands in the sweep.
        crossing = None
        if predicted is not None and closed is None and not predicted[here[1], here[0]]:
            crossing = next((cell for cell in ahead if predicted[cell[1], cell[0]]), None)
        self._yield(env, follower, crossing is not None and self.config.replan == "replan", t, crossing)
        if predicted is not None:
            blocked = blocked | predicted  # a replan keeps out of the sweeps too
        if closed is None:
            self._blocked_before = False
            self._hold(follower, False, t)
            return
        if not self._blocked_before:
            self.triggers.append({"t_s": t, "x_m": state.x_m, "y_m": state.y_m, "cell": list(closed)})
        self._blocked_before = True
        # (A nanosecond of slack: the times are k / 30 s and the interval a decimal, Lidar.due's rule.)
        if self.config.replan != "replan" or t - self._last_replan_s < self.config.replan_interval_s - 1e-9:
            return
        replanned = self._replan(env, snapshot, blocked, state, here, closed, t)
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
                # A return within reach of a wall of the given map (its obstacle cells, the
                # border) is that wall; only one farther from every wall is something new.
                near = bool((wall_distance_m(self.world, points[close]) > self._wall_gap_m).any())
        if near and self._stopped_since is None:
            self._stopped_since = t
            self.stops.append({"t_s": t, "x_m": state.x_m, "y_m": state.y_m, "until_s": None})
        elif not near and self._stopped_since is not None:
            self._stopped_since = None
            self.stops[-1]["until_s"] = t
        self._set_speed(follower)

    def _yield(self, env, follower, wait: bool, t: float, cell) -> None:
        # A yield ends once the way ahead has been clear of every sweep for YIELD_CLEAR_S: one
        # scan's track lost (a cluster split or merged, its velocity unknown again) is no all-clear.
        if wait:
            self._clear_since = None
        elif self._yielding:
            if self._clear_since is None:
                self._clear_since = t
            if t - self._clear_since < YIELD_CLEAR_S - 1e-9:
                wait = True
        if wait and not self._yielding:
            self.yields.append({"t_s": t, "until_s": None, "cell": list(cell)})
        elif not wait and self._yielding:
            self.yields[-1]["until_s"] = t
        self._yielding = wait
        if wait:
            env.hold_progress()  # waiting for a walker is not being stuck (the time limit still holds)
        self._set_speed(follower)

    def _hold(self, follower, hold: bool, t: float) -> None:
        if hold and not self._held:
            self.holds.append({"t_s": t, "until_s": None})
        elif not hold and self._held:
            self.holds[-1]["until_s"] = t
        self._held = hold
        self._set_speed(follower)

    def _set_speed(self, follower) -> None:
        stopped = self._held or self._yielding or self._stopped_since is not None
        follower.speed_scale = 0.0 if stopped else 1.0

    def _replan(self, env, snapshot, blocked, state, here, closed, t: float) -> bool:
        """Plan from the robot's cell on the belief (``blocked``: its configuration space, with
        the cells the moving bodies are predicted to sweep); whether it gave the robot a new path."""
        self._last_replan_s = t
        goal = self.world.goal
        record = {
            "t_s": t,
            "x_m": state.x_m,
            "y_m": state.y_m,
            "trigger_cell": list(closed),
            "from_cell": None,
        }
        start = self._start_cell(blocked, here, state)
        if blocked[goal[1], goal[0]]:
            outcome = "goal_blocked"
        elif start is None:
            outcome = "start_blocked"
        else:
            record["from_cell"] = list(start)
            world = dataclasses.replace(snapshot.planning_world(), obstacles=blocked, start=start)
            began = time.perf_counter()
            # From the goal itself (the one free cell beside a robot hemmed in), the way is one step.
            planned = Replanned((goal,)) if start == goal else self.planner.plan(world)
            self.wall_ms.append((time.perf_counter() - began) * 1000.0)
            record["episodes"], record["steps"] = planned.episodes, planned.steps
            cells = planned.cells
            if cells is None or (len(cells) < 2 and start != goal):
                outcome = "no_path"
            else:
                old = np.asarray(env.path_ahead, dtype=float)
                centres = np.array([self.world.cell_centre_m(x, y) for x, y in cells], dtype=float)
                here_m = np.array([[state.x_m, state.y_m]])
                # From where the robot is: the start cell's centre is behind it or beside it
                # (and from the goal, the goal's centre is all there is to drive to).
                new = np.vstack([here_m, centres[1:] if start == here and start != goal else centres])
                record["moved_m"] = _deviation_m(new[1:], old)
                record["length_change_m"] = float(
                    suffix_lengths_m(new)[0] - suffix_lengths_m(np.vstack([here_m, old]))[0]
                )
                record["cells"] = [list(cell) for cell in cells]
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
                if (
                    (dx or dy)
                    and 0 <= x < self.world.width
                    and 0 <= y < self.world.height
                    and not blocked[y, x]
                ):
                    cx, cy = self.world.cell_centre_m(x, y)
                    options.append((math.hypot(cx - state.x_m, cy - state.y_m), y, x))
        if not options:
            return None
        _, y, x = min(options)
        return x, y

    def hits_at(self, t_s: float) -> np.ndarray | None:
        """The return points (M, 2) of the latest scan at or before ``t_s``, None before the first
        (the video draws them frame by frame)."""
        k = int(np.searchsorted(np.asarray(self.scan_times), t_s + 1e-9)) - 1
        if k < 0:
            return None
        x, y, yaw = self.scan_poses[k]
        config = self.lidar_config
        ranges = self.scan_ranges[k]
        angles = yaw + config.angle_min_rad + np.arange(len(ranges)) * config.angle_increment_rad
        hit = np.isfinite(ranges)
        return np.column_stack([x + ranges[hit] * np.cos(angles[hit]), y + ranges[hit] * np.sin(angles[hit])])

    def marks(self) -> dict:
        """What the pictures draw of the sensing (sim.render's snapshots and encode_video): where
        the robot replanned, its later paths, and the last scan's returns."""
        return {
            "replans": [(r["x_m"], r["y_m"]) for r in self.replans if r["outcome"] == "replanned"],
            "replanned_paths": list(self.paths),
        }

    def document(self) -> dict:
        """sim.json's ``sensing`` object: the options, the sensor, and every trigger, replan and
        stop (deterministic: the wall times are :attr:`wall_ms`, apart)."""
        outcomes = [r["outcome"] for r in self.replans]
        return {
            # The positions here are the physics' (metres from the grid's corner); trace.csv and
            # the bag put them in the world's frame (sim.json's "frame").
            "frame_id": "grid",
            "config": self.config.to_dict(),
            "lidar": dataclasses.asdict(self.lidar_config),
            "scans": len(self.scan_times),
            "triggers": self.triggers,
            "replans": self.replans,
            "replanned": outcomes.count("replanned"),
            "stops": self.stops,
            "holds": self.holds,
            "yields": self.yields,
        }
