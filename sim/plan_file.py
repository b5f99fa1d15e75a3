"""Reading and checking the ``plan.json`` that ``iqlsim plan`` writes, before anything runs.

Every problem is a :class:`SimError` naming the file and saying how to fix it, so that a bad
plan ends the command in one line and writes nothing.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iqlsim.sim.errors import SimError
from iqlsim.worlds import World
from iqlsim.worlds.frames import GRID, Frame, world_frame
from iqlsim.worlds.inputs import InputError, load_json, read_bytes, shown

_REQUIRED = {
    "world": str,
    "algo": str,
    "seed": int,
    "state": str,
    "converged": bool,
    "waypoints": list,
    "waypoints_m": list,
}
MAX_PLAN_BYTES = 64 * 1024 * 1024
"""A plan of the largest world (65 536 cells on its path) is a few MiB; a larger file is refused unread."""
CENTRE_TOLERANCE_M = 1e-6
"""How far a ``waypoints_m`` entry may sit from its cell's centre (JSON rounding, not drift)."""


@dataclass(frozen=True, eq=False)
class Plan:
    """A checked plan: cells and their centres in metres (world frame), start to goal."""

    source: str
    world: str
    algo: str
    seed: int
    state: str
    converged: bool
    waypoints: tuple[tuple[int, int], ...]
    waypoints_m: np.ndarray
    sha256: str | None = None

    def provenance(self) -> dict:
        """What ``sim.json`` records of the plan it drove."""
        return {
            "file": self.source,
            "sha256": self.sha256,
            "world": self.world,
            "algo": self.algo,
            "seed": self.seed,
            "state": self.state,
            "converged": self.converged,
            "waypoints": [list(cell) for cell in self.waypoints],
        }


def _type_name(kind: type) -> str:
    return {str: "a string", int: "an integer", bool: "true or false", list: "a list"}[kind]


def _pose_text(pose) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in pose) + "]"


def _frame_difference(recorded: object, frame: Frame, world_name: str) -> str | None:
    """What differs between a plan's recorded ``frame`` and its world's, in a few words (None
    if nothing): the frame's name, or where the grid's corner lies in it."""
    if not isinstance(recorded, dict):
        return (
            f"the plan's 'frame' must be an object with frame_id and grid_origin, got {shown(recorded, 40)}"
        )
    frame_id = recorded.get("frame_id")
    if frame_id != frame.frame_id:
        return f"the plan is in frame {shown(frame_id, 40)}, world '{world_name}' in '{frame.frame_id}'"
    origin = recorded.get("grid_origin")
    if not (
        isinstance(origin, list)
        and len(origin) == 3
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin)
    ):
        return f"the plan's frame has grid_origin {shown(origin, 40)}, not [x, y, yaw] numbers"
    expected = (frame.x_m, frame.y_m, frame.yaw_rad)
    if not max(abs(a - b) for a, b in zip(origin, expected)) <= CENTRE_TOLERANCE_M:
        return (
            f"the plan puts the grid's corner at {_pose_text(origin)} in frame '{frame.frame_id}', world "
            f"'{world_name}' at {_pose_text(expected)}"
        )
    return None


