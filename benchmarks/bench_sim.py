"""How fast the physics check runs: real-time factor against world size, and the cost of each picture.

    .venv/bin/python benchmarks/bench_sim.py [--repeats 3] [--big-repeats 1] [--sizes 20,64,128,256]

The real-time factor is simulated seconds per wall-clock second of ``sim.runner.simulate``
driving the exact shortest path (the planner's Dijkstra reference), with everything a real run
does: 240 Hz physics, the PD follower, contact checks at every physics step and a clearance
query at every control step. No video, no snapshots. It is measured on each bundled paper world
and on random worlds of 10 % obstacle density (``worlds.generate.random_world``, seed 0, 0.5 m
cells like the paper worlds, so the 0.2 m robot fits every free cell) of growing size, with the
number of static bodies and box shapes the scene is built from. Beside it, the same seconds of
bare ``stepSimulation`` show what the Python around the physics costs, and the CPU time of the run
what it costs when it has a core to itself (the machine may be shared).
Each figure is the best of ``--repeats`` runs (``--big-repeats`` for worlds of 128 cells or more).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import matplotlib.pyplot as plt
import numpy as np

from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.plan import plan
from iqlsim.sim.config import SimConfig
from iqlsim.sim.render import SnapshotStudio, clearance_figure, final_pose, torque_figure
from iqlsim.sim.runner import simulate
from iqlsim.sim.stepper import Stepper
from iqlsim.worlds import resolve_world
from iqlsim.worlds.generate import random_world

WORLDS = ("two_walls", "mixed_obstacles")
RANDOM_SIZES = (20, 64, 128, 256)
RANDOM_DENSITY = 0.1
#: Worlds at least this wide are timed ``--big-repeats`` times, not ``--repeats``.
BIG_CELLS = 128


def best_of(repeats: int, work) -> tuple[float, object]:
    best, value = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        value = work()
        best = min(best, time.perf_counter() - start)
    return best, value


def timed_run(world, waypoints, config: SimConfig) -> tuple[float, float, object]:
    """(wall s, CPU s, run) of one ``simulate``."""
    wall, cpu = time.perf_counter(), time.process_time()
    run = simulate(world, waypoints, config)
    return time.perf_counter() - wall, time.process_time() - cpu, run


def scene_size(world, config: SimConfig) -> tuple[int, int]:
    """(static obstacle bodies, box shapes) of the world's scene."""
    stepper = Stepper(world, config)
    try:
        x, y = world.cell_centre_m(*world.start)
        stepper.reset(x, y, 0.0)
        return len(stepper.scene.obstacle_bodies), len(stepper.scene.box_shapes)
    finally:
        stepper.close()


def bare_physics_s(world, config: SimConfig, seconds: float) -> float:
    """Wall time of ``seconds`` of stepSimulation alone, robot standing still."""
    stepper = Stepper(world, config)
    try:
        x, y = world.cell_centre_m(*world.start)
        stepper.reset(x, y, 0.0)
        steps = int(seconds * config.physics_hz)
        step_simulation = stepper.client.stepSimulation
        start = time.perf_counter()
        for _ in range(steps):
            step_simulation()
        return time.perf_counter() - start
    finally:
        stepper.close()


def clearance_query_us(world, config: SimConfig, queries: int = 2000) -> float:
    stepper = Stepper(world, config)
    try:
        x, y = world.cell_centre_m(*world.start)
        stepper.reset(x, y, 0.0)
        start = time.perf_counter()
        for _ in range(queries):
            stepper.scene.clearance_m(stepper.robot.body, x, y, config.chassis_radius_m)
        return (time.perf_counter() - start) / queries * 1e6
    finally:
        stepper.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--repeats", type=int, default=3, help="runs per figure; the best is kept (default: 3)"
    )
    parser.add_argument(
        "--big-repeats",
        type=int,
        default=1,
        help=f"runs per figure on worlds of {BIG_CELLS} cells or more (default: 1)",
    )
    parser.add_argument(
        "--sizes",
        default=",".join(map(str, RANDOM_SIZES)),
        help="random world sizes, comma-separated (default: %(default)s)",
    )
    args = parser.parse_args()
    config = SimConfig()
    print(
        f"physics {config.physics_hz} Hz, control {1 / config.control_dt_s:.0f} Hz, {config.solver_iterations} solver iterations"
    )
    print()
    print(
        f"{'world':<18}{'bodies':>7}{'boxes':>7}{'sim s':>8}{'wall s':>9}{'real-time x':>13}"
        f"{'CPU x':>8}{'bare physics x':>16}{'clearance us':>14}"
    )
    worlds = [resolve_world(name) for name in WORLDS]
    for size in (int(text) for text in args.sizes.split(",") if text):
        world = random_world(size, size, RANDOM_DENSITY, np.random.default_rng(0))
        worlds.append(dataclasses.replace(world, name=f"random {size}x{size}"))
    last = None
    for world in worlds:
        repeats = args.big_repeats if max(world.width, world.height) >= BIG_CELLS else args.repeats
        waypoints = np.array(
            plan(world, "shortest", 0, PlannerConfig()).to_dict()["waypoints_m"], dtype=float
        )
        runs = [timed_run(world, waypoints, config) for _ in range(repeats)]
        wall_s, cpu_s = min(r[0] for r in runs), min(r[1] for r in runs)
        run = runs[-1][2]
        sim_s = float(run.trace.t[-1])
        bare_s = min(bare_physics_s(world, config, sim_s) for _ in range(repeats))
        query_us = clearance_query_us(world, config)
        bodies, boxes = scene_size(world, config)
        print(
            f"{world.name:<18}{bodies:>7}{boxes:>7}{sim_s:>8.1f}{wall_s:>9.2f}{sim_s / wall_s:>13.1f}"
            f"{sim_s / cpu_s:>8.1f}{sim_s / bare_s:>16.1f}{query_us:>14.1f}",
            flush=True,
        )
        if world.name in WORLDS:
            last = (world, waypoints, run)

    world, waypoints, run = last
    print()
    print(f"picture costs on {world.name} ({config.snapshot_px} px wide), best of {args.repeats}:")
    studio_s, studio = best_of(1, lambda: SnapshotStudio(world, config))
    pose = final_pose(run.trace)
    top_s, _ = best_of(args.repeats, lambda: studio.top(waypoints, run.trace.xy, pose))
    perspective_s, _ = best_of(args.repeats, lambda: studio.perspective(waypoints, run.trace.xy, pose))
    frame_s, _ = best_of(args.repeats, lambda: studio.top(waypoints, run.trace.xy, pose, config.video_px))
    studio.close()

    def plot(make):
        figure = make(run.trace, config)
        figure.canvas.draw()
        plt.close(figure)

    torque_s, _ = best_of(args.repeats, lambda: plot(torque_figure))
    clearance_s, _ = best_of(args.repeats, lambda: plot(clearance_figure))
    frames = int(run.trace.t[-1] * config.video_fps) + 1
    for label, seconds in (
        ("scene rebuilt for pictures", studio_s),
        ("snapshot_top.png", top_s),
        ("snapshot_perspective.png", perspective_s),
        ("torque.png (draw)", torque_s),
        ("clearance.png (draw)", clearance_s),
        (f"one video frame ({config.video_px} px)", frame_s),
        (f"--video for this run ({frames} frames)", frame_s * frames),
    ):
        print(f"  {label:<36}{seconds * 1000:>9.1f} ms")


if __name__ == "__main__":
    main()
