"""``report.md`` of ``iqlsim compare``, put together: a summary of the verdicts first, then how
the runs were made and judged (:mod:`iqlsim.method`), Table 1 per state model and world
(:mod:`iqlsim.table_1`) with every claim of the paper against every baseline
(:mod:`iqlsim.claims`), a matrix of which claims survive every protocol, each learner against its
own exact optimum (:mod:`iqlsim.convergence`), the ablation of IQL's parts
(:mod:`iqlsim.ablation`), NNQL's prior (:mod:`iqlsim.nnql_prior`) and the figures' links.

Every figure here is computed from the runs passed in; the only constants are the paper's own
Table 1 (:mod:`iqlsim.paper`) and the Conclusion's two ratios, printed beside ours.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from iqlsim.ablation import ablation_section
from iqlsim.claims import (
    CLAIMS_METHOD,
    claim_block,
    claim_blocks,
    claims_table,
    matrix_data,
    matrix_markdown,
    runs_of,
    verdict_summary,
)
from iqlsim.convergence import OPTIMUM_METHOD, optimum_summary, optimum_table
from iqlsim.core.text import markdown_text
from iqlsim.method import counting_text, method_section, protocol_configs
from iqlsim.nnql_prior import nnql_section
from iqlsim.records import protocol_of, protocols_in
from iqlsim.stats import FAMILY_LEVEL
from iqlsim.table_1 import PAPER_TABLE_NOTE, paper_table_1, table_1

STATE_LABELS = {
    "cell": "cell states (the paper's: the learner sees only the grid cell)",
    "cell_heading": "cell-heading states (the cell plus the previous move, so Alg. 4's turn cost is Markov)",
}
REGRET_FIGURE = "regret_curves.png"
REGRET_MOVES_FIGURE = "regret_curves_moves.png"
"""The files :func:`report` links for the regret curves (drawn by :mod:`iqlsim.plots`)."""
FIGURE_5A_FILE = "figure_5a.png"
FIGURE_5B_FILE = "figure_5b.png"
"""The files :func:`report` links for Fig. 5 (drawn by :mod:`iqlsim.plots`)."""


def _n_runs(runs, protocols, worlds, states, algos) -> int:
    return max(
        (len(runs_of(runs, p, w, s, a)) for p in protocols for w in worlds for s in states for a in algos),
        default=0,
    )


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
    configs = protocol_configs(runs, protocols)
    per = "planner, protocol, world and state model" if several else "planner, world and state model"
    blocks = claim_blocks(runs, algos, names, states, protocols)
    out = [
        "# iqlsim compare: the paper's Table 1",
        "",
        f"Command: {markdown_text(command, limit=2000, code=True)}"
        if command
        else "Command: not recorded (these results predate the record)",
        "",
        f"{n_runs} runs per {per}; run *i* uses seed *base + i* and is reproduced by "
        "`iqlsim plan --seed` with that seed. " + counting_text(configs),
        "",
        "## The verdicts at a glance",
        "",
        "The paper's grid claims for IQL against CQL, IQL − CQL (its share of CQL's mean); the tables below give "
        "every baseline, the intervals and the tests (*held* needs a Holm-adjusted p at most "
        f"{FAMILY_LEVEL} and an effect at least the least that matters, else *negligible* or *not shown*).",
        "",
        verdict_summary(blocks),
        "",
    ]
    for section in summary_sections:
        out += [section.rstrip(), ""]
    out += method_section(runs, configs, protocols)
    out += [CLAIMS_METHOD, ""]
    for protocol in protocols:
        for state in states:
            heading = STATE_LABELS.get(state, state)
            out += [f"## Protocol `{protocol}`: {heading}" if several else f"## {heading}", ""]
            for world, description in worlds:
                out += [f"### {world}" + (f" (protocol `{protocol}`)" if several else ""), ""]
                if description:
                    out += [f"_{markdown_text(description)}_", ""]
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
