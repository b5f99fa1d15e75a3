"""What a benchmark user reads off a sweep's store: per map family and planner the success rate,
convergence, regret against the exact optimum, MovingAI-style suboptimality, turns, clearance,
and per robot the physics (and on maps with moving bodies, theirs apart); then the paper's claims
as verdicts across the whole set (in how many problems each claim holds, per family). ``iqlsim sweep report`` writes it; it reads only
the store, so it can run while the sweep goes on.
"""

from __future__ import annotations

import csv
import io
import math
import statistics
from collections import Counter
from collections.abc import Sequence

from iqlsim.claims import PAIRWISE_CLAIMS, claim_block
from iqlsim.core.text import markdown_text
from iqlsim.physics import CLAIMS as PHYSICAL_CLAIMS
from iqlsim.physics import (
    MOVING_CLAIMS,
    MOVING_HEADER,
    has_moving_bodies,
    moving_cells,
    moving_text,
    physics_claims,
)
from iqlsim.physics import metric_value as physics_value
from iqlsim.planner.algorithms import algo_label
from iqlsim.planner.config import REFERENCES
from iqlsim.records import counted, protocol_of, values
from iqlsim.results_csv import csv_rows
from iqlsim.roles import BASELINES, BASELINES_TEXT, TABLE_ORDER, ordered
from iqlsim.stats import mean_sd_text

VERDICT_ORDER = ("held", "opposite", "negligible", "not shown", "untestable")


def _order(algos: Sequence[str]) -> list[str]:
    return [a for a in ordered(algos) if a not in REFERENCES] + [a for a in REFERENCES if a in algos]


def _mean(values: list[float], digits: int = 2) -> str:
    return mean_sd_text(values, digits, empty="–")


def _share(part: int, whole: int) -> str:
    return "–" if not whole else f"{part}/{whole} ({part / whole:.0%})"


def _grouped(records: list[dict], key) -> dict[tuple, list[dict]]:
    """The records by ``key(record)``, groups and their records in first-seen order (one pass)."""
    groups: dict[tuple, list[dict]] = {}
    for record in records:
        groups.setdefault(key(record), []).append(record)
    return groups


def _map_blocks(records: list[dict]) -> list[tuple[str, str, str, list[dict]]]:
    """(where, state, protocol, records) per map, state and protocol; ``where`` names the family,
    and the map too when the family has several."""
    maps: dict[str, set] = {}
    for r in records:
        maps.setdefault(r["family"], set()).add(r.get("map"))
    groups = _grouped(records, lambda r: (r["family"], r.get("map"), r["state"], protocol_of(r)))
    return [
        (markdown_text(family if len(maps[family]) == 1 else f"{family}: {name}"), state, protocol, mine)
        for (family, name, state, protocol), mine in groups.items()
    ]


def _blocks(records: list[dict]) -> list[tuple[str, str, str, list[dict]]]:
    """(family, state, protocol, records) in first-seen order."""
    groups = _grouped(records, lambda r: (r["family"], r["state"], protocol_of(r)))
    return [(*key, mine) for key, mine in groups.items()]


def _by_problem(records: list[dict]) -> list[list[dict]]:
    """The records of each problem, problems in first-seen order."""
    return list(_grouped(records, lambda r: (r["problem"],)).values())


def suboptimality(record: dict) -> float | None:
    """MovingAI's suboptimality: the path's length over the ``.scen`` optimal length (both in
    cells, diagonal sqrt 2), when the problem came from a ``.scen`` file and the path arrived."""
    optimal = record.get("scen_optimal_length")
    metrics = record.get("metrics")
    if not optimal or not metrics:
        return None
    return metrics["length_cells"] / optimal


