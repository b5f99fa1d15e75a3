"""How fast ``iqlsim simulate`` and ``iqlsim run`` are as whole commands: real time per second.

    .venv/bin/python benchmarks/bench_simulate_command.py [--world two_walls] [--repeats 5]

Each command runs as a process of its own, start-up, imports, physics, the two snapshots, the
two plots (PNG and SVG) and every file written included, ``--quiet``; the two take turns, so
that both see the same load. Its real-time factor is the simulated seconds (``time_s`` of the
sim.json it wrote) over the process's wall-clock seconds, and over its CPU seconds (user +
system, from the operating system's accounting of the finished child: what it costs with a core
to itself, the machine may be shared). Medians over ``--repeats`` runs, after one run of each
not counted (it warms the disk cache and numba's). ``run`` plans first (the exact shortest path
by default, ``--algo``), so it also loads the planner's compiled kernels and draws plan.png.

Then, in one fresh process, where the CPU time of one ``simulate`` goes: the imports, the physics
(``sim.runner.simulate``), the snapshots, the plots, and the rest, to show what bounds it.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PHASES = r"""
import sys, time
phases = []
mark = [time.process_time()]
def lap(name):
    now = time.process_time()
    phases.append((name, now - mark[0]))
    mark[0] = now
import numpy
lap("import numpy")
import iqlsim.cli, iqlsim.commands.simulate
lap("import the command line")
from iqlsim.sim.runner import simulate
lap("import the simulator (pybullet, gymnasium)")
from iqlsim.sim import render
lap("import the pictures (cv2, matplotlib)")
from iqlsim.io import encode_figure, encode_png
from iqlsim.sim.config import SimConfig
from iqlsim.sim.plan_file import read_plan
from iqlsim.worlds import resolve_world
world, config = resolve_world(sys.argv[1]), SimConfig()
plan = read_plan(sys.argv[2], world)
lap("read the world and the plan")
run = simulate(world, plan.waypoints_m, config)
lap("physics (simulate)")
images = render.snapshots(world, config, plan.waypoints_m, run.trace, ["a", "b", "c"])
encode_png(images["top"]), encode_png(images["perspective"])
lap("two snapshots (render, draw, PNG)")
for make in (render.torque_figure, render.clearance_figure):
    encode_figure(make(run.trace, config, ["a", "b"]))
lap("two plots (PNG and SVG)")
run.trace.to_csv()
lap("trace.csv")
print(repr((phases, float(run.trace.t[-1]))))
"""


def timed(command: list[str]) -> tuple[float, float]:
    """(wall s, CPU s of the finished child) of one command, its output thrown away."""
    start = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - start
    process.returncode = os.waitstatus_to_exitcode(status)
    error = process.stderr.read().decode(errors="replace")
    process.stderr.close()
    if process.returncode != 0:
        raise SystemExit(f"{' '.join(command)} exited {process.returncode}: {error.strip()}")
    return wall, usage.ru_utime + usage.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--world", default="two_walls", help="bundled world or world file (default: %(default)s)"
    )
    parser.add_argument(
        "--algo", default="shortest", help="planner of the plan driven (default: %(default)s)"
    )
    parser.add_argument("--repeats", type=int, default=5, help="counted runs of each command (default: 5)")
    args = parser.parse_args()
    iqlsim = [sys.executable, "-m", "iqlsim"]
    with tempfile.TemporaryDirectory(prefix="iqlsim-bench-") as folder:
        folder = Path(folder)
        subprocess.run(
            [*iqlsim, "plan", "--world", args.world, "--algo", args.algo, "--out", str(folder / "plan")],
            check=True,
            capture_output=True,
        )
        plan = folder / "plan" / "plan.json"
        commands = {  # each ends with --out, its folder given per run
            "simulate": [*iqlsim, "simulate", "--world", args.world, "--plan", str(plan), "--quiet", "--out"],
            "run": [*iqlsim, "run", "--world", args.world, "--algo", args.algo, "--quiet", "--out"],
        }
        figures: dict[str, list[tuple[float, float]]] = {name: [] for name in commands}
        sim_s = None
        for number in range(args.repeats + 1):  # the first of each not counted
            for name, command in commands.items():
                out = folder / f"{name}{number}"
                figure = timed([*command, str(out)])
                sim_s = json.loads((out / "sim.json").read_text())["time_s"]
                if number:
                    figures[name].append(figure)
        print(
            f"{args.world}, {args.algo}: {sim_s:.1f} s simulated; medians of {args.repeats} runs each, in turns"
        )
        print(f"{'command':<12}{'wall s':>9}{'CPU s':>9}{'real time x (wall)':>21}{'(CPU)':>9}")
        for name, runs in figures.items():
            wall = statistics.median(r[0] for r in runs)
            cpu = statistics.median(r[1] for r in runs)
            print(f"iqlsim {name:<5}{wall:>9.2f}{cpu:>9.2f}{sim_s / wall:>21.1f}{sim_s / cpu:>9.1f}")

        child = subprocess.run(
            [sys.executable, "-c", PHASES, args.world, str(plan)], check=True, capture_output=True, text=True
        )
        phases, simulated = eval(child.stdout.strip().splitlines()[-1])  # our own repr, just printed
        total = sum(seconds for _, seconds in phases)
        print()
        print(
            f"where one simulate's CPU time goes (one process, {total:.2f} s, {simulated / total:.1f}x real time):"
        )
        for name, seconds in phases:
            print(f"  {name:<44}{seconds:>7.3f} s {seconds / total:>5.0%}")


if __name__ == "__main__":
    main()
