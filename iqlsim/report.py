"""``report.md`` of ``iqlsim compare``: a summary of the verdicts first, then Table 1 per state
model and world, every claim of the paper against every baseline (:mod:`iqlsim.claims`), the
Conclusion's ratios, each learner against its own exact optimum (:mod:`iqlsim.convergence`), the
ablation of IQL's parts (:mod:`iqlsim.ablation`) and a matrix of which claims survive every
protocol.

Every figure here is computed from the runs passed in; the only constants are the paper's own
Table 1 (:mod:`iqlsim.paper`) and the Conclusion's two ratios, printed beside ours.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from iqlsim.ablation import ablation_section
from iqlsim.claims import (
    BASELINES,
    CLAIMS_METHOD,
    PAIRWISE_CLAIMS,
    TABLE_ORDER,
    claim_block,
    claim_blocks,
    claims_table,
    matrix_data,
    matrix_markdown,
    runs_of,
    verdict_cell,
)
from iqlsim.convergence import OPTIMUM_METHOD, optimum_summary, optimum_table
from iqlsim.paper import PAPER_TABLE_1
from iqlsim.planner.algorithms import LEARNERS, algo_label
from iqlsim.planner.config import REFERENCES
from iqlsim.records import (
    EFFORT_METRICS,
    PAPER_PROTOCOL,
    censored,
    common_horizon,
    counted,
    efforts,
    fixed_budget,
    protocol_of,
    protocols_in,
    restricted,
    values,
)
from iqlsim.stats import FAMILY_LEVEL, Comparison, judge, mean_sd, mean_sd_text

STATE_LABELS = {
    "cell": "cell states (the paper's: the learner sees only the grid cell)",
    "cell_heading": "cell-heading states (the cell plus the previous move, so Alg. 4's turn cost is Markov)",
}
REGRET_FIGURE = "regret_curves.png"
REGRET_MOVES_FIGURE = "regret_curves_moves.png"
"""The files :func:`report` links for the regret curves (drawn by :mod:`iqlsim.plots`)."""


def ordered(algos: Sequence[str]) -> list[str]:
    """The paper's column order first, then the rest as given."""
    return [a for a in TABLE_ORDER if a in algos] + [a for a in algos if a not in TABLE_ORDER]


def _cell(values_: Sequence[float], digits: int = 1, exact: bool = False, lower_bound: bool = False) -> str:
    if exact and values_:
        return f"{mean_sd(values_)[0]:,.{digits}f}"
    return mean_sd_text(values_, digits, lower_bound)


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


FIGURE_5A_FILE = "figure_5a.png"
FIGURE_5B_FILE = "figure_5b.png"
"""The files :func:`report` links for Fig. 5 (drawn by :mod:`iqlsim.plots`)."""


def nnql_section(runs, protocols, worlds, states, algos) -> list[str]:
    """Whether NNQL's prior still buys it fewer episodes than CQL (the same learner from zeros),
    per protocol, world and state model: one claim's verdict over the runs that count (restricted
    means at one horizon under a fixed budget, as the claims tables compute them)."""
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
                    f"| {protocol} | {world} | {state} | {prior} | {_cell(a, 1)} | {_cell(b, 1)} | {difference} |"
                )
    return [*lines, ""]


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


def _per_protocol(configs: dict[str, dict[str, Any]], key: str) -> str:
    values = {p: c.get(key, "?") for p, c in configs.items()}
    if len({repr(v) for v in values.values()}) <= 1:
        return str(next(iter(values.values()), "?"))
    return ", ".join(f"{v} under {p}" for p, v in values.items())


def _n_runs(runs, protocols, worlds, states, algos) -> int:
    return max(
        (len(runs_of(runs, p, w, s, a)) for p in protocols for w in worlds for s in states for a in algos),
        default=0,
    )


