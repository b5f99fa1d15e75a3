"""New worlds: an empty grid, or a random one that is guaranteed solvable.

Start and goal sit in opposite corners (bottom-left and top-right) so that the planners have
the whole grid to cross. A random world draws each cell as an obstacle with probability
``density`` from the given ``rng`` (the start's and goal's neighbours are kept free); when no draw out of ``MAX_DRAWS`` connects start and goal,
the last draw gets a random monotone corridor carved through it, so the result depends on the
seed alone. :func:`with_walkers` adds a group of seeded random walkers (worlds/dynamics.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from iqlsim.worlds.dynamics import Dynamics, WalkerSpec, expand_walkers
from iqlsim.worlds.lattice import reachable
from iqlsim.worlds.world import DEFAULT_CELL_SIZE_M, World

MAX_DRAWS = 100
WALKER_SPEED_M_S = 1.0
"""The speed ``world new --walkers`` gives its walkers: an unhurried indoor walk."""


def _corners(width: int, height: int) -> tuple[tuple[int, int], tuple[int, int]]:
    if width * height < 2:
        raise ValueError("a world needs at least two cells, one for the start and one for the goal")
    return (0, 0), (width - 1, height - 1)


def empty_world(
    width: int, height: int, name: str = "empty", cell_size_m: float = DEFAULT_CELL_SIZE_M
) -> World:
    """A ``width`` x ``height`` world without obstacles, start bottom-left, goal top-right."""
    start, goal = _corners(width, height)
    return World(
        name=name,
        description=f"empty {width}x{height} world",
        cell_size_m=cell_size_m,
        obstacles=np.zeros((height, width), dtype=bool),
        start=start,
        goal=goal,
        metadata={"generator": "empty"},
    )


def _carve(
    obstacles: np.ndarray, start: tuple[int, int], goal: tuple[int, int], rng: np.random.Generator
) -> None:
    """Clear a 4-connected staircase from start to goal, each step right or up at random."""
    x, y = start
    obstacles[y, x] = False
    while (x, y) != goal:
        go_right = y == goal[1] or (x != goal[0] and rng.random() < 0.5)
        x, y = (x + 1, y) if go_right else (x, y + 1)
        obstacles[y, x] = False


def random_world(
    width: int,
    height: int,
    density: float,
    rng: np.random.Generator,
    name: str = "random",
    cell_size_m: float = DEFAULT_CELL_SIZE_M,
) -> World:
    """A random world whose goal is reachable from its start (see the module docstring)."""
    if not 0.0 <= density < 1.0:
        raise ValueError(f"density must be in [0, 1), got {density}")
    start, goal = _corners(width, height)
    draws, carved = 0, False
    while True:
        draws += 1
        obstacles = rng.random((height, width)) < density
        # Clear the start's and the goal's neighbours: a random world should be hard because of
        # its clutter, not because its start or goal happens to be walled in (check_world).
        for x, y in (start, goal):
            obstacles[max(0, y - 1) : y + 2, max(0, x - 1) : x + 2] = False
        if reachable(obstacles, start)[goal[1], goal[0]]:
            break
        if draws == MAX_DRAWS:
            _carve(obstacles, start, goal, rng)
            carved = True
            break
    return World(
        name=name,
        description=f"random {width}x{height} world, obstacle density {density:g}",
        cell_size_m=cell_size_m,
        obstacles=obstacles,
        start=start,
        goal=goal,
        metadata={
            "generator": "random",
            "density": float(density),
            "draws": draws,
            "carved": carved,
            "obstacle_fraction": round(float(obstacles.mean()), 4),
        },
    )


def with_walkers(world: World, count: int, seed: int, speed_m_s: float = WALKER_SPEED_M_S) -> World:
    """``world`` with a ``walkers:`` group of ``count`` over the whole grid, seeded by ``seed``
    (as a world file declaring it reads back). Raises ValueError if the grid has too few cells
    for them to set off from."""
    spec = WalkerSpec(count=count, speed=float(speed_m_s), seed=seed)
    bodies = expand_walkers(spec, 0, world.obstacles, world.cell_size_m, world.start, world.goal)
    return dataclasses.replace(world, dynamics=Dynamics(walkers=(spec,), bodies=bodies))
