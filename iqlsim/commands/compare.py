"""``iqlsim compare``: every planner on every world, many seeds, the paper's Table 1 as a report."""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import os
import shlex
import sys
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING

from iqlsim.commands.common import (
    add_plan_options,
    add_quiet_option,
    add_world_scale_option,
    planner_config_from_args,
    runs_counted,
    say_fitted,
    say_static_drive,
    world_robot,
)
from iqlsim.core.bounds import Bound
from iqlsim.errors import UsageError
from iqlsim.options import InRange, add_options, from_args, seed
from iqlsim.planner.algorithms import LEARNERS
from iqlsim.planner.config import ALGORITHMS, REFERENCES, STATE_MODELS, ConfigError
from iqlsim.planner.protocols import PROTOCOLS, parse_protocol
from iqlsim.sim.config import FIT, SimConfig
from iqlsim.sim.robots import DEFAULT_ROBOT, RobotError, resolve_robot

if TYPE_CHECKING:
    from iqlsim.worlds import World

DEFAULT_WORLDS = ("two_walls", "mixed_obstacles")
LEARNING_CURVES_FILE = "learning_curves.png"
MAX_JOBS = 256
"""More worker processes than this is a typo; fewer runs than workers start only as many."""
JOBS = Bound(1, MAX_JOBS, "more is a typo; fewer runs than workers start only as many", whole=True)
RUNS = Bound(1, 10_000, "seeds per planner and world; each run's curve is kept in results.json", whole=True)


class _Once(argparse.Action):
    """An option that may be given once: a second ``--algos`` would silently replace the first."""

    def __call__(self, parser, namespace, values, option_string=None):
        if getattr(namespace, f"_{self.dest}_given", False):
            parser.error(
                f"{option_string} is given twice: give one list (comma-separated, or space-separated worlds)"
            )
        setattr(namespace, f"_{self.dest}_given", True)
        setattr(namespace, self.dest, values)


def world_specs(values: list[str]) -> list[str]:
    """``--world`` items: space-separated, comma-separated, or both (as ``--algos`` takes them)."""
    return [item.strip() for value in values for item in value.split(",") if item.strip()]


def _split(text: str, option: str, allowed: tuple[str, ...], check=None) -> list[str]:
    """A comma-separated option's items: none empty or twice, each one of ``allowed`` (or, with
    ``check``, accepted by it: it raises ConfigError naming the fix)."""
    items = [item.strip() for item in text.split(",") if item.strip()]
    if not items:
        raise UsageError(f"{option} is empty: give a comma-separated list from {', '.join(allowed)}")
    for item in items:
        if check is None and item not in allowed:
            raise UsageError(f"{option}: unknown {item!r}; choose from {', '.join(allowed)}")
        if check is not None:
            try:
                check(item)
            except (ConfigError, RobotError) as error:
                raise UsageError(f"{option}: {error}") from None
    if len(set(items)) != len(items):
        raise UsageError(f"{option} names an item twice: {text}")
    return items


