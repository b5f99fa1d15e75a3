"""How long a LiDAR scan takes: ``Lidar.scan`` against a bare ``rayTestBatch`` of the same rays.

    .venv/bin/python benchmarks/bench_lidar.py [--scans 500] [--repeats 5]

For each world (two_walls, and a random 100 x 100 world of 10 % obstacles, 0.5 m cells,
``worlds.generate.random_world`` seed 0) and each preset sensor (the LDS-01's 360 beams, the
LMS111's 541, the UTM-30LX's 1,081), the robot stands at ``--scans`` seeded random free cells;
three loops go over the same poses one after the other:

* ``bare``: ``pybullet.rayTestBatch`` of the scan's rays (prepared beforehand), nothing else;
* ``cast``: :meth:`Lidar.cast`, the rays from the pose, the batch and its results read into
  numpy;
* ``scan``: :meth:`Lidar.scan`, the whole scan with noise (what a run calls).

The figure is CPU time per scan, the best of ``--repeats`` (the machine is shared: CPU time,
and the best of repeats, are what survive its load; the loops take turns within each repeat),
and ``scan / bare`` the median over the repeats of each repeat's own ratio: what the wrapper
adds to the physics engine's own ray test.

Beside them, what the robot's belief (:mod:`worlds.belief`) costs with those scans: ``fold``,
:meth:`Belief.fold_scan` of one scan (the traversal of every beam, the marks, the evidence), and
``snapshot``, :meth:`Belief.snapshot` (the thresholded world, its configuration space for the
Burger's 0.205 m and the changed cells), timed over the same scans.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from iqlsim.sim.bullet import pybullet
from iqlsim.sim.config import SimConfig
from iqlsim.sim.lidar import SENSORS, Lidar, ray_mask
from iqlsim.sim.stepper import Stepper
from iqlsim.worlds import resolve_world
from iqlsim.worlds.belief import Belief
from iqlsim.worlds.generate import random_world


def poses(world, count: int, rng: np.random.Generator) -> np.ndarray:
    free = np.argwhere(~world.obstacles)  # [y, x]
    picked = free[rng.integers(0, len(free), count)]
    c = world.cell_size_m
    return np.column_stack(
        [(picked[:, 1] + 0.5) * c, (picked[:, 0] + 0.5) * c, rng.uniform(-np.pi, np.pi, count)]
    )


def cpu_per_call(repeats: int, calls) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        calls()
        best = min(best, time.process_time() - start)
    return best


def bench(world, sensor: str, scans: int, repeats: int) -> dict:
    stepper = Stepper(world, SimConfig())
    stepper.reset(*world.cell_centre_m(*world.start), 0.0)
    config = SENSORS[sensor]
    lidar = Lidar(stepper.client, config, obstacle_height_m=0.3, rng=np.random.default_rng(0))
    at = poses(world, scans, np.random.default_rng(1))
    rays = []
    for x, y, yaw in at:  # the same rays the scans cast, prepared outside the timing
        lidar.cast(x, y, yaw)
        rays.append((lidar._from.copy(), lidar._to.copy()))
    client_id, mask = stepper.client._client, ray_mask()

    def bare():
        for frm, to in rays:
            pybullet.rayTestBatch(frm, to, collisionFilterMask=mask, physicsClientId=client_id)

    def cast():
        for x, y, yaw in at:
            lidar.cast(x, y, yaw)

    def scan():
        for x, y, yaw in at:
            lidar.scan(x, y, yaw)

    recorded = [lidar.scan(x, y, yaw) for x, y, yaw in at]
    belief = Belief(world, clearance_m=0.205)

    def fold():
        for one in recorded:
            belief.fold_scan(one.origin_m, one.beam_ends_m(), one.hit)

    snapshots = max(1, scans // 10)

    def snapshot():
        for _ in range(snapshots):
            belief.snapshot()

    # The loops take turns within each repeat, so that the machine's load falls on all of them
    # alike; the ratio is the median of each repeat's own scan / bare.
    work = {"bare": (bare, scans), "cast": (cast, scans), "scan": (scan, scans), "fold": (fold, scans)}
    work["snapshot"] = (snapshot, snapshots)
    times: dict[str, list[float]] = {name: [] for name in work}
    for _ in range(repeats):
        for name, (calls, count) in work.items():
            times[name].append(cpu_per_call(1, calls) / count * 1e3)
    figures = {name: min(values) for name, values in times.items()}
    figures["ratio"] = float(np.median(np.array(times["scan"]) / np.array(times["bare"])))
    stepper.client.disconnect()
    return {
        "world": world.name,
        "size": f"{world.width}x{world.height}",
        "sensor": sensor,
        "beams": config.beams,
        **figures,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    worlds = [resolve_world("two_walls"), random_world(100, 100, 0.1, np.random.default_rng(0))]
    print(
        "| world | size | sensor | beams | bare rayTestBatch ms | cast ms | scan ms | scan / bare | belief fold ms | belief snapshot ms |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for world in worlds:
        for sensor in ("lds01", "lms111", "utm30lx"):
            row = bench(world, sensor, args.scans, args.repeats)
            print(
                f"| {row['world']} | {row['size']} | {row['sensor']} | {row['beams']} | {row['bare']:.3f} | "
                f"{row['cast']:.3f} | {row['scan']:.3f} | {row['ratio']:.2f} | {row['fold']:.3f} | "
                f"{row['snapshot']:.3f} |"
            )


if __name__ == "__main__":
    main()
