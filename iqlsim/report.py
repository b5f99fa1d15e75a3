"""``report.md`` of ``iqlsim compare``: Table 1 per state model and world, every claim of the
paper against every baseline (Holm-adjusted), the Conclusion's ratios, each learner's distance to
its own optimum, and a matrix of which claims survive every exploration protocol.

Every figure here is computed from the runs passed in; the only constants are the paper's own
Table 1 (:mod:`iqlsim.paper`) and the Conclusion's two ratios, printed beside ours.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from iqlsim.paper import PAPER_TABLE_1
from iqlsim.planner.config import ALGORITHMS, REFERENCES
from iqlsim.stats import (
    BOOTSTRAP_RESAMPLES,
    FAMILY_LEVEL,
    MIN_SAMPLES,
    VERDICTS,
    Difference,
    Ratio,
    bootstrap_difference,
    bootstrap_ratio,
    claim_verdict,
    family_verdicts,
    mean_sd,
)

ALGO_LABELS = {
    "cql": "CQL",
    "nnql": "NNQL",
    "sarsa": "SARSA",
    "iql": "IQL",
    "shortest": "shortest",
    "optimal": "optimal",
}
TABLE_ORDER = ("cql", "nnql", "sarsa", "iql")  # the paper's column order
STATE_LABELS = {
    "cell": "cell states (the paper's: the learner sees only the grid cell)",
    "cell_heading": "cell-heading states (the cell plus the previous move, so Alg. 4's turn cost is Markov)",
}


def _runs(runs, world, state, algo):
    return [r for r in runs if r["world"] == world and r["state"] == state and r["algo"] == algo]


def _values(runs: Sequence[dict[str, Any]], key: str) -> list[float]:
    """A metric over the converged runs: an unconverged run's episode count is only the limit
    it hit, and its final greedy path is not a learned result (it is counted in *converged*)."""
    done = [r for r in runs if r["converged"]]
    if key in ("episodes", "total_steps"):
        return [float(r[key]) for r in done]
    if key.startswith("gap:"):
        return [float(r["gaps"][key[4:]]) for r in done if r["gaps"] is not None]
    return [float(r["metrics"][key]) for r in done if r["metrics"] is not None]


def _cell(values: Sequence[float], digits: int = 1, exact: bool = False) -> str:
    if not values:
        return "n/a"
    mean, sd = mean_sd(values)
    if exact:
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {sd:.{digits}f}"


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
        if r["metrics"] is not None and "turns_wide" not in r["metrics"]:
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


def table_1(
    runs: Sequence[dict[str, Any]], world: str, state: str, algos: Sequence[str], protocol: str | None = None
) -> str:
    """Table 1 for one world and state model (and protocol; every run when None): planners as
    rows, mean ± sd over runs. The paper's own figures are :func:`paper_table_1`'s, apart."""
    runs = list(_with_wide_turns(_of_protocol(runs, protocol)))
    headers = ["planner", "converged", *(header for header, _, _ in COLUMNS)]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    order = [a for a in TABLE_ORDER if a in algos] + [a for a in algos if a not in TABLE_ORDER]
    for algo in [*order, *REFERENCES]:
        subset = _runs(runs, world, state, algo)
        if not subset:
            continue
        exact = algo in REFERENCES
        converged = sum(r["converged"] for r in subset)
        label = ALGO_LABELS.get(algo, algo) + (" (exact)" if exact else "")
        row = [label, "exact" if exact else f"{converged}/{len(subset)}"]
        for _, key, digits in COLUMNS:
            row.append("—" if exact and key == "episodes" else _cell(_values(subset, key), digits, exact))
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
        lines.append("| " + " | ".join([f"{ALGO_LABELS.get(algo, algo)} (paper)", *cells]) + " |")
    return "\n".join(lines)


def claims(runs: Sequence[dict[str, Any]], world: str, state: str, algos: Sequence[str]) -> str:
    """The paper's grid claims for IQL against CQL (fewer episodes, fewer 90-degree turns, a
    safer but longer path), each tested with a bootstrap 95% CI of the difference of means over
    converged runs (:func:`iqlsim.stats.claim_verdict`), with no correction for multiplicity.
    :func:`report` prints :func:`claims_table` instead, which tests every claim against every
    baseline with Holm's correction."""
    if "iql" not in algos or "cql" not in algos:
        return "_The claims compare IQL with CQL; run both to test them._"
    iql_runs, cql_runs = _runs(runs, world, state, "iql"), _runs(runs, world, state, "cql")

    def claim(title, key, label, direction, digits=2, extra=""):
        iql, cql = _values(iql_runs, key), _values(cql_runs, key)
        verdict, diff = claim_verdict(iql, cql, direction)
        text = (
            f"{label}: IQL {_cell(iql, digits)} (n = {len(iql)}) vs CQL {_cell(cql, digits)} (n = {len(cql)})"
        )
        if diff is not None:
            text += f", difference {diff.format(digits)} (95% bootstrap CI)"
        return f"- *{title}*: {VERDICTS[verdict]}. {text}{extra}."

    others = [
        f"{ALGO_LABELS[a]} {_cell(_values(_runs(runs, world, state, a), 'episodes'), 1)}"
        for a in ("nnql", "sarsa")
        if a in algos
    ]
    min_iql, min_cql = _values(iql_runs, "min_clearance_cells"), _values(cql_runs, "min_clearance_cells")
    return "\n".join(
        [
            claim("IQL needs fewer episodes than CQL", "episodes", "episodes", "lower", 1)
            + (f" Others: {', '.join(others)}." if others else ""),
            claim("IQL makes fewer 90° turns than CQL", "turns_90", "90° turns", "lower"),
            claim(
                "IQL keeps a safer distance from obstacles than CQL",
                "mean_clearance_cells",
                "mean clearance (cells)",
                "higher",
                extra=f"; min clearance IQL {_cell(min_iql, 2)} vs CQL {_cell(min_cql, 2)}",
            ),
            claim(
                "IQL's path is longer than CQL's (the price the paper accepts)",
                "length_cells",
                "length (cells)",
                "higher",
            ),
        ]
    )


