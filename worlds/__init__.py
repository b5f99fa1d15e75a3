"""What the map is: world files, their validation and the 8-connected lattice.

The names below are imported on first use (PEP 562), not with the package: ``iqlsim.worlds``'s
light modules (:mod:`worlds.inputs`, :mod:`worlds.limits`) then load without numpy, which is
most of what ``iqlsim --help`` would otherwise cost.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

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
_FROM_LATTICE = {"ACTION_NAMES", "MOVES", "N_ACTIONS", "move_target", "reachable"}  # the rest: world

if TYPE_CHECKING:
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


def __getattr__(name: str):
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = "lattice" if name in _FROM_LATTICE else "world"
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
