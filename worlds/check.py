"""Warnings for worlds that load but are probably not what the author meant.

These never stop a world from being used (the paper's planners run on them); ``iqlsim world
validate`` prints them so that an author notices a slip such as a goal typed one cell from the
start, or a start walled in so tightly that most first moves are collisions.
"""

from __future__ import annotations

from iqlsim.worlds.lattice import N_ACTIONS, legal_moves
from iqlsim.worlds.world import Problem, World

BOXED_IN_MAX_MOVES = 2
"""A start (or goal) with at most this many legal moves of the eight is reported as boxed in."""


def check_world(world: World, marks: dict[str, tuple[int | None, int | None]] | None = None) -> list[Problem]:
    """Warnings (``severity="warning"``) for a valid ``world``, placed at ``marks[key]`` if known."""
    marks = marks or {}
    warnings: list[Problem] = []

    def warn(key: str, message: str, fix: str) -> None:
        line, col = marks.get(key, (None, None))
        warnings.append(Problem(line, col, message, fix, severity="warning"))

    (sx, sy), (gx, gy) = world.start, world.goal
    if max(abs(sx - gx), abs(sy - gy)) == 1:
        warn(
            "goal",
            f"the goal {[gx, gy]} is next to the start {[sx, sy]}, one move solves the world",
            "move the goal further away unless a one-step world is intended",
        )
    legal = legal_moves(world.obstacles)
    for key, (x, y) in (("start", world.start), ("goal", world.goal)):
        moves = int(legal[:, y, x].sum())
        if moves <= BOXED_IN_MAX_MOVES:
            warn(
                key,
                f"the {key} {[x, y]} is boxed in: {moves} of its {N_ACTIONS} moves {'is' if moves == 1 else 'are'} legal",
                f"clear some obstacles around the {key}; diagonal moves may not cut corners",
            )
    return warnings
