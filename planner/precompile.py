"""Compile the planner's numba kernels into numba's on-disk cache, once per installation.

    python -m iqlsim.planner.precompile

A fresh installation has an empty cache, so its first ``plan`` compiles the training kernel
(:func:`planner.kernel.train_run`), the exact optimum's value iteration
(:func:`planner.optimum._jacobi`) and the shortest-path reference
(:func:`planner.reference._dijkstra`): about 7 s of CPU, against about 1.5 s for the same
command once they are cached. ``scripts/main.sh`` runs this after installing, with a message,
so that the main job and the user's first command start warm. Each kernel has one
specialisation (every learner, protocol and state model calls it with the same types), so one
tiny plan compiles all three.
"""

from __future__ import annotations

import sys
import time


def precompile() -> float:
    """Plan one short IQL run on the bundled ``two_walls`` world (which compiles or loads every
    kernel) and return the CPU seconds it took."""
    from iqlsim.planner.config import PlannerConfig
    from iqlsim.planner.plan import plan
    from iqlsim.worlds import resolve_world

    started = time.process_time()
    plan(resolve_world("two_walls"), "iql", 0, PlannerConfig(max_episodes=2))
    return time.process_time() - started


def main() -> int:
    print("compiling the planner's kernels into numba's cache (once; about 7 s of CPU)", file=sys.stderr)
    seconds = precompile()
    print(f"compiled or loaded in {seconds:.1f} s of CPU", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
