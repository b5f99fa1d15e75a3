"""``iqlsim plan``: one planning run, written as ``plan.json`` and ``plan.png``."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from iqlsim.io import check_out_dir, write_json_atomic, write_png_atomic
from iqlsim.options import add_options, from_args, seed
from planner.config import REFERENCES, PlannerConfig
from planner.plan import ALL_ALGOS, PlanResult, plan
from planner.protocols import protocol_config, protocol_label
from worlds import World, resolve_world
from worlds.render import render_world


def add_plan_options(parser: argparse.ArgumentParser, exclude: tuple[str, ...] = ()) -> None:
    """The planner's configuration options (every PlannerConfig field but ``exclude``)."""
    add_options(parser, PlannerConfig, exclude=exclude)


def planner_config_from_args(
    args: argparse.Namespace, exclude: tuple[str, ...] = (), protocol: str | None = None
) -> PlannerConfig:
    """The configuration the options give: the protocol's preset (``--protocol``, or ``protocol``
    when the command chooses it), then every option given explicitly on top."""
    spec = protocol or getattr(args, "protocol", None) or PlannerConfig().protocol
    base = protocol_config(spec)
    config = from_args(PlannerConfig, args, base=base, exclude=(*exclude, "protocol")).validate()
    return dataclasses.replace(config, protocol=protocol_label(spec, config))


def plan_image(world: World, result: PlanResult):
    return render_world(world, path=list(result.waypoints) or None)


def plan_to_dir(world: World, algo: str, seed: int, config: PlannerConfig, out_dir: Path) -> dict[str, Any]:
    """Plan and write ``out_dir/plan.json`` and ``out_dir/plan.png``; returns the plan dict."""
    out_dir = check_out_dir(out_dir)
    result = plan(world, algo, seed, config)
    write_png_atomic(out_dir / "plan.png", plan_image(world, result))
    record = result.to_dict()
    write_json_atomic(out_dir / "plan.json", record)
    return record


def describe(record: dict[str, Any]) -> str:
    metrics = record["metrics"]
    head = (
        f"{record['algo']} on {record['world']} (seed {record['seed']}, {record['state']} states, "
        f"protocol {record.get('protocol', 'paper')}): "
    )
    if record["algo"] in REFERENCES:
        head += "exact Dijkstra reference; "
    elif not record["converged"]:
        head += f"did not converge in {record['episodes_trained']} episodes; "
    else:
        head += f"converged at episode {record['episodes']} ({record['total_steps']} steps); "
    if metrics is None:
        return head + "the greedy path does not reach the goal"
    text = head + (
        f"path {metrics['steps']} moves, length {metrics['length_cells']:.2f} cells, turns "
        f"{metrics['turns_45']} x 45, {metrics['turns_90']} x 90, {metrics['turns_135']} x 135, "
        f"{metrics['turns_180']} x 180 degrees, min clearance {metrics['min_clearance_cells']:.2f} cells"
    )
    regret = record.get("regret")
    if regret and regret.get("regret") is not None:
        verdict = "optimal" if regret["optimal"] else f"{100 * regret['relative_regret']:.1f}% below it"
        reference = (
            "" if regret["markov"] else ", the (cell, heading) optimum: the reward is not Markov in the cell"
        )
        text += (
            f"; return {regret['path_return']:.2f} against its own optimum's {regret['optimum_return']:.2f} "
            f"({verdict}{reference})"
        )
    return text


def run(args: argparse.Namespace) -> int:
    world = resolve_world(args.world)
    config = planner_config_from_args(args)
    record = plan_to_dir(world, args.algo, args.seed, config, Path(args.out))
    print(describe(record))
    print(f"wrote {Path(args.out) / 'plan.json'} and plan.png")
    return 0


def register(subparsers) -> None:
    parser = subparsers.add_parser("plan", help="plan a path on a world with one algorithm")
    parser.add_argument("--world", required=True, help="a world file, or the name of a bundled world")
    parser.add_argument("--algo", required=True, choices=ALL_ALGOS, help="the planner")
    parser.add_argument("--seed", type=seed, default=0, help="the run's random seed, >= 0 (default: 0)")
    parser.add_argument("--out", required=True, help="output directory for plan.json and plan.png")
    add_plan_options(parser)
    parser.set_defaults(func=run)
