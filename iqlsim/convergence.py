"""Convergence against ground truth: each learner's runs against its own exact optimum.

Two views of the same runs. The *final* view replays each run's last greedy path in the
learner's own MDP (``regret``: :mod:`planner.optimum`). The *oracle* view (``oracle``:
:mod:`planner.oracle`) asks when the greedy path reached that optimum (within the run's
``optimum_tolerance``, 1% by default) and stayed there to the end of training: the share of
runs that got there, and the episodes and moves it took (median and interquartile range over
the runs that did; the rest "not within the budget"). The regret curves behind the figure are
the oracle's kept samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from iqlsim.planner.algorithms import algo_label
from iqlsim.records import protocol_of

NOT_MARKOV_NOTE = "not Markov on cell states: the reference is the (cell, heading) optimum"

OPTIMUM_METHOD = (
    "*At its optimum from* is the oracle: the first episode after which the greedy path's discounted return stays "
    "within the run's tolerance (`--optimum-tolerance`, 1% by default) of the learner's own exact optimum (value iteration on exactly the MDP it trains on: its reward, "
    "γ, collisions and state) until the end of training, and the moves made until then; median [interquartile "
    "range] over the runs that got there. *Exact* is the same with no tolerance (float rounding only). *Final "
    "regret* replays the last greedy path: the optimum's return minus the path's, and its share of |optimum "
    "return|, mean over the paths that reach the goal. A greedy path that does not reach the goal is never "
    "within any tolerance."
)


def _quartiles(values: list[float]) -> tuple[float, float, float] | None:
    if not values:
        return None
    low, median, high = np.percentile(np.asarray(values, dtype=float), [25, 50, 75])
    return float(low), float(median), float(high)


def optimum_summary(runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per protocol, world, state and learner (first-seen order), how the runs met their own
    optimum. Only runs with a ``regret`` dict count.

    Keys: ``protocol``, ``world``, ``state``, ``algo``, ``runs``, ``converged``, ``reached_goal``
    (final greedy paths that reach the goal), ``within_1pct`` (the final path, relative regret at
    most 0.01) and ``optimal`` (exact) with their fractions, ``mean_regret`` and
    ``mean_relative_regret`` (over the final paths that reach the goal; None without any), the
    oracle's ``reached_optimal`` and ``reached_exact`` counts, ``episodes_to_optimal`` and
    ``moves_to_optimal`` (quartiles over the runs that reached it, or None), ``budget`` (the
    most episodes a run trained), ``markov`` and ``note``.
    """
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in runs:
        if r.get("regret") is not None:
            groups.setdefault((protocol_of(r), r["world"], r["state"], r["algo"]), []).append(r)
    out = []
    for (protocol, world, state, algo), group in groups.items():
        regrets = [r["regret"] for r in group]
        reached = [g for g in regrets if g["regret"] is not None]
        within = sum(g["relative_regret"] is not None and g["relative_regret"] <= 0.01 for g in regrets)
        optimal = sum(bool(g["optimal"]) for g in regrets)
        markov = all(bool(g["markov"]) for g in regrets)
        oracles = [r["oracle"] for r in group if r.get("oracle")]
        at_optimum = [o for o in oracles if o["reached_optimal"]]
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
                "oracle_runs": len(oracles),
                "reached_optimal": len(at_optimum),
                "reached_exact": sum(bool(o["reached_exact_optimal"]) for o in oracles),
                "episodes_to_optimal": _quartiles([o["episodes_to_optimal"] for o in at_optimum]),
                "moves_to_optimal": _quartiles([o["moves_to_optimal"] for o in at_optimum]),
                "budget": max((int(r["episodes_trained"]) for r in group), default=0),
                "markov": markov,
                "note": "" if markov else NOT_MARKOV_NOTE,
            }
        )
    return out


