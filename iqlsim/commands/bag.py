"""``iqlsim bag RUN_DIR --out FILE.mcap|DIR``: a driven run as a rosbag2 for RViz and Foxglove.

The bag is made by :mod:`sim.bag` (the optional ``ros`` extra) from what the run folder holds:
``sim.json`` (the robot, the frame, which plan or path was driven), ``trace.csv`` (every
pose, speed, torque and clearance) and the plan or path file ``sim.json`` names (checked by its
SHA-256), on the world it names (or ``--world``) at the cell size the run drove on (the plan's,
or sim.json's ``path.cell_size_m``); for a run with sensing (sim.json's ``sensing``) also
``scans.npy``. ``simulate --bag`` and ``run --bag`` write the same bag into their ``--out`` as
``bag/`` with the other outputs.

Outputs appear whole or not at all: a bag is written into a temporary sibling of ``--out`` and
renamed into place, replacing only a folder that holds a bag's files alone. Everything is
checked before the first byte is written.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from iqlsim.commands.common import add_world_scale_option
from iqlsim.errors import UsageError

if TYPE_CHECKING:
    from iqlsim.sim.bag import BagRun, SensingRows
    from iqlsim.sim.config import SimConfig
    from iqlsim.worlds import World
    from iqlsim.worlds.frames import Frame

FORMATS = ("mcap", "sqlite3")
""":data:`sim.bag.STORAGES`, named here so that building the parser loads no numpy."""
DISTROS = ("jazzy", "humble")
"""The keys of :data:`sim.bag.DISTROS` (tests/test_bag.py holds the two equal)."""
RUN_BAG = "bag"
"""The folder ``simulate --bag`` writes into its ``--out``: ``bag/metadata.yaml`` and ``bag/bag.mcap``."""
MAX_SIM_JSON_BYTES = 64 * 1024 * 1024
MAX_TRACE_BYTES = 1 << 30
"""A trace of a million rows (the longest run a path allows) is about 150 MB; a GiB is no trace."""
NOT_A_RUN = "give the --out folder of 'iqlsim simulate' or 'iqlsim run'"
SCANS_FILE = "scans.npy"
MAX_SCANS_BYTES = 1 << 34
"""The longest run (a million trace rows, 33,000 s) scanning with an LMS111 at 50 Hz, 541 beams,
writes 7 GB; 16 GiB is no scans.npy. It is memory-mapped, not read whole."""


def register(subparsers) -> None:
    bag = subparsers.add_parser(
        "bag",
        help="a driven run as a rosbag2 (MCAP or sqlite3) for RViz and Foxglove (needs the 'ros' extra)",
        description="Write RUN_DIR (the --out of 'iqlsim simulate' or 'iqlsim run') as a rosbag2: /map, "
        "/global_costmap/costmap, /plan, /odom, /tf, /tf_static, /joint_states, /clearance and /footprint; "
        "/scan and /replans for a run with sensing ('run --replan'), /moving_obstacles and /clearance_moving "
        "on a world with moving bodies; stamped with the simulated time (docs/ros.md). Needs the optional 'ros' extra: "
        'pip install "iqlsim[ros]"; no ROS installation.',
    )
    bag.add_argument(
        "run_dir", metavar="RUN_DIR", type=Path, help="a run folder (holding sim.json and trace.csv)"
    )
    bag.add_argument(
        "--out",
        required=True,
        type=Path,
        help="FILE.mcap: one MCAP file (Foxglove opens it); any other name: a rosbag2 folder of metadata.yaml "
        "and the storage file ('ros2 bag play DIR')",
    )
    bag.add_argument(
        "--format",
        choices=FORMATS,
        default="mcap",
        help="the rosbag2 folder's storage (default: mcap; a FILE.mcap is always mcap)",
    )
    bag.add_argument(
        "--distro",
        choices=DISTROS,
        default="jazzy",
        help="the ROS 2 distribution to replay it in: jazzy (default; also read by later ones) or humble "
        "(the metadata Humble's rosbag2 reads; docs/ros.md)",
    )
    bag.add_argument(
        "--world",
        help="the world file the run drove on (default: the one sim.json names, as it was given then)",
    )
    add_world_scale_option(bag)
    bag.set_defaults(func=run_bag)


# -- the run folder -----------------------------------------------------------------------------
def _read_json(path: Path, what: str) -> dict:
    from iqlsim.sim.errors import SimError
    from iqlsim.worlds.inputs import InputError, load_json, read_bytes

    try:
        data = load_json(
            read_bytes(path, what, MAX_SIM_JSON_BYTES, missing=NOT_A_RUN), str(path), what, NOT_A_RUN
        )
    except InputError as exc:
        raise SimError(str(exc)) from None
    if not isinstance(data, dict):
        raise SimError(f"{path}: not a {what} (a JSON object) ({NOT_A_RUN})")
    return data


def _run_document(run_dir: Path) -> dict:
    from iqlsim.sim.errors import SimError

    if not run_dir.is_dir():
        what = "no such folder" if not run_dir.exists() else "not a folder"
        raise SimError(f"{run_dir}: {what} ({NOT_A_RUN})")
    if not (run_dir / "sim.json").exists():
        raise SimError(f"{run_dir}: not a run folder, it has no sim.json ({NOT_A_RUN})")
    document = _read_json(run_dir / "sim.json", "sim.json")
    keys = ("config", "frame", "world")
    missing = [key for key in keys if not isinstance(document.get(key), dict)]
    if missing or not isinstance(document.get("plan", document.get("path")), dict):
        lacks = ", ".join(missing) or "plan or path"
        raise SimError(f"{run_dir / 'sim.json'}: not the sim.json of a run: it lacks {lacks} ({NOT_A_RUN})")
    return document


def _config(document: dict, source: Path) -> SimConfig:
    from iqlsim.sim.config import SimConfig
    from iqlsim.sim.errors import SimError

    try:
        return SimConfig(**document["config"]).validate()
    except TypeError as exc:
        raise SimError(
            f"{source}: its config does not match this version's SimConfig ({exc}): simulate the run again"
        ) from None


def _world(document: dict, args: argparse.Namespace, run_dir: Path) -> World:
    """The world the run drove on: ``--world``, else the file sim.json names (a bundled world as
    ``worlds/NAME.yaml``, wherever this checkout is)."""
    from iqlsim.worlds import resolve_world
    from iqlsim.worlds.world import bundled_world_names

    if args.world:
        return resolve_world(args.world)
    recorded = document["world"].get("file")
    name = document["world"].get("name")
    if not isinstance(recorded, str) or not recorded:
        raise UsageError(f"{run_dir / 'sim.json'} names no world file: give it with --world")
    path = Path(recorded)
    if not path.exists():
        bundled = (
            path.parent == Path("worlds") and path.suffix == ".yaml" and path.stem in bundled_world_names()
        )
        if bundled:
            return resolve_world(path.stem)
        for beside in (run_dir / path.name, run_dir.parent / path.name):  # the run moved with its world
            if beside.is_file():
                return resolve_world(str(beside))
        raise UsageError(
            f"{run_dir / 'sim.json'}: the run drove on {recorded} (world '{name}'), which is not there from "
            "here: give it with --world FILE"
        )
    return resolve_world(recorded)


def _recorded_file(run_dir: Path, entry: dict, default_name: str | None, what: str) -> Path:
    """The plan or path file sim.json names, found by its SHA-256: in the run folder, or where
    it was when the run was made."""
    from iqlsim.sim.errors import SimError

    recorded = entry.get("file")
    digest = entry.get("sha256")
    candidates = []
    if default_name:
        candidates.append(run_dir / default_name)
    if isinstance(recorded, str) and recorded:
        candidates += [Path(recorded), run_dir / Path(recorded).name]
    for candidate in dict.fromkeys(candidates):
        try:
            if candidate.is_file() and hashlib.sha256(candidate.read_bytes()).hexdigest() == digest:
                return candidate
        except OSError:
            continue
    raise SimError(
        f"{run_dir / 'sim.json'}: the {what} it drove ({recorded}, SHA-256 {str(digest)[:12]}...) is not in "
        f"{run_dir} nor where it was, unchanged: put it back, or simulate again"
    )


def _sized_world(world: World, cell_size, config: SimConfig) -> World:
    from iqlsim.sim.fit import scaled

    return scaled(world, cell_size, config)


def _number(value) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _driven_world(world: World, asked, driven: float | None, config: SimConfig, record: Path) -> World:
    """The world at the cell size the run drove on: the one its plan or sim.json records
    (``driven``), which a ``--cell-size`` given must agree with; or ``--cell-size``, or the
    world's own, for a run that records none."""
    from iqlsim.sim.errors import SimError

    if driven is None:
        return _sized_world(world, asked, config)
    if asked is None:
        return _sized_world(world, None if driven == world.cell_size_m else driven, config)
    sized = _sized_world(world, asked, config)
    if sized.cell_size_m != driven:
        raise SimError(
            f"{record}: the run drove on world '{world.name}' at {driven:g} m cells, not the {sized.cell_size_m:g} m "
            f"of --cell-size {asked}: leave --cell-size out (the run's own is used)"
        )
    return sized