def run(args: argparse.Namespace) -> int:
    from iqlsim.io import check_out_dir
    from iqlsim.planner.plan import PlanRequest, plan_many
    from iqlsim.progress import BatchProgress

    out = check_report_outputs(check_out_dir(args.out))  # before any training
    algos = _split(args.algos, "--algos", LEARNERS)
    states = _split(args.state, "--state", STATE_MODELS)
    from iqlsim.worlds import resolve_world

    worlds = [resolve_world(spec) for spec in world_specs(args.world)]
    names = [w.name for w in worlds]
    if len(set(names)) != len(names):
        raise UsageError(
            f"--world names two worlds called the same ({', '.join(names)}): give each world once"
        )
    protocols = _split(args.protocols, "--protocols", tuple(PROTOCOLS), check=parse_protocol)
    bases = {p: planner_config_from_args(args, exclude=("state",), protocol=p) for p in protocols}
    # What each protocol is recorded as (its name, plus any of its options given explicitly).
    labels = [bases[p].protocol for p in protocols]
    robots = _robots(args, worlds)  # checked now, before any training time is spent
    from iqlsim.commands.simulate import replan_config_from_args

    args.replan_config = replan_config_from_args(args)
    if args.replan_config.sensing and not robots:
        raise UsageError("--replan drives the plans with a LiDAR: add --simulate (and --robots)")
    if robots:
        for world in worlds:
            say_static_drive("iqlsim compare", world)
    paths = _paths(args, worlds)
    planning = worlds if not robots else [robots[0].planned_on[w.name] for w in worlds]
    requests = []
    for protocol, state in [(p, s) for p in protocols for s in states]:
        config = dataclasses.replace(bases[protocol], state=state).validate()
        for world in planning:
            for algo in [*algos, *REFERENCES]:
                seeds = [args.seed] if algo in REFERENCES else range(args.seed, args.seed + args.runs)
                requests += [PlanRequest(world, algo, seed, config) for seed in seeds]
    learners = [r for r in requests if r.algo not in REFERENCES]
    n_learners = len(learners)

    def describe_run(index: int) -> str:
        request = learners[index]
        config = request.config
        return (
            f"{request.algo} seed {request.seed} on {request.world.name} ({config.state}, {config.protocol})"
        )

    with BatchProgress("iqlsim compare", n_learners, describe_run, quiet=args.quiet) as progress:
        # Runs in worker processes report only when done (on_run_done); here also while they train.
        results = plan_many(
            requests, on_run_done=progress.run_done, jobs=args.jobs, progress=progress.progress
        )
    runs = [result.to_dict() for result in results]
    pictures: dict[str, object] = {}
    sections: list[str] = []
    if robots:
        sections, pictures = _simulate(runs, worlds, states, algos, labels, robots, paths, args)

    command = "iqlsim " + " ".join(shlex.quote(a) for a in args.argv)
    world_pairs = [(w.name, w.description) for w in worlds]
    entries = [r.entry for r in robots]
    write_report_files(
        out, runs, world_pairs, states, algos, labels, command, sections, pictures, entries, paths
    )
    simulated = f" driven by {len(robots)} robot(s)," if robots else ""
    print(
        f"wrote {out / 'report.md'}, results.json, results.csv and figures ({runs_counted(runs)},{simulated} "
        f"{len(pictures)} snapshots)"
    )
    warn_unconverged_runs(runs)
    return _warn_lost_physics(runs, robots)


def _warn_lost_physics(runs: list[dict], robots: list) -> int:
    """One line on stderr per robot that lost runs' physics with their worker process (the
    report names them and leaves them out); exit code EXIT_WORKER_LOST if any, else 0."""
    from iqlsim.core.workers import EXIT_WORKER_LOST
    from iqlsim.physics import describe_runs, for_robot, lost_runs

    code = 0
    for robot in robots:
        lost = lost_runs(for_robot(runs, robot.config.robot))
        if lost:
            print(
                f"iqlsim compare: the physics of {len(lost)} run(s) was lost with {robot.config.robot}'s worker "
                f"process (killed, out of memory or crashed, each time it was driven): {describe_runs(lost)}; "
                f"the report leaves them out: exit {EXIT_WORKER_LOST}",
                file=sys.stderr,
            )
            code = EXIT_WORKER_LOST
    return code


def warn_unconverged_runs(runs: list[dict], stream=None) -> None:
    """One line on stderr per learner, protocol and reason of the runs that stopped unconverged:
    how many, and the option that would help (:func:`iqlsim.progress.unconverged_reason`)."""
    from iqlsim.progress import batch_hint, unconverged_reason

    stream = sys.stderr if stream is None else stream
    totals = Counter((r["algo"], r["protocol"]) for r in runs if r["algo"] not in REFERENCES)
    groups = Counter((r["algo"], r["protocol"], unconverged_reason(r)) for r in runs)
    for (algo, protocol, reason), count in groups.items():
        if reason is not None:
            what = "reach their own optimum" if reason == "short" else "converge"
            print(
                f"iqlsim compare: {count} of {totals[(algo, protocol)]} {algo} runs under {protocol} did not "
                f"{what}; {batch_hint(reason, algo)}",
                file=stream,
            )


def check_report_outputs(out: Path) -> Path:
    """``out``, once none of the files a report writes whatever its runs hold (the regret
    figures too: they are drawn whenever a learner's optimum is known) is a pipe, a folder or a
    device: refused before the work, not after it. The snapshots are refused by the final write
    with the same line, and then nothing is written."""
    from iqlsim.io import check_outputs, figure_svg_path
    from iqlsim.report import FIGURE_5A_FILE, FIGURE_5B_FILE, REGRET_FIGURE, REGRET_MOVES_FIGURE

    figures = (LEARNING_CURVES_FILE, FIGURE_5A_FILE, FIGURE_5B_FILE, REGRET_FIGURE, REGRET_MOVES_FIGURE)
    svgs = (figure_svg_path(f).name for f in figures)
    check_outputs(out, ("results.json", "results.csv", "report.md", *figures, *svgs))
    return out


