"""IQL taken apart: which of its three parts buys which effect.

IQL is CQL with three changes (:data:`planner.algorithms.PARTS`): the Eq. 2-3 prior, the Alg.
1-3 action selection and the Alg. 4 reward. The ablation trains all eight combinations (a 2^3
factorial design: CQL is none, IQL all three) on the same seeds and budget, plus IQL with NNQL's
wave prior in place of Eq. 2-3. This module reads those runs:

* a table per block (protocol, world, state model): each variant's figures, mean ± sd over the
  runs that count (:mod:`iqlsim.records`), and the share of its runs at their own optimum;
* the *main effect* of each part on each figure: the difference it makes, averaged over the four
  combinations of the other two parts, ``(1/4) sum (mean with - mean without)``, with a
  percentile bootstrap 95% interval (each of the eight cells resampled on its own). The effects
  are estimates, not verdicts: no multiplicity correction, and an interval that excludes 0 is
  marked, not called held;
* the wave prior's effect: IQL on NNQL's prior minus IQL.

Physical figures come from each run's ``physics`` for every robot that drove the runs.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from iqlsim.planner.algorithms import ABLATION, PARTS, VARIANTS, algo_label, parts_of
from iqlsim.records import censored, counted, protocol_of, values
from iqlsim.stats import BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, MIN_SAMPLES, mean_sd_text

#: (label, reader, digits) of the grid figures: a reader takes the runs of one variant and gives
#: the values that count.
GRID_FIGURES = (
    ("episodes to its optimum", "episodes", 0),
    ("at its optimum (share)", "at_optimum", 2),
    ("90° turns", "turns_90", 2),
    ("45° turns", "turns_45", 2),
    ("length (cells)", "length_cells", 2),
    ("min clearance (cells)", "min_clearance_cells", 2),
    ("mean clearance (cells)", "mean_clearance_cells", 2),
)
#: (label, physics key, per wheel, digits) of the physical figures, per robot.
PHYSICS_FIGURES = (
    ("torque RMS (N m)", "torque_rms_nm", True, 4),
    ("energy (J)", "energy_j", True, 3),
    ("min clearance (m)", "min_clearance_m", False, 3),
)


def _at_optimum(runs: Sequence[dict[str, Any]]) -> list[float]:
    return [float(bool((r.get("oracle") or {}).get("reached_optimal"))) for r in runs if r.get("oracle")]


def _physics(runs: Sequence[dict[str, Any]], robot: str, key: str, per_wheel: bool) -> list[float]:
    from iqlsim.physics import metric_value, physics_by_robot

    out = []
    for run in runs:
        physics = physics_by_robot(run).get(robot)
        if not counted(run) or not physics or not physics.get("reached_goal"):
            continue
        value = metric_value(physics, key, per_wheel)
        if value is not None:
            out.append(value)
    return out


def figure_values(runs: Sequence[dict[str, Any]], figure: str, robot: str | None = None) -> list[float]:
    """The values of one ablation figure over one variant's runs (grid, or a robot's physics)."""
    if robot is not None:
        _, key, per_wheel, _ = next(f for f in PHYSICS_FIGURES if f[1] == figure)
        return _physics(runs, robot, key, per_wheel)
    if figure == "at_optimum":
        return _at_optimum(runs)
    return values(runs, figure)


def main_effect(
    cells: dict[tuple[bool, ...], Sequence[float]],
    part: int,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float, float] | None:
    """The main effect of factor ``part`` in a 2^k design and its percentile bootstrap 95%
    interval: the mean over the other factors' combinations of mean(with) - mean(without).
    ``cells`` maps each combination (a tuple of k booleans) to its values; None if any cell has
    fewer than :data:`MIN_SAMPLES`."""
    if any(len(v) < MIN_SAMPLES for v in cells.values()):
        return None
    rng = np.random.default_rng(seed)
    combos = sorted(cells)
    k = len(combos[0])
    total = np.zeros(resamples)
    estimate = 0.0
    pairs = 0
    for others in itertools.product((False, True), repeat=k - 1):
        with_part = tuple(list(others[:part]) + [True] + list(others[part:]))
        without = tuple(list(others[:part]) + [False] + list(others[part:]))
        a, b = np.asarray(cells[with_part], dtype=float), np.asarray(cells[without], dtype=float)
        estimate += a.mean() - b.mean()
        total += a[rng.integers(0, a.size, (resamples, a.size))].mean(axis=1)
        total -= b[rng.integers(0, b.size, (resamples, b.size))].mean(axis=1)
        pairs += 1
    low, high = np.quantile(total / pairs, [0.025, 0.975])
    return estimate / pairs, float(low), float(high)


def _effect_text(effect: tuple[float, float, float] | None, digits: int) -> str:
    if effect is None:
        return "–"
    mean, low, high = effect
    mark = " *" if low > 0.0 or high < 0.0 else ""
    return f"{mean:+,.{digits}f} [{low:+,.{digits}f}, {high:+,.{digits}f}]{mark}"


def _variant_cell(vals: list[float], digits: int, cut: int = 0) -> str:
    """Mean ± sd; ``cut`` runs censored at their budget are marked (≥, and how many)."""
    if not vals:
        return "–"
    return mean_sd_text(vals, digits, lower_bound=bool(cut), empty="–") + (
        f" ({cut} at the budget)" if cut else ""
    )


def _robots(runs: Sequence[dict[str, Any]]) -> list[str]:
    from iqlsim.physics import physics_by_robot

    return list(dict.fromkeys(name for run in runs for name in physics_by_robot(run)))


def _factor_key(algo: str) -> tuple[bool, ...] | None:
    """The combination of IQL's parts a learner is, if it is one of the 2^3 design's cells."""
    parts = parts_of(algo)
    if any(p not in {suffix for suffix, *_ in PARTS} for p in parts):
        return None  # the wave prior, or SARSA's update: outside the design
    return tuple(suffix in parts for suffix, *_ in PARTS)


def ablation_block(runs: Sequence[dict[str, Any]], protocol: str, world: str, state: str) -> list[str]:
    """Markdown lines of one block's ablation."""
    mine = [r for r in runs if protocol_of(r) == protocol and r["world"] == world and r["state"] == state]
    by_algo = {a: [r for r in mine if r["algo"] == a] for a in ABLATION}
    by_algo = {a: rs for a, rs in by_algo.items() if rs}
    robots = _robots(mine)
    figures = [(label, key, None, digits) for label, key, digits in GRID_FIGURES]
    figures += [
        (f"{label}, {robot}", key, robot, digits)
        for robot in robots
        for label, key, _, digits in PHYSICS_FIGURES
    ]
    part_names = [text for _, _, _, text in PARTS]
    headers = ["variant", *part_names, "runs", *(label for label, *_ in figures)]
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for algo, algo_runs in by_algo.items():
        parts = parts_of(algo)
        marks = ["✓" if suffix in parts else "" for suffix, *_ in PARTS]
        if "wave" in parts:
            marks[0] = "wave"
        cells = [
            _variant_cell(
                figure_values(algo_runs, key, robot), d, censored(algo_runs) if key == "episodes" else 0
            )
            for _, key, robot, d in figures
        ]
        lines.append("| " + " | ".join([algo_label(algo), *marks, str(len(algo_runs)), *cells]) + " |")
    design = {key: algo for algo in by_algo if (key := _factor_key(algo)) is not None}
    if len(design) == 2 ** len(PARTS):
        lines += [
            "",
            "Main effect of each part (with − without, averaged over the other two parts' four combinations; "
            "95% bootstrap interval, * where it excludes 0). The parts interact (Alg. 3 with Alg. 4 is not the "
            "sum of the two): where they do, the variant rows above say more than the averages. Episodes counted "
            "at the budget for runs that never reached their optimum make an effect on them a lower bound:",
            "",
            "| figure | "
            + " | ".join(f"+ {name}" for name in part_names)
            + " | NNQL's wave prior for Eq. 3 |",
            "|" + "---|" * (len(part_names) + 2),
        ]
        for label, key, robot, digits in figures:
            cells = {combo: figure_values(by_algo[algo], key, robot) for combo, algo in design.items()}
            row = [label]
            for index in range(len(PARTS)):
                row.append(_effect_text(main_effect(cells, index), digits))
            wave = "–"
            if "nnql+alg3+alg4" in by_algo and "iql" in by_algo:
                from iqlsim.stats import bootstrap_difference

                a = figure_values(by_algo["nnql+alg3+alg4"], key, robot)
                b = figure_values(by_algo["iql"], key, robot)
                if min(len(a), len(b)) >= MIN_SAMPLES:
                    diff = bootstrap_difference(a, b)
                    wave = _effect_text((diff.mean, diff.low, diff.high), digits)
            row.append(wave)
            lines.append("| " + " | ".join(row) + " |")
    return lines


