"""The physics part of ``iqlsim compare --simulate``: simulate many runs, report, picture them.

Wiring only: the physics lives in ``sim``, the plans come from the caller. Each run dict is a
``results.json`` run (``world``, ``algo``, ``state``, ``seed``, ``waypoints_m`` ...); this module
adds nothing to it but returns, per run and robot, the physics dict that the caller stores
under ``run["physics"][ROBOT]`` (:func:`physics_by_robot` reads it, and the single dict of
results written before there were robots):

* every metric key of ``sim.json`` (``reached_goal``, ``failure``, ``time_s``, ``torque_rms_nm``
  {left, right, total}, ... see ``sim.result.METRIC_KEYS``), and
* ``driven_path_m``: the driven path as [x, y] points in metres, every ``PATH_EVERY_ROWS`` control
  steps and the last, for the all-paths figure.

On a world with moving or unknown bodies (``worlds/dynamics.py``) the dict also has sim.json's
keys for them (``collisions_moving`` and the rest, ``sim.result.MOVING_METRIC_KEYS``), and only
there: the report reads their presence as "this world has moving bodies" (:func:`has_moving_bodies`)
and adds their table and claims; a static world's report is what it was.

A run whose plan has fewer than two waypoints has nothing to drive: its physics dict says
``reached_goal: false, failure: "no_path"`` with every figure null. A run whose worker process
kept dying (:mod:`iqlsim.core.workers`: killed twice running alone, out of memory or a crash) says
``failure: "worker_lost"`` with every figure null; the report leaves it out of its tables and
names it.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable

import numpy as np

from iqlsim.claims import verdict_cell
from iqlsim.core.text import markdown_text
from iqlsim.core.workers import map_in_workers
from iqlsim.planner.algorithms import algo_label
from iqlsim.planner.config import REFERENCES
from iqlsim.records import counted, fixed_budget, protocol_of
from iqlsim.roles import BASELINES, TABLE_ORDER
from iqlsim.sim.config import SimConfig
from iqlsim.sim.errors import SimError
from iqlsim.sim.result import METRIC_KEYS
from iqlsim.stats import BOOTSTRAP_SEED, Comparison, Verdict, judge_family, mean_sd, mean_sd_text
from iqlsim.worlds import World
from iqlsim.worlds.frames import world_frame

PATH_EVERY_ROWS = 6
"""Driven-path points kept for the figure: every 6th control step (0.2 s at 30 Hz)."""

#: (report label, physics key, per-wheel?) of the physics columns, in report order.
PHYSICS_COLUMNS = (
    ("torque RMS (N m)", "torque_rms_nm", True),
    ("torque peak (N m)", "torque_peak_nm", True),
    ("peak / motor limit", "torque_limit_used", True),
    ("time at the limit (s)", "time_at_torque_limit_s", False),
    ("energy (J)", "energy_j", True),
    ("min clearance (m)", "min_clearance_m", False),
    ("mean clearance (m)", "mean_clearance_m", False),
    ("time near obstacles (s)", "time_near_obstacle_s", False),
    ("collisions", "collisions", False),
    ("completion time (s)", "time_s", False),
)

#: Decimals of each kind of figure in the physics tables, means and sds alike, whatever the robot
#: (as the sweep report prints them): newton metres to 0.1 mN m, a burger's 0.01 N m included;
#: joules, metres and the share of the motor limit to three; seconds to two (a control step is 1/30 s).
PHYSICS_DECIMALS = {
    "torque_rms_nm": 4,
    "torque_peak_nm": 4,
    "torque_limit_used": 3,
    "time_at_torque_limit_s": 2,
    "energy_j": 3,
    "min_clearance_m": 3,
    "mean_clearance_m": 3,
    "time_near_obstacle_s": 2,
    "time_s": 2,
    "min_clearance_moving_m": 3,
    "mean_clearance_moving_m": 3,
    "time_near_moving_s": 2,
    "collisions_moving_robot_fault": 2,  # a mean count of collisions a run
}

#: (report label, physics key) of the collisions the moving-body table counts over every run,
#: the walls' apart from the moving bodies', and these by whose fault (docs/simulation.md,
#: Moving obstacles: the robot's when it drove into the body faster than 5 cm/s, else the body's
#: when it moved faster than that).
MOVING_COUNTS = (
    ("collisions with walls", "collisions"),
    ("collisions with moving bodies", "collisions_moving"),
    ("robot's fault", "collisions_moving_robot_fault"),
    ("body's fault", "collisions_moving_body_fault"),
)

#: (report label, physics key) of the figures against the moving bodies, mean ± SD over every
#: run driven, in report order (sim.json's keys: docs/simulation.md, Moving obstacles).
MOVING_COLUMNS = (
    ("min clearance to moving bodies (m)", "min_clearance_moving_m"),
    ("mean clearance to moving bodies (m)", "mean_clearance_moving_m"),
    ("time near moving bodies (s)", "time_near_moving_s"),
)

MOVING_HEADER = (
    "reached the goal",
    *(label for label, _ in MOVING_COUNTS),
    *(label for label, _ in MOVING_COLUMNS),
    "time to goal (s)",
)
"""The moving-body table's columns after the planner (:func:`moving_cells`)."""