def verdict_summary(blocks, algos: Sequence[str], baseline: str = "cql") -> str:
    """Markdown: the grid claims of IQL against ``baseline`` (else the first baseline run), one
    column per protocol × world × state block: the verdict and the effect."""
    present = [b for b in BASELINES if any(b in block.baselines for block in blocks.values())]
    if not blocks or not present:
        return "_No IQL and baseline runs to compare._"
    baseline = baseline if baseline in present else present[0]
    headers = [f"claim (IQL vs {algo_label(baseline)})"]
    headers += [f"{w} · {s} · `{p}`" for p, w, s in blocks]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for claim in PAIRWISE_CLAIMS:
        cells = []
        for block in blocks.values():
            test = block.tests.get((claim.key, baseline))
            if test is None or test.verdict.difference is None:
                cells.append("untestable")
                continue
            diff = test.verdict.difference.mean
            share = f" ({diff / abs(test.mean_baseline):+.0%})" if test.mean_baseline else ""
            cells.append(f"**{test.word}** {diff:+,.{claim.digits}f}{share}")
        lines.append("| " + " | ".join([claim.label, *cells]) + " |")
    return "\n".join(lines)


def report(
    runs: Sequence[dict[str, Any]],
    worlds: Sequence[tuple[str, str]],
    states: Sequence[str],
    algos: Sequence[str],
    command: str,
    extra_sections: Sequence[str] = (),
    protocols: Sequence[str] | None = None,
    figure_5: bool = False,
    summary_sections: Sequence[str] = (),
    regret_figures: bool = False,
) -> str:
    """The whole ``report.md``. ``worlds`` is (name, description) pairs in command order;
    ``protocols`` the protocols to report, in order (default: those of ``runs``, first seen);
    ``figure_5`` links :data:`FIGURE_5A_FILE` and :data:`FIGURE_5B_FILE`, ``regret_figures``
    :data:`REGRET_FIGURE` and :data:`REGRET_MOVES_FIGURE`, which the caller writes;
    ``summary_sections`` follow the grid verdicts at the top (the physics' verdicts)."""
    protocols = protocols_in(runs) if protocols is None else list(protocols)
    several = len(protocols) > 1
    names = [w for w, _ in worlds]
    n_runs = _n_runs(runs, protocols, names, states, algos)
    if several:
        configs = {p: _protocol_config(runs, p) for p in protocols}
    else:
        configs = {p: _protocol_config(runs, p) or next((r["config"] for r in runs), {}) for p in protocols}
        configs = configs or {PAPER_PROTOCOL: {}}
    per = "planner, protocol, world and state model" if several else "planner, world and state model"
    budgets = [p for p, c in configs.items() if c.get("stop_rule") == "none"]
    stopped = [p for p, c in configs.items() if c.get("stop_rule") != "none"]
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
    blocks = claim_blocks(runs, algos, names, states, protocols)
    out = [
        "# iqlsim compare: the paper's Table 1",
        "",
        f"Command: `{command}`" if command else "Command: not recorded (these results predate the record)",
        "",
        f"{n_runs} runs per {per}; run *i* uses seed *base + i* and is reproduced by "
        "`iqlsim plan --seed` with that seed. " + " ".join(counting),
        "",
        "## The verdicts at a glance",
        "",
        "The paper's grid claims for IQL against CQL, IQL − CQL (its share of CQL's mean); the tables below give "
        "every baseline, the intervals and the tests (*held* needs a Holm-adjusted p at most "
        f"{FAMILY_LEVEL} and an effect at least the least that matters, else *negligible* or *not shown*).",
        "",
        verdict_summary(blocks, algos),
        "",
    ]
    for section in summary_sections:
        out += [section.rstrip(), ""]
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
    out += ["## How the runs were made and judged", "", method, ""]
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
    out += [CLAIMS_METHOD, ""]
    for protocol in protocols:
        for state in states:
            heading = STATE_LABELS.get(state, state)
            out += [f"## Protocol `{protocol}`: {heading}" if several else f"## {heading}", ""]
            for world, description in worlds:
                out += [f"### {world}" + (f" (protocol `{protocol}`)" if several else ""), ""]
                if description:
                    out += [f"_{description}_", ""]
                out += [table_1(runs, world, state, algos, protocol), ""]
                paper = paper_table_1(world, algos)
                if paper is not None:
                    out += [PAPER_TABLE_NOTE, "", paper, ""]
                block = blocks.get((protocol, world, state)) or claim_block(
                    runs, protocol, world, state, algos
                )
                out += [
                    f"Claims, IQL − baseline over the runs that count: Holm–Bonferroni over the {block.family_size} "
                    f"bootstrapped verdicts of this table at family-wise level {FAMILY_LEVEL}"
                    + (f" (protocol `{protocol}`)" if several else "")
                    + ":",
                    "",
                    claims_table(block),
                    "",
                ]
    out += [
        "## Robustness: which claims hold under every protocol",
        "",
        "The verdict of each claim in each protocol × world × state block (the tables above); the "
        "last column names the worlds and state models where it held under every protocol run there"
        + (f" (one protocol here: `{protocols[0]}`)." if not several else "."),
        "",
        matrix_markdown(matrix_data(blocks, algos)),
        "",
    ]
    chosen = [
        r
        for r in runs
        if protocol_of(r) in protocols and r["world"] in names and r["state"] in states and r["algo"] in algos
    ]
    if optimum_summary(chosen):
        out += [
            "## Convergence against ground truth: each learner against its own exact optimum",
            "",
            OPTIMUM_METHOD,
            "",
            optimum_table(chosen),
            "",
        ]
    if regret_figures:
        out += [
            "Relative regret of the greedy path after each episode (median and interquartile band over the runs; "
            "a greedy path that does not reach the goal is drawn at the top):",
            "",
            f"![relative regret against episodes]({REGRET_FIGURE})",
            "",
            f"![relative regret against moves]({REGRET_MOVES_FIGURE})",
            "",
        ]
    out += ablation_section(chosen, protocols, names, states)
    out += nnql_section(runs, protocols, names, states, algos)
    out += ["## Learning curves", "", "![steps per episode](learning_curves.png)", ""]
    if figure_5:
        out += [
            "## Fig. 5",
            "",
            "(a) episodes to convergence, mean ± sd over the runs that count; (b) the standard deviation of the "
            "steps per episode within a run, mean ± sd over the runs that count.",
            "",
            f"![Fig. 5(a): episodes]({FIGURE_5A_FILE})",
            "",
            f"![Fig. 5(b): standard deviation of steps per episode]({FIGURE_5B_FILE})",
            "",
        ]
    for section in extra_sections:
        out += [section.rstrip(), ""]
    return "\n".join(out).rstrip() + "\n"