def _start_cell_size_m(world: World, trace) -> float | None:
    """The cell size at which the run's start (the path's first point) is the centre of the
    world's start cell, as it is for a path exported from a plan; None if there is none."""
    import numpy as np

    from iqlsim.worlds.frames import world_frame

    start = world_frame(world).points_in(np.asarray([[trace["x"][0], trace["y"][0]]]))[0]
    sizes = start / (np.asarray(world.start, dtype=float) + 0.5)
    same = np.isclose(sizes[0], sizes[1], rtol=1e-6, atol=0) and sizes[0] > 0
    return float(round(sizes[0], 9)) if same else None


def _check_unrecorded_cell_size(run_dir: Path, world: World, trace, off_world: bool) -> None:
    """A path run whose sim.json records no cell size (one made before sim.json did): refused
    when its start says it drove at another cell size than the world's own (``--cell-size``),
    or its path leaves the world at the world's own, naming the --cell-size to give."""
    from iqlsim.sim.errors import SimError

    size = _start_cell_size_m(world, trace)
    if size is not None and math.isclose(size, world.cell_size_m, rel_tol=1e-6):
        size = None
    if size is None and not off_world:
        return
    side = f"{world.width * world.cell_size_m:g} x {world.height * world.cell_size_m:g} m"
    where = f"{run_dir / 'sim.json'} records no cell size (a run made before sim.json did)"
    if size is None:
        raise SimError(
            f"{where}, and its path leaves world '{world.name}' at its own {world.cell_size_m:g} m cells "
            f"({side}): give the --cell-size it was simulated with"
        )
    raise SimError(
        f"{where}, and it started at the centre of start cell {list(world.start)} at {size:g} m cells, not at "
        f"the {world.cell_size_m:g} m cells of world '{world.name}': it was driven with --cell-size {size:g}, "
        f"so give --cell-size {size:g}"
    )


