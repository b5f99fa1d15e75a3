"""The paper's grid claims, IQL against every baseline, as verdicts a team can act on.

A claim is "IQL's metric is lower (or higher) than the baseline's". Each is tested per protocol,
world and state model (a *block*, the Holm family) by :func:`iqlsim.stats.judge_family`: the
difference of means with a bootstrap interval and p-value, Holm-adjusted over the block, an
exact difference where neither side varies, and a least effect that matters below which a real
difference reads *negligible*, not *held*. The values come from :mod:`iqlsim.records` (which runs
count, and the oracle's episodes under a fixed budget).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from iqlsim.paper import PAPER_TABLE_1
from iqlsim.planner.algorithms import algo_label
from iqlsim.planner.config import REFERENCES
from iqlsim.records import (
    EFFORT_METRICS,
    censored,
    common_horizon,
    efforts,
    protocol_of,
    protocols_in,
    restricted,
    values,
)
from iqlsim.roles import BASELINES, BASELINES_TEXT
from iqlsim.stats import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    FAMILY_LEVEL,
    MAX_RESAMPLES,
    MC_MARGIN_SE,
    MIN_SAMPLES,
    Comparison,
    Ratio,
    Verdict,
    bootstrap_ratio,
    judge_family,
    mean_sd,
)


@dataclass(frozen=True)
class Claim:
    """A claim "IQL's ``metric`` is ``direction`` than the baseline's", and the least difference
    that matters: ``smallest`` in the metric's units, or with ``relative`` a share of the
    baseline's mean."""

    key: str  # stable identifier, used in plain-data output
    label: str
    metric: str
    direction: str  # "lower" or "higher"
    digits: int
    smallest: float
    relative: bool = False

    def smallest_effect(self, baseline_mean: float) -> float:
        return self.smallest * abs(baseline_mean) if self.relative else self.smallest

    def smallest_text(self) -> str:
        return f"{self.smallest:.0%} of the baseline's mean" if self.relative else f"{self.smallest:g}"


#: Sec. 4 and the Conclusion: computational efficiency, smoothness, safety, and the longer path
#: the paper accepts. The paper's length unit is not stated, so both units are tested. The least
#: effects that matter (docs/planner.md, "Verdicts"): a tenth of the learning effort (the paper
#: claims a fifth), half a turn (the paper's Table 1 differs by 0.8-1.0), half a cell or a move of
#: length, a tenth of a cell of clearance (the lattice's clearances are whole cells and their
#: square roots).
PAIRWISE_CLAIMS = (
    Claim("fewer_episodes", "fewer episodes", "episodes", "lower", 1, 0.10, relative=True),
    Claim("fewer_total_steps", "fewer total steps", "total_steps", "lower", 0, 0.10, relative=True),
    Claim("fewer_turns_90", "fewer 90° turns", "turns_90", "lower", 2, 0.5),
    Claim("more_turns_45", "more 45° turns", "turns_45", "higher", 2, 0.5),
    Claim("longer_path_cells", "longer path (cells, diagonal √2)", "length_cells", "higher", 2, 0.5),
    Claim("longer_path_moves", "longer path (moves)", "steps", "higher", 2, 0.5),
    Claim("larger_mean_clearance", "safer: larger mean clearance", "mean_clearance_cells", "higher", 2, 0.1),
    Claim("larger_min_clearance", "safer: larger minimum clearance", "min_clearance_cells", "higher", 2, 0.1),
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
    "**How the claims are tested.** Each claim compares IQL with one baseline in one protocol, world and state "
    "model by the difference of means, IQL − baseline, over the runs that count: under a protocol with a stop "
    "rule the converged runs; under a fixed budget (`anneal`) every run with a plan for the path's figures, and "
    "every run for *episodes* and *total steps*, which are then the oracle's episodes and moves to the "
    "learner's own optimum: a run that never got there is censored at its budget, and both sides are cut at one "
    "horizon (the budget for episodes; for moves the fewest moves a censored run of either side made), so the "
    "difference is one of restricted means (a lower bound on the uncut one; the cell counts the censored runs). "
    "The interval is a percentile "
    f"bootstrap 95% one ({BOOTSTRAP_RESAMPLES:,} resamples of each side, from a fixed seed) and p the two-sided "
    "bootstrap achieved significance level of a zero difference, Holm–Bonferroni-adjusted over the table's "
    f"claims (p_H; family-wise level {FAMILY_LEVEL}). A p_H within {MC_MARGIN_SE:g} Monte Carlo standard errors "
    f"of the level is computed again with four times the resamples, up to {MAX_RESAMPLES:,}, so that the "
    "bootstrap's own seed is very unlikely to move a verdict (± gives that error where it matters); one still "
    "that close reads *not shown (borderline)*. Where neither side varies (every run the same path) the difference is exact: "
    "*deterministic*, no interval and no member of the family. Verdicts: *held* (p_H at most the level, the "
    "claimed sign, and an estimate at least the least effect that matters), *negligible* (an estimate smaller "
    "than that: a small difference, or none), *opposite* (the other sign, at least that large), *not shown*, "
    "*untestable* (fewer than "
    f"{MIN_SAMPLES} runs on a side). The least effects: a tenth of the baseline's mean for episodes and total "
    "steps, half a turn, half a cell or a move of path length, a tenth of a cell of clearance. The conjunctions "
    "(*fewest … of all*, the last column) hold only if the pairwise claim held against every baseline present. "
    "The ratio rows are estimates with unadjusted 95% intervals, not verdicts."
)