#: The paper's physical claims, IQL against each baseline: (label, physics key, per-wheel?, IQL
#: should be, the least effect that matters, relative to the baseline's mean?). 5% of the
#: torque or energy is what a motor's spec sheet and a battery's life notice; a centimetre of
#: clearance is a tenth of the smallest robot's clearance margin (the Burger's 0.10 m,
#: docs/robots.md): less changes no robot's chance of touching a wall.
CLAIMS = (
    ("less torque (RMS)", "torque_rms_nm", True, "lower", 0.05, True),
    ("less energy", "energy_j", True, "lower", 0.05, True),
    ("larger clearance (min)", "min_clearance_m", False, "higher", 0.01, False),
)

#: The same claims of a world's moving bodies, in the same family, only on a world that has
#: some (:func:`claims_of`). Judged over every run driven, whether it reached the goal or not
#: (:func:`claim_values`): under the ``stop`` policy a body met ends the run, so the runs that
#: reached the goal are those that met none. A centimetre of clearance as for the walls; a tenth
#: of a collision a run: under ``stop`` a run meets at most one body, so one more run in ten
#: ending against one.
MOVING_CLAIMS = (
    ("larger clearance to moving bodies (min)", "min_clearance_moving_m", False, "higher", 0.01, False),
    ("fewer moving collisions (robot's fault)", "collisions_moving_robot_fault", False, "lower", 0.1, False),
)
_MOVING_CLAIM_KEYS = frozenset(claim[1] for claim in MOVING_CLAIMS)


def _smallest_text(smallest: float, relative: bool, key: str = "") -> str:
    if relative:
        return f"{smallest:.0%}"
    return f"{smallest:g} a run" if key.startswith("collisions") else f"{smallest * 100:g} cm"


# -- (a) simulate many runs ---------------------------------------------------------------
def physics_by_robot(run: dict) -> dict[str, dict]:
    """``run``'s physics per robot name (results before robots hold one dict: the default's)."""
    from iqlsim.sim.robots import DEFAULT_ROBOT

    physics = run.get("physics")
    if not isinstance(physics, dict) or not physics:
        return {}
    if "reached_goal" in physics:
        return {DEFAULT_ROBOT: physics}
    return {name: value for name, value in physics.items() if isinstance(value, dict)}


def for_robot(runs: list[dict], robot: str) -> list[dict]:
    """The runs with ``physics`` the one dict of ``robot`` (None where it did not drive them),
    as the report's tables and pictures read them."""
    return [{**run, "physics": physics_by_robot(run).get(robot)} for run in runs]


def _no_path(failure: str = "no_path") -> dict:
    physics = {key: None for key in METRIC_KEYS}
    physics.update(reached_goal=False, failure=failure, driven_path_m=[])
    return physics


LOST = "worker_lost"
"""The ``failure`` of a run whose physics was lost with its worker process (nothing measured)."""


def lost_runs(runs: list[dict]) -> list[dict]:
    """The runs (one robot's, :func:`for_robot`) whose physics was lost with its worker."""
    return [run for run in runs if (run.get("physics") or {}).get("failure") == LOST]


def describe_runs(runs: list[dict]) -> str:
    """``cql seed 3 on two_walls (cell), ...``: the runs, for a line of the report or stderr."""
    return ", ".join(
        f"{run['algo']} seed {run.get('seed')} on {run['world']} ({run.get('state', 'cell')})" for run in runs
    )


def _centres(world: World, run: dict) -> np.ndarray | None:
    """The centres, in metres from the grid's corner, of a run's cells on ``world``: the world
    a robot drives may be the planning grid scaled to it (``--cell-size``), so the cells, not
    the planner's ``waypoints_m``, say where to drive."""
    cells = run.get("waypoints")
    if cells is None:  # a run from before cells were recorded: its waypoints_m, in the world's frame
        points = run.get("waypoints_m")
        return None if points is None else world_frame(world).points_in(points)
    return np.array([world.cell_centre_m(x, y) for x, y in cells], dtype=float).reshape(-1, 2)


def simulate_run(
    world: World, run: dict, config: SimConfig, replan: dict | None = None, planner_config=None
) -> dict:
    """The physics dict of one run (a ``results.json`` run with its ``waypoints`` cells) driven
    on ``world`` by the robot of ``config``, in this process. ``replan`` (the fields of
    :class:`sim.replan_config.ReplanConfig`; None or empty: no sensing) gives the robot its LiDAR
    and, in mode ``replan``, the run's own planner to replan with, trained again as the run was
    (``planner_config``, the run's) to hold its Q-table (docs/replanning.md)."""
    centres = _centres(world, run)
    if not replan or centres is None or len(centres) < 2:
        return _simulate_one((world, centres, config))
    return _simulate_one((world, centres, config), _sensing_for(world, run, config, replan, planner_config))


def _sensing_for(world: World, run: dict, config: SimConfig, replan: dict, planner_config):
    from iqlsim.replan import online_planner
    from iqlsim.sim.fit import robot_world
    from iqlsim.sim.replan import ReplanConfig, Sensing

    options = ReplanConfig(**replan).validate()
    if planner_config is None:
        from iqlsim.planner.config import PlannerConfig

        planner_config = PlannerConfig()
    planner = None
    if options.replan == "replan":
        planner = online_planner(
            run["algo"], run["seed"], planner_config, options.replan_episodes, options.replan_epsilon
        )
        first = planner.plan(robot_world(world, config))
        if [list(cell) for cell in first.cells or ()] != [list(cell) for cell in run.get("waypoints") or ()]:
            raise RuntimeError(
                f"the replanner's first plan differs from the run's ({run['algo']}, seed {run['seed']})"
            )
    return Sensing(world, config, options, planner)


