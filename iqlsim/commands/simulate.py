"""``iqlsim simulate`` (drive a plan in pybullet) and ``iqlsim run`` (plan, then simulate).

Everything that can be wrong with the request (the world, the plan file, an option) is checked
before the physics runs, and every output is built in memory or in a temporary file before the
first one is written, so an error leaves no half-written output behind.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from iqlsim.commands.common import (
    add_plan_options,
    add_quiet_option,
    add_world_scale_option,
    planner_config_from_args,
    robot_and_world,
)
from iqlsim.errors import UsageError
from iqlsim.options import add_options, seed
from iqlsim.sim.config import SimConfig
from iqlsim.sim.robots import resolve_robot

if TYPE_CHECKING:
    from iqlsim.sim.path_file import DrivenPath
    from iqlsim.sim.plan_file import Plan
    from iqlsim.worlds import World

OUTPUT_FILES = (
    "sim.json",
    "trace.csv",
    "snapshot_top.png",
    "snapshot_perspective.png",
    "torque.png",
    "torque.svg",
    "clearance.png",
    "clearance.svg",
)
VIDEO_FILE = "video.mp4"
#: A run with sensing (``run --replan none|replan``) also writes these: every scan's ranges
#: (scans.npy: a row a scan, its time then its ranges) and the replans' planning wall times
#: (timing.json: the one output that depends on the machine, kept out of sim.json).
SENSING_FILES = ("scans.npy", "timing.json")
EXIT_ROBOT_FAILED = 3
"""Exit code of ``simulate`` and ``run`` when the robot did not reach the goal (a collision or
the time limit); the outputs are written all the same. ``--allow-failure`` exits 0 instead."""


def _add_bag(parser) -> None:
    parser.add_argument(
        "--bag",
        action="store_true",
        help="also write the run as a rosbag2 for RViz and Foxglove: bag/metadata.yaml and bag/bag.mcap "
        "(as 'iqlsim bag' writes it; needs the optional 'ros' extra, docs/ros.md)",
    )


def _add_allow_failure(parser) -> None:
    parser.add_argument(
        "--allow-failure",
        action="store_true",
        help=f"exit 0 when the robot does not reach the goal (default: exit {EXIT_ROBOT_FAILED}, the outputs "
        "written all the same)",
    )


def _exit_code(document: dict, args: argparse.Namespace) -> int:
    if document["reached_goal"] or args.allow_failure:
        return 0
    print(
        f"iqlsim {args.command}: the robot did not reach the goal ({document['failure']}): exit "
        f"{EXIT_ROBOT_FAILED} ('--allow-failure' exits 0)",
        file=sys.stderr,
    )
    return EXIT_ROBOT_FAILED


def register(subparsers) -> None:
    simulate = subparsers.add_parser(
        "simulate",
        help="drive a plan with a differential-drive robot in pybullet; measure torque and clearance",
        description="Drive DIR/plan.json with the PD follower in pybullet (headless) and write sim.json, "
        "trace.csv, snapshots and plots to --out.",
    )
    simulate.add_argument(
        "--world",
        help="world file or bundled world name the plan was made on (default with --plan: the world and cell "
        "size plan.json records)",
    )
    drive = simulate.add_mutually_exclusive_group(required=True)
    drive.add_argument("--plan", type=Path, help="the plan.json written by 'iqlsim plan'")
    drive.add_argument(
        "--path",
        type=Path,
        help="a path from any planner: a CSV of x,y in metres (header optional; a frame_id column is checked) or a "
        "nav_msgs/Path YAML ('path export --format nav_path' or as 'ros2 topic echo' prints it), in the world's "
        "frame (docs/simulation.md)",
    )
    simulate.add_argument(
        "--out", required=True, type=Path, help="folder for sim.json, trace.csv and the pictures"
    )
    simulate.add_argument("--video", action="store_true", help=f"also write {VIDEO_FILE} (top view, slower)")
    _add_bag(simulate)
    add_quiet_option(simulate)
    _add_allow_failure(simulate)
    add_world_scale_option(simulate)
    add_options(simulate, SimConfig)
    simulate.set_defaults(func=run_simulate)

    run = subparsers.add_parser(
        "run",
        help="plan, then simulate, in one command",
        description="Plan on --world with --algo and --seed (as 'iqlsim plan'), then drive the plan in pybullet "
        "(as 'iqlsim simulate'); everything goes to --out.",
    )
    run.add_argument("--world", required=True, help="world file or bundled world name")
    run.add_argument(
        "--algo",
        required=True,
        help="planner: cql, sarsa, nnql, iql, an ablation variant (cql+eq3, ...: docs/planner.md), shortest or "
        "optimal",
    )
    run.add_argument(
        "--seed", type=seed, default=0, help="seed of the planner's random generator, >= 0 (default: 0)"
    )
    run.add_argument(
        "--out", required=True, type=Path, help="folder for plan.json, sim.json and the pictures"
    )
    run.add_argument("--video", action="store_true", help=f"also write {VIDEO_FILE} (top view, slower)")
    _add_bag(run)
    add_quiet_option(run)
    _add_allow_failure(run)
    add_world_scale_option(run)
    add_plan_options(run)
    add_options(run, SimConfig)
    from iqlsim.sim.replan_config import ReplanConfig

    add_options(run, ReplanConfig)
    run.set_defaults(func=run_plan_and_simulate)


def simulate_to_dir(
    world: World,
    plan: Plan | DrivenPath,
    config: SimConfig,
    out_dir: Path,
    video: bool = False,
    command: str = "iqlsim simulate",
    quiet: bool = False,
    bag: bool = False,
    sensing=None,
) -> dict:
    """Run the physics on a checked plan and write every output to ``out_dir``; returns sim.json's
    dict. Progress (the simulated seconds driven, the video's frames) goes to stderr unless
    ``quiet``: a bar on a terminal, a line every few seconds otherwise. ``sensing`` (a
    :class:`sim.replan.Sensing`) puts the LiDAR, belief and replanner in the run: sim.json gains
    its ``sensing`` object and the :data:`SENSING_FILES` are written too."""
    from iqlsim.io import (
        check_outputs,
        dumps_json,
        encode_figure,
        encode_png,
        figure_files,
        write_files_atomic,
    )
    from iqlsim.progress import CountProgress
    from iqlsim.sim.path_file import DrivenPath
    from iqlsim.sim.render import clearance_figure, encode_video, snapshots, torque_figure
    from iqlsim.sim.runner import simulate
    from iqlsim.worlds.frames import world_frame
    from iqlsim.worlds.world import portable_source

    check_outputs(
        out_dir, (*OUTPUT_FILES, *((VIDEO_FILE,) if video else ()), *(SENSING_FILES if sensing else ()))
    )  # before the work, not after it
    if bag:
        from iqlsim.commands.bag import check_run_bag

        check_run_bag(out_dir)
    with CountProgress(command, "driving in pybullet", None, "s simulated", quiet) as driving:
        run = simulate(
            world,
            plan.waypoints_m,
            config,
            on_time=lambda seconds: driving.set(int(seconds)),
            sensing=sensing,
        )
    frame = world_frame(world)  # what the outputs' coordinates are measured in
    document = {
        **run.result.to_dict(),
        "world": {"name": world.name, "file": portable_source(world.source)},
        ("path" if isinstance(plan, DrivenPath) else "plan"): plan.provenance(),
        "config": config.to_dict(),
        "frame": frame.to_dict(),
    }
    if isinstance(plan, DrivenPath):  # a path is metres: the cells it drove on (--cell-size) are not in it
        document["path"]["cell_size_m"] = world.cell_size_m
    if sensing is not None:
        document["sensing"] = sensing.document()
    # Everything is made in memory first: a failure while rendering writes nothing.
    caption = snapshot_caption(world, plan, config, document)
    marks = {} if sensing is None else sensing.marks()
    images = snapshots(
        world,
        config,
        plan.waypoints_m,
        run.trace,
        caption,
        **marks,
        **({} if sensing is None else {"scan_hits": sensing.last_hits}),
    )
    encoded = {
        "sim.json": dumps_json(document).encode("utf-8"),
        "trace.csv": run.trace.to_csv(frame).encode("utf-8"),
        "snapshot_top.png": encode_png(images["top"]),
        "snapshot_perspective.png": encode_png(images["perspective"]),
    }
    if sensing is not None:
        encoded.update(sensing_files(sensing))
    figures = {
        "torque.png": torque_figure(run.trace, config, caption[:2]),  # the world, the planner, the robot
        "clearance.png": clearance_figure(run.trace, config, caption[:2]),
    }
    if bag:  # made from trace.csv's own text, so that 'iqlsim bag' on this folder gives the same bytes
        import json

        from iqlsim.commands.bag import bag_files, bag_run, bag_sensing
        from iqlsim.sim.bag import parse_trace_csv

        trace = parse_trace_csv(encoded["trace.csv"].decode("utf-8"), str(out_dir / "trace.csv"))
        # sim.json and scans.npy as they are about to be written, as 'iqlsim bag' would read them.
        written = json.loads(encoded["sim.json"])
        scans = bag_sensing(written, encoded.get("scans.npy"), out_dir, trace)
        encoded.update(bag_files(bag_run(world, frame, plan.waypoints_m, config, trace, sensing=scans)))
    if video:
        with CountProgress(command, f"drawing {VIDEO_FILE}", None, "frames", quiet) as frames:
            encoded[VIDEO_FILE] = encode_video(
                world,
                config,
                plan.waypoints_m,
                run.trace,
                frames.set,
                **marks,
                **({} if sensing is None else {"scan_hits_at": sensing.hits_at}),
            )
    for name, figure in figures.items():
        encoded.update(figure_files(name, encode_figure(figure)))
    # One set: a late failure (a full disk) never leaves a new sim.json beside an old trace.csv.
    write_files_atomic(out_dir, encoded)
    if sensing is None:
        # A run without sensing leaves no scans or timings of an earlier run beside its sim.json.
        for name in SENSING_FILES:
            stale = out_dir / name
            if stale.is_file() and not stale.is_symlink():
                stale.unlink()
    if bag or (out_dir / "bag").is_dir():
        from iqlsim.commands.bag import settle_run_bag

        settle_run_bag(out_dir, bag, command)  # no old storage left in bag/, or a word on an old bag
    return document


def sensing_files(sensing) -> dict[str, bytes]:
    """scans.npy and timing.json of a run with sensing (:data:`SENSING_FILES`)."""
    import io

    import numpy as np

    from iqlsim.io import dumps_json

    beams = sensing.lidar_config.beams
    table = np.empty((len(sensing.scan_times), 1 + beams))
    if len(table):
        table[:, 0] = sensing.scan_times
        table[:, 1:] = np.vstack(sensing.scan_ranges)
    buffer = io.BytesIO()
    np.save(buffer, table, allow_pickle=False)
    timing = {
        "what": "each replan's planning wall time on this machine (ms), in sim.json's sensing.replans order "
        "for those that planned; the one output of a run that depends on the machine",
        "replan_wall_ms": sensing.wall_ms,
    }
    return {"scans.npy": buffer.getvalue(), "timing.json": dumps_json(timing).encode("utf-8")}


def snapshot_caption(world: World, plan: Plan | DrivenPath, config: SimConfig, document: dict) -> list[str]:
    """What a snapshot of this run says above the picture: the world, whose path (the planner,
    its seed unless it is an exact reference, and its state model; or the path file), the robot,
    and how the run ended."""
    from iqlsim.planner.algorithms import algo_label
    from iqlsim.planner.config import REFERENCES
    from iqlsim.sim.path_file import DrivenPath
    from iqlsim.sim.render import outcome_text
    from iqlsim.sim.robots import RobotError

    if isinstance(plan, DrivenPath):
        who = f"path {Path(plan.source).name} ({plan.fmt}, {len(plan.waypoints_m)} poses)"
    else:
        label = algo_label(plan.algo)
        seeded = " (exact reference)" if plan.algo in REFERENCES else f", seed {plan.seed}"
        who = f"{label}{seeded}, {plan.state} states"
    try:
        robot = f"robot {config.robot}: {resolve_robot(config.robot).title}"
    except RobotError:
        robot = f"robot {config.robot}"
    return [
        f"{world.name}: {who}",
        robot,
        f"{outcome_text(document)}; torque RMS {document['torque_rms_nm']['total']:.4f} N m, "
        f"min clearance {document['min_clearance_m']:.3f} m",
    ]


def _summary(document: dict, out_dir: Path) -> str:
    if document["reached_goal"]:
        outcome = f"reached the goal in {document['time_s']:.1f} s"
    else:
        outcome = f"did not reach the goal ({document['failure']} after {document['time_s']:.1f} s)"
    return (
        f"{outcome}; torque RMS {document['torque_rms_nm']['total']:.4f} N m (peak "
        f"{document['torque_limit_used']['total']:.0%} of the motor limit, "
        f"{document['time_at_torque_limit_s']:.1f} s at it), energy "
        f"{document['energy_j']['total']:.3f} J, min clearance {document['min_clearance_m']:.3f} m, "
        f"collisions {document['collisions']}{_moving_summary(document)} -> {out_dir / 'sim.json'}"
    )


def _moving_summary(document: dict) -> str:
    """The moving bodies' figures for the summary line, '' in a world without them."""
    if "collisions_moving" not in document:
        return ""
    nearest = document.get("min_clearance_moving_m")
    shown = "none present" if nearest is None else f"min clearance {nearest:.3f} m"
    return (
        f"; moving bodies: {shown}, collisions {document['collisions_moving']} "
        f"({document['collisions_moving_robot_fault']} the robot's fault)"
    )


def _plan_record(path: Path, strict: bool) -> dict:
    """plan.json as a dict, for what it records of its world and robot (``read_plan`` checks it
    as a plan later, and says what is wrong with a bad one: not ``strict``, a bad file is {});
    ``strict`` (the world comes from it) makes a file that cannot be read or parsed one line."""
    if not strict:
        try:
            return _plan_record(path, strict=True)
        except UsageError:
            return {}
    from iqlsim.sim.plan_file import MAX_PLAN_BYTES
    from iqlsim.worlds.inputs import InputError, load_json, read_bytes

    try:
        raw = read_bytes(path, "plan", MAX_PLAN_BYTES, missing="write one with 'iqlsim plan --out DIR'")
    except InputError as exc:
        raise UsageError(f"--plan {exc}") from None
    try:
        data = load_json(raw, str(path), "plan", "give the plan.json 'iqlsim plan' wrote")
    except InputError as exc:
        what = "not JSON" if exc.message.startswith("not valid JSON") else exc.message
        raise UsageError(f"--plan {exc.where}: not a plan.json ({what}): {exc.fix}") from None
    return data if isinstance(data, dict) else {}


def _world_from_plan(args: argparse.Namespace, record: dict) -> None:
    """``--world`` (and ``--cell-size``) from what plan.json records, when not given."""
    if args.path is not None:
        raise UsageError("--path is a path in some world's frame: give --world (the world it was planned on)")
    from iqlsim.sim.fit import is_metric
    from iqlsim.worlds import bundled_world_names, resolve_world

    world_file, cell_size = record.get("world_file"), record.get("cell_size_m")
    if not isinstance(world_file, str) or not world_file:
        raise UsageError(f"--plan {args.plan}: the plan does not record its world file: give --world")
    name = Path(world_file).stem
    bundled = (
        world_file.startswith("worlds/") and not Path(world_file).exists() and name in bundled_world_names()
    )
    args.world = name if bundled else world_file
    if args.cell_size is None and isinstance(cell_size, (int, float)) and not isinstance(cell_size, bool):
        world = resolve_world(args.world)
        if cell_size != world.cell_size_m and not is_metric(world):
            args.cell_size = float(cell_size)  # the plan was made on the world scaled (--cell-size)


def _robot_from_plan(args: argparse.Namespace, record: dict) -> None:
    """``--robot`` from the robot plan.json was made for, when not given and it is a bundled one."""
    from iqlsim.sim.robots import robot_names

    robot = record.get("robot")
    name = robot.get("name") if isinstance(robot, dict) else None
    if isinstance(name, str) and name in robot_names():
        args.robot = name


def run_simulate(args: argparse.Namespace) -> int:
    if args.world is None and args.path is not None:
        raise UsageError("--path is a path in some world's frame: give --world (the world it was planned on)")
    record = (
        _plan_record(args.plan, strict=args.world is None)
        if args.plan is not None and (args.robot is None or args.world is None)
        else {}
    )
    if args.plan is not None and args.robot is None:
        _robot_from_plan(args, record)
    if args.world is None:
        _world_from_plan(args, record)
    from iqlsim.io import check_out_dir
    from iqlsim.sim.fit import check_plan_fits
    from iqlsim.sim.path_file import read_path
    from iqlsim.sim.plan_file import read_plan
    from iqlsim.sim.runner import check_path_length, check_waypoint_count

    config, world = robot_and_world(args)
    config.check_world(world)
    if args.path is not None:  # metres at its planner's spacing: bounded by its length
        plan = read_path(args.path, world)
        check_path_length(world, plan.waypoints_m, str(args.path))
    else:
        plan = read_plan(args.plan, world)
        check_waypoint_count(world, len(plan.waypoints), str(args.plan), plan.state)
        check_plan_fits(world, config, plan.waypoints, str(args.plan))
    check_out_dir(args.out)
    document = simulate_to_dir(
        world, plan, config, args.out, video=args.video, quiet=args.quiet, bag=args.bag
    )
    print(_summary(document, args.out))
    return _exit_code(document, args)


def run_plan_and_simulate(args: argparse.Namespace) -> int:
    from iqlsim.commands.plan import check_plan_found, describe, plan_with_progress
    from iqlsim.io import check_out_dir, check_outputs
    from iqlsim.progress import warn_unconverged
    from iqlsim.sim.plan_file import read_plan

    # Every option is checked before planning starts, so a bad one costs no training time.
    config, world = robot_and_world(args)
    config.check_world(world)
    planner_config = planner_config_from_args(args)
    replan_config = replan_config_from_args(args)
    check_out_dir(args.out)
    # A pipe or a folder at any output is refused now: a late refusal would leave a new plan
    # beside the old run's sim.json.
    check_outputs(
        args.out,
        (
            "plan.png",
            "plan.json",
            *OUTPUT_FILES,
            *((VIDEO_FILE,) if args.video else ()),
            *(SENSING_FILES if replan_config.sensing else ()),
        ),
    )
    if args.bag:  # before the training, not after it
        from iqlsim.commands.bag import check_run_bag

        check_run_bag(args.out)
    record = plan_with_progress(
        "iqlsim run", world, args.algo, args.seed, planner_config, args.out, args.quiet, robot=config
    )
    print(describe(record))
    check_plan_found(record)  # nothing to drive: exit 4, plan.json written and marked
    plan = read_plan(args.out / "plan.json", world)
    sensing = None
    if replan_config.sensing:
        sensing = _sensing(world, config, replan_config, args, planner_config, plan)
    document = simulate_to_dir(
        world, plan, config, args.out, args.video, "iqlsim run", args.quiet, args.bag, sensing=sensing
    )
    print(_summary(document, args.out))
    warn_unconverged("iqlsim run", record)
    return _exit_code(document, args)


def replan_config_from_args(args: argparse.Namespace):
    """The command's ReplanConfig (``--replan`` and its options), checked: a bad one is one line."""
    from iqlsim.options import from_args
    from iqlsim.sim.replan_config import ReplanConfig, ReplanError

    try:
        return from_args(ReplanConfig, args).validate()
    except ReplanError as exc:
        raise UsageError(str(exc)) from None


def _sensing(world, config, replan_config, args, planner_config, plan):
    """The run's :class:`sim.replan.Sensing`; with ``--replan replan`` its planner, holding the
    first plan: a learner trains it again, as plan.json was made, to keep its Q-table (the same
    path, checked)."""
    from iqlsim.replan import online_planner
    from iqlsim.sim.fit import robot_world
    from iqlsim.sim.replan import Sensing

    planner = None
    if replan_config.replan == "replan":
        planner = online_planner(
            args.algo, args.seed, planner_config, replan_config.replan_episodes, replan_config.replan_epsilon
        )
        first = planner.plan(robot_world(world, config))
        if tuple(map(tuple, plan.waypoints)) != tuple(first.cells or ()):
            raise RuntimeError(
                f"the replanner's first plan differs from plan.json's ({args.algo}, seed {args.seed})"
            )
    return Sensing(world, config, replan_config, planner)