def planner_table(records: list[dict]) -> str:
    """Per family, state, protocol and planner: the grid results."""
    headers = [
        "family (map)",
        "state / protocol",
        "planner",
        "problems",
        "success",
        "converged",
        "episodes",
        "relative regret",
        "suboptimality (/ .scen)",
        "over shortest (cells)",
        "90° turns",
        "45° turns",
        "135°+180° turns",
        "min clearance (cells)",
    ]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for family, state, protocol, mine in _map_blocks(records):
        for algo in _order(list(dict.fromkeys(r["algo"] for r in mine))):
            runs = [r for r in mine if r["algo"] == algo]
            arrived = [r for r in runs if r.get("metrics")]
            converged = [r for r in runs if r["converged"]]
            regrets = [
                r["regret"]["relative_regret"]
                for r in runs
                if r.get("regret") and r["regret"].get("relative_regret") is not None
            ]
            sub = [s for r in runs if (s := suboptimality(r)) is not None]
            metric = lambda key, rs=arrived: [float(r["metrics"][key]) for r in rs]  # noqa: E731
            wide = [float(r["metrics"]["turns_135"] + r["metrics"]["turns_180"]) for r in arrived]
            exact = algo in REFERENCES
            row = [
                family,
                f"{state} / {protocol}",
                algo_label(algo) + (" (exact)" if exact else ""),
                str(len({r["problem"] for r in runs})),
                _share(len(arrived), len(runs)),
                "exact" if exact else _share(len(converged), len(runs)),
                "–" if exact else _mean(values(runs, "episodes"), 1),
                "–" if exact else _mean(regrets, 3),
                _mean(sub, 3) + (f" (max {max(sub):.3f})" if sub else ""),
                _mean([float(r["gaps"]["length_over_shortest_cells"]) for r in arrived]),
                _mean(metric("turns_90")),
                _mean(metric("turns_45")),
                _mean(wide),
                _mean(metric("min_clearance_cells")),
            ]
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def robots_in(records: list[dict]) -> list[str]:
    return list(dict.fromkeys(name for r in records for name in (r.get("physics") or {})))


def _robot_runs(records: list[dict], robot: str) -> list[dict]:
    """The records driven by ``robot``, with ``physics`` that robot's one dict."""
    return [{**r, "physics": r["physics"][robot]} for r in records if robot in (r.get("physics") or {})]


def _dynamic(records: list[dict]) -> bool:
    """Whether some record was driven among moving bodies, by any robot."""
    return any(has_moving_bodies(_robot_runs(records, robot)) for robot in robots_in(records))


def _replans(physics: dict) -> int | None:
    value = physics.get("replans")
    return value if type(value) is int else None


def physics_table(records: list[dict]) -> str:
    """Per family, state, protocol, robot and planner: what the robot did. On a set with moving
    bodies the collisions are said to be the walls' (theirs: :func:`moving_table`); where some
    record counts ``replans`` (an integer), a column sums them."""
    replans = any(
        _replans(physics) is not None for r in records for physics in (r.get("physics") or {}).values()
    )
    headers = [
        "family (map)",
        "state / protocol",
        "robot",
        "planner",
        "reached (of plans)",
        "collisions (walls)" if _dynamic(records) else "collisions",
        "min clearance (m)",
        "torque RMS (N m)",
        "peak / motor limit",
        "time at the limit (s)",
        "energy (J)",
        *(["replans"] if replans else []),
    ]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for family, state, protocol, mine in _map_blocks(records):
        for robot in robots_in(mine):
            for algo in _order(list(dict.fromkeys(r["algo"] for r in mine))):
                physics = [
                    r["physics"][robot]
                    for r in mine
                    if r["algo"] == algo and robot in (r.get("physics") or {})
                ]
                driven = [p for p in physics if p.get("time_s") is not None]
                reached = [p for p in driven if p.get("reached_goal")]

                def values(key: str, per_wheel: bool, runs: list[dict] = reached) -> list[float]:
                    return [v for p in runs if (v := physics_value(p, key, per_wheel)) is not None]

                row = [
                    family,
                    f"{state} / {protocol}",
                    f"`{robot}`",
                    algo_label(algo),
                    _share(len(reached), len(driven)),
                    str(sum(1 for p in driven if (p.get("collisions") or 0) > 0)),
                    _mean(values("min_clearance_m", False), 3),
                    _mean(values("torque_rms_nm", True), 4),
                    _mean(values("torque_limit_used", True), 3),
                    _mean(values("time_at_torque_limit_s", False), 2),
                    _mean(values("energy_j", True), 3),
                ]
                if replans:
                    row.append(str(sum(_replans(p) or 0 for p in driven)))
                lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def moving_table(records: list[dict]) -> str:
    """Per family, state, protocol, robot and planner, on the maps with moving bodies only: the
    figures of :func:`iqlsim.physics.moving_cells` over the runs driven (reached the goal of
    them, as *reached (of plans)*); empty when no map has moving bodies."""
    headers = ["family (map)", "state / protocol", "robot", "planner", *MOVING_HEADER]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for family, state, protocol, mine in _map_blocks(records):
        for robot in robots_in(mine):
            driven = [r for r in _robot_runs(mine, robot) if r["physics"].get("time_s") is not None]
            if not has_moving_bodies(driven):
                continue
            for algo in _order(list(dict.fromkeys(r["algo"] for r in mine))):
                physics = [r["physics"] for r in driven if r["algo"] == algo]
                row = [
                    family,
                    f"{state} / {protocol}",
                    f"`{robot}`",
                    algo_label(algo),
                    *moving_cells(physics),
                ]
                lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) if len(lines) > 2 else ""


