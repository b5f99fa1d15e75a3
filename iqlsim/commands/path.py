"""``iqlsim path export``: a plan as a path other tools read (a ROS nav_msgs/Path, or a CSV)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from iqlsim.errors import UsageError
from iqlsim.sim.errors import SimError
from iqlsim.worlds.inputs import InputError, load_json, read_bytes


def _read_plan_document(path: Path) -> dict:
    """``plan.json`` as a dict with at least two ``waypoints_m`` points (else one line)."""
    from iqlsim.sim.plan_file import MAX_PLAN_BYTES

    again = "give the plan.json that 'iqlsim plan' or 'iqlsim run' wrote"
    try:
        data = load_json(read_bytes(path, "plan", MAX_PLAN_BYTES, missing=again), str(path), "plan", again)
    except InputError as exc:
        raise SimError(str(exc)) from None
    points = data.get("waypoints_m") if isinstance(data, dict) else None
    if not isinstance(points, list) or not all(
        isinstance(p, list)
        and len(p) == 2
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in p)
        for p in points
    ):
        raise SimError(f"{path}: 'waypoints_m' must be a list of [x, y] metres ({again})")
    if len(points) < 2:
        raise SimError(f"{path}: the plan has {len(points)} waypoint(s), no path to export (plan again)")
    return data


def run_export(args: argparse.Namespace) -> int:
    from iqlsim.io import write_text_atomic
    from iqlsim.sim.path_file import export_path

    out = Path(args.out)
    if out.is_dir():
        raise UsageError(
            f"--out {out} is a folder: give the file to write (for example {out / 'plan_path.yaml'})"
        )
    document = _read_plan_document(Path(args.plan))
    text = export_path(document, args.format)
    write_text_atomic(out, text)
    frame = document.get("frame", {}).get("frame_id", "grid")
    print(f"wrote {out}: {len(document['waypoints_m'])} poses in frame '{frame}' ({args.format})")
    return 0


FORMATS = ("nav_path", "echo", "csv")
""":data:`sim.path_file.FORMATS`, named here so that building the parser loads no numpy
(``tests/test_startup.py`` holds the two equal)."""


def register(subparsers) -> None:
    path = subparsers.add_parser("path", help="export a plan as a ROS nav_msgs/Path or a CSV")
    actions = path.add_subparsers(
        dest="path_command", required=True, parser_class=type(path), metavar="ACTION"
    )
    export = actions.add_parser(
        "export",
        help="write a plan's waypoints as poses (position, orientation, frame_id)",
        description="Write PLAN.json's waypoints as poses facing along the path, in the plan's frame: "
        "nav_path (a nav_msgs/Path as one YAML document: yaml.safe_load and "
        "'ros2 topic pub /plan nav_msgs/msg/Path \"$(cat FILE)\"' read it as it is, the latter up to about 550 "
        "poses: Linux passes one argument of under 131072 bytes, at about 235 a pose; publish a longer one from "
        "a node or a bag ('iqlsim bag'), or drive it here as --format csv), echo (the same "
        "message exactly as 'ros2 topic echo --full-length' prints it, ending in '---') or csv "
        "(x,y,yaw,frame_id). 'iqlsim simulate --path FILE' drives any of them, or any CSV of x,y in metres.",
    )
    export.add_argument(
        "plan", metavar="PLAN.json", help="a plan.json written by 'iqlsim plan' or 'iqlsim run'"
    )
    export.add_argument(
        "--format",
        required=True,
        choices=FORMATS,
        help="nav_path (YAML that ros2 topic pub and yaml.safe_load read), echo (as ros2 topic echo prints it) "
        "or csv",
    )
    export.add_argument("--out", required=True, metavar="FILE", help="the file to write")
    export.set_defaults(func=run_export)