def read_run(run_dir: Path, args: argparse.Namespace) -> BagRun:
    """Everything :func:`sim.bag.write_bag` needs, read from ``run_dir`` and checked."""
    from iqlsim.sim.bag import parse_trace_csv
    from iqlsim.sim.errors import SimError
    from iqlsim.worlds.frames import world_frame
    from iqlsim.worlds.inputs import InputError, read_text

    document = _run_document(run_dir)
    config = _config(document, run_dir / "sim.json")
    try:
        trace_text = read_text(run_dir / "trace.csv", "trace", MAX_TRACE_BYTES, missing=NOT_A_RUN)
    except InputError as exc:
        raise SimError(str(exc)) from None
    trace = parse_trace_csv(trace_text, str(run_dir / "trace.csv"))
    world = _world(document, args, run_dir)
    if "plan" in document:
        from iqlsim.sim.plan_file import read_plan

        plan_file = _recorded_file(run_dir, document["plan"], "plan.json", "plan")
        driven = _number(_read_json(plan_file, "plan").get("cell_size_m"))
        world = _driven_world(world, args.cell_size, driven, config, plan_file)
        waypoints = read_plan(plan_file, world).waypoints_m
    else:
        from iqlsim.sim.path_file import read_path

        driven = _number(document["path"].get("cell_size_m"))
        path_file = _recorded_file(run_dir, document["path"], None, "path")
        world = _driven_world(world, args.cell_size, driven, config, run_dir / "sim.json")
        unrecorded = driven is None and args.cell_size is None  # a sim.json of before it recorded one
        if unrecorded:
            _check_unrecorded_cell_size(run_dir, world, trace, off_world=False)
        try:
            waypoints = read_path(path_file, world).waypoints_m
        except SimError:
            if unrecorded:
                _check_unrecorded_cell_size(run_dir, world, trace, off_world=True)
            raise
    frame = world_frame(world)
    if frame.to_dict() != document["frame"] or trace.frame_id != frame.frame_id:
        raise SimError(
            f"{run_dir}: the run is in frame {document['frame'].get('frame_id')!r} at "
            f"{document['frame'].get('grid_origin')}, but world '{world.name}' ({world.source}) is in "
            f"{frame.frame_id!r} at {[frame.x_m, frame.y_m, frame.yaw_rad]}: give the world it drove on with --world"
        )
    return bag_run(
        world, frame, waypoints, config, trace, sensing=bag_sensing(document, None, run_dir, trace)
    )


