"""Table 1, ours and the paper's, for one world and state model: planners as rows, mean ± sd of
each figure over the runs that count (:func:`iqlsim.records.counted`), the exact references
below the learners; and the paper's own Table 1 (:mod:`iqlsim.paper`) as it prints it, apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from iqlsim.paper import PAPER_TABLE_1
from iqlsim.planner.algorithms import algo_label
from iqlsim.planner.config import REFERENCES
from iqlsim.records import EFFORT_METRICS, censored, counted, fixed_budget, protocol_of, values
from iqlsim.roles import TABLE_ORDER, ordered
from iqlsim.stats import mean_sd, mean_sd_text

COLUMNS = (
    # (header, key, digits): one kind of figure, one number of decimals (counts of episodes to
    # one, everything measured along a path to two)
    ("episodes", "episodes", 1),
    ("90° turns", "turns_90", 2),
    ("45° turns", "turns_45", 2),
    ("135°+180° turns", "turns_wide", 2),
    ("length (cells)", "length_cells", 2),
    ("min clearance (cells)", "min_clearance_cells", 2),
    ("mean clearance (cells)", "mean_clearance_cells", 2),
    ("IQL cost", "cost", 2),
    ("over shortest (cells)", "gap:length_over_shortest_cells", 2),
    ("over optimal (IQL cost)", "gap:cost_over_optimal", 2),
)

PAPER_COLUMNS = (
    # (header, the paper's key): the four figures its Table 1 gives, as it gives them
    ("episodes", "episodes"),
    ("90° turns", "turns_90"),
    ("45° turns", "turns_45"),
    ("length (cells)", "length_cells"),
)
PAPER_TABLE_NOTE = (
    "The paper's Table 1 for this experiment, as it prints it (means; no spread given), on its own map, which "
    "is not published (ours is redrawn from its text): compare the direction of differences, not the values."
)


def _cell(values_: Sequence[float], digits: int = 1, exact: bool = False, lower_bound: bool = False) -> str:
    if exact and values_:
        return f"{mean_sd(values_)[0]:,.{digits}f}"
    return mean_sd_text(values_, digits, lower_bound)


def _with_wide_turns(runs):
    for r in runs:
        if r.get("metrics") is not None and "turns_wide" not in r["metrics"]:
            r = {
                **r,
                "metrics": {
                    **r["metrics"],
                    "turns_wide": r["metrics"]["turns_135"] + r["metrics"]["turns_180"],
                },
            }
        yield r


def _of_protocol(runs: Sequence[dict[str, Any]], protocol: str | None) -> list[dict[str, Any]]:
    """The learner runs of ``protocol`` (all when None) and the exact references, which no
    protocol changes: those of ``protocol`` if it has any, else every reference run."""
    if protocol is None:
        return list(runs)
    learners = [r for r in runs if r["algo"] not in REFERENCES and protocol_of(r) == protocol]
    references = [r for r in runs if r["algo"] in REFERENCES]
    own = [r for r in references if protocol_of(r) == protocol]
    return learners + (own or references)


def _runs(runs, world, state, algo):
    return [r for r in runs if r["world"] == world and r["state"] == state and r["algo"] == algo]


def table_1(
    runs: Sequence[dict[str, Any]], world: str, state: str, algos: Sequence[str], protocol: str | None = None
) -> str:
    """Table 1 for one world and state model (and protocol; every run when None): planners as
    rows, mean ± sd over the runs that count (:func:`iqlsim.records.counted`). The paper's own
    figures are :func:`paper_table_1`'s, apart."""
    runs = list(_with_wide_turns(_of_protocol(runs, protocol)))
    learners = [r for r in runs if r["algo"] not in REFERENCES]
    budget = bool(learners) and all(fixed_budget(r) for r in learners)
    status = "at its optimum" if budget else "converged"
    first = "episodes to its optimum" if budget else "episodes"
    headers = ["planner", status, *(first if key == "episodes" else header for header, key, _ in COLUMNS)]
    if budget:
        headers.insert(2, "with a plan")
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for algo in [*ordered(algos), *REFERENCES]:
        subset = _runs(runs, world, state, algo)
        if not subset:
            continue
        exact = algo in REFERENCES
        label = algo_label(algo) + (" (exact)" if exact else "")
        row = [label, "exact" if exact else f"{sum(r['converged'] for r in subset)}/{len(subset)}"]
        if budget:
            row.append("exact" if exact else f"{sum(counted(r) for r in subset)}/{len(subset)}")
        for _, key, digits in COLUMNS:
            if key == "episodes" and exact:
                row.append("—")
                continue
            cut = key in EFFORT_METRICS and censored(subset, key) > 0
            text = _cell(values(subset, key), digits, exact, lower_bound=cut)
            if cut:
                text += f" ({censored(subset, key)} never at it: counted at the budget)"
            row.append(text)
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def paper_table_1(world: str, algos: Sequence[str]) -> str | None:
    """The paper's Table 1 for ``world`` (None if it is not one of the paper's), a row per
    planner of ``algos`` that it reports, its figures to its own one decimal."""
    paper = PAPER_TABLE_1.get(world)
    order = [a for a in TABLE_ORDER if a in algos and a in (paper or {})]
    if not order:
        return None
    headers = ["planner", *(header for header, _ in PAPER_COLUMNS)]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for algo in order:
        figures = [paper[algo].get(key) for _, key in PAPER_COLUMNS]
        cells = ["" if figure is None else f"{figure:.1f}" for figure in figures]
        # "IQL (paper)": a row never to be read as one of ours (nor counted as one of Table 1's)
        lines.append("| " + " | ".join([f"{algo_label(algo)} (paper)", *cells]) + " |")
    return "\n".join(lines)