def _tally(verdicts: list[str], effects: list[float] = (), share: bool = False) -> str:
    """How many problems gave each verdict, then the median effect over the problems where it
    could be measured (IQL - baseline: as a share of the baseline's mean with ``share``)."""
    counts = Counter(verdicts)
    total = len(verdicts)
    parts = [f"{word} {counts[word]}" for word in VERDICT_ORDER[1:] if counts[word]]
    held = counts["held"]
    text = f"**{held}/{total}** held" + (f" ({', '.join(parts)})" if parts else "")
    if effects:
        middle = statistics.median(effects)
        text += f"; median {middle:+.0%}" if share else f"; median {middle:+.3g}"
    return text


def _measured(effect: float | None) -> list[float]:
    return [] if effect is None or not math.isfinite(effect) else [effect]


def grid_claims_table(records: list[dict]) -> str:
    """For each family, state and protocol: in how many problems each pairwise claim held
    against each baseline (each problem its own Holm family, as in Table 1)."""
    algos = list(dict.fromkeys(r["algo"] for r in records))
    if "iql" not in algos:
        return "_The claims are IQL's; the sweep has no IQL runs._"
    baselines = [b for b in BASELINES if b in algos]
    if not baselines:
        return f"_The claims compare IQL with {BASELINES_TEXT}; the sweep has none of them._"
    headers = [
        "family",
        "state / protocol",
        "claim (IQL vs baseline)",
        *(f"vs {algo_label(b)}" for b in baselines),
    ]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for family, state, protocol, mine in _blocks(records):
        # each problem's claims from its own records (claim_block filters whatever it is given)
        blocks = [claim_block(runs, protocol, runs[0]["problem"], state, algos) for runs in _by_problem(mine)]
        for claim in PAIRWISE_CLAIMS:
            cells = []
            for baseline in baselines:
                tests = [
                    block.tests[(claim.key, baseline)] for block in blocks if baseline in block.baselines
                ]
                verdicts = [t.word for t in tests] + ["untestable"] * (len(blocks) - len(tests))
                shares = [  # IQL - baseline as a share of the baseline's mean, problem by problem
                    share
                    for t in tests
                    if t.verdict.difference is not None and t.mean_baseline
                    for share in _measured(t.verdict.difference.mean / abs(t.mean_baseline))
                ]
                cells.append(_tally(verdicts, shares, share=True))
            lines.append("| " + " | ".join([family, f"{state} / {protocol}", claim.label, *cells]) + " |")
    return "\n".join(lines)


