"""Training budgets that follow the map: how long an episode may run and how many episodes a
run may take, derived from the world unless given (``docs/planner.md``, "Budgets").

``max_steps`` 0 (the default) cuts an episode after ``steps_per_free_cell`` moves per free cell,
never fewer than :data:`MIN_EPISODE_STEPS` (the fixed cut used before the budgets followed
the map). An episode of the exploring learners is close to a random walk, whose time to find
a given cell grows with the free area, so a cut that grows with it lets the first episodes of a
200x100 map reach the goal instead of ending at 1,000 moves wherever they are.

``max_episodes`` 0 gives ``episodes_per_move`` episodes per move of the route from start to
goal (the fewest 8-connected moves, corners not cut), counting at least :data:`MIN_ROUTE_MOVES`
moves: one-step learning carries the goal's value back about one move per episode, so the
episodes a run needs grow with the route. The protocols set ``episodes_per_move`` (settled 200,
paper 40), which on the paper's worlds (routes under 25 moves) gives their fixed 5,000 and 1,000.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from iqlsim.planner.config import MAX_COUNT, PlannerConfig
from iqlsim.worlds import World
from iqlsim.worlds.lattice import step_distances

MIN_EPISODE_STEPS = 1000
MIN_ROUTE_MOVES = 25


@dataclass(frozen=True)
class Budget:
    """The budget a run trains with, and what it was derived from."""

    max_steps: int
    max_episodes: int
    free_cells: int
    route_moves: int  # fewest moves from start to goal; -1 if the goal cannot be reached
    derived: tuple[str, ...]  # the fields taken from the map rather than given
    capped: bool = False  # the derived max_episodes was cut at max_derived_episodes

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "derived": list(self.derived)}


def route_moves(world: World) -> int:
    """The fewest 8-connected moves from start to goal (corners not cut), or -1 if there is no
    route."""
    return int(step_distances(world.obstacles, world.start)[world.goal[1], world.goal[0]])


def map_budget(world: World, config: PlannerConfig) -> Budget:
    """``config``'s budget on ``world``: its ``max_steps`` and ``max_episodes``, each derived
    from the map when it is 0."""
    free = int((~world.obstacles).sum())
    moves = route_moves(world)
    derived = []
    capped = False
    max_steps, max_episodes = config.max_steps, config.max_episodes
    if max_steps == 0:
        max_steps = max(MIN_EPISODE_STEPS, math.ceil(config.steps_per_free_cell * free))
        derived.append("max_steps")
    if max_episodes == 0:
        max_episodes = math.ceil(config.episodes_per_move * max(MIN_ROUTE_MOVES, moves))
        if config.max_derived_episodes and max_episodes > config.max_derived_episodes:
            max_episodes, capped = config.max_derived_episodes, True
        derived.append("max_episodes")
    return Budget(
        max_steps=min(max_steps, MAX_COUNT),
        max_episodes=max(1, min(max_episodes, MAX_COUNT)),
        free_cells=free,
        route_moves=moves,
        derived=tuple(derived),
        capped=capped,
    )
