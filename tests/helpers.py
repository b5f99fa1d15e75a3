"""Small worlds written inline, so each test shows the map it is about."""

from __future__ import annotations

from iqlsim.worlds import World, parse_world


def grid_world(*rows: str, name: str = "tiny", cell_size: float = 0.5) -> World:
    """A world from grid rows given top (north) row first."""
    text = f"name: {name}\ncell_size: {cell_size}\ngrid: |\n" + "".join(f"  {row}\n" for row in rows)
    return parse_world(text, f"{name}.yaml")


#: A 9x4 world with a wall between start and goal (the planner tests' small case).
SMALL = grid_world(
    "........G",
    "...###...",
    ".....#...",
    "S....#...",
    name="small",
)

#: A 10x6 world whose walls make a trap in front of the start.
TRAP = grid_world(
    "..........",
    "..####....",
    ".....#....",
    "S....#..G.",
    ".....#....",
    "..####....",
    name="trap",
)

#: A 5x3 world with a wall between start and goal: for the tests that run the plain reference
#: loop (slow by design), so that they stay short while every branch is still taken.
CORNER = grid_world(
    "....G",
    ".##..",
    "S....",
    name="corner",
)