# -- every claim of the paper, against every baseline -------------------------------------

PAPER_PROTOCOL = "paper"
"""The protocol of a run that names none (results made before protocols existed)."""

BASELINES = ("cql", "nnql", "sarsa")  # the paper's column order


def protocol_of(run: dict[str, Any]) -> str:
    """The run's protocol: its ``protocol`` key, else its configuration's, else the paper's."""
    return run.get("protocol") or (run.get("config") or {}).get("protocol") or PAPER_PROTOCOL


def protocols_in(runs: Sequence[dict[str, Any]]) -> list[str]:
    """The protocols of ``runs`` in first-seen order."""
    return list(dict.fromkeys(protocol_of(r) for r in runs))


@dataclass(frozen=True)
class Claim:
    """A claim "IQL's ``metric`` is ``direction`` than the baseline's"."""

    key: str  # stable identifier, used in plain-data output
    label: str
    metric: str
    direction: str  # "lower" or "higher"
    digits: int


#: Sec. 4 and the Conclusion: computational efficiency, smoothness, safety, and the longer path
#: the paper accepts. The paper's length unit is not stated, so both units are tested.
PAIRWISE_CLAIMS = (
    Claim("fewer_episodes", "fewer episodes", "episodes", "lower", 1),
    Claim("fewer_total_steps", "fewer total steps", "total_steps", "lower", 0),
    Claim("fewer_turns_90", "fewer 90° turns", "turns_90", "lower", 2),
    Claim("more_turns_45", "more 45° turns", "turns_45", "higher", 2),
    Claim("longer_path_cells", "longer path (cells, diagonal √2)", "length_cells", "higher", 2),
    Claim("longer_path_moves", "longer path (moves)", "steps", "higher", 2),
    Claim("larger_mean_clearance", "safer: larger mean clearance", "mean_clearance_cells", "higher", 2),
    Claim("larger_min_clearance", "safer: larger minimum clearance", "min_clearance_cells", "higher", 2),
)

