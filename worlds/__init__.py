"""What the map is: world files, their validation and the 8-connected lattice."""

from iqlsim.worlds.lattice import ACTION_NAMES, MOVES, N_ACTIONS, move_target, reachable
from iqlsim.worlds.world import (
    Problem,
    World,
    WorldError,
    bundled_world_names,
    bundled_world_path,
    load_world,
    load_world_checked,
    parse_world,
    parse_world_checked,
    resolve_world,
)

__all__ = [
    "ACTION_NAMES",
    "MOVES",
    "N_ACTIONS",
    "Problem",
    "World",
    "WorldError",
    "bundled_world_names",
    "bundled_world_path",
    "load_world",
    "load_world_checked",
    "move_target",
    "parse_world",
    "parse_world_checked",
    "reachable",
    "resolve_world",
]