def sensing_summary(sensing) -> dict:
    """What a run's physics dict keeps of its sensing (no wall times: a record is the same on every
    machine): how many scans, triggers, replans by outcome, stops, holds and yields."""
    document = sensing.document()
    outcomes: dict[str, int] = {}
    for record in document["replans"]:
        outcomes[record["outcome"]] = outcomes.get(record["outcome"], 0) + 1
    return {
        "mode": document["config"]["replan"],
        "scans": document["scans"],
        "triggers": len(document["triggers"]),
        "first_trigger_s": document["triggers"][0]["t_s"] if document["triggers"] else None,
        "replan_outcomes": dict(sorted(outcomes.items())),
        "stops": len(document["stops"]),
        "holds": len(document["holds"]),
        "yields": len(document["yields"]),
    }


def simulate_path(world: World, waypoints_m: np.ndarray, config: SimConfig) -> dict:
    """The physics dict of one path (metres from ``world``'s grid corner), as for a run."""
    return _simulate_one((world, waypoints_m, config))


def _simulate_one(task: tuple[World, np.ndarray | None, SimConfig], sensing=None) -> dict:
    """One run in this process, with a physics client of its own (workers share nothing);
    ``sensing`` a :class:`sim.replan.Sensing` for this run, or None."""
    from iqlsim.sim.runner import simulate

    world, waypoints_m, config = task
    if waypoints_m is None or len(waypoints_m) < 2:
        return _no_path()
    run = simulate(world, waypoints_m, config, sensing=sensing)
    physics = run.result.to_dict()
    rows = sorted(set(range(0, len(run.trace), PATH_EVERY_ROWS)) | {len(run.trace) - 1})
    physics["driven_path_m"] = [
        [round(float(run.trace.x[k]), 4), round(float(run.trace.y[k]), 4)] for k in rows
    ]
    if sensing is not None:
        physics["replans"] = sensing.document()["replanned"]
        physics["sensing"] = sensing_summary(sensing)
    return physics


def simulate_runs(
    world_by_name: dict[str, World],
    runs: list[dict],
    config: SimConfig,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
    replan: dict | None = None,
) -> list[dict]:
    """Simulate every run's ``waypoints`` (cells) and return its physics dict, in the order of ``runs``.
    ``replan`` (ReplanConfig's fields) drives each with its LiDAR and, in mode ``replan``, its own
    planner (:func:`simulate_run`): a learner's run is then driven on its own, since two learners
    with one path hold different Q-tables and replan apart.

    ``world_by_name`` maps each run's ``world`` to the loaded :class:`World`. ``jobs`` > 1 uses
    that many worker processes (``ProcessPoolExecutor``), each run in a physics client reset for
    it (a leased one is a fresh one's equal: sim.scene.lease_client), so the results do not
    depend on ``jobs``; runs with the same path on the same world are driven
    once (the physics is deterministic) and given copies of its result. ``progress(done, total)``
    is told each time a distinct path has been driven (``total`` of them). Raises
    :class:`SimError` for a run on an unknown world or a config the robot cannot use.
    """
    tasks = []
    for index, run in enumerate(runs):
        name = run.get("world")
        if name not in world_by_name:
            raise SimError(
                f"run {index} is on world {name!r}, which was not loaded (known: {sorted(world_by_name)})"
            )
        tasks.append((world_by_name[name], _centres(world_by_name[name], run), config))
    config.validate()  # here, before any worker starts
    if replan:
        return _simulate_runs_sensing(tasks, runs, replan, jobs, progress)
    # The physics is deterministic: runs that planned the same path on the same world drive it
    # identically, so each distinct path is driven once (converged learners often share one).
    unique: dict[tuple, int] = {}
    slots, distinct = [], []
    for task in tasks:
        world, centres, _ = task
        key = (id(world), None if centres is None else np.asarray(centres, dtype=float).tobytes())
        if key not in unique:
            unique[key] = len(distinct)
            distinct.append(task)
        slots.append(unique[key])
    return _drive_distinct(_simulate_one, distinct, slots, jobs, progress)


def _drive_distinct(drive, distinct: list, slots: list[int], jobs: int, progress) -> list[dict]:
    """``drive`` each of the ``distinct`` tasks once (in ``jobs`` worker processes), telling
    ``progress(done, total)`` as each is done, and give each run (``slots``: its task's index)
    a copy of its task's physics dict."""
    finished = 0

    def one_done(*_) -> None:
        nonlocal finished
        finished += 1
        if progress is not None:
            progress(finished, len(distinct))

    if jobs <= 1 or len(distinct) <= 1:
        driven = []
        for task in distinct:
            driven.append(drive(task))
            one_done()
    else:
        # iqlsim.core.workers: the workers end with the command, and a run whose worker died is
        # driven again alone; one that kills its worker every time is recorded as lost.
        driven = map_in_workers(drive, distinct, jobs, on_result=one_done, on_lost=lambda _: _no_path(LOST))
    return [copy.deepcopy(driven[slot]) for slot in slots]


