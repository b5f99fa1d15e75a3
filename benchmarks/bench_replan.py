"""How long a replan takes: each learner warm-started from its Q-table, against the exact
references solved again, on the paper worlds and a 100 x 100 map.

    .venv/bin/python benchmarks/bench_replan.py [--repeats 5] [--episodes 300] [--worlds two_walls,...]

The problem is the one a run meets (sim.replan): the robot, partway along its plan, finds the way
ahead closed. On each world's configuration space for the Burger (0.205 m of clearance), the
exact shortest path is the route; a block of 2 x 2 cells is put on it 40 % of the way along (the
first such place, moving on, that leaves the goal reachable), and the replan starts from the
route's cell 20 % of the way along. Each planner first plans on the unchanged map (untimed: for a
learner that is its full training, the table the warm start begins from), then replans on the
changed map from that cell, ``--repeats`` times from the same table (restored before each, so
every repeat does the same work); a first, untimed replan compiles what numba compiles.

The figure is the wall time of ``planner.plan(changed_world)`` (what timing.json records in a
run): the median over the repeats, in milliseconds, with its ratio against the ``shortest``
reference's re-solve measured in the same run (the classical baseline, a Dijkstra from scratch),
and whether the replan gave a path round the block and its length.

The worlds: two_walls, mixed_obstacles, u_trap, corridors, clutter (20 x 20, 0.5 m cells) and a
random 100 x 100 world of 10 % obstacles (``worlds.generate.random_world``, seed 0, 0.5 m cells).
The learners' first plans on the 100 x 100 map take their full budget (minutes for all four).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import numpy as np

from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.model import build_model
from iqlsim.planner.reference import reference_path
from iqlsim.replan import LearnerPlanner, online_planner
from iqlsim.sim.fit import robot_world
from iqlsim.sim.robots import resolve_robot
from iqlsim.worlds import resolve_world
from iqlsim.worlds.generate import random_world
from iqlsim.worlds.lattice import reachable

PAPER_WORLDS = ("two_walls", "mixed_obstacles", "u_trap", "corridors", "clutter")
ALGOS = ("shortest", "optimal", "cql", "sarsa", "nnql", "iql")
BLOCK_CELLS = 2


def the_worlds(names):
    config = resolve_robot("burger").config()
    for name in names:
        if name == "random100":
            world = random_world(100, 100, 0.1, np.random.default_rng(0), name="random100")
        else:
            world = resolve_world(name)
        yield robot_world(world, config)


def replan_problem(world):
    """(the changed world with the robot's cell as its start, that cell, the blocked cells)."""
    route = reference_path(build_model(world, PlannerConfig()), "shortest")
    start = route[len(route) // 5]
    for k in range(int(len(route) * 0.4), len(route) - 2):
        x, y = route[k]
        obstacles = world.obstacles.copy()
        obstacles[y : y + BLOCK_CELLS, x : x + BLOCK_CELLS] = True
        goal = world.goal
        if obstacles[start[1], start[0]] or obstacles[goal[1], goal[0]]:
            continue
        if reachable(obstacles, start)[goal[1], goal[0]]:
            changed = dataclasses.replace(world, obstacles=obstacles, start=start)
            return changed, start, (x, y)
    raise SystemExit(f"{world.name}: no block on the route leaves the goal reachable")


def time_replans(planner, changed, repeats: int) -> tuple[list[float], object]:
    table = planner.q.copy() if isinstance(planner, LearnerPlanner) else None

    def once():
        if table is not None:
            planner.q = table.copy()
        began = time.perf_counter()
        result = planner.plan(changed)
        return (time.perf_counter() - began) * 1000.0, result

    once()  # compiles what numba compiles for this map's shapes
    times, result = [], None
    for _ in range(repeats):
        ms, result = once()
        times.append(ms)
    return times, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=300, help="a learner's replan budget (run's default)")
    parser.add_argument("--worlds", default=",".join((*PAPER_WORLDS, "random100")))
    parser.add_argument("--algos", default=",".join(ALGOS))
    args = parser.parse_args()
    algos = args.algos.split(",")
    print(
        f"replan wall time, median of {args.repeats} (ms); x shortest = against the shortest reference's "
        f"re-solve in the same run; learners warm-started, at most {args.episodes} episodes"
    )
    print(f"{'world':<16} {'algo':<9} {'first plan s':>12} {'replan ms':>10} {'x shortest':>10}  path")
    for world in the_worlds(args.worlds.split(",")):
        changed, start, block = replan_problem(world)
        baseline = None
        rows = []
        for algo in algos:
            planner = online_planner(algo, 0, PlannerConfig(), args.episodes)
            began = time.perf_counter()
            planner.plan(world)
            first_s = time.perf_counter() - began
            times, result = time_replans(planner, changed, args.repeats)
            median = statistics.median(times)
            if algo == "shortest":
                baseline = median
            cells = result.cells
            blocked = cells is not None and any(changed.obstacles[y, x] for x, y in cells)
            path = (
                "none"
                if cells is None
                else f"{len(cells)} cells" + (" (through the block!)" if blocked else "")
            )
            rows.append((algo, first_s, median, path))
        for algo, first_s, median, path in rows:
            ratio = f"{median / baseline:10.1f}" if baseline else f"{'-':>10}"
            print(f"{world.name:<16} {algo:<9} {first_s:12.2f} {median:10.2f} {ratio}  {path}")
        print(f"{'':<16} (from cell {list(start)}, block at {list(block)}, {world.width}x{world.height})")


if __name__ == "__main__":
    main()