#: "IQL generates the least 90° turns ... the most 45° turns" (Sec. 4): the conjunction of the
#: pairwise claim against every baseline present.
CONJUNCTIONS = (
    ("fewest_turns_90", "fewest 90° turns of all", "fewer_turns_90"),
    ("most_turns_45", "most 45° turns of all", "more_turns_45"),
)


@dataclass(frozen=True)
class PaperRatio:
    key: str
    label: str
    metric: str
    figure: float  # the Conclusion's figure, from its Experiment 1
    figure_text: str


#: The Conclusion's two quantitative claims (Experiment 1): IQL/CQL as a ratio of means.
PAPER_RATIOS = (
    PaperRatio("episodes_ratio", "episodes IQL/CQL", "episodes", 0.803, "0.803 (19.7% fewer episodes)"),
    PaperRatio(
        "turns_90_ratio", "90° turns IQL/CQL", "turns_90", 0.5, "0.5 (IQL's 90° turns are 50% of CQL's)"
    ),
)

CLAIMS_METHOD = (
    "**How the claims are tested.** Each claim compares IQL with one baseline over the converged runs of one "
    "protocol, world and state model by the difference of means, IQL − baseline, with a percentile bootstrap "
    f"95% interval ({BOOTSTRAP_RESAMPLES} resamples of each side independently, from a fixed seed, so the report "
    "is the same every time). Its p-value is the two-sided bootstrap achieved significance level of a zero "
    "difference, 2 min(P*(d ≤ 0), P*(d ≥ 0)), each tail counted as (k + 1)/(B + 1). The family is one claims "
    "table, that is one protocol × world × state block: every pairwise claim × baseline with at least "
    f"{MIN_SAMPLES} converged runs on each side (the table's heading says how many). Holm–Bonferroni's step-down "
    f"correction keeps the family-wise error at {FAMILY_LEVEL}: a claim is *held* when its Holm-adjusted p "
    "(p_H in the cells) is at most 0.05 and the difference has the claimed sign, *opposite* when it is at most "
    "0.05 with the other sign, *not shown* otherwise, and *untestable* with too few runs. The interval printed is "
    "the unadjusted 95% one, so it may exclude 0 for a claim that Holm leaves *not shown*. The conjunctions "
    "(*fewest … of all*, the last column) hold only if the pairwise claim held against every baseline present; "
    "as an intersection of tests each at the family's level they need no further correction. The ratio rows are "
    "estimates with unadjusted 95% intervals, not verdicts, and are not members of the family."
)


@dataclass(frozen=True)
class ClaimTest:
    """One pairwise claim against one baseline in one block, after Holm's correction."""

    claim: str
    baseline: str
    verdict: str  # a key of VERDICTS, Holm-adjusted
    difference: Difference | None
    p_holm: float | None
    n_iql: int
    n_baseline: int


@dataclass(frozen=True)
class ClaimBlock:
    """Every claim of one protocol × world × state block (the Holm family)."""

    protocol: str
    world: str
    state: str
    baselines: tuple[str, ...]
    tests: dict[tuple[str, str], ClaimTest]  # (claim key, baseline) -> test
    ratios: dict[str, Ratio | None]  # PaperRatio key -> IQL/CQL ratio (None: no runs)

    @property
    def family_size(self) -> int:
        return sum(t.verdict != "untestable" for t in self.tests.values())

    def conjunction(self, claim: str) -> str:
        """The claim against every baseline: opposite if any opposite, else not shown if any
        not shown, else untestable if any untestable (or no baseline), else held."""
        verdicts = [self.tests[(claim, b)].verdict for b in self.baselines]
        for word in ("opposite", "not shown", "untestable"):
            if word in verdicts:
                return word
        return "held" if verdicts else "untestable"


