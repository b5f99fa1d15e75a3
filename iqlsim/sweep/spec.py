"""The runs a sweep file expands to: every run as a :class:`RunTask`, a plain value that carries
its world and robots (a worker needs only the installed package), and a key derived from what
defines it (:func:`definition`).

:func:`expand` loads the maps of a checked sweep file (:mod:`iqlsim.sweep.sweep_file`), imports
ROS maps for each robot and MovingAI problems one by one, fits the cells to the robots, and
crosses problems, protocols, states, planners and seeds in a fixed order; it raises
:class:`SweepError` for a map that cannot be loaded or crossed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from iqlsim.planner.config import REFERENCES, PlannerConfig
from iqlsim.sim.config import SimConfig
from iqlsim.sim.errors import SimError
from iqlsim.sim.fit import robot_world, scaled
from iqlsim.sim.robots import resolve_robot
from iqlsim.sweep.sweep_file import (
    MapEntry,
    SweepError,
    SweepSpec,
    load_spec,
    parse_spec,
    planner_config,
    robot_file,
)
from iqlsim.worlds import World, WorldError, resolve_world
from iqlsim.worlds.cspace import RobotSize
from iqlsim.worlds.frames import world_frame
from iqlsim.worlds.world import portable_source

# The sweep file's reader is named here too, for the callers that read a file and expand it in one
# breath (``iqlsim sweep``, the sweep benchmark).
__all__ = [
    "NOT_DEFINING",
    "RunTask",
    "SweepError",
    "SweepSpec",
    "definition",
    "expand",
    "load_spec",
    "parse_spec",
    "world_digest",
]


@dataclass(frozen=True)
class RunTask:
    """One run of a sweep: a planner, seed, state model and protocol on one problem's planning
    grid, and the robots that drive its plan (each with the world it drives)."""

    key: str
    position: int
    family: str
    problem: str
    world: World
    algo: str
    seed: int
    config: PlannerConfig
    drives: tuple[tuple[SimConfig, World], ...]
    extra: dict[str, Any]
    defines: dict[str, Any] | None = dataclasses.field(default=None, compare=False, repr=False)
    """:func:`definition`, computed once when the sweep is expanded."""
    #: The sweep's ``replan:`` options (sim.replan_config.ReplanConfig's fields) each drive runs
    #: with; None: the static physics.
    replan: dict[str, Any] | None = None

    @property
    def label(self) -> str:
        return f"{self.algo} seed {self.seed} on {self.problem} ({self.config.state}, {self.config.protocol})"


def world_digest(world: World) -> str:
    """What a world is, as far as a run can tell: its grid, endpoints, cell size, name and frame,
    and its moving and unknown bodies."""
    digest = hashlib.sha256()
    head = {
        "name": world.name,
        "cell_size_m": world.cell_size_m,
        "shape": list(world.obstacles.shape),
        "start": list(world.start),
        "goal": list(world.goal),
        "frame": world_frame(world).to_dict(),
    }
    digest.update(json.dumps(head, sort_keys=True).encode())
    digest.update(np.ascontiguousarray(world.obstacles, dtype=np.bool_).tobytes())
    if not world.dynamics.empty:  # (a static world's digest is what it was before bodies existed)
        digest.update(json.dumps(world.dynamics.document(), sort_keys=True).encode())
    return digest.hexdigest()


# SimConfig fields that guard the machine rather than define the run: a run's key leaves them out,
# so that raising a limit (or a new limit) does not make a stored sweep run everything again.
NOT_DEFINING = ("wall_clock_limit_s",)


def _robot_definition(robot: SimConfig) -> dict[str, Any]:
    return {name: value for name, value in dataclasses.asdict(robot).items() if name not in NOT_DEFINING}


def definition(task: RunTask, digest=world_digest) -> dict[str, Any]:
    """The plain data that defines a run (its key is the digest of this)."""
    if task.defines is not None:
        return task.defines
    return {
        "family": task.family,
        "problem": task.problem,
        "world": digest(task.world),
        "algo": task.algo,
        "seed": task.seed,
        "config": task.config.to_dict(),
        "drives": [
            {"robot": _robot_definition(robot), "world": digest(drive)} for robot, drive in task.drives
        ],
        **({} if task.replan is None else {"replan": dict(task.replan)}),
    }


def _key(values: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()[:32]


@dataclass(frozen=True)
class _Problem:
    family: str
    name: str
    world: World  # as drawn (or as imported, for a ros map with no robot)
    extra: dict[str, Any]
    entry: MapEntry


def _robot_config(spec: SweepSpec, name: str) -> SimConfig:
    try:
        return dataclasses.replace(resolve_robot(robot_file(spec.path, name)).config(), **spec.sim).validate()
    except SimError as exc:
        raise SweepError(f"{spec.path}: robot {name} with the 'sim' options: {exc}") from None


def _load_problems(spec: SweepSpec, entry: MapEntry, robot: SimConfig | None) -> list[_Problem]:
    """The problems of one map entry; a ros map is imported for ``robot`` (its cells and endpoints).
    Each world's ``source`` is made portable here, so a run's record does not depend on where the
    worker that ran it has its files."""
    problems = _with_walkers(entry, _load_entry(spec, entry, robot))
    label = Path(entry.source).name
    return [
        dataclasses.replace(
            p,
            world=dataclasses.replace(p.world, source=portable_source(p.world.source)),
            extra={"map": label, **p.extra},
        )
        for p in problems
    ]


def _with_walkers(entry: MapEntry, problems: list[_Problem]) -> list[_Problem]:
    """A map's ``walkers:``: each problem once per walker seed, with that seed's walkers
    (worlds.generate.with_walkers), named ``NAME-wK``."""
    if entry.walkers is None:
        return problems
    from iqlsim.worlds.generate import with_walkers

    count, speed, seeds, first = entry.walkers
    out = []
    for problem in problems:
        for seed in range(first, first + seeds):
            try:
                world = with_walkers(problem.world, count, seed, speed)
            except ValueError as exc:
                raise SweepError(f"{entry.where}: walkers on {problem.name}: {exc}") from None
            name = f"{problem.name}-w{seed:02d}"
            world = dataclasses.replace(world, name=name)
            out.append(
                dataclasses.replace(
                    problem, name=name, world=world, extra={**problem.extra, "walker_seed": seed}
                )
            )
    return out


def _load_entry(spec: SweepSpec, entry: MapEntry, robot: SimConfig | None) -> list[_Problem]:
    try:
        if entry.kind == "world":
            world = resolve_world(entry.path)
            if entry.name:
                world = dataclasses.replace(world, name=entry.name)
            return [_Problem(entry.family, world.name, world, {}, entry)]
        if entry.kind == "ros":
            from iqlsim.worlds.ros import import_ros

            size = (
                None
                if robot is None
                else RobotSize(robot.robot, robot.footprint_radius_m, robot.clearance_needed_m)
            )
            world, _ = import_ros(
                entry.path, entry.cell_size, name=entry.name, robot=size, made_for_robot=robot is not None
            )
            return [_Problem(entry.family, world.name, world, {}, entry)]
        from iqlsim.worlds.movingai import import_movingai

        stem = entry.name or Path(entry.path).name.removesuffix(".map")
        if entry.problems is None:
            world, _ = import_movingai(entry.path, name=stem)
            return [_Problem(entry.family, world.name, world, {}, entry)]
        problems = []
        for index in entry.problems:
            world, _ = import_movingai(entry.path, entry.scen, index, name=f"{stem}-{index:03d}")
            extra = {"scen_index": index, "scen_optimal_length": world.metadata.get("scen_optimal_length")}
            problems.append(_Problem(entry.family, world.name, world, extra, entry))
        return problems
    except (WorldError, SimError) as exc:
        raise SweepError(f"{entry.where}: {entry.kind} {entry.source!r}: {exc}") from None


def expand(spec: SweepSpec) -> list[RunTask]:
    """Every run of the sweep, in a fixed order (map, problem, robot grid, protocol, state,
    planner, seed), the references (``shortest``, ``optimal``) once per problem, state and
    protocol. Raises :class:`SweepError` for a map that cannot be loaded or crossed."""
    robots = [_robot_config(spec, name) for name in spec.robots]
    digests: dict[int, tuple[World, str]] = {}  # by id: each world hashed once (kept alive here)

    def digest(world: World) -> str:
        if id(world) not in digests:
            digests[id(world)] = (world, world_digest(world))
        return digests[id(world)][1]

    tasks: list[RunTask] = []
    names: dict[str, str] = {}
    for entry in spec.maps:
        # A ros map's cells are chosen for the robot it is imported for, so it is loaded per robot.
        per_robot = entry.kind == "ros" and robots
        loads = (
            [(robot, _load_problems(spec, entry, robot)) for robot in robots]
            if per_robot
            else [(None, _load_problems(spec, entry, None))]
        )
        for index in range(len(loads[0][1])):
            problem = loads[0][1][index]
            if names.setdefault(problem.name, entry.where) != entry.where:
                raise SweepError(
                    f"{entry.where}: a second problem named {problem.name!r} (the first is at {names[problem.name]}): give the map a 'name:'"
                )
            groups: dict[str, tuple[World, list[tuple[SimConfig, World]]]] = {}
            if not robots:
                plain = problem.world
                if spec.cell_size is not None and entry.kind != "ros":
                    plain = dataclasses.replace(plain, cell_size_m=float(spec.cell_size))
                groups[""] = (plain, [])
            for position, robot in enumerate(robots):
                drawn = loads[position][1][index].world if per_robot else problem.world
                try:
                    drive = drawn if entry.kind == "ros" else scaled(drawn, spec.cell_size, robot)
                    planned = robot_world(drive, robot)
                except SimError as exc:
                    raise SweepError(f"{entry.where}: {problem.name} for {robot.robot}: {exc}") from None
                group = groups.setdefault(digest(planned), (planned, []))
                group[1].append((robot, drive))
            for planned, drives in groups.values():
                for protocol in spec.protocols:
                    for state in spec.states:
                        config = planner_config(spec, protocol, state)
                        runs = [
                            (algo, spec.first_seed + i) for algo in spec.planners for i in range(spec.seeds)
                        ]
                        runs += [(algo, spec.first_seed) for algo in REFERENCES]
                        for algo, seed in runs:
                            drive_tuple = tuple(drives) if spec.simulate else ()
                            task = RunTask(
                                "",
                                len(tasks),
                                problem.family,
                                problem.name,
                                planned,
                                algo,
                                seed,
                                config,
                                drive_tuple,
                                problem.extra,
                                replan=dict(spec.replan) if spec.replan and drive_tuple else None,
                            )
                            defines = definition(task, digest)
                            tasks.append(dataclasses.replace(task, key=_key(defines), defines=defines))
    seen: dict[str, RunTask] = {}
    for task in tasks:
        if task.key in seen:
            raise SweepError(
                f"{spec.path}: runs {seen[task.key].position} and {task.position} are the same run ({task.label}): "
                "two protocols, maps or robots of the sweep make the same runs; give each once"
            )
        seen[task.key] = task
    return tasks