ABLATION_METHOD = (
    "IQL is CQL with three changes: the Eq. 2-3 prior (*Eq. 3*), the Alg. 1-3 action selection (*Alg. 3*: "
    "Boltzmann exploitation and goal-ward random exploration) and the Alg. 4 reward (*Alg. 4*). The eight "
    "combinations run on the same seeds and budget (a 2^3 design: CQL none, IQL all three), with IQL on NNQL's wave "
    "prior beside them. Figures are over the runs that count, as in Table 1 (*episodes to its optimum* counts a "
    "run that never got there at its budget); physical figures over the counted runs whose robot reached the goal. "
    "A part's main effect is the difference it makes averaged over the other parts' combinations; these are "
    "estimates with unadjusted 95% intervals, not verdicts."
)


def ablation_section(
    runs: Sequence[dict[str, Any]], protocols: Sequence[str], worlds: Sequence[str], states: Sequence[str]
) -> list[str]:
    """The report's ablation section (empty unless at least two of the variants ran)."""
    present = {r["algo"] for r in runs}
    variants = [a for a in ABLATION if a in present and a in VARIANTS]
    if len(variants) < 2:
        return []
    out = ["## IQL taken apart: which part buys which effect", "", ABLATION_METHOD, ""]
    for protocol in protocols:
        for world in worlds:
            for state in states:
                lines = ablation_block(runs, protocol, world, state)
                if len(lines) > 2:
                    out += [f"### {world}, {state} states, protocol `{protocol}`", "", *lines, ""]
    return out
