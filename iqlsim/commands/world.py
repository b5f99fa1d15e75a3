"""iqlsim world: validate, render, create, import and export world files.

Thin wiring only: the formats live in ``worlds/`` (``ros``, ``movingai``, ``png``,
``generate``, ``render``); this module parses options, writes files atomically and turns
every :class:`WorldError` into ``FILE:LINE:COL: what (fix)`` lines with exit code 2.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from iqlsim.core.bounds import Bound
from iqlsim.errors import UsageError
from iqlsim.io import write_files_atomic, write_png_atomic, write_text_atomic
from iqlsim.options import InRange
from iqlsim.worlds.limits import MAX_SIDE_CELLS, WALKER_COUNT

if TYPE_CHECKING:  # the formats and numpy load when an action runs, not to build the parser
    import numpy as np

    from iqlsim.worlds.cspace import RobotSize
    from iqlsim.worlds.world import World, WorldError

IMPORT_FORMATS = ("ros", "movingai", "png")
EXPORT_FORMATS = ("ros", "movingai", "png")
RENDER_MAX_PX = 1536
"""Longest image side ``world render`` aims for when ``--cell-px`` is not given."""
RENDER_LIMIT_PX = 8192
"""Longest image side ``world render`` draws (an 8192 px square is 200 MB of RGB)."""
CELL_PX = Bound(1, 512, "and at most 8,192 px across the world's longest side", whole=True)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    if not re.fullmatch(r"\d+", text.strip()) or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {text!r}")
    return int(text)


def _index(text: str) -> int:
    if not re.fullmatch(r"\d+", text.strip()):
        raise argparse.ArgumentTypeError(f"expected a problem number 0, 1, 2, ..., got {text!r}")
    return int(text)


def _count(text: str) -> int:
    from iqlsim.worlds.movingai import MAX_SCENARIO_PROBLEMS

    if not re.fullmatch(r"\d+", text.strip()) or not 1 <= int(text) <= MAX_SCENARIO_PROBLEMS:
        raise argparse.ArgumentTypeError(
            f"expected a number of problems from 1 to {MAX_SCENARIO_PROBLEMS}, got {text!r}"
        )
    return int(text)


def _size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 20x20, got {text!r}")
    width, height = int(match[1]), int(match[2])
    if not (1 <= width <= MAX_SIDE_CELLS and 1 <= height <= MAX_SIDE_CELLS):
        raise argparse.ArgumentTypeError(f"each side must be 1 to {MAX_SIDE_CELLS} cells, got {text!r}")
    if width * height < 2:
        raise argparse.ArgumentTypeError(
            f"a world needs at least 2 cells for its start and goal, got {text!r}"
        )
    return width, height


def _density(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a fraction such as 0.2, got {text!r}") from None
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"the density is a fraction of cells, 0 <= D < 1, got {text!r}")
    return value


def _point(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y such as 3,4, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected finite X,Y, got {text!r}")
    return x, y


def _whole(point: tuple[float, float] | None, option: str, what: str) -> tuple[int, int] | None:
    if point is None:
        return None
    if not all(float(v).is_integer() for v in point):
        raise UsageError(
            f"{option} {point[0]:g},{point[1]:g}: {what} are whole numbers (give e.g. {option} 3,4)"
        )
    return int(point[0]), int(point[1])


def _print_first_problem(exc: WorldError, action: str) -> None:
    """One line for a bad import: the first problem, and how many more there are."""
    lines = exc.lines()
    more = f" (and {len(lines) - 1} more problem(s) in the same file)" if len(lines) > 1 else ""
    print(f"iqlsim world {action}: error: {lines[0]}{more}", file=sys.stderr)


def _write_files(out_dir: Path, files: dict[str, bytes]) -> list[Path]:
    # One set, renamed in the order given: an image before the yaml naming it. A file that
    # cannot be written is already one UsageError line with its fix (iqlsim.io).
    return write_files_atomic(out_dir, files)


def _write_world(out: str, world: World) -> World:
    """Write ``world`` as a world file, read back through the loader so it surely validates."""
    from iqlsim.worlds.world import parse_world

    text = world.to_yaml()
    checked = parse_world(text, out)
    write_text_atomic(out, text)
    return checked


def _summary(out: str, world: World) -> str:
    from iqlsim.worlds.frames import GRID, world_frame

    frame = world_frame(world)
    if frame.frame_id == GRID:
        return (
            f"wrote {out}: {world.width}x{world.height} cells of {world.cell_size_m:g} m, "
            f"start {list(world.start)}, goal {list(world.goal)}"
        )
    # A ROS world: the endpoints where ROS tools show them, the centres of their cells.
    # Rounded to the nanometre, as the import's other lines are: no 4.44089e-16 for 0.
    start, goal = (
        [round(float(v), 9) + 0.0 for v in point]
        for point in frame.points_out(
            [[(v + 0.5) * world.cell_size_m for v in p] for p in (world.start, world.goal)]
        )
    )
    return (
        f"wrote {out}: {world.width}x{world.height} cells of {world.cell_size_m:g} m, "
        f"start {list(world.start)} at ({start[0]:.6g}, {start[1]:.6g}) m, "
        f"goal {list(world.goal)} at ({goal[0]:.6g}, {goal[1]:.6g}) m in frame '{frame.frame_id}'"
    )


def run_validate(args: argparse.Namespace) -> int:
    """Every file gets 'ok' (plus warnings) or every one of its problems; exit 2 if any is bad."""
    from iqlsim.worlds import bundled_world_names, bundled_world_path
    from iqlsim.worlds.world import WorldError, load_world_checked

    status = 0
    for path in args.files:
        # A bundled world's name, as every other command takes it (a file of that name wins).
        source = (
            bundled_world_path(path) if not Path(path).exists() and path in bundled_world_names() else path
        )
        try:
            _, warnings = load_world_checked(source)
        except WorldError as exc:
            status = 2
            for line in exc.lines():
                print(line)
            continue
        print(f"{path}: ok")
        for warning in warnings:
            print(warning.format(path))
    return status


FIELD_LABEL = ("U, Eq. 2", "gain/cell")
"""What ``world render --field``'s colour bar shows, and its unit."""


