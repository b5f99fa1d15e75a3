"""The report on the maps people bring: every map in tests/fixtures/maps, every learner.

    .venv/bin/python scripts/maps_report.py [--runs 3] [--out docs/results/maps]

Each shared map (the ROS and MovingAI imports, with the cell sizes the import test uses) is
planned by CQL, NNQL, SARSA and IQL under the early-stop protocol ``settled`` and the paper's
(``paper``), and by CQL and NNQL under ``settled`` with exploring starts (``--exploring-starts
1``), with the budgets derived from the map (planner/budget.py). SARSA and IQL run one seed
under ``settled``, where they do not converge by design (docs/planner.md), with their full
budget except on depot, where they stop after :data:`NOT_BY_DESIGN_EPISODES` episodes. A
budget of more than :data:`ONE_SEED_MOVES` moves (depot) runs one seed.

For every run that does not converge the report measures why: how many of its episodes were
cut at ``max_steps``, whether its final greedy path reaches the goal, and if not where that path
ends (trained again from its seed to get its Q-table: the training is deterministic) and how
far that cell is from the goal, by route and in a straight line. For IQL the same is measured
for the greedy path of its initial Q-table (the inverse-Euclidean field of Eq. 2-3): where the
field alone leads. Writes ``report.md`` and ``runs.csv`` (one row per run) into ``--out``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import io
import math
import os
import platform
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iqlsim.cli import main as iqlsim_main
from iqlsim.io import write_text_atomic
from iqlsim.planner.algorithms import get_algorithm, initial_q_table
from iqlsim.planner.config import ALGORITHMS
from iqlsim.planner.model import N_HEADINGS, GridModel, build_model
from iqlsim.planner.optimum import learner_optimum
from iqlsim.planner.plan import PlanRequest, PlanResult, plan_many
from iqlsim.planner.protocols import protocol_config, protocol_label
from iqlsim.planner.reference import reference_path
from iqlsim.planner.train import RunSpec, train_run_with_q
from iqlsim.worlds import World, load_world
from iqlsim.worlds.lattice import step_distances

ROOT = Path(__file__).resolve().parents[1]
MAPS = ROOT / "tests" / "fixtures" / "maps"
CELL_SIZE = {"tb3_sandbox": 0.1, "map_circular": 0.1, "depot": 0.15}  # as the import test
NOT_BY_DESIGN = {"sarsa", "iql"}  # do not converge under settled (docs/planner.md)
#: A budget (max_steps x max_episodes) above this many moves runs one seed (depot: 1.2-6 G).
ONE_SEED_MOVES = 1_000_000_000
#: SARSA and IQL under settled, where they cannot converge, stop after this many episodes when
#: their budget is above ONE_SEED_MOVES (the label records it): depot's full 39,600 episodes
#: of up to 152,000 moves would take SARSA about an hour and show nothing the other maps do not.
NOT_BY_DESIGN_EPISODES = 2000


@dataclass(frozen=True)
class Variant:
    label: str
    protocol: str
    overrides: tuple[tuple[str, object], ...] = ()

    def config(self):
        return protocol_config(self.protocol, **dict(self.overrides))


VARIANTS = (
    Variant("settled", "settled"),
    Variant("paper", "paper"),
    Variant("settled, exploring starts", "settled", (("exploring_starts", 1.0),)),
)


def shared_maps(folder: Path) -> list[World]:
    sources = sorted((MAPS / "ros").glob("*.yaml")) + sorted((MAPS / "movingai").glob("*.map"))
    worlds = []
    for source in sources:
        extra = ["--cell-size", str(CELL_SIZE[source.stem])] if source.stem in CELL_SIZE else []
        if source.suffix == ".yaml":
            # The committed report (docs/results/maps) was made before ROS imports were cut to
            # their known area by default: keep its worlds whole.
            extra.append("--no-crop")
        target = folder / f"{source.stem}.yaml"
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            code = iqlsim_main(["world", "import", str(source), *extra, "--out", str(target)])
        if code != 0:
            raise SystemExit(f"{source}: the import failed (exit {code})")
        worlds.append(load_world(target))
    return worlds


def moves_to_goal(model: GridModel) -> np.ndarray:
    """[C] the fewest moves from each cell to the goal (-1 where the goal cannot be reached):
    a legal move is legal backwards too, so they are the moves from the goal."""
    return step_distances(model.world.obstacles, model.world.goal).reshape(-1)


def greedy_end(model: GridModel, q: np.ndarray, obs_of_full: np.ndarray) -> tuple[int, str]:
    """Where the greedy path from the start stops: (cell, 'goal' | 'collides' | 'loops')."""
    greedy = q.argmax(axis=1)
    full, seen = model.start_full, {model.start_full}
    while not model.is_goal_full[full]:
        nxt = int(model.next_full[full, greedy[obs_of_full[full]]])
        if nxt // N_HEADINGS == full // N_HEADINGS:
            return full // N_HEADINGS, "collides"
        if nxt in seen:
            return nxt // N_HEADINGS, "loops"
        seen.add(nxt)
        full = nxt
    return full // N_HEADINGS, "goal"


def where(model: GridModel, to_goal: np.ndarray, cell: int, how: str) -> str:
    x, y = model.cell_xy(cell)
    gx, gy = model.world.goal
    return (
        f"{how} at ({x}, {y}), {to_goal[cell]} moves from the goal by route, "
        f"{math.hypot(x - gx, y - gy):.1f} cells in a straight line"
    )


def diagnose(model: GridModel, to_goal: np.ndarray, result: PlanResult) -> str:
    """Why a run did not converge, in measured figures."""
    curve = np.asarray(result.steps_per_episode)
    cut = int((curve >= result.config["max_steps"]).sum())
    parts = [f"{cut:,} of {curve.size:,} episodes cut at {result.config['max_steps']:,} moves"]
    if result.waypoints:
        parts.append("the final greedy path reaches the goal but its values had not settled")
    else:
        _, q = train_run_with_q(RunSpec(model, result.algo, result.seed))
        cell, how = greedy_end(model, q, model.obs_of_full(model.config.state))
        parts.append("final greedy path " + where(model, to_goal, cell, how))
    return "; ".join(parts)


def field_end(model: GridModel, to_goal: np.ndarray) -> str:
    q0 = initial_q_table(model, get_algorithm("iql"))
    cell, how = greedy_end(model, q0, model.obs_of_full(model.config.state))
    return where(model, to_goal, cell, how)


def _median(values):
    return statistics.median(values) if values else None


def _fmt(value, spec=",.0f"):
    return "-" if value is None else format(value, spec)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="seeds per learner and protocol")
    parser.add_argument("--out", default=str(ROOT / "docs" / "results" / "maps"))
    parser.add_argument("--maps", default="", help="comma-separated map names (default: all)")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    machine = (
        f"{platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}, "
        f"numpy {np.__version__}"
    )
    rows, sections, summary = [], [], []
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        worlds = shared_maps(Path(folder))
    wanted = set(filter(None, args.maps.split(",")))
    for world in worlds:
        if wanted and world.name not in wanted:
            continue
        base = build_model(world, protocol_config("settled"))
        to_goal = moves_to_goal(base)
        t0 = time.perf_counter()
        for kind in ("shortest", "optimal"):
            reference_path(base, kind)
        refs_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        learner_optimum(base, "cql")
        vi_s = time.perf_counter() - t0
        paper_budget = build_model(world, protocol_config("paper")).budget
        lines = [
            f"### {world.name}",
            "",
            f"{world.width}x{world.height} cells, {base.budget.free_cells:,} free, route "
            f"{base.budget.route_moves} moves; episodes cut at {base.budget.max_steps:,} moves; "
            f"at most {base.budget.max_episodes:,} episodes (settled), {paper_budget.max_episodes:,} "
            f"(paper). Exact references {refs_s:.2f} s, value iteration {vi_s:.2f} s per reward.",
            "",
            "| learner | protocol | converged | episodes (median) | steps (median) | s per run | "
            "optimal | relative regret (median) | why not converged (measured) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for variant in VARIANTS:
            for algo in ALGORITHMS:
                exploring = bool(variant.overrides)
                if exploring and algo in NOT_BY_DESIGN:
                    continue
                config = variant.config()
                model = build_model(world, config)
                heavy = model.budget.max_steps * model.budget.max_episodes > ONE_SEED_MOVES
                by_design = variant.label == "settled" and algo in NOT_BY_DESIGN
                n = 1 if (by_design or heavy) else args.runs
                if by_design and heavy:
                    config = dataclasses.replace(config, max_episodes=NOT_BY_DESIGN_EPISODES)
                    model = build_model(world, config)
                label = protocol_label(variant.protocol, config)
                t0 = time.perf_counter()
                results = plan_many([PlanRequest(world, algo, seed, config) for seed in range(n)])
                per_run_s = (time.perf_counter() - t0) / n
                converged = [r for r in results if r.converged]
                regrets = [
                    r.regret["relative_regret"] for r in results if r.regret["relative_regret"] is not None
                ]
                optimal = sum(bool(r.regret["optimal"]) for r in results)
                why = []
                for r in results:
                    if not r.converged:
                        why.append(f"seed {r.seed}: {diagnose(model, to_goal, r)}")
                        if algo == "iql" and not r.waypoints and len(why) == 1:
                            why.append("the field's own greedy path " + field_end(model, to_goal))
                for r in results:
                    rows.append(
                        {
                            "map": world.name,
                            "protocol": ", ".join([variant.label, *label.split("+")[1:]]),
                            "algo": algo,
                            "seed": r.seed,
                            "converged": r.converged,
                            "episodes": r.episodes,
                            "episodes_trained": r.episodes_trained,
                            "total_steps": r.total_steps,
                            "max_steps": r.config["max_steps"],
                            "max_episodes": r.config["max_episodes"],
                            "reaches_goal": bool(r.waypoints),
                            "optimal": r.regret["optimal"],
                            "relative_regret": r.regret["relative_regret"],
                            "seconds_per_run": round(per_run_s, 3),
                        }
                    )
                lines.append(
                    f"| {algo.upper()} | {', '.join([variant.label, *label.split('+')[1:]])} | {len(converged)}/{n} | "
                    f"{_fmt(_median([r.episodes for r in converged]))} | "
                    f"{_fmt(_median([r.total_steps for r in results]))} | {per_run_s:.1f} | {optimal}/{n} | "
                    f"{_fmt(_median(regrets), '.3g')} | {'<br>'.join(why) or ''} |"
                )
                summary.append((world.name, variant.label, algo, len(converged), n))
                print(
                    f"{world.name} {variant.label} {algo}: {len(converged)}/{n} converged, {per_run_s:.1f} s/run",
                    flush=True,
                )
        sections.append("\n".join(lines))

    total_s = time.perf_counter() - started
    never = [f"{a.upper()} on {m} ({v}, {k}/{n})" for m, v, a, k, n in summary if k < n]
    text = "\n".join(
        [
            "# The shared maps: does every learner converge?",
            "",
            f"Generated by `.venv/bin/python scripts/maps_report.py --runs {args.runs}` in {total_s / 60:.1f} min "
            f"on {machine}. Every map in `tests/fixtures/maps`, imported as the import test does; "
            "budgets derived from the map (docs/planner.md, Budgets). *converged* is the protocol's stop rule; "
            "*optimal* and *relative regret* are against the exact optimum of each learner's own problem "
            "(value iteration); *s per run* is the wall time of `plan` (training, references and value iteration). "
            "SARSA and IQL run one seed under `settled`, where they cannot converge by design (docs/planner.md); "
            f"on depot they stop there after {NOT_BY_DESIGN_EPISODES:,} episodes (the protocol column says so), "
            "and every run on depot (a budget over 1 G moves) is one seed.",
            "",
            "Runs that did not converge: " + ("; ".join(never) if never else "none") + ".",
            "",
            "\n\n".join(sections),
            "",
        ]
    )
    write_text_atomic(out / "report.md", text)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(out / "runs.csv", buffer.getvalue())
    print(f"wrote {out / 'report.md'} and {out / 'runs.csv'} in {total_s / 60:.1f} min")


if __name__ == "__main__":
    main()