def load_scans(source: Path | bytes, name: str):
    """scans.npy as a numpy array: the file ``source`` (memory-mapped) or its bytes; a file that
    is not there, not a regular file, too large or not an .npy array is a :class:`SimError`
    naming ``name`` and the fix. Its shape and values are :func:`sim.bag.parse_scans`'s to check."""
    import io
    import stat

    import numpy as np

    from iqlsim.sim.bag import SCANS_FIX
    from iqlsim.sim.errors import SimError
    from iqlsim.worlds.inputs import file_kind

    if isinstance(source, Path):
        try:
            info = os.stat(source)
        except FileNotFoundError:
            raise SimError(
                f"{name}: no such file, but sim.json records a run with sensing, whose scans "
                f"'iqlsim run --replan' writes beside it: put it back, or run it again"
            ) from None
        except OSError as exc:
            raise SimError(f"{name}: cannot be read ({exc.strerror}) ({SCANS_FIX})") from None
        if not stat.S_ISREG(info.st_mode):
            raise SimError(f"{name} is {file_kind(info.st_mode)}, not a scans.npy file ({SCANS_FIX})")
        if info.st_size > MAX_SCANS_BYTES:
            raise SimError(f"{name} is {info.st_size:,} bytes, more than any run's scans ({SCANS_FIX})")
    try:
        if isinstance(source, Path):
            return np.load(source, mmap_mode="r", allow_pickle=False)
        return np.load(io.BytesIO(source), allow_pickle=False)
    except (ValueError, EOFError, OSError):  # pickled, truncated, empty, or no .npy at all
        raise SimError(
            f"{name}: not a NumPy .npy array (damaged, or another kind of file) ({SCANS_FIX})"
        ) from None


def bag_sensing(document: dict, scans_npy: bytes | None, run_dir: Path, trace) -> SensingRows | None:
    """The sensing of a run for its bag (:class:`sim.bag.SensingRows`), None for a run without:
    sim.json's ``sensing`` (``document``) and its scans, ``scans_npy`` (the bytes ``simulate``
    is about to write) or, when None, ``run_dir``'s scans.npy; every fault one line."""
    if "sensing" not in document:
        return None
    from iqlsim.sim.bag import sensing_rows

    path = Path(run_dir) / SCANS_FILE
    table = load_scans(path if scans_npy is None else scans_npy, str(path))
    return sensing_rows(
        document["sensing"], table, str(Path(run_dir) / "sim.json"), str(path), float(trace["t"][-1])
    )


def bag_run(
    world: World, frame: Frame, waypoints_grid_m, config: SimConfig, trace, sensing: SensingRows | None = None
) -> BagRun:
    """A :class:`sim.bag.BagRun` of a run: the waypoints (in the grid's frame, as plans and
    paths hold them) and any replans' positions put in the run's frame, and what the bag's
    custom data records (nothing that names a place on this machine, so that the same run gives
    the same bytes anywhere)."""
    from iqlsim.sim.bag import BagRun

    about = {
        "iqlsim.world": world.name,
        "iqlsim.cell_size_m": repr(float(world.cell_size_m)),
        "iqlsim.robot": config.robot,
        "iqlsim.frame": frame.frame_id,
        "iqlsim.grid_origin": json.dumps([frame.x_m, frame.y_m, frame.yaw_rad]),
    }
    if sensing is not None:
        about["iqlsim.replan"] = sensing.mode
        about["iqlsim.lidar"] = sensing.lidar.model
        sensing = sensing.in_frame(frame)
    return BagRun(world, frame, frame.points_out(waypoints_grid_m), config, trace, about, sensing)