def _simulate_runs_sensing(tasks, runs, replan: dict, jobs: int, progress) -> list[dict]:
    """:func:`simulate_runs` with sensing: each run is driven with the options ``replan``; runs
    that cannot differ (the same path and the same planner to replan with) are driven once."""
    from iqlsim.planner.config import REFERENCES

    replans = replan.get("replan") == "replan"
    unique: dict[tuple, int] = {}
    slots, distinct = [], []
    for (world, centres, config), run in zip(tasks, runs, strict=True):
        path = None if centres is None else np.asarray(centres, dtype=float).tobytes()
        # Replanning, a run replans with its own planner: the references by their cost (shortest
        # and optimal part at the first replan), a learner by its table (its seed too).
        who = None
        if replans:
            seed = None if run.get("algo") in REFERENCES else run.get("seed")
            who = (run.get("algo"), seed, json.dumps(run.get("config"), sort_keys=True))
        key = (id(world), path, who)
        if key not in unique:
            unique[key] = len(distinct)
            about = {k: run.get(k) for k in ("algo", "seed", "waypoints", "config", "budget")}
            distinct.append((world, about, config, replan))
        slots.append(unique[key])
    return _drive_distinct(_simulate_sensing, distinct, slots, jobs, progress)


def _simulate_sensing(task) -> dict:
    """One run with sensing, in this process (a worker's: the planner is made here)."""
    from iqlsim.planner.config import PlannerConfig

    world, run, config, replan = task
    planner_config = PlannerConfig()
    if run.get("config"):
        # The budget as given, not as derived from the first map (derived again on each belief,
        # as 'run' and a sweep do).
        given = dict(run["config"])
        for name in (run.get("budget") or {}).get("derived", ()):
            given[name] = 0
        planner_config = PlannerConfig.from_dict(given)
    return simulate_run(world, run, config, replan, planner_config)


# -- (b) the report section ---------------------------------------------------------------
def metric_value(physics: dict, key: str, per_wheel: bool) -> float | None:
    """One figure of a run's physics dict: the total of a per-wheel one; None when not measured."""
    value = physics.get(key)
    if value is None:
        return None
    return float(value["total"]) if per_wheel else float(value)


def _format(value: float) -> str:
    if value == 0 or not math.isfinite(value):
        return f"{value:.3g}"
    return f"{value:.4f}" if abs(value) >= 0.01 else f"{value:.3g}"


def _groups(runs: list[dict]) -> dict[tuple[str, str], dict[str, list[dict]]]:
    """(world, state) -> algo -> runs, all in first-seen order."""
    groups: dict[tuple[str, str], dict[str, list[dict]]] = {}
    for run in runs:
        if run.get("physics") is None or not counted({"converged": True, **run}):
            continue  # a run that does not count in Table 1 (unconverged under a stop rule) here neither
        if run["physics"].get("failure") == LOST:
            continue  # nothing was measured (the section names it)
        key = (run["world"], run.get("state", "cell"))
        groups.setdefault(key, {}).setdefault(run["algo"], []).append(run)
    return groups


def _reached_values(runs: list[dict], key: str, per_wheel: bool) -> list[float]:
    return [
        v
        for run in runs
        if run["physics"].get("reached_goal")
        and (v := metric_value(run["physics"], key, per_wheel)) is not None
    ]


def _driven_values(runs: list[dict], key: str, per_wheel: bool) -> list[float]:
    """``key`` over every run that was driven (a path to drive, its physics measured), reached
    the goal or not."""
    return [
        v
        for run in runs
        if run["physics"].get("time_s") is not None
        and (v := metric_value(run["physics"], key, per_wheel)) is not None
    ]


def claim_values(runs: list[dict], key: str, per_wheel: bool) -> list[float]:
    """A physical claim's sample from one planner's runs: the runs whose robot reached the goal
    (a run stopped short drove less: its torque and energy are not comparable), but every run
    driven for the moving bodies' claims (:data:`MOVING_CLAIMS`)."""
    if key in _MOVING_CLAIM_KEYS:
        return _driven_values(runs, key, per_wheel)
    return _reached_values(runs, key, per_wheel)


def has_moving_bodies(runs) -> bool:
    """Whether some run (one robot's, :func:`for_robot`) was driven among moving or unknown
    bodies: sim.json has their keys only for a world with some."""
    return any("collisions_moving" in (run.get("physics") or {}) for run in runs)


def claims_of(by_algo: dict[str, list[dict]]) -> tuple[tuple, ...]:
    """The physical claims of one block: :data:`CLAIMS`, and :data:`MOVING_CLAIMS` on a world
    with moving bodies."""
    dynamic = any(has_moving_bodies(runs) for runs in by_algo.values())
    return CLAIMS + MOVING_CLAIMS if dynamic else CLAIMS


def physics_claims(
    by_algo: dict[str, list[dict]], seed: int = BOOTSTRAP_SEED
) -> dict[tuple[str, str], Verdict]:
    """Every physical claim (:func:`claims_of`) of IQL against every baseline driven in one
    block (robot, protocol, world, state), as one Holm family (:func:`iqlsim.stats.judge_family`):
    (claim key, baseline) -> verdict, over the runs that count (:func:`claim_values`: whose
    robot reached the goal; every one driven for the moving bodies' claims)."""
    keys, comparisons = [], []
    iql = by_algo.get("iql", [])
    for _, key, per_wheel, direction, smallest, relative in claims_of(by_algo):
        a = claim_values(iql, key, per_wheel)
        for baseline in BASELINES:
            if baseline not in by_algo:
                continue
            b = claim_values(by_algo[baseline], key, per_wheel)
            effect = smallest * abs(mean_sd(b)[0]) if relative and b else smallest
            keys.append((key, baseline))
            comparisons.append(Comparison(tuple(a), tuple(b), direction, effect) if a and b else None)
    return dict(zip(keys, judge_family(comparisons, seed=seed)))