def plan_from_dict(data: object, world: World, source: str, sha256: str | None = None) -> Plan:
    """Check a plan object against ``world``; ``source`` names it in error messages."""
    again = "write it again with 'iqlsim plan'"
    if not isinstance(data, dict):
        raise SimError(f"{source}: a plan must be a JSON object, got {type(data).__name__} ({again})")
    missing = [key for key in _REQUIRED if key not in data]
    if missing:
        raise SimError(f"{source}: the plan lacks {', '.join(missing)} ({again})")
    for key, kind in _REQUIRED.items():
        value = data[key]
        wrong = not isinstance(value, kind) or (kind is int and isinstance(value, bool))
        if wrong:
            raise SimError(f"{source}: '{key}' must be {_type_name(kind)}, got {shown(value, 40)} ({again})")
    if data["world"] != world.name:
        raise SimError(
            f"{source}: the plan was made for world '{data['world'][:64]}', not '{world.name}' "
            f"(pass --world {data['world'][:64]}, or plan again on '{world.name}')"
        )
    frame = world_frame(world)
    recorded = data.get("frame", {"frame_id": GRID, "grid_origin": [0.0, 0.0, 0.0]})  # (older plans: grid)
    difference = _frame_difference(recorded, frame, world.name)
    if difference is not None:
        raise SimError(f"{source}: {difference} (plan again on this world)")
    cells = data["waypoints"]
    centres = data["waypoints_m"]
    if len(cells) < 2:
        raise SimError(
            f"{source}: the plan has {len(cells)} waypoint(s), nothing to drive "
            "(plan_found: false: the learner's greedy path did not reach the goal, 'iqlsim plan' exited 4; plan "
            "again with a longer budget, another --algo or --algo optimal)"
        )
    if len(centres) != len(cells):
        raise SimError(
            f"{source}: 'waypoints' has {len(cells)} entries but 'waypoints_m' has {len(centres)} ({again})"
        )
    checked = []
    for index, cell in enumerate(cells):
        if not (
            isinstance(cell, list)
            and len(cell) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) for v in cell)
        ):
            raise SimError(
                f"{source}: waypoint {index} must be [x, y] integers, got {shown(cell, 40)} ({again})"
            )
        x, y = cell
        if not (0 <= x < world.width and 0 <= y < world.height):
            raise SimError(
                f"{source}: waypoint {index} {cell} is off the {world.width}x{world.height} grid of "
                f"world '{world.name}' (the plan was made for another world file; plan again)"
            )
        if world.obstacles[y, x]:
            raise SimError(
                f"{source}: waypoint {index} {cell} is on an obstacle of world '{world.name}' "
                f"(the plan was made for another version of the world; plan again)"
            )
        centre = centres[index]
        if not (
            isinstance(centre, list)
            and len(centre) == 2
            and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in centre
            )
        ):
            raise SimError(
                f"{source}: waypoints_m[{index}] must be [x, y] numbers in metres, got {shown(centre, 40)} ({again})"
            )
        expected = tuple(frame.points_out([world.cell_centre_m(x, y)])[0])
        if max(abs(centre[0] - expected[0]), abs(centre[1] - expected[1])) > CENTRE_TOLERANCE_M:
            made = data.get("cell_size_m")
            fix = (
                f"the plan was made on {made:g} m cells: give --cell-size {made:g}"
                if isinstance(made, (int, float))
                and not isinstance(made, bool)
                and made > 0
                and made != world.cell_size_m
                else "the plan used another cell size; plan again"
            )
            raise SimError(
                f"{source}: waypoints_m[{index}] {centre} is not the centre {[round(float(v), 9) for v in expected]} of cell {cell} "
                f"with {world.cell_size_m:g} m cells ({fix})"
            )
        checked.append((x, y))
    if tuple(checked[0]) != tuple(world.start):
        raise SimError(
            f"{source}: the plan starts at {list(checked[0])} but the world's start is {list(world.start)} "
            f"(plan again on this world)"
        )
    return Plan(
        source=source,
        world=data["world"],
        algo=data["algo"],
        seed=data["seed"],
        state=data["state"],
        converged=data["converged"],
        waypoints=tuple(checked),
        waypoints_m=np.array([world.cell_centre_m(x, y) for x, y in checked], dtype=float),
        sha256=sha256,
    )


def read_plan(path: str | Path, world: World) -> Plan:
    """Read ``path`` (a ``plan.json``) and check it against ``world``."""
    source = str(path)
    fix = "give the plan.json that 'iqlsim plan' wrote"
    try:
        raw = read_bytes(
            path, "plan", MAX_PLAN_BYTES, missing="write one with 'iqlsim plan --out DIR', or check the path"
        )
        data = load_json(raw, source, "plan", fix)
    except InputError as exc:
        raise SimError(str(exc)) from None
    return plan_from_dict(data, world, source, sha256=hashlib.sha256(raw).hexdigest())