def _learner_runs(runs, protocol, world, state, algo):
    return [r for r in _runs(runs, world, state, algo) if protocol_of(r) == protocol]


def claim_block(
    runs: Sequence[dict[str, Any]], protocol: str, world: str, state: str, algos: Sequence[str]
) -> ClaimBlock:
    """Test every pairwise claim of IQL against each baseline in ``algos`` that has runs in the
    block, with Holm's correction over the block's testable claims
    (:func:`iqlsim.stats.family_verdicts`)."""
    # the baselines present: in ``algos`` and run in this block
    baselines = tuple(b for b in BASELINES if b in algos and _learner_runs(runs, protocol, world, state, b))
    iql_runs = _learner_runs(runs, protocol, world, state, "iql") if "iql" in algos else []
    keys, samples, pending = [], [], []
    for claim in PAIRWISE_CLAIMS:
        iql = _values(iql_runs, claim.metric)
        for baseline in baselines:
            other = _values(_learner_runs(runs, protocol, world, state, baseline), claim.metric)
            testable = min(len(iql), len(other)) >= MIN_SAMPLES
            keys.append((claim.key, baseline))
            samples.append((len(iql), len(other)))
            pending.append((bootstrap_difference(iql, other) if testable else None, claim.direction))
    tests = {}
    for key, (n_iql, n_other), (diff, _), (verdict, p_holm) in zip(
        keys, samples, pending, family_verdicts(pending)
    ):
        tests[key] = ClaimTest(key[0], key[1], verdict, diff, p_holm, n_iql, n_other)
    ratios: dict[str, Ratio | None] = {}
    cql_runs = _learner_runs(runs, protocol, world, state, "cql") if "cql" in algos else []
    for ratio in PAPER_RATIOS:
        iql, cql = _values(iql_runs, ratio.metric), _values(cql_runs, ratio.metric)
        ratios[ratio.key] = bootstrap_ratio(iql, cql) if min(len(iql), len(cql)) >= MIN_SAMPLES else None
    return ClaimBlock(protocol, world, state, baselines, tests, ratios)


def _test_cell(test: ClaimTest, digits: int) -> str:
    if test.difference is None:
        return f"untestable (n = {test.n_iql} vs {test.n_baseline})"
    return f"**{test.verdict}** {test.difference.format(digits)}, p_H {p_value(test.p_holm)}"


def p_value(p: float) -> str:
    """A p-value to three decimals, and below what three decimals show as "< 0.001"."""
    return "< 0.001" if p < 0.0005 else f"{p:.3f}"


def _conjunction_label(label: str, block: ClaimBlock) -> str:
    planners = "four" if len(block.baselines) == len(BASELINES) else f"{len(block.baselines) + 1} compared"
    return f"{label} {planners}"


def claims_table(block: ClaimBlock) -> str:
    """Markdown: one row per claim, one column per baseline (Holm-adjusted verdict, IQL − baseline
    with its 95% bootstrap interval, Holm-adjusted p), the last column against every baseline;
    then the Conclusion's ratios."""
    if not block.baselines:
        return "_The claims compare IQL with CQL, NNQL or SARSA; run at least one of them._"
    if all(t.n_iql == 0 for t in block.tests.values()):
        return "_The claims are IQL's; no converged IQL run here to test them._"
    conjunctions = {source: key for key, _, source in CONJUNCTIONS}
    headers = [
        "claim (IQL vs baseline)",
        *(f"vs {ALGO_LABELS[b]}" for b in block.baselines),
        "vs every baseline",
    ]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for claim in PAIRWISE_CLAIMS:
        label = claim.label
        if claim.key in conjunctions:
            name = next(text for key, text, _ in CONJUNCTIONS if key == conjunctions[claim.key])
            label += f" (last column: *{_conjunction_label(name, block)}*)"
        cells = [_test_cell(block.tests[(claim.key, b)], claim.digits) for b in block.baselines]
        lines.append("| " + " | ".join([label, *cells, f"**{block.conjunction(claim.key)}**"]) + " |")
    lines += ["", _ratio_table(block)]
    return "\n".join(lines)