@dataclass(frozen=True)
class ClaimTest:
    """One pairwise claim against one baseline in one block, after its family's test."""

    claim: str
    baseline: str
    verdict: Verdict
    n_iql: int
    n_baseline: int
    mean_iql: float
    mean_baseline: float
    censored_iql: int = 0  # runs entered at their budget (effort metrics under a fixed budget)
    censored_baseline: int = 0

    @property
    def word(self) -> str:
        return self.verdict.word


@dataclass(frozen=True)
class ClaimBlock:
    """Every claim of one protocol × world × state block (the Holm family)."""

    protocol: str
    world: str
    state: str
    baselines: tuple[str, ...]
    tests: dict[tuple[str, str], ClaimTest]  # (claim key, baseline) -> test
    ratios: dict[str, Ratio | None]  # PaperRatio key -> IQL/CQL ratio (None: no runs)
    censored_ratios: tuple[str, ...] = ()  # PaperRatio keys whose runs include censored ones

    @property
    def family_size(self) -> int:
        return sum(t.verdict.p_holm is not None for t in self.tests.values())

    def conjunction(self, claim: str) -> str:
        """The claim against every baseline: opposite if any opposite, else not shown if any
        not shown (or negligible), else untestable if any untestable (or no baseline), else held."""
        verdicts = [self.tests[(claim, b)].word for b in self.baselines]
        for word in ("opposite", "not shown", "negligible", "untestable"):
            if word in verdicts:
                return word
        return "held" if verdicts else "untestable"


def runs_of(runs, protocol, world, state, algo):
    """The runs of one learner in one block."""
    return [
        r
        for r in runs
        if r["world"] == world and r["state"] == state and r["algo"] == algo and protocol_of(r) == protocol
    ]


