"""Training speed: the compiled kernel against the plain loop, one run and a batch, and Table 1.

    python benchmarks/bench_planner.py [--runs 30] [--loop-runs 3] [--state cell] [--protocol paper] [--jobs 2]

Prints, in one run:
  the kernel's compile time (a fresh process with an empty numba cache) and its load time from
  the cache (a second fresh process), and what this process's first call cost;
  single-run environment steps/s (one run at a time, each planner's first seed on each world)
  of the kernel (``planner.train.train_run_with_q``) and of the plain loop
  (``planner.train_loop.train_one``, the specification), per planner, and their ratio;
  batch steps/s of both on the same runs (the first --loop-runs seeds of every planner and
  world), checking that they learn bit for bit the same thing, and their ratio;
  the wall time of the full Table 1 (the paper's 2 worlds x 4 planners x --runs runs) by the
  kernel in one process and in --jobs worker processes, and the plain loop's estimated time;
  one run of each planner on a real-sized map (MovingAI's arena, 49x49, 2054 free cells, the
  default protocol and the budget it derives; the first --map-episodes episodes, so that the
  plain loop finishes), kernel against loop.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from iqlsim.cli import main as iqlsim_main
from iqlsim.planner import kernel
from iqlsim.planner.config import ALGORITHMS
from iqlsim.planner.model import build_model
from iqlsim.planner.protocols import protocol_config
from iqlsim.planner.train import RunSpec, kernel_tables, train_batch, train_run_with_q
from iqlsim.planner.train_loop import train_one
from iqlsim.worlds import load_world, resolve_world

WORLDS = ("two_walls", "mixed_obstacles")
ROOT = Path(__file__).resolve().parents[1]
REPEATS = 3

_FIRST_CALL = """
import json, time
from iqlsim.cli import main as iqlsim_main
from iqlsim.planner import kernel
start = time.perf_counter()
kernel.warm_up()
seconds = time.perf_counter() - start
stats = kernel.train_run.stats
print(json.dumps({"seconds": seconds, "compiled": sum(stats.cache_misses.values()) > 0}))
"""


def _first_call_in_a_fresh_process(cache_dir: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _timed(function, *args, **kwargs):
    start = time.perf_counter()
    value = function(*args, **kwargs)
    return value, time.perf_counter() - start


def _rate(steps: float, seconds: float) -> str:
    rate = steps / seconds
    return f"{rate / 1e6:.2f} M steps/s" if rate >= 1e6 else f"{rate / 1e3:.1f} k steps/s"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--loop-runs", type=int, default=3)
    parser.add_argument("--state", default="cell", choices=("cell", "cell_heading"))
    parser.add_argument("--protocol", default="paper", help="training protocol (planner/protocols.py)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes for Table 1")
    parser.add_argument("--map-episodes", type=int, default=20, help="episodes of the real-sized map runs")
    args = parser.parse_args()

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or 'cpu'}; "
        f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}"
    )
    with tempfile.TemporaryDirectory() as cache_dir:
        cold = _first_call_in_a_fresh_process(cache_dir)
        warm = _first_call_in_a_fresh_process(cache_dir)
    _, first_call_s = _timed(kernel.warm_up)
    here = "compiled" if sum(kernel.train_run.stats.cache_misses.values()) else "loaded from numba's cache"
    print(
        f"kernel: compile {cold['seconds']:.2f} s (fresh process, empty cache); load from the cache "
        f"{warm['seconds']:.2f} s (a second process; compiled again: {warm['compiled']}); "
        f"this process's first call {first_call_s:.2f} s ({here})"
    )

    config = protocol_config(args.protocol, state=args.state)
    models, build_s = _timed(lambda: {name: build_model(resolve_world(name), config) for name in WORLDS})

    def specs(n_runs, algos=ALGORITHMS):
        return [RunSpec(models[w], a, s) for w in WORLDS for a in algos for s in range(n_runs)]

    print(f"protocol {args.protocol}, {args.state} states; worlds {', '.join(WORLDS)}")
    print(
        "single run (each planner's seed 0 on each world, one run at a time; the model's tables "
        f"prepared beforehand; the kernel's best of {REPEATS}):"
    )
    total_steps = total_kernel_s = total_loop_s = 0.0
    for algo in ALGORITHMS:
        runs = specs(1, (algo,))
        tables = [kernel_tables(spec.model, spec.algo) for spec in runs]
        kernel_s = loop_s = 0.0
        same = True
        for spec, spec_tables in zip(runs, tables):
            timings = [_timed(train_run_with_q, spec, spec_tables) for _ in range(REPEATS)]
            kernel_s += min(seconds for _, seconds in timings)
            slow, seconds = _timed(train_one, spec)
            loop_s += seconds
            same &= timings[0][0][0] == slow
        steps = sum(train_run_with_q(spec, t)[0].total_steps for spec, t in zip(runs, tables))
        total_steps += steps
        total_kernel_s += kernel_s
        total_loop_s += loop_s
        print(
            f"  {algo:6s} {steps:7d} steps: kernel {_rate(steps, kernel_s)}, plain loop {_rate(steps, loop_s)}; "
            f"kernel {loop_s / kernel_s:,.0f}x faster; identical results: {same}"
        )
    print(
        f"  all    {int(total_steps):7d} steps: kernel {_rate(total_steps, total_kernel_s)}, "
        f"plain loop {_rate(total_steps, total_loop_s)}; kernel {total_loop_s / total_kernel_s:,.0f}x faster"
    )

    subset = specs(args.loop_runs)
    batch_subset, batch_subset_s = _timed(train_batch, subset)
    loop_subset, loop_s = _timed(lambda: [train_one(spec) for spec in subset])
    steps = sum(r.total_steps for r in loop_subset)
    print(
        f"batch of the same {len(subset)} runs ({args.loop_runs} seeds, {steps} steps): kernel {batch_subset_s:.3f} s "
        f"({_rate(steps, batch_subset_s)}), plain loop {loop_s:.1f} s ({_rate(steps, loop_s)}); "
        f"kernel {loop_s / batch_subset_s:,.0f}x faster; identical results: {batch_subset == loop_subset}"
    )

    full = specs(args.runs)
    results, batch_s = _timed(train_batch, full)
    steps = sum(r.total_steps for r in results)
    print(
        f"Table 1 ({len(WORLDS)} worlds x {len(ALGORITHMS)} planners x {args.runs} runs): "
        f"{batch_s:.3f} s training ({_rate(steps, batch_s)}) + {build_s:.2f} s building the models; {steps} steps"
    )
    if args.jobs > 1:
        parallel, parallel_s = _timed(train_batch, full, jobs=args.jobs)
        print(
            f"Table 1 in {args.jobs} worker processes: {parallel_s:.3f} s ({_rate(steps, parallel_s)}); "
            f"same results: {parallel == results}"
        )
    per_run_loop_s = loop_s / len(subset)
    print(
        f"the full Table 1 by the plain loop would take about {per_run_loop_s * len(full):.0f} s "
        f"({per_run_loop_s * len(full) / batch_s:,.0f}x the kernel in one process)"
    )
    _real_sized_map(args.map_episodes)


def _real_sized_map(episodes: int) -> None:
    with tempfile.TemporaryDirectory() as folder:
        target = Path(folder) / "arena.yaml"
        with contextlib.redirect_stdout(io.StringIO()):
            code = iqlsim_main(
                [
                    "world",
                    "import",
                    str(ROOT / "tests/fixtures/maps/movingai/arena.map"),
                    "--out",
                    str(target),
                ]
            )
        assert code == 0, "the arena import failed"
        world = load_world(target)
    model = build_model(world, protocol_config("settled", max_episodes=episodes))
    print(
        f"one run on {world.name} ({world.width}x{world.height}, {model.budget.free_cells} free cells, settled, "
        f"episodes cut at {model.config.max_steps} moves; the first {episodes} episodes):"
    )
    for algo in ALGORITHMS:
        spec = RunSpec(model, algo, 0)
        tables = kernel_tables(model, algo)
        kernel_s = min(_timed(train_run_with_q, spec, tables)[1] for _ in range(REPEATS))
        slow, loop_s = _timed(train_one, spec)
        fast = train_run_with_q(spec, tables)[0]
        print(
            f"  {algo:6s} {fast.total_steps:8d} steps: kernel {_rate(fast.total_steps, kernel_s)}, plain loop "
            f"{_rate(fast.total_steps, loop_s)}; kernel {loop_s / kernel_s:,.0f}x faster; identical results: {fast == slow}"
        )


if __name__ == "__main__":
    main()