def _ratio_table(block: ClaimBlock) -> str:
    if "cql" not in block.baselines:
        return "_The Conclusion's ratios are IQL/CQL; run CQL to measure them._"
    table = PAPER_TABLE_1.get(block.world)
    headers = [
        "Conclusion's claim",
        "measured IQL/CQL [95% CI]",
        "paper (Conclusion, Experiment 1)",
        "inside?",
    ]
    if table:
        headers += ["paper (Table 1, this experiment)", "inside?"]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for paper in PAPER_RATIOS:
        ratio = block.ratios[paper.key]
        measured = "untestable" if ratio is None else ratio.format(3)
        row = [paper.label, measured, paper.figure_text, _inside(ratio, paper.figure)]
        if table:
            figure = table["iql"][paper.metric] / table["cql"][paper.metric]
            row += [f"{figure:.3f}", _inside(ratio, figure)]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def _inside(ratio: Ratio | None, figure: float) -> str:
    if ratio is None:
        return "untestable"
    inside = ratio.contains(figure)
    return "undefined" if inside is None else "yes" if inside else "no"


def claim_blocks(
    runs: Sequence[dict[str, Any]],
    algos: Sequence[str],
    worlds: Sequence[str] | None = None,
    states: Sequence[str] | None = None,
    protocols: Sequence[str] | None = None,
) -> dict[tuple[str, str, str], ClaimBlock]:
    """Every (protocol, world, state) block with learner runs, ordered world, state, protocol
    (each in the given order, else first-seen), so a claim's protocols sit side by side."""
    learners = [r for r in runs if r["algo"] not in REFERENCES]
    worlds = list(dict.fromkeys(r["world"] for r in learners)) if worlds is None else list(worlds)
    states = list(dict.fromkeys(r["state"] for r in learners)) if states is None else list(states)
    protocols = protocols_in(learners) if protocols is None else list(protocols)
    present = {(protocol_of(r), r["world"], r["state"]) for r in learners}
    return {
        (p, w, s): claim_block(runs, p, w, s, algos)
        for w in worlds
        for s in states
        for p in protocols
        if (p, w, s) in present
    }


def _matrix_rows(blocks: dict[tuple[str, str, str], ClaimBlock], algos: Sequence[str]):
    """(key, baseline or "every", label, verdict per block) for each matrix row; a baseline not
    run in a block is untestable there."""
    baselines = [b for b in BASELINES if b in algos and any(b in k.baselines for k in blocks.values())]
    for claim in PAIRWISE_CLAIMS:
        for baseline in baselines:
            label = f"{claim.label} vs {ALGO_LABELS[baseline]}"
            verdicts = []
            for block in blocks.values():
                test = block.tests.get((claim.key, baseline))
                verdicts.append("untestable" if test is None else test.verdict)
            yield claim.key, baseline, label, verdicts
    for key, label, source in CONJUNCTIONS:
        full = "four" if len(baselines) == len(BASELINES) else f"{len(baselines) + 1} compared"
        yield key, "every", f"{label} {full}", [block.conjunction(source) for block in blocks.values()]


def _matrix_data(blocks, algos) -> dict[str, Any]:
    columns = [{"protocol": p, "world": w, "state": s} for p, w, s in blocks]
    places = list(dict.fromkeys((w, s) for _, w, s in blocks))
    rows = []
    for key, baseline, label, verdicts in _matrix_rows(blocks, algos):
        every = [
            [w, s]
            for w, s in places
            if all(v == "held" for (_, bw, bs), v in zip(blocks, verdicts) if (bw, bs) == (w, s))
        ]
        rows.append(
            {
                "claim": key,
                "baseline": baseline,
                "label": label,
                "verdicts": verdicts,
                "holds_under_every_protocol": every,
                "holds_everywhere": bool(places) and len(every) == len(places),
            }
        )
    return {"columns": columns, "rows": rows}