def robot_entry(name: str, title: str, config: SimConfig, worlds: list[World]) -> dict:
    """What ``results.json`` records of a robot that drove the runs (``robots``), for the report."""
    return {
        "name": name,
        "title": title,
        "clearance_needed_m": round(config.clearance_needed_m, 9),
        "motor_torque_limit_nm": config.motor_torque_limit_nm,
        "cell_size_m": {world.name: world.cell_size_m for world in worlds},
    }


def robots_of(runs: list[dict], recorded: list | None = None) -> list[dict]:
    """The robots of ``results.json`` (``recorded``), or else those the runs' physics names."""
    if recorded:
        return [r for r in recorded if isinstance(r, dict) and isinstance(r.get("name"), str)]
    names = list(dict.fromkeys(name for run in runs for name in physics_by_robot(run)))
    return [{"name": name, "title": name} for name in names]


def physics_sections(
    runs: list[dict], protocols: list[str], robots: list[dict], paths: list[dict] | None = None
) -> list[str]:
    """The claims per robot (a table), then :func:`physics_report_section` for each robot and
    protocol (the protocol named in the heading when there are several), with the ``paths``
    from other planners (``compare --path``) beside the planners' rows."""
    several = len(protocols) > 1
    sections = [claims_by_robot(runs, protocols, robots)]
    for robot in robots:
        mine = for_robot(runs, robot["name"])
        theirs = [
            {**path, "physics": path["physics"][robot["name"]]}
            for path in paths or []
            if isinstance(path.get("physics"), dict) and robot["name"] in path["physics"]
        ]
        sections += [
            physics_report_section(
                [r for r in mine if protocol_of(r) == protocol], protocol if several else None, robot, theirs
            )
            for protocol in protocols
        ]
    return sections


def _baseline_mean(by_algo: dict[str, list[dict]], baseline: str, key: str, per_wheel: bool) -> float | None:
    values = claim_values(by_algo.get(baseline, []), key, per_wheel)
    return mean_sd(values)[0] if values else None


def _claim_cell(verdict: Verdict | None, claim: tuple, by_algo: dict[str, list[dict]], baseline: str) -> str:
    """A physical claim's verdict cell: the effect in the claim's units, and for a claim whose
    least effect is a share (torque, energy) its share of the baseline's mean; ``–`` for a claim
    the block does not have (a moving bodies' claim on a world without them)."""
    if verdict is None:
        return "–"
    _, key, per_wheel, _, _, relative = claim
    mean = _baseline_mean(by_algo, baseline, key, per_wheel) if relative else None
    return verdict_cell(verdict, PHYSICS_DECIMALS[key], mean)


PHYSICS_CLAIMS_METHOD = (
    "Each claim compares IQL with each baseline over the runs that count (Table 1's) whose robot reached the goal, "
    "by IQL − baseline and its bootstrap 95% interval; the claims of one robot, protocol, world and state model "
    "against every baseline are one Holm family (family-wise level 0.05), as the grid claims are. *held* needs "
    "the adjusted p at most 0.05 and at least the least effect that matters, "
    + ", ".join(f"{_smallest_text(c[4], c[5])} for {c[0]}" for c in CLAIMS)
    + " (of the baseline's mean where a share); a smaller real difference reads *negligible*; where every "
    "run of both drove the same path the difference is exact (*deterministic*)."
)

MOVING_CLAIMS_METHOD = (
    "On a world with moving or unknown bodies the family has two claims more, "
    + " and ".join(f"{c[0]} (at least {_smallest_text(c[4], c[5], c[1])})" for c in MOVING_CLAIMS)
    + ", judged over every run that counts and was driven, whether it reached the goal or not (a body met "
    "ends a run under the `stop` policy: the runs that reached the goal are those that met none); the "
    "clearance over the time a body was present."
)