def write_report_files(
    out, runs, world_pairs, states, algos, protocols, command, sections, pictures, robots=(), paths=()
) -> None:
    """results.json (with the command that made it), results.csv, the figures and report.md
    (written last, so a report never describes files that are not there yet)."""
    from iqlsim.io import dumps_json_rows, encode_figure, encode_png, figure_files, write_files_atomic
    from iqlsim.plots import figure_5a, figure_5b, learning_curves_figure, regret_curves_figure
    from iqlsim.records import RESULTS_FORMAT
    from iqlsim.report import FIGURE_5A_FILE, FIGURE_5B_FILE, REGRET_FIGURE, REGRET_MOVES_FIGURE, report
    from iqlsim.results_csv import csv_rows

    names = [name for name, _ in world_pairs]
    summary = [s for s in sections if s.startswith("## The paper's physical claims")]
    rest = [s for s in sections if s not in summary]
    regrets = any(r.get("oracle") for r in runs)
    text = report(
        runs,
        world_pairs,
        states,
        algos,
        command,
        rest,
        protocols=protocols,
        figure_5=True,
        summary_sections=summary,
        regret_figures=regrets,
    )
    header, rows = csv_rows(runs)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    # The command (None: not recorded) and the worlds' descriptions, for 'iqlsim report'.
    worlds = [{"name": name, "description": description} for name, description in world_pairs]
    # format_version: the layout 'iqlsim report' checks (iqlsim.records.RESULTS_FORMAT).
    document = {"command": command, "format_version": RESULTS_FORMAT, "worlds": worlds, "runs": runs}
    if robots:
        document["robots"] = list(robots)
    if paths:
        document["paths"] = list(paths)
    # Every output is made in memory, then all are written as one set (write_files_atomic): a
    # late failure (a full disk) leaves the old set whole, never new results beside an old report.
    files = {
        "results.json": dumps_json_rows(document, "runs").encode("utf-8"),
        "results.csv": buffer.getvalue().encode("utf-8"),
        **figure_files(
            LEARNING_CURVES_FILE, encode_figure(learning_curves_figure(runs, names, states, algos))
        ),
        **figure_files(FIGURE_5A_FILE, encode_figure(figure_5a(runs, names, states, algos))),
        **figure_files(FIGURE_5B_FILE, encode_figure(figure_5b(runs, names, states, algos))),
    }
    if regrets:
        for name, axis in ((REGRET_FIGURE, "episodes"), (REGRET_MOVES_FIGURE, "moves")):
            figure = regret_curves_figure(runs, names, states, algos, axis)
            files.update(figure_files(name, encode_figure(figure)))
    # A rendered snapshot (RGB), a figure's (PNG, SVG), or a file's bytes.
    for name, picture in pictures.items():
        if isinstance(picture, bytes):
            files[name] = picture
            continue
        files.update(
            figure_files(name, picture) if isinstance(picture, tuple) else {name: encode_png(picture)}
        )
    files["report.md"] = text.encode("utf-8")
    write_files_atomic(out, files)


@dataclasses.dataclass(frozen=True)
class _Robot:
    """A robot of ``--robots``: its config, the worlds it drives (scaled by ``--cell-size``)
    and plans on (its configuration space), and what results.json records of it."""

    config: SimConfig
    drives_on: dict[str, World]
    planned_on: dict[str, World]
    entry: dict


