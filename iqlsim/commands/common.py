"""What the commands that plan and drive share: the planner's, robot's and world-scale options
and the configurations they give. Only configuration modules are imported here, so that building
the parser (``iqlsim --help``) loads no numerics: no numpy, numba, pybullet or matplotlib
(``tests/test_startup.py``)."""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import TYPE_CHECKING

from iqlsim.errors import UsageError
from iqlsim.options import InRange, add_options, from_args
from iqlsim.planner.config import REFERENCES, PlannerConfig
from iqlsim.planner.protocols import protocol_config, protocol_label
from iqlsim.sim.config import FIT, SimConfig
from iqlsim.sim.robots import DEFAULT_ROBOT, resolve_robot, robot_names
from iqlsim.worlds.inputs import shown
from iqlsim.worlds.limits import CELL_SIZE_RANGE_M

if TYPE_CHECKING:
    from iqlsim.worlds import World


def add_plan_options(parser: argparse.ArgumentParser, exclude: tuple[str, ...] = ()) -> None:
    """The planner's configuration options (every PlannerConfig field but ``exclude``)."""
    add_options(parser, PlannerConfig, exclude=exclude)


def planner_config_from_args(
    args: argparse.Namespace, exclude: tuple[str, ...] = (), protocol: str | None = None
) -> PlannerConfig:
    """The configuration the options give: the protocol's preset (``--protocol``, or ``protocol``
    when the command chooses it), then every option given explicitly on top."""
    spec = protocol or getattr(args, "protocol", None) or PlannerConfig().protocol
    base = protocol_config(spec)
    config = from_args(PlannerConfig, args, base=base, exclude=(*exclude, "protocol")).validate()
    return dataclasses.replace(config, protocol=protocol_label(spec, config))


def add_quiet_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="show no progress on stderr (training, driving, drawing: otherwise a bar on a terminal, a line every few seconds "
        "elsewhere; the outputs are the same either way)",
    )


def sim_config_from_args(args: argparse.Namespace, world: World | None = None) -> SimConfig:
    """The SimConfig the options ask for: the robot (``--robot``, else the one ``world`` was
    imported for, else the default; sim/robots.py), with every option given on the command
    line over it; checked."""
    robot = resolve_robot(getattr(args, "robot", None) or world_robot(world) or DEFAULT_ROBOT)
    config = from_args(SimConfig, args, base=robot.config(), exclude=("robot",))
    return config.validate()


def world_robot(world: World | None) -> str | None:
    """The robot ``world import --robot`` made ``world`` for (its ``metadata.imported_for``)."""
    name = (world.metadata or {}).get("imported_for") if world is not None else None
    return name if isinstance(name, str) else None


def cell_size_arg(text: str) -> float | str:
    if text == FIT:
        return FIT
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected metres (a number > 0) or '{FIT}', got {shown(text)}"
        ) from None
    low, high = CELL_SIZE_RANGE_M  # what a world file may say (a millimetre to a kilometre)
    if not (math.isfinite(value) and low <= value <= high):
        raise argparse.ArgumentTypeError(
            f"a cell size must be {low:g} to {high:g} m (or '{FIT}'), got {shown(text)}"
        )
    return value


def add_world_scale_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--cell-size",
        type=cell_size_arg,
        metavar="M|fit",
        help="metres a cell of a native world, over its file's cell_size; 'fit': enlarged just enough for the "
        "robot to use every free cell (an imported ROS map or image keeps its cells: import it again "
        "with --robot)",
    )


def add_robot_options(parser: argparse.ArgumentParser) -> None:
    """``--robot`` and ``--clearance-margin-m`` alone, for commands that plan but do not drive."""
    group = parser.add_argument_group(
        "robot", "the robot the plan is for: plans keep its size from obstacles"
    )
    group.add_argument(
        "--robot",
        metavar="NAME|FILE",
        help=f"a bundled robot ({', '.join(robot_names())}) or a robot file: the plan keeps its size from "
        "obstacles (default: the robot the world was imported for, else none: the grid as drawn)",
    )
    group.add_argument(
        "--clearance-margin-m",
        type=float,
        action=InRange,
        bound=SimConfig.field_range("clearance_margin_m"),  # the range SimConfig declares
        metavar="X",
        help="room left for tracking error beyond the robot's footprint (m; default: the robot's)",
    )


def robot_and_world(args: argparse.Namespace, robot_optional: bool = False) -> tuple[SimConfig | None, World]:
    """The robot the options ask for, and ``--world`` at the ``--cell-size`` asked for.

    With ``robot_optional`` (``plan``), no robot unless one is asked for (``--robot``,
    ``--clearance-margin-m``) or the world was imported for one: the grid as drawn.
    """
    from iqlsim.sim.fit import scaled
    from iqlsim.worlds import resolve_world

    world = resolve_world(args.world)
    asked = getattr(args, "robot", None) or getattr(args, "clearance_margin_m", None) is not None
    if robot_optional and not asked and world_robot(world) is None:
        if getattr(args, "cell_size", None) == FIT:
            raise UsageError("--cell-size fit scales the world for a robot: add --robot NAME")
        return None, scaled(world, getattr(args, "cell_size", None), SimConfig())
    config = sim_config_from_args(args, world)
    say_static_drive(f"iqlsim {getattr(args, 'command', '')}".strip(), world)
    sized = scaled(world, getattr(args, "cell_size", None), config)
    if getattr(args, "cell_size", None) == FIT:
        say_fitted(f"iqlsim {getattr(args, 'command', '')}".strip(), world, sized, config.robot)
    return config, sized


#: The kinds of ``world.dynamics.bodies`` the physics places and moves (sim.scene.MovingBodies):
#: every kind worlds/dynamics.py makes today (walkers are ``moving`` bodies).
SIMULATED_BODY_KINDS = frozenset({"moving", "unknown"})


def say_static_drive(command: str, world: World) -> None:
    """On stderr, that some of a world's moving or unknown obstacles (worlds/dynamics.py) are not
    in the physics: the robot drives without them, and its figures say nothing about them.
    Silent when the physics simulates them all (every kind it knows today does)."""
    import sys

    missing = [body for body in world.dynamics.bodies if body.kind not in SIMULATED_BODY_KINDS]
    if not missing:
        return
    count = len(missing)
    print(
        f"{command}: {world.name} has {count} obstacle{'s' * (count != 1)} the simulator does not place or move "
        "yet, so the robot drives without them and its figures leave them out (docs/worlds.md, 'Moving obstacles')",
        file=sys.stderr,
    )


def say_fitted(command: str, world: World, sized: World, robot: str) -> None:
    """What ``--cell-size fit`` chose, on stderr: the user asked for a size without naming it."""
    import sys

    change = "its own" if sized.cell_size_m == world.cell_size_m else f"from {world.cell_size_m:g} m"
    print(
        f"{command}: --cell-size fit: {world.name} at {sized.cell_size_m:g} m a cell for {robot} ({change})",
        file=sys.stderr,
    )


def runs_counted(runs: list[dict]) -> str:
    """How many runs a results set holds, as compare and report both say it: the learners' runs,
    then the exact references' paths (``40 learner runs and 4 reference paths``)."""
    references = sum(run["algo"] in REFERENCES for run in runs)
    learners = len(runs) - references
    text = f"{learners} learner run{'' if learners == 1 else 's'}"
    if references:
        text += f" and {references} reference path{'' if references == 1 else 's'}"
    return text
