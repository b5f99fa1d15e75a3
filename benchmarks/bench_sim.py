"""How fast the physics check runs: real-time factor against world size, against a bare pybullet
loop, and the cost of each picture.

    .venv/bin/python benchmarks/bench_sim.py [--repeats 3] [--big-repeats 1] [--sizes 20,64,128,256]

The real-time factor is simulated seconds per second of ``sim.runner.simulate`` driving the exact
shortest path (the planner's Dijkstra reference), with everything a real run does: 240 Hz
physics, the PD follower, contact checks at every physics step and a clearance query at every
control step. No video, no snapshots. It is measured on each bundled paper world and on random
worlds of 10 % obstacle density (``worlds.generate.random_world``, seed 0, 0.5 m cells like the
paper worlds, so the 0.2 m robot fits every free cell) of growing size, with the number of
static bodies and box shapes the scene is built from.

Beside it, the bare loop: the same robot in the same scene at the same time step, driven by
nothing but ``setJointMotorControlArray`` (the run's own torques, read back from its trace) and
``stepSimulation`` at every physics step. It repeats the run's motion bit for bit (the column
"same" checks its final pose against the trace's), so the two do the same physics and "inside /
bare" is the share of ``simulate``'s time that is physics: the bare loop's CPU time over the
run's, the median over ``--repeats`` pairs run one after the other (the machine may be shared;
CPU time, and ratios of neighbours, are what survive its load). The real-time factors are the
best of the repeats (``--big-repeats`` for worlds of 128 cells or more).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import matplotlib.pyplot as plt
import numpy as np

from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.plan import plan
from iqlsim.sim.bullet import pybullet
from iqlsim.sim.config import SimConfig
from iqlsim.sim.diffdrive_env import start_yaw_rad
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


def bare_loop(world, waypoints, config: SimConfig, run) -> tuple[float, float, bool]:
    """(wall s, CPU s, same motion) of the bare pybullet loop that replays ``run``'s torques.

    The scene and robot are built as ``simulate`` builds them (``Stepper.reset`` at the run's
    start pose); then every physics step is one ``setJointMotorControlArray`` (torque control:
    pybullet clears the torques after each step) and one ``stepSimulation``, nothing measured.
    """
    stepper = Stepper(world, config)
    try:
        start = waypoints[0]
        stepper.reset(float(start[0]), float(start[1]), start_yaw_rad(waypoints))
        client_id, body, joints = stepper.robot.client_id, stepper.robot.body, stepper.robot.wheel_joints
        # The calls as the stepper makes them: pybullet's own, with the client's id.
        set_motors, step_simulation = pybullet.setJointMotorControlArray, pybullet.stepSimulation
        torque, decimation = pybullet.TORQUE_CONTROL, config.control_decimation
        torques = list(zip(run.trace.torque_left[1:].tolist(), run.trace.torque_right[1:].tolist()))
        wall, cpu = time.perf_counter(), time.process_time()
        for left, right in torques:
            forces = [left, right]
            for _ in range(decimation):
                set_motors(body, joints, torque, forces=forces, physicsClientId=client_id)
                step_simulation(client_id)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        state = stepper.robot.state()
        same = (state.x_m, state.y_m, state.yaw_rad) == (run.trace.x[-1], run.trace.y[-1], run.trace.yaw[-1])
        return wall, cpu, same
    finally:
        stepper.close()


def clearance_query_us(world, config: SimConfig, queries: int = 2000) -> tuple[float, float]:
    """Microseconds of one clearance query at the start: (asked afresh of the footprint index,
    as the run's first query is; reusing the candidates of a point nearby, as most are)."""
    stepper = Stepper(world, config)
    try:
        x, y = world.cell_centre_m(*world.start)
        stepper.reset(x, y, 0.0)
        scene, body, reach = stepper.scene, stepper.robot.body, config.footprint_radius_m + 1e-6
        costs = []
        for query in (scene.queried_clearance_m, scene.clearance_m):
            start = time.perf_counter()
            for _ in range(queries):
                query(body, x, y, reach)
            costs.append((time.perf_counter() - start) / queries * 1e6)
        return costs[0], costs[1]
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
    parser.add_argument("--no-pictures", action="store_true", help="skip the picture costs")
    args = parser.parse_args()
    config = SimConfig()
    print(
        f"physics {config.physics_hz} Hz, control {1 / config.control_dt_s:.0f} Hz, {config.solver_iterations} solver iterations"
    )
    print()
    print(
        f"{'world':<18}{'bodies':>7}{'boxes':>7}{'sim s':>8}{'wall s':>9}{'real-time x':>13}"
        f"{'CPU x':>8}{'bare loop CPU x':>17}{'inside / bare':>15}{'same':>6}{'clearance us (fresh, reused)':>30}"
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
        runs, bares = [], []
        for _ in range(repeats):  # in turns, so that both see the same load
            runs.append(timed_run(world, waypoints, config))
            bares.append(bare_loop(world, waypoints, config, runs[-1][2]))
        wall_s, cpu_s = min(r[0] for r in runs), min(r[1] for r in runs)
        run = runs[-1][2]
        sim_s = float(run.trace.t[-1])
        bare_cpu_s = min(b[1] for b in bares)
        inside = float(np.median([b[1] / r[1] for r, b in zip(runs, bares)]))
        same = "yes" if all(b[2] for b in bares) else "NO"
        fresh_us, reused_us = clearance_query_us(world, config)
        bodies, boxes = scene_size(world, config)
        print(
            f"{world.name:<18}{bodies:>7}{boxes:>7}{sim_s:>8.1f}{wall_s:>9.2f}{sim_s / wall_s:>13.1f}"
            f"{sim_s / cpu_s:>8.1f}{sim_s / bare_cpu_s:>17.1f}{inside:>14.2f}x{same:>6}"
            f"{fresh_us:>22.1f}, {reused_us:>5.1f}",
            flush=True,
        )
        if world.name in WORLDS:
            last = (world, waypoints, run)

    if args.no_pictures:
        return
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
