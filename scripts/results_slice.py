"""A slice of a compare's results.json small enough to commit as a test fixture.

    python scripts/results_slice.py docs/results/results.json --world two_walls \
        --out tests/fixtures/results/verdicts_two_walls.json

Keeps the runs of one world (every protocol, state model, learner and reference) with what the
claims and the physical claims read (metrics, gaps, regret, the oracle's scalars, each robot's
physical claims' figures) and drops the per-episode curves, the waypoints, the regret and every
other physical figure.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from iqlsim.io import dumps_json_rows, write_files_atomic

KEEP = (
    "world",
    "algo",
    "state",
    "seed",
    "protocol",
    "converged",
    "plan_found",
    "episodes",
    "episodes_trained",
    "total_steps",
    "metrics",
    "gaps",
)
#: What the physical claims read of a run's physics (sim.result's other figures are left out).
PHYSICS_KEEP = ("reached_goal", "failure", "collisions", "torque_rms_nm", "energy_j", "min_clearance_m")
CONFIG_KEEP = ("protocol", "stop_rule", "max_episodes", "optimum_tolerance", "epsilon_schedule")


def slim(run: dict) -> dict:
    out = {key: run.get(key) for key in KEEP}
    out["config"] = {key: (run.get("config") or {}).get(key) for key in CONFIG_KEEP}
    out["waypoints"] = [[0, 0], [1, 1]] if run.get("waypoints") else []  # only "is there a plan"
    oracle = run.get("oracle")
    out["oracle"] = None if oracle is None else {k: v for k, v in oracle.items() if k != "curve"}
    physics = run.get("physics")
    if isinstance(physics, dict):
        out["physics"] = {
            robot: {k: v for k, v in figures.items() if k in PHYSICS_KEEP}
            for robot, figures in physics.items()
            if isinstance(figures, dict)
        }
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results")
    parser.add_argument("--world", required=True)
    parser.add_argument("--out", required=True, type=Path)
    args = parser.parse_args()
    data = json.loads(Path(args.results).read_text())
    runs = [slim(r) for r in data["runs"] if r["world"] == args.world]
    document = {
        "command": data.get("command"),
        "robots": data.get("robots", []),
        "worlds": [w for w in data.get("worlds", []) if w.get("name") == args.world],
        "runs": runs,
    }
    write_files_atomic(args.out.parent, {args.out.name: dumps_json_rows(document, "runs").encode()})
    print(f"wrote {args.out}: {len(runs)} runs of {args.world}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