def _robots(args: argparse.Namespace, worlds: list[World]) -> list[_Robot]:
    """The robots that drive the plans (none without --simulate). Every robot must be able to
    cross every world, and all must plan on the same grid (the plans are made once)."""
    import numpy as np

    from iqlsim.physics import robot_entry
    from iqlsim.sim.fit import robot_world, scaled

    if args.robots is not None and not args.simulate:
        raise UsageError("--robots drives the plans in pybullet: add --simulate")
    if args.robots is not None and args.robot is not None:
        raise UsageError("give either --robot NAME or --robots A,B,..., not both")
    if not args.simulate:
        return []
    made_for = {world_robot(w) for w in worlds}
    single = args.robot or (made_for.pop() if len(made_for) == 1 and None not in made_for else DEFAULT_ROBOT)
    names = [single] if args.robots is None else _split(args.robots, "--robots", (), check=resolve_robot)
    robots = []
    for name in names:
        config = from_args(SimConfig, args, base=resolve_robot(name).config(), exclude=("robot",)).validate()
        drives = {w.name: scaled(w, args.cell_size, config) for w in worlds}
        if args.cell_size == FIT:
            for world in worlds:
                say_fitted("iqlsim compare", world, drives[world.name], config.robot)
        for drive in drives.values():
            config.check_world(drive)  # the robot can be simulated there: before any training
        planned = {n: robot_world(w, config) for n, w in drives.items()}
        title = resolve_robot(name).title
        robots.append(
            _Robot(config, drives, planned, robot_entry(config.robot, title, config, list(drives.values())))
        )
    for robot in robots[1:]:
        for world in worlds:
            first, other = robots[0].planned_on[world.name], robot.planned_on[world.name]
            if not np.array_equal(first.obstacles, other.obstacles):
                raise UsageError(
                    f"--robots: {robots[0].config.robot} and {robot.config.robot} plan on different grids of "
                    f"{world.name} (their sizes close {first.metadata['configuration_space']['inflated_cells']} and "
                    f"{other.metadata['configuration_space']['inflated_cells']} cells): add --cell-size fit, or "
                    "compare them one robot at a time"
                )
    return robots


def _paths(args: argparse.Namespace, worlds: list[World]) -> list[dict]:
    """``--path`` files, read and checked against the one world, their length too (their physics
    comes later, after the training)."""
    from iqlsim.sim.path_file import read_path

    if not args.path:
        return []
    if not args.simulate:
        raise UsageError("--path drives a path in pybullet: add --simulate")
    if len(worlds) != 1:
        raise UsageError(f"--path is a path on one world: give one --world, not {len(worlds)}")
    labels = [Path(file).stem for file in args.path]
    if len(set(labels)) != len(labels):
        raise UsageError("--path: two files have the same name; give each path its own file name")
    from iqlsim.sim.runner import check_path_length

    paths = []
    for file, label in zip(args.path, labels):
        driven = read_path(file, worlds[0])
        check_path_length(worlds[0], driven.waypoints_m, str(file))  # before any training
        paths.append(
            {"label": label, "world": worlds[0].name, "path": driven.provenance(), "_points": driven}
        )
    return paths


def _simulate(runs, worlds, states, algos, protocols, robots, paths, args):
    """Drive every run's plan in pybullet with each robot; store ``run["physics"][ROBOT]``; the
    report sections and the pictures (the median run of each planner, and all driven paths of
    each world), per robot and protocol."""
    from iqlsim.io import encode_figure
    from iqlsim.physics import (
        driven_paths_figure,
        driven_paths_title,
        for_robot,
        median_run_snapshot,
        physics_sections,
        picture_tag,
        simulate_path,
        simulate_runs,
        snapshot_alt,
    )
    from iqlsim.progress import CountProgress, progress_mode

    mode = progress_mode(args.quiet, sys.stderr)
    for run in runs:
        run["physics"] = {}
    for robot in robots:
        name = robot.config.robot
        if mode == "lines":
            print(
                f"iqlsim compare: driving {len(runs)} plans in pybullet ({name})", file=sys.stderr, flush=True
            )
        # Plans that share a path are driven once (the physics is deterministic): the count is
        # of distinct paths, fewer than the plans when learners converged on one.
        label = f"driving ({name}), each distinct path once"
        with CountProgress("iqlsim compare", label, None, "paths", args.quiet) as driving:
            physics = simulate_runs(
                robot.drives_on,
                runs,
                robot.config,
                jobs=args.jobs,
                progress=driving.set,
                replan=args.replan_config.to_dict() if args.replan_config.sensing else None,
            )
        for run, measured in zip(runs, physics, strict=True):
            run["physics"][name] = measured
        for path in paths:  # a path's metres scale with the grid (--cell-size), like the cells
            world = robot.drives_on[path["world"]]
            scale = world.cell_size_m / next(w for w in worlds if w.name == path["world"]).cell_size_m
            if scale != 1.0:  # said, not done silently: the file's metres are not the ones driven
                print(
                    f"iqlsim compare: --path {path['label']}: its coordinates scaled {scale:g}x with "
                    f"{path['world']}'s cells for {name} (--cell-size {args.cell_size}), as the plans' are",
                    file=sys.stderr,
                )
            measured = simulate_path(world, path["_points"].waypoints_m * scale, robot.config)
            measured["path_scaled_by"] = scale
            path.setdefault("physics", {})[name] = measured
    for path in paths:
        del path["_points"]
    pictures = {}
    lines = ["## Snapshots", ""]
    several = len(protocols) > 1
    drawing = CountProgress(
        "iqlsim compare", "drawing the snapshots and driven paths", None, "pictures", args.quiet
    )
    for robot in robots:
        name = robot.config.robot
        mine_robot = for_robot(runs, name)
        for protocol in protocols:
            mine_protocol = [r for r in mine_robot if r["protocol"] == protocol]
            tag = picture_tag(name, len(robots) > 1, protocol, several)
            for state in states:
                for world in worlds:
                    drives_on = robot.drives_on[world.name]
                    group = [r for r in mine_protocol if r["world"] == world.name and r["state"] == state]
                    picture = f"driven_paths_{tag}{world.name}_{state}.png"
                    title = driven_paths_title(world.name, state, name, protocol if several else None)
                    pictures[picture] = encode_figure(driven_paths_figure(drives_on, group, title))
                    drawing.update()
                    lines += [f"![{title}]({picture})", ""]
                    for algo in [*algos, *REFERENCES]:
                        theirs = [r for r in group if r["algo"] == algo]
                        if not any(r["physics"].get("time_s") is not None for r in theirs):
                            continue
                        picture = f"snapshot_{tag}{world.name}_{state}_{algo}.png"
                        pictures[picture] = median_run_snapshot(drives_on, theirs, robot.config)
                        drawing.update()
                        lines += [f"![{snapshot_alt(algo, name, world.name, state)}]({picture})", ""]
    drawing.close()
    entries = [robot.entry for robot in robots]
    return [*physics_sections(runs, protocols, entries, paths), "\n".join(lines)], pictures


