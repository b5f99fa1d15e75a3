"""Start-up: the CPU a user's first commands cost, against a bare Python start in the same run.

    python benchmarks/bench_startup.py [--repeats 5]

Prints the median CPU seconds (user + system, of the child process) of
  a bare ``python -c pass``, ``import iqlsim``, ``iqlsim --help`` and every command's ``--help``;
  a first ``iqlsim plan --world two_walls --algo iql`` on an empty numba cache (a fresh
  installation: it compiles the kernels), ``python -m iqlsim.planner.precompile`` on an empty
  cache (what ``scripts/main.sh`` runs after installing), and the same plan after it;
each with its ratio to the bare start. The issue's targets: ``--help`` <= 0.3 s, ``import iqlsim``
<= 0.2 s, the first plan after installing <= 4 s.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

BIN = Path(sys.executable).parent


def _cpu(command: list[str], env: dict[str, str] | None = None) -> float:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _median(command: list[str], repeats: int, env: dict[str, str] | None = None) -> float:
    return statistics.median(_cpu(command, env) for _ in range(repeats))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    python, iqlsim = str(BIN / "python"), str(BIN / "iqlsim")
    print(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; Python {sys.version.split()[0]}")
    bare = _median([python, "-c", "pass"], args.repeats)
    rows = [("python -c pass", bare)]
    rows.append(("import iqlsim", _median([python, "-c", "import iqlsim"], args.repeats)))
    rows.append(("iqlsim --help", _median([iqlsim, "--help"], args.repeats)))
    for command in ("plan", "run", "simulate", "compare", "world", "path", "report", "sweep"):
        rows.append((f"iqlsim {command} --help", _median([iqlsim, command, "--help"], args.repeats)))
    with tempfile.TemporaryDirectory() as tmp:
        plan = [iqlsim, "plan", "--world", "two_walls", "--algo", "iql", "--quiet", "--out", f"{tmp}/plan"]
        cold = {**os.environ, "NUMBA_CACHE_DIR": f"{tmp}/cold"}
        rows.append(("first plan, empty numba cache", _cpu(plan, cold)))
        warm = {**os.environ, "NUMBA_CACHE_DIR": f"{tmp}/warm"}
        rows.append(
            ("precompile, empty numba cache", _cpu([python, "-m", "iqlsim.planner.precompile"], warm))
        )
        rows.append(("first plan after precompile", _median(plan, min(args.repeats, 3), warm)))
    width = max(len(name) for name, _ in rows)
    for name, seconds in rows:
        print(f"{name:<{width}}  {seconds:6.3f} s CPU  {seconds / bare:6.1f}x a bare start")
    return 0


if __name__ == "__main__":
    sys.exit(main())