def claim_block(
    runs: Sequence[dict[str, Any]],
    protocol: str,
    world: str,
    state: str,
    algos: Sequence[str],
    seed: int = BOOTSTRAP_SEED,
) -> ClaimBlock:
    """Test every pairwise claim of IQL against each baseline in ``algos`` that has runs in the
    block, as one family (:func:`iqlsim.stats.judge_family`, bootstrap ``seed``)."""
    baselines = tuple(b for b in BASELINES if b in algos and runs_of(runs, protocol, world, state, b))
    iql_runs = runs_of(runs, protocol, world, state, "iql") if "iql" in algos else []
    keys, comparisons, facts = [], [], []
    for claim in PAIRWISE_CLAIMS:
        effort = claim.metric in EFFORT_METRICS
        for baseline in baselines:
            other_runs = runs_of(runs, protocol, world, state, baseline)
            if effort:  # restricted means at one horizon for both sides (records.common_horizon)
                mine, theirs = efforts(iql_runs, claim.metric), efforts(other_runs, claim.metric)
                horizon = common_horizon(mine, theirs)
                iql, other = restricted(mine, horizon), restricted(theirs, horizon)
            else:
                iql, other = values(iql_runs, claim.metric), values(other_runs, claim.metric)
            cut_iql = censored(iql_runs, claim.metric) if effort else 0
            cut_other = censored(other_runs, claim.metric) if effort else 0
            # Neither side reached its optimum in any run: both sit at their budgets, which says
            # nothing about which learns faster.
            never = effort and cut_iql == len(iql) and cut_other == len(other)
            testable = min(len(iql), len(other)) >= MIN_SAMPLES and not never
            base_mean = mean_sd(other)[0] if other else float("nan")
            keys.append((claim.key, baseline))
            comparisons.append(
                Comparison(tuple(iql), tuple(other), claim.direction, claim.smallest_effect(base_mean))
                if testable
                else None
            )
            facts.append(
                (
                    len(iql),
                    len(other),
                    mean_sd(iql)[0] if iql else float("nan"),
                    base_mean,
                    cut_iql,
                    cut_other,
                )
            )
    tests = {
        key: ClaimTest(key[0], key[1], verdict, *fact)
        for key, verdict, fact in zip(keys, judge_family(comparisons, seed=seed), facts)
    }
    ratios: dict[str, Ratio | None] = {}
    cut = []
    cql_runs = runs_of(runs, protocol, world, state, "cql") if "cql" in algos else []
    for ratio in PAPER_RATIOS:
        if ratio.metric in EFFORT_METRICS:
            mine, theirs = efforts(iql_runs, ratio.metric), efforts(cql_runs, ratio.metric)
            horizon = common_horizon(mine, theirs)
            iql, cql = restricted(mine, horizon), restricted(theirs, horizon)
        else:
            iql, cql = values(iql_runs, ratio.metric), values(cql_runs, ratio.metric)
        testable = min(len(iql), len(cql)) >= MIN_SAMPLES
        ratios[ratio.key] = bootstrap_ratio(iql, cql, seed=seed) if testable else None
        if ratio.metric == "episodes" and censored(iql_runs) + censored(cql_runs):
            cut.append(ratio.key)
    return ClaimBlock(protocol, world, state, baselines, tests, ratios, tuple(cut))


def p_value(p: float) -> str:
    """A p-value to three decimals, and below what three decimals show as "< 0.001"."""
    return "< 0.001" if p < 0.0005 else f"{p:.3f}"


def verdict_cell(verdict: Verdict, digits: int, baseline_mean: float | None = None) -> str:
    """``**held** −1.23 [−2.01, −0.52] (−12%), p_H < 0.001``: the verdict, the difference (exact
    where deterministic), its share of the baseline's mean, and the adjusted p with its Monte
    Carlo error where that error could matter."""
    diff = verdict.difference
    if diff is None:
        return "untestable"
    share = ""
    if baseline_mean:
        share = f" ({diff.mean / abs(baseline_mean):+.0%})"
    if verdict.deterministic:
        return f"**{verdict.word}** {diff.mean:+.{digits}f}{share}, deterministic (every run the same)"
    text = f"**{verdict.word}{' (borderline)' if verdict.borderline else ''}** {diff.format(digits)}{share}"
    p_holm = p_value(verdict.p_holm)
    if verdict.resamples > BOOTSTRAP_RESAMPLES or verdict.borderline:
        p_holm = f"{verdict.p_holm:.4f} ± {verdict.mc_error:.4f} ({verdict.resamples:,} resamples)"
    return f"{text}, p_H {p_holm}"


def _test_cell(test: ClaimTest, digits: int) -> str:
    if test.verdict.difference is None:
        if test.n_iql and test.censored_iql == test.n_iql and test.censored_baseline == test.n_baseline:
            return "untestable (no run of either reached its optimum within the budget)"
        return f"untestable (n = {test.n_iql} vs {test.n_baseline})"
    text = verdict_cell(test.verdict, digits, test.mean_baseline)
    notes = []
    if test.censored_iql:
        notes.append(f"IQL {test.censored_iql}/{test.n_iql}")
    if test.censored_baseline:
        notes.append(f"{algo_label(test.baseline)} {test.censored_baseline}/{test.n_baseline}")
    if notes:
        text += f"; censored at the budget: {', '.join(notes)}"
    return text