def claims_by_robot(
    runs: list[dict], protocols: list[str], robots: list[dict], baselines: tuple[str, ...] = ("cql",)
) -> str:
    """Markdown: one row per robot, block (world, state, protocol) and baseline of ``baselines``,
    one column per physical claim (:func:`physics_claims`: the family is every baseline driven,
    whichever rows are shown; each robot's own section gives the rest)."""
    dynamic = any(has_moving_bodies(for_robot(runs, robot["name"])) for robot in robots)
    claims = CLAIMS + MOVING_CLAIMS if dynamic else CLAIMS
    lines = ["## The paper's physical claims, robot by robot", "", PHYSICS_CLAIMS_METHOD]
    if dynamic:
        lines[-1] += " " + MOVING_CLAIMS_METHOD
    if set(baselines) != set(BASELINES):
        shown = ", ".join(algo_label(b) for b in baselines)
        lines[-1] += f" Here IQL against {shown}; each robot's section below gives every baseline."
    lines.append("")
    lines += ["| robot | cells | world | IQL vs | " + " | ".join(c[0] for c in claims) + " |"]
    lines.append("|" + "---|" * (4 + len(claims)))
    for robot in robots:
        mine = for_robot(runs, robot["name"])
        for protocol in protocols:
            groups = _groups([r for r in mine if protocol_of(r) == protocol])
            for (world, state), by_algo in groups.items():
                verdicts = physics_claims(by_algo)
                place = (
                    world
                    + (f" ({state})" if state != "cell" else "")
                    + (f", {protocol}" if len(protocols) > 1 else "")
                )
                cells = robot.get("cell_size_m", {}).get(world)
                for baseline in (b for b in BASELINES if b in by_algo and b in baselines):
                    row = [
                        markdown_text(robot["name"], code=True),
                        "–" if cells is None else f"{cells:g} m",
                        place,
                    ]
                    row.append(algo_label(baseline))
                    for claim in claims:
                        row.append(_claim_cell(verdicts.get((claim[1], baseline)), claim, by_algo, baseline))
                    lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def physics_report_section(
    runs: list[dict], protocol: str | None = None, robot: dict | None = None, paths: list[dict] = ()
) -> str:
    """Markdown: per world (and state), the physics table per planner and the claims' verdicts.

    Each run needs ``world``, ``algo``, ``state``, ``seed`` and a ``physics`` dict from
    :func:`simulate_runs` (one robot's: :func:`for_robot`). Figures are means ± sample SDs over
    the runs that reached the goal (a run stopped by a collision has driven less, so its torque
    and energy are not comparable); "reached" and collisions count every run. Claims compare IQL
    with CQL by the difference of means with a percentile bootstrap 95% interval; a claim holds
    only if the interval excludes 0 in the claimed direction. ``paths`` (each with ``label``,
    ``world`` and one ``physics`` dict) add a row per path from another planner to its world's
    tables, driven once (a path is not learned: there is nothing to average).

    A world with moving bodies (:func:`has_moving_bodies`) gets a second table, theirs
    (:func:`moving_section`), and their claims beside the others (:data:`MOVING_CLAIMS`); its
    first table's collisions are then said to be the walls'. Where some run's physics counts
    ``replans`` (an integer), the first table sums them over every run, as the collisions.
    """
    robot = robot or {"name": "default", "title": "default"}
    heading = f"## Physics check (pybullet), robot {markdown_text(robot['name'], code=True)}" + (
        f", protocol `{protocol}`" if protocol else ""
    )
    lines = [heading, ""]
    limit = robot.get("motor_torque_limit_nm")
    about = f" (motor limit {limit:g} N m a wheel)" if limit else ""
    lines.append(
        f"Each plan driven by the PD follower on the simulated {markdown_text(robot['title'])}{about} (docs/robots.md, "
        "docs/simulation.md), the plans made in its configuration space. Mean ± SD over the runs that count (Table "
        "1's: converged under a stop rule, with a plan under a fixed budget) whose robot reached the goal; *reached* "
        "and *collisions (all runs)* count every run that counts."
    )
    lost = lost_runs(runs)
    if lost:
        lines += [
            "",
            f"Left out: the physics of {len(lost)} run(s) was lost, its worker process killed (out of memory or a "
            f"crash) each time it was driven: {describe_runs(lost)}.",
        ]
    groups = _groups(runs)
    if not groups:
        return "\n".join(lines + ["", "No simulated runs.", ""])
    for (world, state), by_algo in groups.items():
        cells = robot.get("cell_size_m", {}).get(world)
        at = "" if cells is None else f", {cells:g} m cells"
        lines += ["", f"### {world} ({state} states{at})", ""]
        group = [run for algo_runs in by_algo.values() for run in algo_runs]
        theirs = [p for p in paths if p["world"] == world]
        dynamic = has_moving_bodies(group)
        replans = _has_replans([*group, *theirs])
        means = [label for label, key, _ in PHYSICS_COLUMNS if key != "collisions"]
        header = ["planner", "reached", *means, f"collisions{' with walls' * dynamic} (all runs)"]
        header += ["replans (all runs)"] * replans
        lines.append("| " + " | ".join(header) + " |")
        lines.append("|" + "---|" * len(header))
        peaks = []  # each planner's mean torque peak, for the note below the table
        for algo, algo_runs in by_algo.items():
            done = [run for run in algo_runs if run["physics"].get("reached_goal")]
            cells = [algo_label(algo), f"{len(done)}/{len(algo_runs)}"]
            peak = [
                v for run in done if (v := metric_value(run["physics"], "torque_peak_nm", True)) is not None
            ]
            if peak:
                peaks.append(sum(peak) / len(peak))
            for _, key, per_wheel in PHYSICS_COLUMNS:
                if key == "collisions":
                    continue  # counted over every run, in the last column
                values = [
                    v for run in done if (v := metric_value(run["physics"], key, per_wheel)) is not None
                ]
                cells.append(mean_sd_text(values, PHYSICS_DECIMALS[key], empty="–"))
            collisions = sum(int(run["physics"].get("collisions") or 0) for run in algo_runs)
            cells.append(str(collisions))
            if replans:
                cells.append(str(sum(_replans(run["physics"]) for run in algo_runs)))
            lines.append("| " + " | ".join(cells) + " |")
        for path in theirs:
            physics = path["physics"]
            scaled = physics.get("path_scaled_by", 1.0)
            label = f"path {markdown_text(path['label'], code=True)}" + (
                "" if scaled == 1.0 else f" (scaled {scaled:g}x with the cells)"
            )
            cells = [label, "1/1" if physics.get("reached_goal") else "0/1"]
            for _, key, per_wheel in PHYSICS_COLUMNS:
                if key != "collisions":
                    value = metric_value(physics, key, per_wheel)
                    cells.append("–" if value is None else f"{value:.{PHYSICS_DECIMALS[key]}f}")
            cells.append(str(int(physics.get("collisions") or 0)))
            if replans:
                cells.append(str(_replans(physics)))
            lines.append("| " + " | ".join(cells) + " |")
        if len(peaks) > 1 and max(peaks) - min(peaks) <= 0.01 * max(peaks):
            lines += [
                "",
                f"The torque peak is the same for every planner here (within 1%: {max(peaks):.4f} N m): the "
                "controller's acceleration limit sets it, and every plan reaches that limit, so it says nothing "
                "about the paths; torque RMS and energy are what the paths change.",
            ]
        if dynamic:
            lines += ["", *moving_section(world, by_algo, theirs)]
        baselines = [b for b in BASELINES if b in by_algo]
        if "iql" in by_algo and baselines:
            verdicts = physics_claims(by_algo)
            claims = claims_of(by_algo)
            lines += ["", f"The paper's physical claims on {world}, IQL − baseline:", ""]
            lines.append("| IQL vs | " + " | ".join(c[0] for c in claims) + " |")
            lines.append("|" + "---|" * (1 + len(claims)))
            for baseline in baselines:
                cells = [_claim_cell(verdicts[(c[1], baseline)], c, by_algo, baseline) for c in claims]
                lines.append("| " + " | ".join([algo_label(baseline), *cells]) + " |")
    return "\n".join(lines) + "\n"


