"""The robustness matrix: Table 1 under every protocol, both state models, timed.

    python benchmarks/bench_matrix.py [--runs 30] [--protocols anneal,settled,paper,factorial,constant] [--jobs 2]

Trains 2 worlds x 4 planners x --runs runs x 2 state models under each protocol (the full matrix
of issue 7: 4 x 2 x 4 x 30 x 2 = 1920 runs), as ``iqlsim compare --protocols ... --state
cell,cell_heading`` does, and prints the training time and environment steps of each protocol
and of the whole, plus the fraction of runs within 1% of their own optimum per protocol.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from iqlsim.planner.config import ALGORITHMS, STATE_MODELS
from iqlsim.planner.plan import PlanRequest, plan_many
from iqlsim.planner.protocols import protocol_config
from iqlsim.worlds import resolve_world

WORLDS = ("two_walls", "mixed_obstacles")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--protocols", default="anneal,settled,paper,factorial,constant")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.processor() or 'cpu'}; "
        f"python {platform.python_version()}, numpy {np.__version__}; --jobs {args.jobs}"
    )
    worlds = [resolve_world(name) for name in WORLDS]
    total_time, total_steps, total_runs = 0.0, 0, 0
    for protocol in args.protocols.split(","):
        requests = [
            PlanRequest(world, algo, seed, protocol_config(protocol, state=state))
            for state in STATE_MODELS
            for world in worlds
            for algo in ALGORITHMS
            for seed in range(args.runs)
        ]
        start = time.perf_counter()
        results = plan_many(requests, jobs=args.jobs)
        elapsed = time.perf_counter() - start
        steps = sum(r.total_steps for r in results)
        within = np.mean(
            [r.regret["relative_regret"] is not None and r.regret["relative_regret"] <= 0.01 for r in results]
        )
        converged = np.mean([r.converged for r in results])
        print(
            f"{protocol:>10}: {len(results)} runs in {elapsed:7.1f} s, {steps / 1e6:8.2f} M steps "
            f"({steps / elapsed / 1e6:5.2f} M steps/s), converged {converged:.0%}, within 1% of own optimum {within:.0%}"
        )
        total_time += elapsed
        total_steps += steps
        total_runs += len(results)
    print(f"whole matrix: {total_runs} runs, {total_steps / 1e6:.1f} M steps, {total_time:.1f} s")


if __name__ == "__main__":
    main()