def _quartile_text(quartiles: tuple[float, float, float] | None, moves: bool = False) -> str:
    if quartiles is None:
        return "–"
    low, median, high = quartiles
    if moves and high >= 1e6:
        return f"{median / 1e6:.2f} M [{low / 1e6:.2f}, {high / 1e6:.2f}]"
    return f"{median:,.0f} [{low:,.0f}, {high:,.0f}]"


def optimum_table(runs: Sequence[dict[str, Any]]) -> str:
    """Markdown of :func:`optimum_summary`, one row per protocol, world, state and learner."""
    rows = optimum_summary(runs)
    if not rows:
        return "_No run carries a regret against its own optimum._"
    headers = [
        "protocol",
        "learner (world, state)",
        "at its optimum (within its tolerance) by the end",
        "exactly",
        "at its optimum from episode",
        "moves until then",
        "final path reaches goal",
        "final regret (mean)",
        "note",
    ]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for row in rows:
        n = row["runs"]
        regret = "n/a"
        if row["mean_regret"] is not None:
            regret = f"{row['mean_regret']:.3f} ({_share(row['mean_relative_regret'])})"
        if row["oracle_runs"]:
            at = f"{row['reached_optimal']}/{row['oracle_runs']} ({row['reached_optimal'] / row['oracle_runs']:.0%})"
            exact = f"{row['reached_exact']}/{row['oracle_runs']}"
        else:  # results made before the oracle: the final path only
            at = f"{row['within_1pct']}/{n} (final path)"
            exact = f"{row['optimal']}/{n} (final path)"
        cells = [
            row["protocol"],
            f"{algo_label(row['algo'])} ({row['world']}, {row['state']})",
            at,
            exact,
            _quartile_text(row["episodes_to_optimal"]),
            _quartile_text(row["moves_to_optimal"], moves=True),
            f"{row['reached_goal']}/{n}",
            regret,
            row["note"],
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _share(relative: float | None) -> str:
    """A relative regret as a share, with the digits it needs (never "0.00%" for a real one,
    nor float noise for none)."""
    if relative is None:
        return "n/a"
    if abs(relative) < 1e-9:
        return "0%"
    if abs(relative) >= 0.001:
        return f"{relative:.1%}"
    return f"{relative:.2%}" if abs(relative) >= 0.0001 else "< 0.01%"


#: The common axis of :func:`regret_curves`: at most this many points, log-spaced.
CURVE_AXIS_POINTS = 300


def regret_curves(
    runs: Sequence[dict[str, Any]], x: str = "episodes"
) -> dict[tuple[str, str, str, str], tuple[np.ndarray, np.ndarray]]:
    """Per (protocol, world, state, algo): the oracle curves of its runs on a common axis
    (``x`` = ``episodes`` or ``moves``; :data:`CURVE_AXIS_POINTS` log-spaced points from the
    first to the last sample), as (x [P], relative regret [runs, P]); a greedy path that fails
    counts as +inf. Each run's value at a point is that of its last sample at or before it (NaN
    before its first and after its last)."""
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in runs:
        curve = (r.get("oracle") or {}).get("curve")
        if curve and curve.get("episodes"):
            groups.setdefault((protocol_of(r), r["world"], r["state"], r["algo"]), []).append(curve)
    out = {}
    for key, curves in groups.items():
        samples = np.concatenate([np.asarray(c[x], dtype=float) for c in curves])
        low, high = max(1.0, float(samples.min())), max(1.0, float(samples.max()))
        axis = np.unique(np.geomspace(low, high, CURVE_AXIS_POINTS).round())
        rows = np.full((len(curves), axis.size), np.nan)
        for k, curve in enumerate(curves):
            at = np.asarray(curve[x], dtype=float)
            regret = np.array([np.inf if v is None else v for v in curve["relative_regret"]], dtype=float)
            index = np.searchsorted(at, axis, side="right") - 1
            known = index >= 0
            rows[k, known] = regret[index[known]]
            rows[k, axis > at[-1]] = np.nan  # past its own last episode: no longer training
        out[key] = (axis, rows)
    return out