def _flat(prefix: str, value: Any) -> dict[str, Any]:
    """Scalars of a nested dict as ``prefix.key`` (one level of per-wheel dicts included)."""
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for key, item in value.items():
            out.update(_flat(f"{prefix}.{key}" if prefix else key, item))
        return out
    if isinstance(value, list):
        return {}
    return {prefix: value}


def csv_rows(runs: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """Flat rows for ``results.csv``: the scalar fields, then metrics, gaps and physics (per-wheel
    figures as ``physics.torque_rms_nm.left`` and so on); lists such as paths are left out."""
    scalar = [
        "world",
        "algo",
        "protocol",
        "state",
        "seed",
        "converged",
        "episodes",
        "episodes_trained",
        "total_steps",
    ]
    flats = []
    for r in runs:
        flat = _flat("", r.get("metrics") or {})
        for group in ("gaps", "regret", "oracle", "physics"):
            flat.update(_flat(group, r.get(group) or {}))
        flats.append(flat)
    nested = sorted({k for flat in flats for k in flat}, key=lambda k: (k.count("."), k.split(".")[0], k))
    rows = []
    for r, flat in zip(runs, flats):
        row = [protocol_of(r) if k == "protocol" else r[k] for k in scalar]
        for key in nested:
            value = flat.get(key, "")
            row.append("" if value is None or (isinstance(value, float) and math.isnan(value)) else value)
        rows.append(row)
    return scalar + nested, rows