def _replans(physics: dict) -> int:
    value = physics.get("replans")
    return value if type(value) is int else 0


def _has_replans(runs: list[dict]) -> bool:
    """Whether some run's (or path's) physics counts its replans (an integer)."""
    return any(type((run.get("physics") or {}).get("replans")) is int for run in runs)


def moving_text(
    counted: str = "every run that counts", driven: str = "every run that counts and was driven"
) -> str:
    """What the moving-body table (:func:`moving_cells`) counts, after its world's name: the
    ``counted`` runs' collisions and share that reached the goal, the ``driven`` runs' figures."""
    return (
        f"apart from the walls (docs/simulation.md, Moving obstacles): *reached the goal* and the collisions "
        f"count {counted}, each collision with a moving body the robot's fault (it drove into the body faster "
        "than 5 cm/s) or the body's (it moved into the robot); the clearance to the nearest body present and the "
        f"time nearer than the near-obstacle margin are mean ± SD over {driven}, whether it reached the goal or "
        "not (a body met ends a run under the `stop` policy: the runs that reached the goal are those that met "
        "none); the time to goal over the runs that reached it."
    )


def moving_cells(physics: list[dict]) -> list[str]:
    """The moving-body figures of one planner's runs (their physics dicts, one robot's), in
    :data:`MOVING_HEADER`'s order: reached the goal (of the runs given), the collisions summed
    over them (:data:`MOVING_COUNTS`), the figures of :data:`MOVING_COLUMNS` over the runs
    driven, and the time to goal over those that reached it."""
    driven = [p for p in physics if p.get("time_s") is not None]
    reached = [p for p in driven if p.get("reached_goal")]
    share = f" ({len(reached) / len(physics):.0%})" if physics else ""
    cells = [f"{len(reached)}/{len(physics)}{share}"]
    cells += [str(sum(int(p.get(key) or 0) for p in physics)) for _, key in MOVING_COUNTS]
    for _, key in MOVING_COLUMNS:
        values = [float(p[key]) for p in driven if p.get(key) is not None]
        cells.append(mean_sd_text(values, PHYSICS_DECIMALS[key], empty="–"))
    cells.append(mean_sd_text([float(p["time_s"]) for p in reached], PHYSICS_DECIMALS["time_s"], empty="–"))
    return cells


def moving_section(world: str, by_algo: dict[str, list[dict]], paths: list[dict] = ()) -> list[str]:
    """Markdown lines: the moving-body table of one world's block, a row per planner
    (:func:`moving_cells`) and per path of another planner."""
    lines = [f"Moving and unknown bodies on {world}, {moving_text()}", ""]
    header = ["planner", *MOVING_HEADER]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    for algo, algo_runs in by_algo.items():
        cells = moving_cells([run["physics"] for run in algo_runs])
        lines.append("| " + " | ".join([algo_label(algo), *cells]) + " |")
    for path in paths:
        cells = moving_cells([path["physics"]])
        lines.append("| " + " | ".join([f"path {markdown_text(path['label'], code=True)}", *cells]) + " |")
    return lines