def physical_claims_table(records: list[dict]) -> str:
    """For each family, state, protocol and robot: in how many problems each physical claim of
    IQL against CQL held (:func:`iqlsim.physics.physics_claims`: per problem one Holm family, over
    every baseline run as in compare's report, of the runs that count whose robot reached the
    goal)."""
    robots = robots_in(records)
    if not robots:
        return ""
    # The moving bodies' claims (iqlsim.physics.MOVING_CLAIMS) count the problems on maps with
    # moving bodies only: elsewhere there is nothing to claim (a cell of "–" where a row has none).
    claims = PHYSICAL_CLAIMS + MOVING_CLAIMS if _dynamic(records) else PHYSICAL_CLAIMS
    moving = {c[1] for c in MOVING_CLAIMS}
    headers = ["family", "state / protocol", "robot", *(f"{c[0]} vs CQL" for c in claims)]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for family, state, protocol, mine in _blocks(records):
        problems = _by_problem(mine)
        for robot in robots:
            verdicts_by_claim: dict[str, list[str]] = {c[1]: [] for c in claims}
            effects_by_claim: dict[str, list[float]] = {c[1]: [] for c in claims}
            for runs in problems:
                by_algo: dict[str, list[dict]] = {}
                for r in runs:
                    physics = (r.get("physics") or {}).get(robot)
                    if r["algo"] in TABLE_ORDER and physics and counted(r):
                        by_algo.setdefault(r["algo"], []).append({**r, "physics": physics})
                verdicts = physics_claims(by_algo) if "cql" in by_algo else {}
                dynamic = any(has_moving_bodies(side) for side in by_algo.values())
                for _, key, *_ in claims:
                    if key in moving and not dynamic:
                        continue
                    verdict = verdicts.get((key, "cql"))
                    verdicts_by_claim[key].append("untestable" if verdict is None else verdict.word)
                    if verdict is not None and verdict.difference is not None:
                        effects_by_claim[key] += _measured(verdict.difference.mean)
            cells = [
                _tally(verdicts_by_claim[c[1]], effects_by_claim[c[1]]) if verdicts_by_claim[c[1]] else "–"
                for c in claims
            ]
            lines.append("| " + " | ".join([family, f"{state} / {protocol}", f"`{robot}`", *cells]) + " |")
    return "\n".join(lines)


MOVING_CLAIMS_NOTE = (
    "The moving bodies' claims count the problems on maps with moving or unknown bodies only (–: none in the "
    "row), each judged over every run that counts and was driven, whether it reached the goal or not (a body "
    "met ends a run under the `stop` policy), in one Holm family with the others; effects in m and in "
    "collisions a run."
)


def failures_section(failures: list[dict]) -> str:
    if not failures:
        return ""
    lines = [
        "## Failed runs",
        "",
        f"{len(failures)} run(s) raised; each is recorded with its error and the sweep went on:",
        "",
    ]
    for failure in failures[:50]:
        first = (failure["error"] or "").splitlines()[0][:300] if failure["error"] else "?"
        lines.append(
            f"- run {failure['position']} ({markdown_text(failure['label'])}), attempts {failure['attempts']}: "
            f"{markdown_text(first, limit=300, code=True)}"
        )
    if len(failures) > 50:
        lines.append(f"- … and {len(failures) - 50} more (results.csv has none of them; the store has all)")
    return "\n".join(lines)


METHOD = (
    "**How to read it.** *success*: the run's greedy path reaches the goal; *converged*: its stopping rule "
    "was met; *relative regret*: the return lost against the learner's own exact optimum, as a share of it "
    "(docs/planner.md); *suboptimality*: MovingAI's measure, the path's length over the `.scen` file's "
    "optimal length (8-connected, diagonals √2, no corner cutting), on problems from a `.scen` file: a plan "
    "made in a robot's configuration space may be longer than the drawn map's optimum; *over shortest*: "
    "the gap to the exact shortest path on the grid the plan was made on. Means ± standard deviations over "
    "the runs (episodes over the runs that count: the converged ones under a stop rule; under a fixed budget "
    "the oracle's episodes to the learner's own optimum, a run that never got there counted at its budget). "
    "Each claim is tested per problem, as in Table 1 (one Holm family per problem, state and protocol for the "
    "grid claims, one per problem, state, protocol and robot for the physical ones, each with its least effect "
    "that matters), and the tables count the problems where it held: **k/n** held, then how many gave each "
    "verdict, then the median effect over the problems where it was measured (IQL - baseline: on the grid as "
    "a share of the baseline's mean, none where that mean is 0; in physics in the claim's units, N m, J or m)."
)