def register(subparsers) -> None:
    parser = subparsers.add_parser("compare", help="compare planners over many runs (the paper's Table 1)")
    parser.add_argument(
        "--world",
        nargs="+",
        action=_Once,
        default=list(DEFAULT_WORLDS),
        help="world files or bundled names, space- or comma-separated (default: the paper's two)",
    )
    parser.add_argument(
        "--algos",
        action=_Once,
        default=",".join(ALGORITHMS),
        help="comma-separated learners (default: the paper's four); also the ablation's variants "
        "(docs/planner.md, 'IQL taken apart'): " + ", ".join(LEARNERS[len(ALGORITHMS) :]),
    )
    parser.add_argument(
        "--runs",
        type=int,
        default=30,
        action=InRange,
        bound=RUNS,
        help=f"runs (seeds) per planner and world, {RUNS.interval()} (default: 30)",
    )
    parser.add_argument(
        "--seed", type=seed, default=0, help="seed of the first run; run i uses seed + i (default: 0)"
    )
    parser.add_argument("--out", required=True, help="output directory")
    add_quiet_option(parser)
    # The options of earlier versions: --no-progress is --quiet, --progress the default.
    parser.add_argument("--no-progress", dest="quiet", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--progress", dest="quiet", action="store_false", help=argparse.SUPPRESS)
    parser.add_argument(
        "--state",
        action=_Once,
        default="cell",
        help="comma-separated state models: cell, cell_heading (default: cell)",
    )
    parser.add_argument(
        "--protocols",
        action=_Once,
        default="anneal",
        help=f"comma-separated training protocols ({', '.join(PROTOCOLS)}; NAME@K sets the window K), "
        "each a whole table (default: anneal)",
    )
    parser.add_argument(
        "--simulate",
        action="store_true",
        help="also drive every run's plan in pybullet and add the measured torque and clearance",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        action=InRange,
        bound=JOBS,
        default=min(os.cpu_count() or 1, MAX_JOBS),
        help="worker processes for training and for --simulate (each with its own physics client); results do "
        "not depend on it (default: all cores)",
    )
    parser.add_argument(
        "--robots",
        action=_Once,
        metavar="A,B,...",
        help="with --simulate: drive every plan with each of these robots (bundled names or robot files), "
        "a physics table and the claims per robot",
    )
    parser.add_argument(
        "--path",
        action="append",
        metavar="FILE",
        help="with --simulate and one --world: also drive this path from another planner (CSV of x,y or a "
        "nav_msgs/Path YAML, as 'simulate --path'), a row of its own in the physics tables; repeatable",
    )
    add_world_scale_option(parser)
    add_plan_options(parser, exclude=("state", "protocol"))
    add_options(parser, SimConfig)
    from iqlsim.sim.replan_config import ReplanConfig

    add_options(parser, ReplanConfig)
    parser.set_defaults(func=run)
