"""How the runs were made and judged, in words: what *converged* means under each protocol's
stop rule (or the oracle's verdict under a fixed budget), the episode budgets by world, which
runs the means are over, and the planner options in which the reported protocols differ.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from iqlsim.planner.algorithms import LEARNERS
from iqlsim.planner.config import REFERENCES
from iqlsim.records import PAPER_PROTOCOL, protocol_of


def stop_rule_text(protocol: str | None, config: dict[str, Any]) -> str:
    """One sentence: what ``converged`` means under a run's configuration."""
    where = f"Under `{protocol}`" if protocol else "Here"
    rule = config.get("stop_rule", "path")
    explore = (
        f"epsilon starts at {config.get('epsilon')} ({config.get('epsilon_schedule')} schedule) and never falls "
        f"below {config.get('epsilon_min', 0.0)}"
    )
    if rule == "none":
        start, end = config.get("anneal_start"), config.get("anneal_end")
        phases = ""
        if config.get("epsilon_schedule") == "anneal":
            phases = (
                f" (epsilon {config.get('epsilon')} for the first {start:.0%} of the budget, linear to "
                f"{config.get('epsilon_min', 0.0)} by {end:.0%}, then a greedy tail"
                + (
                    ", IQL's temperature annealed over the same phase"
                    if config.get("temperature_schedule") == "anneal"
                    else ""
                )
                + ")"
            )
        return (
            f"{where} every run trains its whole budget{phases} and no stop rule declares it converged: "
            f"*converged* is the oracle's verdict, the greedy path within {config.get('optimum_tolerance', 0.01):.0%} "
            "of the learner's own exact optimum from some episode to the end of the budget, and *episodes* that "
            "episode."
        )
    if rule == "path_values":
        return (
            f"{where} convergence also needs every Q entry at the greedy path's states (all eight actions) to stay "
            f"within {config.get('value_tolerance')} of its value at the window's start, and every legal move "
            f"there to have been updated again inside the window (a value nobody re-tested is not settled); {explore}."
        )
    if rule == "return":
        return (
            f"{where} the window compares the greedy path's discounted return (within "
            f"{config.get('value_tolerance')}), not the path itself; {explore}."
        )
    return f"{where} the stop rule compares the greedy path only; {explore}."


def _protocol_config(runs: Sequence[dict[str, Any]], protocol: str) -> dict[str, Any]:
    return next((r["config"] for r in runs if r["algo"] not in REFERENCES and protocol_of(r) == protocol), {})


def protocol_configs(runs: Sequence[dict[str, Any]], protocols: Sequence[str]) -> dict[str, dict[str, Any]]:
    """The planner options of each protocol reported (a learner run's); with one protocol, any
    run's where no learner ran, and the paper's protocol where none is named."""
    if len(protocols) > 1:
        return {p: _protocol_config(runs, p) for p in protocols}
    configs = {p: _protocol_config(runs, p) or next((r["config"] for r in runs), {}) for p in protocols}
    return configs or {PAPER_PROTOCOL: {}}


def _by_stop_rule(configs: dict[str, dict[str, Any]]) -> tuple[list[str], list[str]]:
    """(the protocols of a fixed budget, those of a stop rule)."""
    budgets = [p for p, c in configs.items() if c.get("stop_rule") == "none"]
    stopped = [p for p, c in configs.items() if c.get("stop_rule") != "none"]
    return budgets, stopped


def counting_text(configs: dict[str, dict[str, Any]]) -> str:
    """Which runs the means are over and what the count columns count, per kind of protocol."""
    budgets, stopped = _by_stop_rule(configs)
    counting = []
    if stopped:
        counting.append(
            ("Under " + ", ".join(f"`{p}`" for p in stopped) + " (a stop rule) m" if budgets else "M")
            + "eans ± standard deviations are over the converged runs (their converged greedy paths); "
            "*converged* counts them, and an unconverged run, whose episode count is only the limit it hit, "
            "enters no figure."
        )
    if budgets:
        counting.append(
            ("Under " + ", ".join(f"`{p}`" for p in budgets) + " (a fixed budget) e" if stopped else "E")
            + "very run trains its whole budget, its final greedy path is its result: means ± standard "
            "deviations are over the runs with a plan (their final greedy path reaches the goal), *at its "
            "optimum* counts the runs the oracle finds within the tolerance (1% by default) of their own exact "
            "optimum to the end, and *episodes to its optimum* is the oracle's episode over every run, one that "
            "never got there counted at its budget (a restricted mean, a lower bound on the uncut one: marked ≥)."
        )
    return " ".join(counting)


def _budgets(runs: Sequence[dict[str, Any]]) -> str:
    """The episode limits and cuts the runs trained with, by world (the budgets follow the map)."""
    limits: dict[tuple[str, int, int], set[str]] = {}
    for r in runs:
        c = r.get("config", {})
        if "max_episodes" in c and r.get("algo") in LEARNERS:
            limits.setdefault((r["world"], c["max_episodes"], c.get("max_steps", "?")), set()).add(
                r.get("protocol", "?")
            )
    if not limits:
        return "at most ? episodes"
    parts = [
        f"{episodes} episodes of up to {steps} moves on {world} ({', '.join(sorted(protocols))})"
        for (world, episodes, steps), protocols in sorted(limits.items())
    ]
    return "at most " + "; ".join(parts) + " (derived from the map unless given: docs/planner.md, Budgets)"


def method_section(
    runs: Sequence[dict[str, Any]], configs: dict[str, dict[str, Any]], protocols: Sequence[str]
) -> list[str]:
    """The report's "How the runs were made and judged" (``configs``: :func:`protocol_configs`),
    up to the claims' method: convergence, the budgets, the measures, each protocol's stop rule,
    and the protocol (or the options in which the protocols differ)."""
    several = len(protocols) > 1
    _, stopped = _by_stop_rule(configs)
    method = (
        "**Convergence**: "
        + ("under a stop rule, the first episode after which it fired; " if stopped else "")
        + f"{_budgets(runs)}. "
        "*Length* counts a diagonal move as sqrt 2 cells; *clearance* is the Euclidean distance in cells from a "
        "path cell to the nearest obstacle cell (the border counting as obstacles); *IQL cost* is the path's cost "
        "under IQL's reward (length, Alg. 4's turn and near-obstacle costs); *over shortest* and *over optimal* "
        "are the gaps to the exact Dijkstra references on the same lattice."
    )
    for p, c in configs.items():
        method += " " + stop_rule_text(p if several else None, c)
    out = ["## How the runs were made and judged", "", method, ""]
    if not several and protocols:
        out += [f"**Protocol** (exploration, budget and stop rule): `{protocols[0]}`.", ""]
    if several:
        differ = sorted(
            {
                k
                for c in configs.values()
                for k in c
                if k != "protocol" and len({repr(d.get(k)) for d in configs.values()}) > 1
            }
        )
        out += ["**Protocols** (the planner options in which they differ):", ""]
        for p, c in configs.items():
            options = ", ".join(f"{k} = {c.get(k)}" for k in differ) or "the same options"
            out.append(f"- `{p}`: {options}")
        out.append("")
    return out