# -- writing ------------------------------------------------------------------------------------
def is_single_file(out: Path) -> bool:
    return out.suffix.lower() == ".mcap"


def check_bag_out(out: Path, storage: str) -> None:
    """Refuse, before any work, an ``--out`` the bag cannot replace: a FILE.mcap with another
    storage, a file or special file where a folder goes, a folder where the file goes, or a
    folder holding anything but a bag."""
    from iqlsim.io import check_out_dir, check_outputs

    check_out_dir(out.parent if str(out.parent) else Path("."))
    if is_single_file(out):
        if storage != "mcap":
            raise UsageError(
                f"--out {out}: a .mcap file holds MCAP storage, not {storage} (give a folder for --format {storage})"
            )
        if out.is_dir():
            raise UsageError(
                f"--out {out} is a folder: give a file name ending .mcap, or a folder name without it"
            )
        check_outputs(out.parent, [out.name])  # a pipe or a device is never replaced
        return
    if out.suffix.lower() == ".db3":
        raise UsageError(
            f"--out {out}: rosbag2 reads a sqlite3 bag as a folder (metadata.yaml beside the .db3): give a "
            "folder name, without .db3"
        )
    if os.path.lexists(out) and not out.is_dir():
        check_outputs(out.parent, [out.name])
        raise UsageError(f"--out {out} is a file: give a folder for the bag (or FILE.mcap for one MCAP file)")
    if out.is_dir():
        check_only_a_bag(out, f"--out {out}")


BAG_STORAGE_SUFFIXES = (".mcap", ".db3")
"""The storage files a rosbag2 folder holds beside its metadata.yaml."""


def check_only_a_bag(folder: Path, what: str) -> None:
    """Refuse a folder that holds anything but a bag's files (a rosbag2 ``metadata.yaml``, its
    ``.mcap`` or ``.db3`` storage), since writing a bag there replaces the folder whole."""
    held = sorted(folder.iterdir())
    others = [
        p.name
        for p in held
        if not (p.is_file() and (p.name == "metadata.yaml" or p.suffix in BAG_STORAGE_SUFFIXES))
    ]
    if others:
        shown = ", ".join(others[:3]) + (f" and {len(others) - 3} more" if len(others) > 3 else "")
        raise UsageError(
            f"{what} is a folder holding other files ({shown}), not a bag: a bag replaces its folder whole, "
            "so choose another --out (or move them)"
        )
    if held and not _is_rosbag2_metadata(folder / "metadata.yaml"):
        why = (
            "is not a rosbag2 bag's metadata (no rosbag2_bagfile_information)"
            if (folder / "metadata.yaml").exists()
            else "is missing"
        )
        raise UsageError(
            f"{what}: {folder / 'metadata.yaml'} {why}, so the folder is not a bag to replace: choose another --out"
        )


def _is_rosbag2_metadata(path: Path) -> bool:
    """Whether ``path`` is a rosbag2 ``metadata.yaml`` (a YAML mapping of ``rosbag2_bagfile_information``)."""
    import yaml

    try:
        if path.stat().st_size > MAX_SIM_JSON_BYTES:
            return False
        document = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False
    return isinstance(document, dict) and isinstance(document.get("rosbag2_bagfile_information"), dict)


