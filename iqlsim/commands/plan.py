"""``iqlsim plan``: one planning run, written as ``plan.json`` and ``plan.png``."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from iqlsim.commands.common import (
    add_plan_options,
    add_quiet_option,
    add_robot_options,
    add_world_scale_option,
    planner_config_from_args,
    robot_and_world,
)
from iqlsim.errors import NoPlan
from iqlsim.options import seed
from iqlsim.planner.algorithms import ALL_ALGOS
from iqlsim.planner.config import REFERENCES, PlannerConfig
from iqlsim.sim.config import SimConfig

if TYPE_CHECKING:
    from iqlsim.planner.plan import PlanResult
    from iqlsim.planner.train import TrainProgress
    from iqlsim.worlds import World


def plan_image(world: World, result: PlanResult, planned_on: World | None = None):
    """The world as drawn, the path, and light where ``planned_on`` (the robot's configuration
    space) closes a free cell."""
    from iqlsim.worlds.render import render_world

    inflated = None if planned_on is None else planned_on.obstacles & ~world.obstacles
    return render_world(world, path=list(result.waypoints) or None, inflated=inflated)


def robot_record(world: World, robot: SimConfig) -> dict[str, Any]:
    """What ``plan.json`` records of the robot a plan was made for (``sim.fit``)."""
    space = world.metadata["configuration_space"]
    return {
        "name": robot.robot,
        "footprint_radius_m": round(robot.footprint_radius_m, 9),
        "clearance_margin_m": robot.clearance_margin_m,
        "clearance_needed_m": space["clearance_needed_m"],
        "inflated_cells": space["inflated_cells"],
    }


def plan_to_dir(
    world: World,
    algo: str,
    seed: int,
    config: PlannerConfig,
    out_dir: Path,
    progress: Callable[[TrainProgress], None] | None = None,
    robot: SimConfig | None = None,
) -> dict[str, Any]:
    """Plan and write ``out_dir/plan.json`` and ``out_dir/plan.png``; returns the plan dict.
    ``progress`` reports on the training (:func:`planner.plan.plan`). With ``robot`` the plan
    is made in that robot's configuration space (:func:`sim.fit.robot_world`, which refuses a
    world the robot cannot cross before anything is trained or written)."""
    from iqlsim.io import check_out_dir, dumps_json, encode_png, write_files_atomic
    from iqlsim.planner.plan import plan
    from iqlsim.sim.fit import robot_world

    planned_on = world if robot is None else robot_world(world, robot)
    out_dir = check_out_dir(out_dir)
    result = plan(planned_on, algo, seed, config, progress=progress)
    record = result.to_dict()
    if robot is not None:
        record["robot"] = robot_record(planned_on, robot)
    files = {
        "plan.png": encode_png(plan_image(world, result, planned_on)),
        "plan.json": dumps_json(record).encode(),
    }
    write_files_atomic(out_dir, files)  # one set: never a new plan.json beside an old plan.png
    return record


def describe(record: dict[str, Any]) -> str:
    from iqlsim.progress import percent, shortfall

    metrics = record["metrics"]
    head = (
        f"{record['algo']} on {record['world']} (seed {record['seed']}, {record['state']} states, "
        f"protocol {record.get('protocol', 'paper')}): "
    )
    robot = record.get("robot")
    if robot:
        closed = robot["inflated_cells"]
        head += f"for {robot['name']}, {robot['clearance_needed_m']:g} m from obstacles" + (
            f" ({closed} cells too tight for it closed); " if closed else "; "
        )
    oracle = record.get("oracle")
    if record["algo"] in REFERENCES:
        head += "exact Dijkstra reference; "
    elif record["config"].get("stop_rule") == "none" and oracle is not None:
        budget = f"its {record['episodes_trained']:,}-episode budget"
        tolerance = percent(oracle["tolerance"])
        if oracle["reached_optimal"]:
            head += (
                f"within {tolerance} of its own optimum from episode {oracle['episodes_to_optimal']:,} "
                f"({oracle['moves_to_optimal']:,} moves) to the end of {budget}; "
            )
        else:
            head += f"not within {tolerance} of its own optimum at the end of {budget}; "
    elif not record["converged"]:
        head += f"did not converge in {record['episodes_trained']} episodes; "
    else:
        head += f"converged at episode {record['episodes']} ({record['total_steps']} steps); "
    regret = record.get("regret")
    circles = bool(regret) and regret.get("optimum_reaches_goal") is False
    note = (
        "; the exact optimum of this reward does not go to the goal either (the discounted goal reward is "
        "worth less than the costs it saves by circling: raise --gamma or --goal-reward)"
        if circles
        else ""
    )
    if metrics is None:
        return head + "the greedy path does not reach the goal" + note
    text = head + (
        f"path {metrics['steps']} moves, length {metrics['length_cells']:.2f} cells, turns "
        f"{metrics['turns_45']} x 45, {metrics['turns_90']} x 90, {metrics['turns_135']} x 135, "
        f"{metrics['turns_180']} x 180 degrees, min clearance {metrics['min_clearance_cells']:.2f} cells"
    )
    if regret and regret.get("regret") is not None:
        verdict = "optimal" if regret["optimal"] else f"{shortfall(regret)} below it"
        reference = (
            "" if regret["markov"] else ", the (cell, heading) optimum: the reward is not Markov in the cell"
        )
        text += (
            f"; return {regret['path_return']:.2f} against its own optimum's {regret['optimum_return']:.2f} "
            f"({verdict}{reference})"
        )
    return text + note


def plan_with_progress(
    command: str,
    world: World,
    algo: str,
    seed: int,
    config: PlannerConfig,
    out_dir: Path,
    quiet: bool,
    robot: SimConfig | None = None,
) -> dict[str, Any]:
    """:func:`plan_to_dir`, showing the training's progress on stderr unless ``quiet``."""
    from iqlsim.progress import RunProgress

    with RunProgress(command, f"training {algo} on {world.name}", quiet=quiet) as progress:
        return plan_to_dir(world, algo, seed, config, out_dir, progress=progress, robot=robot)


def run(args: argparse.Namespace) -> int:
    from iqlsim.progress import warn_unconverged

    robot, world = robot_and_world(args, robot_optional=True)
    config = planner_config_from_args(args)
    record = plan_with_progress(
        "iqlsim plan", world, args.algo, args.seed, config, Path(args.out), args.quiet, robot=robot
    )
    print(describe(record))
    print(f"wrote {Path(args.out) / 'plan.json'} and plan.png")
    check_plan_found(record)
    warn_unconverged("iqlsim plan", record)
    return 0


def check_plan_found(record: dict[str, Any]) -> None:
    """Raise :class:`NoPlan` (exit 4) when a learner's greedy path does not reach the goal."""
    from iqlsim.progress import no_plan_hint

    if not record["waypoints"]:
        raise NoPlan(no_plan_hint(record))


def register(subparsers) -> None:
    parser = subparsers.add_parser("plan", help="plan a path on a world with one algorithm")
    parser.add_argument("--world", required=True, help="a world file, or the name of a bundled world")
    parser.add_argument("--algo", required=True, choices=ALL_ALGOS, help="the planner")
    parser.add_argument("--seed", type=seed, default=0, help="the run's random seed, >= 0 (default: 0)")
    parser.add_argument("--out", required=True, help="output directory for plan.json and plan.png")
    add_world_scale_option(parser)
    add_robot_options(parser)
    add_quiet_option(parser)
    add_plan_options(parser)
    parser.set_defaults(func=run)