def summary_report(
    records: list[dict],
    counts: dict[str, int],
    failures: list[dict],
    title: str,
    command: str,
    figures: Sequence[str],
    description: str = "",
) -> str:
    total = sum(counts.values())
    status = (
        f"{counts['complete']} of {total} runs complete, {counts['failed']} failed, {counts['pending']} not yet run"
        + (" (the sweep is unfinished or was stopped: `--resume` continues it)" if counts["pending"] else "")
    )
    parts = [f"# iqlsim sweep: {markdown_text(title)}", ""]
    if description.strip():  # the sweep file's own words, as text (never markup)
        parts += [markdown_text(description, limit=1000), ""]
    parts += [f"Spec: {markdown_text(command, limit=1000, code=True)}", "", status + ".", "", METHOD, ""]
    if not records:
        parts += ["_No run has finished yet._"]
        return "\n".join(parts) + "\n"
    # The verdicts first, with their effects; then the figures they come from.
    parts += [
        "## The paper's claims across the set",
        "",
        "### On the grid",
        "",
        grid_claims_table(records),
        "",
    ]
    if robots_in(records):
        parts += ["### In physics (IQL against CQL)", "", physical_claims_table(records), ""]
        if _dynamic(records):
            parts += [MOVING_CLAIMS_NOTE, ""]
    parts += ["## Planners, per map", "", planner_table(records), ""]
    if robots_in(records):
        parts += ["## Physics, per robot", "", physics_table(records), ""]
    moving = moving_table(records)
    if moving:
        text = moving_text("every run driven", "every run driven")
        parts += ["## Moving bodies, per robot", "", f"On the maps with moving or unknown bodies, {text}"]
        parts += ["", moving, ""]
    for name in figures:
        parts += [f"![{name}]({name})", ""]
    failed = failures_section(failures)
    if failed:
        parts += [failed, ""]
    return "\n".join(parts)


def results_csv(records: list[dict]) -> str:
    header, rows = csv_rows(records)
    extra = ["family", "problem", "scen_optimal_length"]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([*extra, *header])
    for record, row in zip(records, rows):
        values = [record.get(k) for k in extra]
        writer.writerow(
            ["" if v is None or (isinstance(v, float) and math.isnan(v)) else v for v in values] + row
        )
    return buffer.getvalue()


def suboptimality_figure(records: list[dict]):
    """Mean suboptimality against the problem's optimal length (MovingAI's buckets of 4), one
    line per planner and state / protocol."""
    from iqlsim.plots import plt

    fig, ax = plt.subplots(figsize=(7, 4))
    groups = list(
        dict.fromkeys(
            (r["algo"], r["state"], protocol_of(r)) for r in records if suboptimality(r) is not None
        )
    )
    for algo, state, protocol in groups:
        by_bucket: dict[int, list[float]] = {}
        for r in records:
            if (r["algo"], r["state"], protocol_of(r)) == (algo, state, protocol) and (
                s := suboptimality(r)
            ) is not None:
                by_bucket.setdefault(int(r["scen_optimal_length"] // 4), []).append(s)
        buckets = sorted(by_bucket)
        label = (
            f"{algo_label(algo)} ({state}, {protocol})"
            if len(groups) > len({g[0] for g in groups})
            else algo_label(algo)
        )
        ax.plot(
            [4 * b + 2 for b in buckets],
            [sum(by_bucket[b]) / len(by_bucket[b]) for b in buckets],
            marker="o",
            label=label,
        )
    ax.set_xlabel("optimal length of the problem (cells; MovingAI bucket centres)")
    ax.set_ylabel("path length / optimal length")
    ax.set_title("Suboptimality against the .scen optimum")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