def write_bag_out(run: BagRun, out: Path, storage: str, distro: str = "jazzy") -> dict[str, int]:
    """Write the bag to ``out`` whole or not at all (a temporary sibling, then a rename); an old
    bag there is replaced."""
    from iqlsim.io import _write_failed  # the one wording of an output that cannot be written
    from iqlsim.sim.bag import write_bag

    check_bag_out(out, storage)
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        # The bag's own name inside the temporary folder is the final one (rosbag2 records the
        # storage file's name in the metadata), so renaming changes no byte.
        temporary = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    except OSError as exc:  # named as the user gave it, not as the temporary it would have been
        raise _write_failed(out, exc) from None
    try:
        made = temporary / (out.stem if is_single_file(out) else out.name)
        counts = write_bag(made, run, storage, distro)
        if is_single_file(out):
            os.replace(made / f"{made.name}.mcap", out)
        else:
            old = None
            if out.is_dir():
                old = temporary / "old"
                os.rename(out, old)
            try:
                os.rename(made, out)
            except BaseException:
                if old is not None:
                    os.rename(old, out)
                raise
        return counts
    except OSError as exc:  # a full disk, say: named as the user gave it, not as the temporary
        raise _write_failed(out, exc) from None
    finally:
        shutil.rmtree(temporary, ignore_errors=True)


def bag_files(run: BagRun) -> dict[str, bytes]:
    """The MCAP bag of ``run`` as ``simulate --bag`` writes it into its ``--out``, as bytes
    ({``bag/metadata.yaml``, ``bag/bag.mcap``}), for the one atomic set of the run's outputs."""
    from iqlsim.sim.bag import write_bag

    with tempfile.TemporaryDirectory(prefix="iqlsim-bag-") as folder:
        made = Path(folder) / RUN_BAG
        write_bag(made, run, "mcap")
        return {
            f"{RUN_BAG}/{name}": (made / name).read_bytes() for name in ("metadata.yaml", f"{RUN_BAG}.mcap")
        }


def summary(counts: dict[str, int]) -> str:
    rows = max(counts.get("/odom", 0), 0)
    return f"{sum(counts.values()):,} messages on {len(counts)} topics ({rows:,} trace rows)"


def run_bag(args: argparse.Namespace) -> int:
    from iqlsim.sim.bag import require_rosbags

    out = Path(args.out)
    require_rosbags()  # one line saying how to install it, before anything is read
    check_bag_out(out, args.format)
    run = read_run(Path(args.run_dir), args)
    counts = write_bag_out(run, out, args.format, args.distro)
    size = out.stat().st_size if out.is_file() else sum(p.stat().st_size for p in out.iterdir())
    print(
        f"wrote {out}: {summary(counts)}, {size / 1024:.0f} KiB, {args.format} storage for ROS 2 {args.distro.title()}, frame 'map'"
    )
    return 0


def check_run_bag(out_dir: Path) -> None:
    """What ``simulate --bag`` checks before the physics: the ``ros`` extra is installed, and
    ``OUT/bag`` is a folder or nothing (its two files are checked with the run's others)."""
    from iqlsim.io import check_outputs
    from iqlsim.sim.bag import require_rosbags

    require_rosbags()
    folder = Path(out_dir) / RUN_BAG
    if os.path.lexists(folder) and not folder.is_dir():
        check_outputs(out_dir, [RUN_BAG])
        raise UsageError(f"{folder} is a file, where --bag writes a folder: move it, or choose another --out")
    check_outputs(folder, ("metadata.yaml", f"{RUN_BAG}.mcap"))
    if folder.is_dir():
        check_only_a_bag(folder, str(folder))


def settle_run_bag(out_dir: Path, bagged: bool, command: str) -> None:
    """After ``simulate`` wrote its outputs: with ``--bag``, remove from ``OUT/bag`` any other
    storage file an earlier bag left there (a ``bag.db3``), so that the folder is this run's bag
    alone; without it, say in one line that an ``OUT/bag`` there is an earlier run's, left as it
    was (it is the user's to keep or delete, as an old video.mp4 is)."""
    import sys

    folder = Path(out_dir) / RUN_BAG
    if bagged:
        for stale in folder.iterdir():
            if stale.suffix in BAG_STORAGE_SUFFIXES and stale.name != f"{RUN_BAG}.mcap" and stale.is_file():
                stale.unlink()
        return
    if (folder / "metadata.yaml").is_file():
        print(
            f"{command}: {folder} is an earlier run's bag, not this run's (left as it was): "
            f"'iqlsim bag {out_dir} --out {folder}' makes this run's, or delete it",
            file=sys.stderr,
        )