def _conjunction_label(label: str, block: ClaimBlock) -> str:
    planners = "four" if len(block.baselines) == len(BASELINES) else f"{len(block.baselines) + 1} compared"
    return f"{label} {planners}"


def claims_table(block: ClaimBlock) -> str:
    """Markdown: one row per claim, one column per baseline (:func:`verdict_cell`), the last
    column against every baseline; then the Conclusion's ratios."""
    if not block.baselines:
        return f"_The claims compare IQL with {BASELINES_TEXT}; run at least one of them._"
    if all(t.n_iql == 0 for t in block.tests.values()):
        return "_The claims are IQL's; no IQL run here counts (none converged, or none has a plan)._"
    conjunctions = {source: key for key, _, source in CONJUNCTIONS}
    headers = [
        "claim (IQL vs baseline)",
        *(f"vs {algo_label(b)}" for b in block.baselines),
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
        if ratio is not None and paper.key in block.censored_ratios:
            measured += " (runs that never reached their optimum counted at the budget)"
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
    seed: int = BOOTSTRAP_SEED,
) -> dict[tuple[str, str, str], ClaimBlock]:
    """Every (protocol, world, state) block with learner runs, ordered world, state, protocol
    (each in the given order, else first-seen), so a claim's protocols sit side by side."""
    learners = [r for r in runs if r["algo"] not in REFERENCES]
    worlds = list(dict.fromkeys(r["world"] for r in learners)) if worlds is None else list(worlds)
    states = list(dict.fromkeys(r["state"] for r in learners)) if states is None else list(states)
    protocols = protocols_in(learners) if protocols is None else list(protocols)
    present = {(protocol_of(r), r["world"], r["state"]) for r in learners}
    return {
        (p, w, s): claim_block(runs, p, w, s, algos, seed)
        for w in worlds
        for s in states
        for p in protocols
        if (p, w, s) in present
    }


def verdict_summary(blocks: dict[tuple[str, str, str], ClaimBlock], baseline: str = "cql") -> str:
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


def _matrix_rows(blocks: dict[tuple[str, str, str], ClaimBlock], algos: Sequence[str]):
    """(key, baseline or "every", label, verdict per block) for each matrix row; a baseline not
    run in a block is untestable there."""
    baselines = [b for b in BASELINES if b in algos and any(b in k.baselines for k in blocks.values())]
    for claim in PAIRWISE_CLAIMS:
        for baseline in baselines:
            label = f"{claim.label} vs {algo_label(baseline)}"
            verdicts = []
            for block in blocks.values():
                test = block.tests.get((claim.key, baseline))
                verdicts.append("untestable" if test is None else test.word)
            yield claim.key, baseline, label, verdicts
    for key, label, source in CONJUNCTIONS:
        full = "four" if len(baselines) == len(BASELINES) else f"{len(baselines) + 1} compared"
        yield key, "every", f"{label} {full}", [block.conjunction(source) for block in blocks.values()]


def matrix_data(blocks: dict[tuple[str, str, str], ClaimBlock], algos: Sequence[str]) -> dict[str, Any]:
    """The robustness matrix as plain data.

    ``columns``: one {"protocol", "world", "state"} per block. ``rows``: one per claim and
    baseline ("every" for the conjunctions), each {"claim", "baseline", "label", "verdicts"
    (words aligned with ``columns``), "holds_under_every_protocol" (the [world, state] pairs
    where it held under every protocol run there), "holds_everywhere"}.
    """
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
    """:func:`matrix_data` of every block in ``runs``."""
    return matrix_data(claim_blocks(runs, algos), algos)


def matrix_markdown(data: dict[str, Any]) -> str:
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
    """Markdown: the verdict of every claim (rows) in every protocol × world × state block
    present in ``runs`` (columns), and where each held under every protocol."""
    return matrix_markdown(verdict_matrix_data(runs, algos))