# -- (c) pictures ---------------------------------------------------------------------------
def median_run(runs: list[dict], key: str = "torque_rms_nm") -> dict:
    """The run with the (lower) median ``key`` among those that reached the goal (else all).

    Ties and order are broken by seed, so the choice is deterministic.
    """
    per_wheel = key in {column[1] for column in PHYSICS_COLUMNS if column[2]}
    candidates = [run for run in runs if run.get("physics") and run["physics"].get("reached_goal")]
    candidates = candidates or [
        run for run in runs if run.get("physics") and run["physics"].get(key) is not None
    ]
    if not candidates:
        raise SimError("no simulated run to pick a median from (simulate the runs first)")
    ordered = sorted(
        candidates, key=lambda run: (metric_value(run["physics"], key, per_wheel), run.get("seed", 0))
    )
    return ordered[(len(ordered) - 1) // 2]


def median_run_snapshot(
    world: World, runs: list[dict], config: SimConfig, key: str = "torque_rms_nm"
) -> np.ndarray:
    """Top-down snapshot (RGB) of one planner's median run on ``world``, with a caption.

    ``runs`` are that planner's runs on that world, each with ``waypoints`` and ``physics``.
    The median run (:func:`median_run`) is simulated again, which reproduces its trace exactly
    (the physics is deterministic), and drawn with its plan and driven path. The caption says
    where, which run (an exact reference has no seed: there is one, whatever the seed) and what
    it measured, in the report's words and units.
    """
    from iqlsim.sim.render import snapshots
    from iqlsim.sim.runner import simulate

    chosen = median_run(runs, key)
    waypoints = _centres(world, chosen)
    run = simulate(world, waypoints, config)
    caption = median_caption(world.name, config.robot, chosen, len(runs), run.result.to_dict(), key)
    return snapshots(world, config, waypoints, run.trace, caption)["top"]


def median_caption(world: str, robot: str, chosen: dict, n_runs: int, physics: dict, key: str) -> list[str]:
    """The caption of :func:`median_run_snapshot`: where and which run (an exact reference is
    one deterministic run: no seed, no median), then what it measured, in the report's words
    and units (:data:`PHYSICS_COLUMNS`), and how it ended."""
    from iqlsim.sim.render import outcome_text

    label = algo_label(chosen["algo"])
    states = f"{chosen.get('state', 'cell')} states"
    if chosen["algo"] in REFERENCES:
        which = f"{label}, the exact reference (deterministic: one run)"
    else:  # the protocol too: runs of two protocols must not share a caption
        which = f"{label}, seed {chosen.get('seed')}: the median of {n_runs} runs by {_label(key)}"
        states += f", protocol {protocol_of(chosen)}"
    return [
        f"{world} ({states}), robot {robot}: {which}",
        f"{_quantity('torque_rms_nm', physics)}, {_quantity('min_clearance_m', physics)}; {outcome_text(physics)}",
    ]


def _label(key: str) -> str:
    """The report's label of a physics key, unit included: ``torque RMS (N m)``."""
    return next(label for label, column, _ in PHYSICS_COLUMNS if column == key)


def _quantity(key: str, physics: dict) -> str:
    """One measured figure in words with its unit: ``torque RMS 0.0065 N m``."""
    per_wheel = next(wheel for _, column, wheel in PHYSICS_COLUMNS if column == key)
    name, _, unit = _label(key).partition(" (")
    value = metric_value(physics, key, per_wheel)
    return f"{name} {value:.{PHYSICS_DECIMALS[key]}f} {unit.rstrip(')')}".rstrip()


def picture_tag(robot: str, several_robots: bool, protocol: str, several_protocols: bool) -> str:
    """What tells the pictures of robots and of protocols apart in their file names, when a
    compare has several: ``burger_settled_`` and so on (empty with one of each)."""
    return (f"{robot}_" if several_robots else "") + (
        f"{protocol.replace('@', '_w')}_" if several_protocols else ""
    )


def driven_paths_title(world: str, state: str, robot: str, protocol: str | None = None) -> str:
    """The driven-paths figure's title, also its alt text in the report."""
    return f"Driven paths on {world} ({state} states), robot {robot}" + (
        f", protocol {protocol}" if protocol else ""
    )


def snapshot_alt(algo: str, robot: str, world: str, state: str) -> str:
    """A snapshot's alt text in the report: whose run, driven by which robot, where."""
    label = algo_label(algo)
    which = f"{label} (exact reference)" if algo in REFERENCES else f"{label}, median run"
    return f"{which}, robot {robot}, {world} ({state} states)"


def driven_paths_figure(world: World, runs_with_traces: list[dict], title: str = ""):
    """All planners' driven paths on ``world`` (matplotlib figure): a panel per planner, in
    metres over the world (:func:`iqlsim.sim.render.driven_paths_figure`).

    Each run needs ``algo`` and ``physics["driven_path_m"]`` (as :func:`simulate_runs` gives).
    """
    from iqlsim.sim.render import driven_paths_figure as draw

    paths: dict[str, list[np.ndarray]] = {}
    converged: dict[str, int] = {}
    notes: dict[str, str] = {}
    for run in runs_with_traces:
        path = (run.get("physics") or {}).get("driven_path_m") or []
        if len(path) >= 2:
            label = algo_label(run["algo"])
            paths.setdefault(label, []).append(np.asarray(path, dtype=float))
            converged[label] = converged.get(label, 0) + bool(run.get("converged", True))
            if run["algo"] in REFERENCES:
                notes[label] = "exact reference"
            elif fixed_budget(run):  # converged is the oracle's: at its own optimum
                notes[label] = f"{converged[label]} of {len(paths[label])} at its optimum"
            else:
                notes[label] = f"{converged[label]} converged"
    order = [algo_label(a) for a in (*TABLE_ORDER, *REFERENCES)]  # the report's order
    paths = dict(
        sorted(
            paths.items(),
            key=lambda item: order.index(item[0]) if item[0] in order else len(TABLE_ORDER) - 0.5,
        )
    )
    return draw(world, paths, title or f"Driven paths on {world.name}", notes)
