"""NNQL's prior: whether it still buys NNQL fewer episodes than CQL, the same learner started
from zeros. One claim per protocol, world and state model, tested as the grid claims are
(:mod:`iqlsim.claims`) but on its own: NNQL − CQL over the runs that count, restricted means at
one horizon under a fixed budget (:mod:`iqlsim.records`), not Holm-adjusted.
"""

from __future__ import annotations

from iqlsim.claims import runs_of, verdict_cell
from iqlsim.records import common_horizon, efforts, restricted
from iqlsim.stats import Comparison, judge, mean_sd, mean_sd_text


def nnql_section(runs, protocols, worlds, states, algos) -> list[str]:
    """The report's section (empty unless NNQL and CQL both ran): per protocol, world and state
    model, the claim's verdict over the runs that count."""
    if "nnql" not in algos or "cql" not in algos:
        return []
    lines = [
        "## NNQL's prior: does its advantage survive?",
        "",
        "NNQL is CQL started from the wave-expansion network's prior; with `nn_prior: reward` the prior is "
        "the discounted goal reward along the shortest route (docs/planner.md). *Fewer episodes* is tested "
        "as the claims are (NNQL − CQL over the runs that count, a tenth of CQL's mean the least effect that "
        "matters; one claim, not Holm-adjusted).",
        "",
        "| protocol | world | state | NNQL prior | NNQL episodes | CQL episodes | fewer episodes: NNQL − CQL |",
        "|---|---|---|---|---|---|---|",
    ]
    for protocol in protocols:
        for world in worlds:
            for state in states:
                nnql = runs_of(runs, protocol, world, state, "nnql")
                cql = runs_of(runs, protocol, world, state, "cql")
                if not nnql or not cql:
                    continue
                prior = (nnql[0].get("config") or {}).get("nn_prior", "free")
                mine, theirs = efforts(nnql, "episodes"), efforts(cql, "episodes")
                horizon = common_horizon(mine, theirs)
                a, b = restricted(mine, horizon), restricted(theirs, horizon)
                if all(cut for _, cut in mine + theirs):
                    difference = "untestable (no run of either reached its optimum within the budget)"
                else:
                    smallest = 0.1 * abs(mean_sd(b)[0]) if b else 0.0
                    verdict = judge(Comparison(tuple(a), tuple(b), "lower", smallest))
                    difference = verdict_cell(verdict, 1, mean_sd(b)[0] if b else None)
                lines.append(
                    f"| {protocol} | {world} | {state} | {prior} | {mean_sd_text(a, 1)} | {mean_sd_text(b, 1)} "
                    f"| {difference} |"
                )
    return [*lines, ""]
