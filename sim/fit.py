"""Planning for the robot's size: the world a plan for a robot is made on, or a refusal.

A robot needs its centre ``R = footprint radius + clearance margin`` from every obstacle
(:attr:`SimConfig.clearance_needed_m`). Plans for it are made in the grid's configuration space
(:func:`worlds.cspace.inflate`): the cells whose centres are nearer than ``R`` to an obstacle
are obstacles too, so that every path a planner can produce keeps ``R`` (the proof is in
:mod:`worlds.cspace`) and the margin is left for the follower's tracking error. A world whose
start and goal are not connected in that space is refused before any training, naming the
narrowest passage and the cell size or robot that would pass.

A native world's cells are abstract (the paper's grids have no scale), so ``--cell-size``
may scale them, and ``--cell-size fit`` scales them just enough that nothing of the grid as
drawn is lost for the robot. An imported map's cells are fixed in metres by the map: its
cell size is chosen when it is imported (``world import --robot``).
"""

from __future__ import annotations

import dataclasses
import math

from iqlsim.sim.config import FIT, SimConfig
from iqlsim.sim.errors import SimError
from iqlsim.worlds import World
from iqlsim.worlds.cspace import bottleneck, clearance_cells, inflate, passing_cell_size_m
from iqlsim.worlds.frames import world_frame
from iqlsim.worlds.lattice import reachable

METRIC_FORMATS = ("ros_map_server", "png")
"""Imported maps whose cells are metres of a real map, which scaling would falsify."""


def is_metric(world: World) -> bool:
    """True for a world imported from a map measured in metres (a ROS map or an image)."""
    return (world.metadata or {}).get("format") in METRIC_FORMATS


def fit_cell_size_m(world: World, config: SimConfig) -> float:
    """The smallest cell size, to the centimetre and at least the world's own, at which the
    robot's configuration space loses no free cell of the grid as drawn."""
    clearance = clearance_cells(world.obstacles)
    free = clearance[~world.obstacles]
    tightest = float(free.min()) if free.size else 0.5
    return max(world.cell_size_m, passing_cell_size_m(tightest, config.clearance_needed_m))


def scaled(world: World, cell_size: float | str | None, config: SimConfig) -> World:
    """``world`` with the cell size ``--cell-size`` asks for (metres, ``fit``, or None: its own)."""
    if cell_size is None:
        return world
    if is_metric(world):
        raise SimError(
            f"{world.source}: --cell-size cannot rescale '{world.name}', a map imported at "
            f"{world.cell_size_m:g} m cells (its metres are the map's): import the map again with "
            f"'iqlsim world import ... --robot {config.robot}' or '--cell-size M'"
        )
    size = fit_cell_size_m(world, config) if cell_size == FIT else float(cell_size)
    return world if size == world.cell_size_m else dataclasses.replace(world, cell_size_m=size)


def _presets_needing_at_most(clearance_m: float) -> list[str]:
    from iqlsim.sim.robots import resolve_robot, robot_names

    return [name for name in robot_names() if resolve_robot(name).config().clearance_needed_m <= clearance_m]


def _place(world: World, cell: tuple[int, int]) -> str:
    frame = world_frame(world)
    x_m, y_m = frame.points_out([world.cell_centre_m(*cell)])[0]
    return f"cell {list(cell)} ({x_m:.2f}, {y_m:.2f} m in frame '{frame.frame_id}')"


def robot_world(world: World, config: SimConfig) -> World:
    """The configuration space of ``world`` for the robot of ``config``, as a :class:`World`
    (same name, start and goal; ``metadata.configuration_space`` says what was inflated).

    Raises :class:`SimError` when the robot cannot get from the start to the goal: one line
    with the narrowest passage of the widest way and what would pass.
    """
    need = config.clearance_needed_m
    blocked = inflate(world.obstacles, world.cell_size_m, need)
    if (
        blocked[world.start[1], world.start[0]]
        or blocked[world.goal[1], world.goal[0]]
        or not (reachable(blocked, world.start)[world.goal[1], world.goal[0]])
    ):
        way = bottleneck(clearance_cells(world.obstacles), world.start, world.goal)
        raise SimError(_refusal(world, config, way.clearance_cells, way.cell))
    inflated = blocked & ~world.obstacles
    metadata = dict(world.metadata or {})
    metadata["configuration_space"] = {
        "robot": config.robot,
        "clearance_needed_m": round(need, 9),
        "inflated_cells": int(inflated.sum()),
    }
    return dataclasses.replace(world, obstacles=blocked, metadata=metadata)


def _refusal(world: World, config: SimConfig, narrowest_cells: float, cell: tuple[int, int]) -> str:
    need = config.clearance_needed_m
    have = narrowest_cells * world.cell_size_m
    what = (
        f"{config.robot} needs {need:.3g} m between its centre and any obstacle (footprint radius "
        f"{config.footprint_radius_m:.3g} m + margin {config.clearance_margin_m:g} m)"
    )
    if cell == world.start:
        where = f"the start, {_place(world, cell)}, is only {have:.3g} m from one"
    elif cell == world.goal:
        where = f"the goal, {_place(world, cell)}, is only {have:.3g} m from one"
    else:
        where = (
            f"the widest way from the start {list(world.start)} to the goal {list(world.goal)} narrows "
            f"to {have:.3g} m at {_place(world, cell)}"
        )
    others = [name for name in _presets_needing_at_most(have) if name != config.robot]
    robot_fix = f"a robot needing at most {have:.3g} m" + (
        f" (--robot {' or '.join(others)})" if others else ""
    )
    if is_metric(world):
        fix = (
            f"import the map again with 'iqlsim world import ... --robot {config.robot}' (it chooses the "
            f"cell size and the endpoints), or use {robot_fix}"
        )
    else:
        passing = passing_cell_size_m(narrowest_cells, need)
        fix = f"scale the grid with --cell-size {passing:g} (or --cell-size fit), or use {robot_fix}"
    return f"{world.source}: {what}, but {where} ({world.cell_size_m:g} m cells): {fix}"


def check_plan_fits(world: World, config: SimConfig, cells, source: str) -> None:
    """Refuse a plan that takes the robot nearer an obstacle than it needs: a plan made for a
    smaller robot, or on another cell size. ``cells`` are the plan's [x, y] cells; a diagonal
    move passes the corner of the two cells beside it, so those are checked too."""
    need = config.clearance_needed_m
    clearance = clearance_cells(world.obstacles) * world.cell_size_m
    cells = [tuple(cell) for cell in cells]
    for index, (x, y) in enumerate(cells):
        passed = [(x, y)]
        if index and abs(x - cells[index - 1][0]) == 1 and abs(y - cells[index - 1][1]) == 1:
            px, py = cells[index - 1]
            passed += [(x, py), (px, y)]
        for cx, cy in passed:
            have = float(clearance[cy, cx])
            if have >= need - 1e-9:
                continue
            anyway = have - config.footprint_radius_m
            hint = (
                f", or accept less margin with --clearance-margin-m {math.floor(anyway * 1000) / 1000:g}"
                if anyway > 0
                else ""
            )
            beside = "" if (cx, cy) == (x, y) else f" (passing cell {[cx, cy]})"
            raise SimError(
                f"{source}: waypoint {index} {[x, y]}{beside} is {have:.3g} m from an obstacle, but "
                f"{config.robot} needs {need:.3g} m (the plan was made for a smaller robot or other cells): "
                f"plan again with --robot {config.robot}{hint}"
            )