def verdict_matrix_data(runs: Sequence[dict[str, Any]], algos: Sequence[str]) -> dict[str, Any]:
    """The robustness matrix as plain data.

    ``columns``: one {"protocol", "world", "state"} per block. ``rows``: one per claim and
    baseline ("every" for the conjunctions), each {"claim", "baseline", "label", "verdicts"
    (Holm-adjusted words aligned with ``columns``), "holds_under_every_protocol" (the
    [world, state] pairs where it held under every protocol run there), "holds_everywhere"}.
    """
    return _matrix_data(claim_blocks(runs, algos), algos)


def _matrix_markdown(data: dict[str, Any]) -> str:
    if not data["columns"]:
        return "_No learner runs._"
    headers = ["claim (IQL vs baseline)"]
    headers += [f"{c['world']} · {c['state']} · {c['protocol']}" for c in data["columns"]]
    headers.append("holds under every protocol")
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for row in data["rows"]:
        if row["holds_everywhere"]:
            every = "**yes** (every world and state)"
        elif row["holds_under_every_protocol"]:
            every = "on " + ", ".join(f"{w} · {s}" for w, s in row["holds_under_every_protocol"])
        else:
            every = "no"
        lines.append("| " + " | ".join([row["label"], *row["verdicts"], every]) + " |")
    return "\n".join(lines)


def verdict_matrix(runs: Sequence[dict[str, Any]], algos: Sequence[str]) -> str:
    """Markdown: the Holm-adjusted verdict of every claim (rows) in every protocol × world ×
    state block present in ``runs`` (columns), and where each held under every protocol."""
    return _matrix_markdown(verdict_matrix_data(runs, algos))


# -- the own optimum ----------------------------------------------------------------------

NEAR_OPTIMAL_RELATIVE_REGRET = 0.01
"""A greedy path is *near optimal* when its regret is at most this fraction of |optimum return|."""

NOT_MARKOV_NOTE = "not Markov on cell states: the reference is the (cell, heading) optimum"