def _field(world: World) -> np.ndarray:
    try:
        from iqlsim.planner.config import PlannerConfig
        from iqlsim.planner.field import potential_field
    except ImportError as exc:
        raise UsageError(
            f"--field needs the planner's potential field, which cannot be imported: {exc}"
        ) from None
    return potential_field(world, PlannerConfig())


def run_render(args: argparse.Namespace) -> int:
    from iqlsim.worlds.render import fit_cell_px, render_world
    from iqlsim.worlds.world import resolve_world

    world = resolve_world(args.file)

    cell_px = args.cell_px or fit_cell_px(world, RENDER_MAX_PX)
    if cell_px * max(world.width, world.height) > RENDER_LIMIT_PX:
        most = max(1, RENDER_LIMIT_PX // max(world.width, world.height))
        raise UsageError(
            f"--cell-px {cell_px}: {world.name} would be {cell_px * max(world.width, world.height):,} px across, "
            f"more than {RENDER_LIMIT_PX:,}: give --cell-px {most} or less"
        )

    field = _field(world) if args.field else None
    # Eq. 2's U is a gain over a distance in cells (PlannerConfig.field_attraction, field_repulsion).
    label = FIELD_LABEL if field is not None else ()
    image = render_world(world, cell_px=cell_px, field=field, grid_lines=not args.no_grid, field_label=label)
    write_png_atomic(args.out, image)
    print(f"wrote {args.out}: {image.shape[1]}x{image.shape[0]} px, {cell_px} px a cell")
    return 0


def run_new(args: argparse.Namespace) -> int:
    import numpy as np

    from iqlsim.worlds.generate import empty_world, random_world
    from iqlsim.worlds.world import safe_name

    width, height = args.size
    name = args.name or safe_name(Path(args.out).stem)
    if not args.random:
        if args.density is not None or args.seed is not None:
            raise UsageError("--density and --seed only apply to a random world (add --random)")
        if args.walkers is not None:
            raise UsageError("--walkers only applies to a random world (add --random; --seed seeds them)")
        world = empty_world(width, height, name=name, cell_size_m=args.cell_size)
    else:
        density = 0.2 if args.density is None else args.density
        seed = 0 if args.seed is None else args.seed
        world = random_world(
            width, height, density, np.random.default_rng(seed), name=name, cell_size_m=args.cell_size
        )
        world.metadata["seed"] = seed
        if args.walkers is not None:
            from iqlsim.worlds.generate import with_walkers

            try:
                world = with_walkers(world, args.walkers, seed)
            except ValueError as exc:
                raise UsageError(f"--walkers {args.walkers}: {exc} (give fewer walkers)") from None
    print(_summary(args.out, _write_world(args.out, world)))
    return 0


def _import_format(args: argparse.Namespace) -> str:
    if args.format:
        return args.format
    suffix = Path(args.src).suffix.lower()
    if suffix == ".scen":
        raise UsageError(
            f"{args.src} is a MovingAI scenario file, not a map: give the .map it poses problems on and this "
            f"file as --scen (iqlsim world import MAP.map --scen {args.src} --out WORLD.yaml)"
        )
    if suffix in (".yaml", ".yml"):
        return "ros"
    if suffix == ".map":
        return "movingai"
    return "png"


def _robot_size(spec: str | None) -> RobotSize:
    """The robot an import picks its cells and endpoints for (``--robot``, else the default
    robot that ``plan`` and ``run`` use)."""
    from iqlsim.sim.robots import DEFAULT_ROBOT, resolve_robot
    from iqlsim.worlds.cspace import RobotSize

    config = resolve_robot(spec or DEFAULT_ROBOT).config()
    return RobotSize(config.robot, config.footprint_radius_m, config.clearance_needed_m)


def run_import(args: argparse.Namespace) -> int:
    from iqlsim.worlds.check import check_world
    from iqlsim.worlds.cspace import passing_cell_size_m
    from iqlsim.worlds.world import WorldError

    fmt = _import_format(args)
    if args.scen is None and args.index is not None:
        raise UsageError("--index picks a problem of a .scen file (add --scen FILE)")
    if args.scen is not None and fmt != "movingai":
        raise UsageError("--scen only applies to a MovingAI .map (or add --format movingai)")
    if args.scen is not None and (args.start or args.goal):
        raise UsageError("give either --scen or --start/--goal, not both")
    if args.crop is not None and fmt == "movingai":
        raise UsageError("--crop and --no-crop apply to ROS maps and images; crop a MovingAI map by hand")
    # A ROS map is cut to its known area plus a margin unless --no-crop (SLAM maps are mostly
    # unknown space); a plain image has no unknown, and is cut to its free area only if --crop.
    crop = args.crop if args.crop is not None else fmt == "ros"
    if args.resolution is not None and fmt != "png":
        raise UsageError("--resolution only applies to a plain image; a ROS map.yaml gives its own")
    robot = _robot_size(args.robot)  # without --robot, the default robot guides picked endpoints
    cell_size = args.cell_size
    if fmt == "movingai" and cell_size is None:
        # A MovingAI grid has no scale: give it the cells the robot fits as drawn (sim.fit).
        cell_size = passing_cell_size_m(0.5, robot.clearance_m) if args.robot else 0.5
    try:
        if fmt == "ros":
            from iqlsim.worlds.ros import import_ros

            world, notes = import_ros(
                args.src,
                args.cell_size,
                args.start,
                args.goal,
                name=args.name,
                crop=crop,
                robot=robot,
                made_for_robot=args.robot is not None,
            )
        elif fmt == "movingai":
            from iqlsim.worlds.movingai import import_movingai

            what = "MovingAI (column, row) coordinates"
            world, notes = import_movingai(
                args.src,
                args.scen,
                args.index or 0,
                _whole(args.start, "--start", what),
                _whole(args.goal, "--goal", what),
                cell_size_m=cell_size,
                name=args.name,
                robot=robot,
                made_for_robot=args.robot is not None,
            )
        else:
            from iqlsim.worlds.png import import_png

            what = "pixel (column, row) coordinates"
            world, notes = import_png(
                args.src,
                args.resolution,
                args.cell_size,
                _whole(args.start, "--start", what),
                _whole(args.goal, "--goal", what),
                name=args.name,
                crop=crop,
                robot=robot,
                made_for_robot=args.robot is not None,
            )
    except WorldError as exc:
        _print_first_problem(exc, "import")
        return 2
    for note in notes:
        print(f"{args.src}: {note}")
    written = _write_world(args.out, world)
    for warning in check_world(written):
        print(warning.format(args.out))
    print(_summary(args.out, written))
    return 0


def run_export(args: argparse.Namespace) -> int:
    from iqlsim.worlds.world import resolve_world

    world = resolve_world(args.file)
    # The world's name becomes a file name: keep it to characters every file system accepts.
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", world.name).strip(".") or "world"
    if args.format == "ros":
        from iqlsim.worlds.ros import export_ros

        files = export_ros(world)  # map.yaml + map.pgm, the names map_server users expect
    elif args.format == "movingai":
        from iqlsim.worlds.movingai import export_movingai

        files = export_movingai(world, stem)
    else:
        from iqlsim.worlds.png import export_png

        files = export_png(world, stem)
    written = _write_files(Path(args.out), files)
    print("wrote " + ", ".join(str(path) for path in written))
    return 0


def run_scenarios(args: argparse.Namespace) -> int:
    if Path(args.map).suffix.lower() != ".map":
        raise UsageError(
            f"{args.map}: scenarios are posed on a MovingAI .map file (give a .map; "
            "'iqlsim world export FILE --format movingai --out DIR' makes one from a world)"
        )
    import numpy as np

    from iqlsim.worlds.movingai import make_scenarios, scenario_bucket, scenario_text
    from iqlsim.worlds.world import WorldError

    try:
        scenarios = make_scenarios(args.map, args.count, np.random.default_rng(args.seed))
    except WorldError as exc:
        _print_first_problem(exc, "scenarios")
        return 2
    write_text_atomic(args.out, scenario_text(scenarios))
    shortest, longest = scenarios[0].optimal_length, scenarios[-1].optimal_length
    print(
        f"wrote {args.out}: {len(scenarios)} problems on {scenarios[0].map_name} "
        f"({scenarios[0].width}x{scenarios[0].height}), buckets {scenario_bucket(shortest)} to "
        f"{scenario_bucket(longest)}, optimal lengths {shortest:.2f} to {longest:.2f}"
    )
    return 0


SCENARIOS_DESCRIPTION = """\
Write --count problems on a MovingAI .map as a MovingAI .scen file: 'version 1', then one
tab-separated line a problem: bucket, map, width, height, start x, start y, goal x, goal y,
optimal length (x the column, y the row from the top). The optimal length is MovingAI's
(8-connected, diagonals sqrt 2, no corner cutting) and the bucket floor(length / 4), as in
MovingAI's own files. Random pairs of cells are mostly of middle length, so the problems are
spread evenly over the buckets the map has instead, shortest to longest (N // B a bucket, the rest
to buckets spaced evenly from the first to the last), so that short and long paths are tested
alike; within a bucket they are drawn at random, each start used as rarely as possible. Start and
goal are distinct connected free cells and no problem is repeated, reversed or not. The same map,
--count and --seed give the same file byte for byte (docs/worlds.md)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``iqlsim world`` and its actions to the top-level command parser."""
    world = subparsers.add_parser(
        "world",
        help="validate, render, create, import and export world files",
        description=__doc__.splitlines()[0],
    )
    actions = world.add_subparsers(
        dest="world_command", required=True, parser_class=type(world), metavar="ACTION"
    )

    validate = actions.add_parser("validate", help="check world files: 'ok', warnings, or every problem")
    validate.add_argument(
        "files", nargs="+", metavar="FILE", help="world files (.yaml) or bundled world names"
    )
    validate.set_defaults(func=run_validate)

    render = actions.add_parser("render", help="draw a world as a PNG")
    render.add_argument("file", metavar="FILE", help="a world file or the name of a bundled world")
    render.add_argument("--out", required=True, metavar="PNG", help="the picture to write")
    render.add_argument(
        "--field", action="store_true", help="overlay the potential field of Eq. 2 as a heat map"
    )
    render.add_argument(
        "--cell-px",
        type=_positive_int,
        action=InRange,
        bound=CELL_PX,
        metavar="N",
        help="pixels a cell (default: fit ~1500 px)",
    )
    render.add_argument("--no-grid", action="store_true", help="leave out the grid lines")
    render.set_defaults(func=run_render)

    new = actions.add_parser("new", help="write an empty or random world")
    new.add_argument(
        "--size", required=True, type=_size, metavar="WxH", help="width x height in cells, e.g. 20x20"
    )
    new.add_argument("--random", action="store_true", help="scatter obstacles at random (always solvable)")
    new.add_argument(
        "--density", type=_density, metavar="D", help="fraction of cells drawn as obstacles (0.2)"
    )
    new.add_argument(
        "--seed", type=_index, metavar="N", help="seed of the random world (0); same seed, same file"
    )
    new.add_argument(
        "--walkers",
        type=int,
        action=InRange,
        bound=WALKER_COUNT,
        metavar="N",
        help="add N seeded random walkers (worlds/dynamics.py; --seed seeds them too)",
    )
    new.add_argument(
        "--cell-size", type=_positive_float, default=0.5, metavar="M", help="metres a cell (0.5)"
    )
    new.add_argument("--name", help="the world's name (default: the output file's stem)")
    new.add_argument("--out", required=True, metavar="FILE", help="the world file to write")
    new.set_defaults(func=run_new)

    imp = actions.add_parser("import", help="make a world from a ROS map.yaml, a MovingAI .map or a PNG")
    imp.add_argument("src", metavar="SRC", help="map.yaml (ROS map_server), .map (MovingAI) or an image")
    imp.add_argument("--out", required=True, metavar="FILE", help="the world file to write")
    imp.add_argument(
        "--format", choices=IMPORT_FORMATS, help="the source format (default: from the extension)"
    )
    imp.add_argument(
        "--cell-size",
        type=_positive_float,
        metavar="M",
        help="metres a planner cell; ROS and PNG maps are resampled, a cell occupied if any pixel is",
    )
    imp.add_argument(
        "--crop",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="ROS: cut the map to its known area plus 0.5 m (the default; --no-crop keeps the whole map); "
        "PNG: cut the image to the box around its free pixels (off unless given)",
    )
    imp.add_argument(
        "--resolution", type=_positive_float, metavar="M", help="metres a pixel of a plain image"
    )
    imp.add_argument(
        "--start",
        type=_point,
        metavar="X,Y",
        help="ROS: metres in the map frame; MovingAI: column,row from the top; PNG: pixel column,row",
    )
    imp.add_argument("--goal", type=_point, metavar="X,Y", help="as --start")
    # argparse takes '-1.5,2' for an option (only '-1.5' looks like a number to it); map-frame
    # poses are often negative, so let "X,Y" pairs with a leading minus count as values.
    imp._negative_number_matcher = re.compile(r"^-\d+$|^-\d*\.\d+$|^-?[\d.]+(e-?\d+)?,-?[\d.]+(e-?\d+)?$")
    imp.add_argument("--scen", metavar="FILE", help="MovingAI scenario file giving start and goal")
    imp.add_argument("--index", type=_index, metavar="N", help="problem number in --scen, from 0 (0)")
    imp.add_argument("--name", help="the world's name (default: the source file's stem)")
    imp.add_argument(
        "--robot",
        metavar="NAME|FILE",
        help="the robot the world is for: picks the cell size (unless --cell-size) and endpoints it fits "
        "(default: the default robot's endpoints, the map's own cells; docs/robots.md)",
    )
    imp.set_defaults(func=run_import)

    export = actions.add_parser("export", help="write a world as a ROS map, a MovingAI map or a PNG")
    export.add_argument("file", metavar="FILE", help="a world file or the name of a bundled world")
    export.add_argument("--format", required=True, choices=EXPORT_FORMATS, help="ros: map.yaml + map.pgm")
    export.add_argument("--out", required=True, metavar="DIR", help="the directory to write into")
    export.set_defaults(func=run_export)

    scenarios = actions.add_parser(
        "scenarios",
        help="write a MovingAI .scen of problems on a .map, spread evenly over its buckets of length",
        description=SCENARIOS_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    scenarios.add_argument("map", metavar="MAP", help="a MovingAI .map file")
    scenarios.add_argument(
        "--count", type=_count, default=100, metavar="N", help="problems to write, 1 to 100000 (100)"
    )
    scenarios.add_argument(
        "--seed", type=_index, default=0, metavar="N", help="seed of the draw (0); same seed, same file"
    )
    scenarios.add_argument("--out", required=True, metavar="FILE.scen", help="the scenario file to write")
    scenarios.set_defaults(func=run_scenarios)