def optimum_summary(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per protocol, world, state and learner (first-seen order), how close the runs' greedy
    paths are to the exact optimum of the learner's own MDP.

    Only runs with a ``regret`` dict count. Keys: ``protocol``, ``world``, ``state``, ``algo``,
    ``runs``, ``converged``, ``reached_goal`` (greedy paths that reach the goal),
    ``within_1pct`` and ``within_1pct_fraction`` (relative regret <= 0.01; a path that fails is
    not within), ``optimal`` and ``optimal_fraction``, ``mean_regret`` and
    ``mean_relative_regret`` (over the paths that reach the goal; None without any),
    ``markov`` (False if any run's reference is not its own state's) and ``note``.
    """
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in runs:
        if r.get("regret") is not None:
            groups.setdefault((protocol_of(r), r["world"], r["state"], r["algo"]), []).append(r)
    out = []
    for (protocol, world, state, algo), group in groups.items():
        regrets = [r["regret"] for r in group]
        reached = [g for g in regrets if g["regret"] is not None]
        within = sum(
            g["relative_regret"] is not None and g["relative_regret"] <= NEAR_OPTIMAL_RELATIVE_REGRET
            for g in regrets
        )
        optimal = sum(bool(g["optimal"]) for g in regrets)
        markov = all(bool(g["markov"]) for g in regrets)
        out.append(
            {
                "protocol": protocol,
                "world": world,
                "state": state,
                "algo": algo,
                "runs": len(group),
                "converged": sum(bool(r["converged"]) for r in group),
                "reached_goal": len(reached),
                "within_1pct": within,
                "within_1pct_fraction": within / len(group),
                "optimal": optimal,
                "optimal_fraction": optimal / len(group),
                "mean_regret": float(np.mean([g["regret"] for g in reached])) if reached else None,
                "mean_relative_regret": (
                    float(np.mean([g["relative_regret"] for g in reached])) if reached else None
                ),
                "markov": markov,
                "note": "" if markov else NOT_MARKOV_NOTE,
            }
        )
    return out


def optimum_table(runs: Sequence[dict[str, Any]]) -> str:
    """Markdown of :func:`optimum_summary`, one row per protocol, world, state and learner."""
    rows = optimum_summary(runs)
    if not rows:
        return "_No run carries a regret against its own optimum._"
    headers = [
        "protocol",
        "learner (world, state)",
        "runs",
        "converged",
        "greedy path reaches goal",
        "within 1% of optimum",
        "optimal",
        "mean regret",
        "mean relative regret",
        "note",
    ]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for row in rows:
        n = row["runs"]

        def optional(value, spec):
            return "n/a" if value is None else format(value, spec)

        cells = [
            row["protocol"],
            f"{ALGO_LABELS.get(row['algo'], row['algo'])} ({row['world']}, {row['state']})",
            str(n),
            f"{row['converged']}/{n}",
            f"{row['reached_goal']}/{n}",
            f"{row['within_1pct']}/{n} ({row['within_1pct_fraction']:.0%})",
            f"{row['optimal']}/{n} ({row['optimal_fraction']:.0%})",
            optional(row["mean_regret"], ".3f"),
            optional(row["mean_relative_regret"], ".2%"),
            row["note"],
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


OPTIMUM_METHOD = (
    "Each learner's greedy path after its last episode, replayed in its own MDP (same reward and γ) from the "
    "start: *regret* is the exact optimum's discounted return (value iteration) minus the path's; *relative "
    "regret* divides by |optimum return|. Fractions count every run with a regret, converged or not; a greedy "
    "path that does not reach the goal is neither within 1% nor optimal, and means are over the paths that reach "
    "the goal."
)


FIGURE_5A_FILE = "figure_5a.png"
FIGURE_5B_FILE = "figure_5b.png"
"""The files :func:`report` links for Fig. 5 (drawn by :mod:`iqlsim.plots`)."""


def nnql_section(runs, protocols, worlds, states, algos) -> list[str]:
    """Whether NNQL's prior still buys it fewer episodes than CQL (the same learner from zeros),
    per protocol, world and state model: a bootstrap verdict over converged runs."""
    if "nnql" not in algos or "cql" not in algos:
        return []
    lines = [
        "## NNQL's prior: does its advantage survive?",
        "",
        "NNQL is CQL started from the wave-expansion network's prior; with `nn_prior: reward` the prior is "
        "the discounted goal reward along the shortest route (docs/planner.md). *Fewer episodes* is tested "
        "as the claims are (bootstrap 95% interval of NNQL − CQL, converged runs; not Holm-adjusted).",
        "",
        "| protocol | world | state | NNQL prior | NNQL episodes | CQL episodes | NNQL − CQL | fewer episodes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for protocol in protocols:
        for world in worlds:
            for state in states:
                nnql = _learner_runs(runs, protocol, world, state, "nnql")
                cql = _learner_runs(runs, protocol, world, state, "cql")
                if not nnql or not cql:
                    continue
                prior = (nnql[0].get("config") or {}).get("nn_prior", "free")
                a, b = _values(nnql, "episodes"), _values(cql, "episodes")
                verdict, diff = claim_verdict(a, b, "lower")
                lines.append(
                    f"| {protocol} | {world} | {state} | {prior} | {_cell(a, 1)} | {_cell(b, 1)} | "
                    f"{diff.format(1) if diff else 'n/a'} | {verdict} |"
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
        if "max_episodes" in c and r.get("algo") in ALGORITHMS:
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


def report(
    runs: Sequence[dict[str, Any]],
    worlds: Sequence[tuple[str, str]],
    states: Sequence[str],
    algos: Sequence[str],
    command: str,
    extra_sections: Sequence[str] = (),
    protocols: Sequence[str] | None = None,
    figure_5: bool = False,
) -> str:
    """The whole ``report.md``. ``worlds`` is (name, description) pairs in command order;
    ``protocols`` the protocols to report, in order (default: those of ``runs``, first seen);
    ``figure_5`` links :data:`FIGURE_5A_FILE` and :data:`FIGURE_5B_FILE`, which the caller writes."""
    protocols = protocols_in(runs) if protocols is None else list(protocols)
    several = len(protocols) > 1
    n_runs = max(
        (
            len(_learner_runs(runs, p, w, s, a))
            for p in protocols
            for w, _ in worlds
            for s in states
            for a in algos
        ),
        default=0,
    )
    if several:
        configs = {p: _protocol_config(runs, p) for p in protocols}
    else:
        configs = {p: next((r["config"] for r in runs), {}) for p in protocols} or {PAPER_PROTOCOL: {}}
    per = "planner, protocol, world and state model" if several else "planner, world and state model"
    out = [
        "# iqlsim compare: the paper's Table 1",
        "",
        f"Command: `{command}`" if command else "Command: not recorded (these results predate the record)",
        "",
        f"{n_runs} runs per {per}; run *i* uses seed *base + i* and is reproduced by "
        "`iqlsim plan --seed` with that seed. Means ± standard deviations are over the converged runs "
        "(their converged greedy paths); *converged* counts them, and an unconverged run, whose episode count "
        "is only the limit it hit, enters no figure.",
        "",
        f"**Convergence**: the first episode after which the greedy path from the start reaches the goal and "
        f"stays the same for K = {_per_protocol(configs, 'convergence_window')} consecutive episodes (that episode "
        f"included), {_budgets(runs)}; *episodes* is that first episode. "
        "*Length* counts a diagonal move as sqrt 2 cells; *clearance* is the Euclidean distance in cells from a "
        "path cell to the nearest obstacle cell (the border counting as obstacles); *IQL cost* is the path's cost "
        "under IQL's reward (length, Alg. 4's turn and near-obstacle costs); *over shortest* and *over optimal* "
        "are the gaps to the exact Dijkstra references on the same lattice.",
        "",
    ]
    for p, c in configs.items():
        out[-2] += " " + stop_rule_text(p if several else None, c)
    if not several and protocols:
        out += [f"**Protocol** (exploration and convergence): `{protocols[0]}`.", ""]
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
    names = [w for w, _ in worlds]
    blocks = claim_blocks(runs, algos, names, states, protocols)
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
                    f"Claims, IQL − baseline over converged runs: Holm–Bonferroni over the {block.family_size} "
                    f"verdicts of this table at family-wise level {FAMILY_LEVEL}"
                    + (f" (protocol `{protocol}`)" if several else "")
                    + ":",
                    "",
                    claims_table(block),
                    "",
                ]
    out += [
        "## Robustness: which claims hold under every protocol",
        "",
        "The Holm-adjusted verdict of each claim in each protocol × world × state block (the tables above); the "
        "last column names the worlds and state models where it held under every protocol run there"
        + (f" (one protocol here: `{protocols[0]}`)." if not several else "."),
        "",
        _matrix_markdown(_matrix_data(blocks, algos)),
        "",
    ]
    chosen = [
        r
        for r in runs
        if protocol_of(r) in protocols and r["world"] in names and r["state"] in states and r["algo"] in algos
    ]
    if optimum_summary(chosen):
        out += [
            "## Own optimum: each greedy path against its learner's exact optimum",
            "",
            OPTIMUM_METHOD,
            "",
            optimum_table(chosen),
            "",
        ]
    out += nnql_section(runs, protocols, names, states, algos)
    out += ["## Learning curves", "", "![steps per episode](learning_curves.png)", ""]
    if figure_5:
        out += [
            "## Fig. 5",
            "",
            "(a) episodes to convergence, mean ± sd over the converged runs; (b) the standard deviation of the "
            "steps per episode within a run, mean ± sd over the converged runs.",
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
        for group in ("gaps", "regret", "physics"):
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
