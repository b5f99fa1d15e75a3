"""The Table 1 report and the claim verdicts: what they say is computed from the runs."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from iqlsim.claims import (
    PAIRWISE_CLAIMS,
    claim_block,
    claims_table,
    p_value,
    verdict_matrix,
    verdict_matrix_data,
)
from iqlsim.convergence import optimum_summary, optimum_table
from iqlsim.report import report
from iqlsim.results_csv import csv_rows
from iqlsim.stats import Comparison, judge, mean_sd
from iqlsim.table_1 import paper_table_1, table_1


def grid_run(algo, seed, episodes, turns_90, length, clearance, converged=True, world="two_walls"):
    metrics = {
        "steps": 10,
        "length_cells": length,
        "turns_45": 3,
        "turns_90": turns_90,
        "turns_135": 0,
        "turns_180": 0,
        "min_clearance_cells": clearance,
        "mean_clearance_cells": clearance + 1.0,
        "near_obstacle_cells": 0,
        "cost": length + 2.0 * turns_90,
    }
    return {
        "world": world,
        "algo": algo,
        "state": "cell",
        "seed": seed,
        "converged": converged,
        "episodes": episodes,
        "episodes_trained": episodes + 9,
        "total_steps": 100 * episodes,
        "metrics": metrics,
        "gaps": {"length_over_shortest_cells": length - 16.0, "cost_over_optimal": 1.0},
    }


def runs_from(iql, cql):
    """iql/cql: lists of (episodes, turns_90, length, clearance)."""
    return [grid_run("iql", s, *v) for s, v in enumerate(iql)] + [
        grid_run("cql", s, *v) for s, v in enumerate(cql)
    ]


#: The four claims the old single-claim summary tested, by the claims table's labels.
FOUR = (
    "fewer episodes",
    "fewer 90° turns",
    "safer: larger mean clearance",
    "longer path (cells, diagonal √2)",
)


def claim_lines(runs):
    """IQL against CQL: the four claims' cells of the claims table (vs CQL)."""
    block = claim_block(runs, "paper", "two_walls", "cell", ["cql", "iql"])
    rows = table_rows(claims_table(block))
    return [rows[label][0] for label in FOUR]


def test_claims_held_when_iql_is_clearly_better():
    rng = np.random.default_rng(0)
    iql = [
        (100 + rng.normal(), 0.5 + 0.1 * rng.normal(), 20 + 0.1 * rng.normal(), 2 + 0.1 * rng.normal())
        for _ in range(20)
    ]
    cql = [
        (150 + rng.normal(), 3.0 + 0.1 * rng.normal(), 17 + 0.1 * rng.normal(), 1 + 0.1 * rng.normal())
        for _ in range(20)
    ]
    lines = claim_lines(runs_from(iql, cql))
    assert len(lines) == 4 and all(line.startswith("**held**") for line in lines)


def test_claims_opposite_and_not_shown():
    rng = np.random.default_rng(1)
    same = [(100 + rng.normal(), 2 + rng.normal(), 18 + rng.normal(), 1.5) for _ in range(20)]
    worse = [(v[0] + 50, v[1], v[2], v[3]) for v in same]  # IQL needs 50 more episodes
    lines = claim_lines(runs_from(worse, same[::-1]))
    assert lines[0].startswith("**opposite**")
    assert lines[1].startswith("**not shown**")


def test_one_run_per_side_cannot_test_a_claim():
    lines = claim_lines(runs_from([(100, 0, 20, 2)], [(150, 3, 17, 1)]))
    assert all(line.startswith("untestable") for line in lines)


def test_unconverged_runs_enter_no_figure():
    runs = runs_from([(100, 1, 20, 2), (110, 1, 20, 2)], [(150, 3, 17, 1), (160, 3, 17, 1)])
    runs.append(grid_run("cql", 9, 1000, 9, 40, 0.5, converged=False))
    table = table_1(runs, "two_walls", "cell", ["cql", "iql"])
    cql_row = next(line for line in table.splitlines() if line.startswith("| CQL |"))
    assert "| 2/3 |" in cql_row
    assert f"{mean_sd([150, 160])[0]:.1f} ± {mean_sd([150, 160])[1]:.1f}" in cql_row
    assert "175.8" not in cql_row  # the paper's figures are a table of their own


def test_table_1_gives_every_clearance_a_unit_and_the_paper_a_table_of_its_own():
    runs = runs_from([(100, 1, 20, 2), (110, 1, 20, 2)], [(150, 3, 17, 1), (160, 3, 17, 1)])
    header = [
        c.strip()
        for c in table_1(runs, "two_walls", "cell", ["cql", "iql"]).splitlines()[0].strip("|").split("|")
    ]
    assert [c for c in header if "clearance" in c] == ["min clearance (cells)", "mean clearance (cells)"]
    assert "paper" not in header and len(header) == 12  # was 16, the paper's four interleaved
    paper = paper_table_1("two_walls", ["cql", "iql"]).splitlines()
    assert paper[0] == "| planner | episodes | 90° turns | 45° turns | length (cells) |"
    assert paper[2:] == [
        "| CQL (paper) | 175.8 | 1.6 | 7.0 | 16.2 |",
        "| IQL (paper) | 141.1 | 0.8 | 8.0 | 19.0 |",
    ]
    assert paper_table_1("small", ["cql", "iql"]) is None  # not one of the paper's worlds
    text = report(synthetic_runs({"cql": "worse"}), [("two_walls", "")], ["cell"], ["cql", "iql"], "x")
    assert text.index("| planner | converged |") < text.index("| CQL (paper) |") < text.index("Claims")
    assert text.count("| IQL |") == 1  # one row of ours


def decimals_by_column(table: str) -> list[set[int]]:
    """For each column of a markdown table, the numbers of decimals its figures are printed with."""
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table.splitlines()[2:]]
    columns = [set() for _ in rows[0]]
    for row in rows:
        for k, cell in enumerate(row):
            for number in re.findall(r"-?\d+(?:\.(\d+))?(?![\d/])", cell.replace("/", " / ")):
                columns[k].add(len(number))
    return columns


def test_table_1_prints_each_column_with_one_number_of_decimals():
    runs = runs_from([(100, 1, 20.5, 2), (110, 1, 20, 2)], [(150, 3, 17, 1), (160, 3, 17, 1)])
    table = table_1(runs, "two_walls", "cell", ["cql", "iql"])
    for k, decimals in enumerate(decimals_by_column(table)[2:]):
        assert len(decimals) == 1, (k, decimals, table)


def physics_of(torque, clearance, time_s=40.1333):
    per_wheel = lambda v: {"left": v, "right": v, "total": v}  # noqa: E731
    return {
        "reached_goal": True,
        "failure": None,
        "collisions": 0,
        "time_s": time_s,
        "torque_rms_nm": per_wheel(torque),
        "torque_peak_nm": per_wheel(7 * torque),
        "torque_limit_used": per_wheel(0.034),
        "time_at_torque_limit_s": 0.0,
        "energy_j": per_wheel(0.606),
        "min_clearance_m": clearance,
        "mean_clearance_m": 0.8732,
        "time_near_obstacle_s": 7.6,
    }


def test_physics_tables_print_each_kind_of_figure_one_way_never_in_scientific_notation():
    from iqlsim.physics import PHYSICS_COLUMNS, PHYSICS_DECIMALS, physics_report_section

    runs = [  # identical runs (an sd of 0, or of 1e-18 after rounding) and an exact reference
        {
            "world": "two_walls",
            "algo": algo,
            "state": "cell",
            "seed": seed,
            "converged": True,
            "physics": physics_of(0.00651, 0.149),
        }
        for algo, seeds in (("cql", 3), ("nnql", 3), ("optimal", 1))
        for seed in range(seeds)
    ]
    runs[0]["physics"] = physics_of(0.00651 + 1e-18, 0.149 + 1e-17)
    section = physics_report_section(runs)
    table = "\n".join(line for line in section.splitlines() if line.startswith("|"))
    assert "e-" not in table and "e+" not in table
    assert (
        "| CQL | 3/3 | 0.0065 |" in table and "| optimal | 1/1 | 0.0065 |" in table
    )  # no "± 0.0000" of noise
    keys = [key for _, key, _ in PHYSICS_COLUMNS if key != "collisions"]
    for key, decimals in zip(keys, decimals_by_column(table)[2:]):
        assert decimals == {PHYSICS_DECIMALS[key]}, key


def test_p_values_are_printed_to_three_decimals():
    text = claims_table(
        claim_block(
            synthetic_runs({"cql": "worse", "nnql": "same"}),
            "paper",
            "two_walls",
            "cell",
            ["cql", "nnql", "iql"],
        )
    )
    shown = re.findall(r"p_H ([^|]+?) \|", text)
    assert shown and all(re.fullmatch(r"< 0\.001|[01]\.\d{3}", p) for p in shown), shown
    assert p_value(0.0001) == "< 0.001" and p_value(1.0) == "1.000" and p_value(0.0123) == "0.012"


def test_snapshot_captions_say_what_the_report_says_and_no_seed_for_an_exact_reference():
    from iqlsim.physics import median_caption, snapshot_alt

    physics = physics_of(0.00651, 0.149)
    reference = " ".join(
        median_caption("two_walls", "burger", {"algo": "optimal", "seed": 0}, 1, physics, "torque_rms_nm")
    )
    assert (
        "seed" not in reference
        and "median" not in reference
        and "_" not in reference.replace("two_walls", "")
    )
    assert reference.startswith("two_walls (cell states), robot burger: optimal, the exact reference")
    assert (
        "torque RMS 0.0065 N m, min clearance 0.149 m; reached the goal in 40.1 s, 0 collisions" in reference
    )
    learner = median_caption(
        "two_walls", "burger", {"algo": "cql", "seed": 14, "state": "cell"}, 30, physics, "torque_rms_nm"
    )
    assert learner[0].endswith("CQL, seed 14: the median of 30 runs by torque RMS (N m)")
    by_protocol = {  # two protocols' median runs never share a caption
        protocol: median_caption(
            "two_walls", "burger", {"algo": "cql", "seed": 14, "state": "cell", "protocol": protocol}, 30,
            physics, "torque_rms_nm",
        )[0]
        for protocol in ("settled", "paper")
    }  # fmt: skip
    assert by_protocol["settled"] != by_protocol["paper"] and "protocol paper" in by_protocol["paper"]
    assert (
        snapshot_alt("optimal", "burger", "two_walls", "cell")
        == "optimal (exact reference), robot burger, two_walls (cell states)"
    )
    assert (
        snapshot_alt("iql", "burger", "two_walls", "cell")
        == "IQL, median run, robot burger, two_walls (cell states)"
    )


def test_claim_verdict_directions():
    low, high = (1.0, 1.1, 0.9, 1.05), (5.0, 5.1, 4.9, 5.2)
    assert judge(Comparison(low, high, "lower", 0.5)).word == "held"
    assert judge(Comparison(low, high, "higher", 0.5)).word == "opposite"
    assert judge(Comparison(low, low[::-1], "lower", 0.5)).word == "not shown"
    assert judge(Comparison((1.0,), high, "lower", 0.5)).word == "untestable"
    with pytest.raises(ValueError):
        judge(Comparison(low, high, "smaller", 0.5))


def test_csv_rows_flatten_per_wheel_physics():
    run = grid_run("iql", 0, 100, 1, 20, 2)
    run["physics"] = {
        "torque_rms_nm": {"left": 0.1, "right": 0.2, "total": 0.3},
        "failure": None,
        "driven_path_m": [[0, 0]],
    }
    header, rows = csv_rows([run])
    assert "physics.torque_rms_nm.total" in header and "physics.driven_path_m" not in header
    assert rows[0][header.index("physics.torque_rms_nm.right")] == 0.2
    assert rows[0][header.index("physics.failure")] == ""


# -- every claim against every baseline -----------------------------------------------------

METRICS = {  # metric -> (IQL's typical value, the gap a baseline is given)
    "episodes": (120.0, 40.0),
    "total_steps": (9000.0, 3000.0),
    "turns_90": (0.5, 2.0),
    "turns_45": (8.0, 3.0),
    "length_cells": (20.0, 3.0),
    "steps": (18.0, 3.0),
    "mean_clearance_cells": (2.5, 1.0),
    "min_clearance_cells": (1.5, 1.0),
}
HIGHER = {"turns_45", "length_cells", "steps", "mean_clearance_cells", "min_clearance_cells"}


def full_run(algo, seed, values, protocol=None, world="two_walls", state="cell", regret=None):
    metrics = {key: values[key] for key in METRICS if key not in ("episodes", "total_steps")}
    metrics.update(turns_135=0, turns_180=0, near_obstacle_cells=0, cost=values["length_cells"])
    run = {
        "world": world,
        "algo": algo,
        "state": state,
        "seed": seed,
        "converged": True,
        "episodes": values["episodes"],
        "episodes_trained": values["episodes"] + 10,
        "total_steps": values["total_steps"],
        "steps_per_episode": [20, 30, 25],
        "metrics": metrics,
        "gaps": None,
        "config": {"convergence_window": 10, "max_episodes": 2000},
        "regret": regret,
    }
    if protocol is not None:
        run["protocol"] = protocol
    return run


def iql_values(n=12, seed=0):
    rng = np.random.default_rng(seed)
    return [{k: v + 0.05 * v * rng.normal() for k, (v, _) in METRICS.items()} for _ in range(n)]


def baseline_values(iql, how):
    """'worse': IQL wins every claim by the gap; 'same': the same values; 'better': IQL loses."""
    if how == "same":
        return [dict(v) for v in iql[::-1]]
    sign = 1.0 if how == "worse" else -1.0
    return [{k: x + (-sign if k in HIGHER else sign) * METRICS[k][1] for k, x in v.items()} for v in iql]


def synthetic_runs(baselines, protocol=None, world="two_walls", state="cell", skip=()):
    """IQL plus each baseline (algo -> 'worse' | 'same' | 'better')."""
    iql = iql_values()
    runs = [full_run("iql", s, v, protocol, world, state) for s, v in enumerate(iql)]
    for algo, how in baselines.items():
        runs += [
            full_run(algo, s, v, protocol, world, state) for s, v in enumerate(baseline_values(iql, how))
        ]
    return runs


def table_rows(table):
    """claim label -> cells of the claims table (the ratio table after it is left out)."""
    rows = {}
    for line in table.split("\n\n")[0].splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0].split(" (last column")[0]] = cells[1:]
    return rows


def test_every_claim_row_gets_its_known_verdict_against_each_baseline():
    runs = synthetic_runs({"cql": "worse", "nnql": "same", "sarsa": "better"})
    block = claim_block(runs, "paper", "two_walls", "cell", ["cql", "nnql", "sarsa", "iql"])
    assert block.family_size == len(PAIRWISE_CLAIMS) * 3
    rows = table_rows(claims_table(block))
    assert set(rows) == {c.label for c in PAIRWISE_CLAIMS}
    for label, cells in rows.items():
        assert cells[0].startswith("**held**"), label  # vs CQL
        assert cells[1].startswith("**not shown**"), label  # vs NNQL
        assert cells[2].startswith("**opposite**"), label  # vs SARSA
        assert cells[3] == "**opposite**", label  # against every baseline


@pytest.mark.parametrize(
    "baselines, every",
    [
        ({"cql": "worse", "nnql": "worse", "sarsa": "worse"}, "held"),
        ({"cql": "worse", "nnql": "same", "sarsa": "worse"}, "not shown"),
        ({"cql": "worse", "nnql": "worse", "sarsa": "better"}, "opposite"),
        ({"cql": "worse"}, "held"),
    ],
)
def test_fewest_and_most_turns_are_the_conjunction_over_baselines(baselines, every):
    runs = synthetic_runs(baselines)
    algos = [*baselines, "iql"]
    data = verdict_matrix_data(runs, algos)
    rows = {(r["claim"], r["baseline"]): r for r in data["rows"]}
    for key in ("fewest_turns_90", "most_turns_45"):
        assert rows[(key, "every")]["verdicts"] == [every]
    label = rows[("fewest_turns_90", "every")]["label"]
    assert label.endswith("four") == (len(baselines) == 3)


def test_one_run_a_side_is_untestable_and_outside_the_family():
    runs = synthetic_runs({"cql": "worse", "sarsa": "worse"})
    runs = [r for r in runs if r["algo"] != "sarsa" or r["seed"] == 0]
    block = claim_block(runs, "paper", "two_walls", "cell", ["cql", "sarsa", "iql"])
    assert block.family_size == len(PAIRWISE_CLAIMS)
    rows = table_rows(claims_table(block))
    assert all(cells[1].startswith("untestable") for cells in rows.values())
    assert all(cells[2] == "**untestable**" for cells in rows.values())


def ratio_rows(table):
    return {
        line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")[1:]]
        for line in table.split("\n\n")[1].splitlines()[2:]
    }


def test_ratio_rows_report_the_paper_figure_inside_or_not():
    iql = [
        {**v, "episodes": e, "turns_90": t} for v, e, t in zip(iql_values(), [75.0, 85.0] * 6, [0.0, 1.0] * 6)
    ]
    cql = [
        {**v, "episodes": e, "turns_90": t}
        for v, e, t in zip(iql_values(), [95.0, 105.0] * 6, [3.0, 5.0] * 6)
    ]
    runs = [full_run("iql", s, v) for s, v in enumerate(iql)] + [
        full_run("cql", s, v) for s, v in enumerate(cql)
    ]
    block = claim_block(runs, "paper", "two_walls", "cell", ["cql", "iql"])
    assert block.ratios["episodes_ratio"].value == pytest.approx(0.8)
    assert block.ratios["turns_90_ratio"].value == pytest.approx(0.125)
    rows = ratio_rows(claims_table(block))
    assert rows["episodes IQL/CQL"][0].startswith("0.800 [")
    assert rows["episodes IQL/CQL"][2] == "yes"  # 0.803 lies inside
    assert rows["90° turns IQL/CQL"][2] == "no"  # 0.5 does not
    assert len(rows["episodes IQL/CQL"]) == 5  # two_walls is a paper world: Table 1's ratio too


def test_ratio_with_cql_never_turning_is_undefined():
    runs = synthetic_runs({"cql": "worse"})
    for r in runs:
        if r["algo"] == "cql":
            r["metrics"]["turns_90"] = 0
    block = claim_block(runs, "paper", "mixed_obstacles_x", "cell", ["cql", "iql"])
    assert block.ratios["turns_90_ratio"] is None  # no runs on that world
    block = claim_block(runs, "paper", "two_walls", "cell", ["cql", "iql"])
    row = ratio_rows(claims_table(block))["90° turns IQL/CQL"]
    assert row[0].startswith("undefined") and row[2] == "undefined"


def test_matrix_shows_which_claims_hold_under_every_protocol():
    paper = synthetic_runs({"cql": "worse"}, protocol="paper")
    constant = synthetic_runs({"cql": "worse"}, protocol="constant")
    for r in constant:  # under 'constant' CQL needs as many episodes as IQL
        if r["algo"] == "cql":
            r["episodes"] = next(
                i["episodes"] for i in constant if i["algo"] == "iql" and i["seed"] == r["seed"]
            )
    runs = paper + constant
    data = verdict_matrix_data(runs, ["cql", "iql"])
    assert data["columns"] == [
        {"protocol": "paper", "world": "two_walls", "state": "cell"},
        {"protocol": "constant", "world": "two_walls", "state": "cell"},
    ]
    rows = {(r["claim"], r["baseline"]): r for r in data["rows"]}
    assert rows[("fewer_episodes", "cql")]["verdicts"] == ["held", "not shown"]
    assert rows[("fewer_episodes", "cql")]["holds_under_every_protocol"] == []
    assert rows[("fewer_turns_90", "cql")]["holds_everywhere"]
    markdown = verdict_matrix(runs, ["cql", "iql"]).splitlines()
    assert "two_walls · cell · constant" in markdown[0] and "holds under every protocol" in markdown[0]
    episodes = next(line for line in markdown if line.startswith("| fewer episodes vs CQL |"))
    assert episodes.endswith("| held | not shown | no |")
    turns = next(line for line in markdown if line.startswith("| fewer 90° turns vs CQL |"))
    assert turns.endswith("| held | held | **yes** (every world and state) |")


def test_missing_protocol_counts_as_paper():
    runs = synthetic_runs({"cql": "worse"})
    assert "protocol" not in runs[0]
    assert [c["protocol"] for c in verdict_matrix_data(runs, ["cql", "iql"])["columns"]] == ["paper"]


# -- the own optimum ---------------------------------------------------------------------------


def regret(relative, optimal=False, markov=True, optimum=-10.0):
    if relative is None:
        return {
            "optimum_return": optimum,
            "path_return": None,
            "regret": None,
            "relative_regret": None,
            "optimal": False,
            "markov": markov,
        }
    return {
        "optimum_return": optimum,
        "path_return": optimum - relative * 10.0,
        "regret": relative * 10.0,
        "relative_regret": relative,
        "optimal": optimal,
        "markov": markov,
    }


def test_optimum_summary_counts_near_optimal_and_failed_paths():
    values = iql_values(4)
    runs = [
        full_run("iql", 0, values[0], regret=regret(0.0, optimal=True, markov=False)),
        full_run("iql", 1, values[1], regret=regret(0.005, markov=False)),
        full_run("iql", 2, values[2], regret=regret(0.02, markov=False)),
        full_run("iql", 3, values[3], regret=regret(None, markov=False)),  # greedy path fails
        full_run("cql", 0, values[0], protocol="settled", regret=regret(0.01)),
        full_run("optimal", 0, values[0]),  # an exact reference: no regret
    ]
    runs[2]["converged"] = False
    iql, cql = optimum_summary(runs)
    assert (iql["protocol"], iql["algo"], iql["runs"], iql["converged"], iql["reached_goal"]) == (
        "paper",
        "iql",
        4,
        3,
        3,
    )
    assert (iql["within_1pct"], iql["within_1pct_fraction"]) == (2, 0.5)
    assert (iql["optimal"], iql["optimal_fraction"]) == (1, 0.25)
    assert iql["mean_regret"] == pytest.approx((0.0 + 0.05 + 0.2) / 3)
    assert iql["mean_relative_regret"] == pytest.approx(0.025 / 3)
    assert not iql["markov"] and "not Markov" in iql["note"]
    assert (cql["protocol"], cql["within_1pct"], cql["optimal"], cql["markov"], cql["note"]) == (
        "settled",
        1,
        0,
        True,
        "",
    )
    table = optimum_table(runs)
    # results without an oracle: the final path's share within 1% and exactly, then how many reach
    assert "| paper | IQL (two_walls, cell) | 2/4 (final path) | 1/4 (final path) | – | – | 3/4 |" in table
    assert "| IQL |" not in table  # the compare test counts Table 1's IQL rows


def test_optimum_summary_reads_the_oracle_when_the_runs_have_one():
    values = iql_values(3)
    runs = [full_run("cql", s, values[s], regret=regret(0.0, optimal=True)) for s in range(3)]
    for seed, (episode, exact) in enumerate([(100, 120), (200, None), (None, None)]):
        runs[seed]["oracle"] = {
            "reached_optimal": episode is not None,
            "episodes_to_optimal": episode,
            "moves_to_optimal": None if episode is None else 1000 * episode,
            "reached_exact_optimal": exact is not None,
            "episodes_to_exact_optimal": exact,
        }
    (row,) = optimum_summary(runs)
    assert (row["reached_optimal"], row["reached_exact"], row["oracle_runs"]) == (2, 1, 3)
    assert row["episodes_to_optimal"] == pytest.approx((125.0, 150.0, 175.0))
    assert "| 2/3 (67%) | 1/3 | 150 [125, 175] | 150,000 [125,000, 175,000] |" in optimum_table(runs)


def test_optimum_summary_of_only_failed_paths_has_no_means():
    (row,) = optimum_summary([full_run("sarsa", 0, iql_values(1)[0], regret=regret(None))])
    assert row["within_1pct"] == 0 and row["mean_regret"] is None and row["mean_relative_regret"] is None
    assert "| 0/1 | n/a |" in optimum_table([full_run("sarsa", 0, iql_values(1)[0], regret=regret(None))])


# -- the whole report --------------------------------------------------------------------------


def test_report_of_one_protocol_keeps_table_1_and_adds_every_section():
    runs = synthetic_runs({"cql": "worse", "sarsa": "worse"})
    runs[0]["regret"] = regret(0.0, optimal=True)
    text = report(
        runs, [("two_walls", "")], ["cell"], ["cql", "sarsa", "iql"], "iqlsim compare", figure_5=True
    )
    assert text.count("| IQL |") == 1 and "175.8" in text and "Claims" in text
    assert "Holm–Bonferroni over the 16 bootstrapped verdicts of this table" in text
    assert (
        "## Robustness" in text and "## Convergence against ground truth" in text and "figure_5a.png" in text
    )
    assert text.index("## The verdicts at a glance") < text.index("| IQL |")  # the verdicts first
    assert "Protocol `" not in text  # no protocol in the headings with one protocol
    assert text == report(
        runs, [("two_walls", "")], ["cell"], ["cql", "sarsa", "iql"], "iqlsim compare", figure_5=True
    )


def test_report_groups_several_protocols():
    runs = synthetic_runs({"cql": "worse"}, protocol="paper") + synthetic_runs(
        {"cql": "same"}, protocol="constant"
    )
    text = report(runs, [("two_walls", "")], ["cell"], ["cql", "iql"], "iqlsim compare")
    assert text.count("| IQL |") == 2
    assert "## Protocol `paper`: cell states" in text and "## Protocol `constant`: cell states" in text
    assert "### two_walls (protocol `constant`)" in text
    assert "## Convergence against ground truth" not in text and "figure_5a.png" not in text
    only = report(runs, [("two_walls", "")], ["cell"], ["cql", "iql"], "x", protocols=["constant"])
    assert only.count("| IQL |") == 1 and "`paper`" not in only


def test_claims_table_without_iql_or_baselines_says_why():
    runs = [r for r in synthetic_runs({"cql": "worse"}) if r["algo"] == "cql"]
    assert "no IQL run here counts" in claims_table(
        claim_block(runs, "paper", "two_walls", "cell", ["cql", "iql"])
    )
    assert "run at least one" in claims_table(claim_block(runs, "paper", "two_walls", "cell", ["iql"]))


# -- `iqlsim report`: every figure again from saved results ----------------------------------

# The paper results (docs/results/paper, regenerated by its compare command; results.json itself is
# not committed) cut to two_walls, cell states, CQL and IQL seeds 0-2 and the references, driven by
# the Burger alone.
PAPER_SLICE = Path(__file__).parent / "fixtures" / "results" / "paper_two_walls_burger.json"


@pytest.fixture
def simulated_results(tmp_path):
    """A small results.json with physics (PAPER_SLICE, with the format version compare writes now:
    the fixture predates it, and a file without one is said so on stderr)."""
    from iqlsim.io import dumps_json_rows
    from iqlsim.records import RESULTS_FORMAT

    path = tmp_path / "results.json"
    document = {**json.loads(PAPER_SLICE.read_text()), "format_version": RESULTS_FORMAT}
    path.write_text(dumps_json_rows(document, "runs"))
    return path


FIGURES = ("learning_curves", "figure_5a", "figure_5b", "driven_paths_two_walls_cell")


def test_report_redraws_every_figure_as_png_and_svg_the_same_bytes_every_time(simulated_results, tmp_path):
    from iqlsim.cli import main

    for out in ("a", "b"):
        assert main(["report", str(simulated_results), "--out", str(tmp_path / out)]) == 0
    for stem in FIGURES:
        for suffix in (".png", ".svg"):
            drawn = (tmp_path / "a" / f"{stem}{suffix}").read_bytes()
            assert drawn == (tmp_path / "b" / f"{stem}{suffix}").read_bytes(), stem + suffix
    text = (tmp_path / "a" / "report.md").read_text()
    assert "![Driven paths on two_walls (cell states), robot burger](driven_paths_two_walls_cell.png)" in text
    assert "snapshot_" not in text  # no snapshot in --out: none linked


def test_report_links_the_snapshots_already_in_out(simulated_results, tmp_path):
    from iqlsim.cli import main

    out = tmp_path / "out"
    out.mkdir()
    (out / "snapshot_two_walls_cell_optimal.png").write_bytes(b"a snapshot compare made")
    assert main(["report", str(simulated_results), "--out", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert (
        "![optimal (exact reference), robot burger, two_walls (cell states)](snapshot_two_walls_cell_optimal.png)"
        in text
    )
    assert (out / "snapshot_two_walls_cell_optimal.png").read_bytes() == b"a snapshot compare made"


def test_report_into_a_new_folder_copies_the_snapshots_beside_the_results_and_says_what_it_lacks(
    simulated_results, tmp_path, capsys
):
    from iqlsim.cli import main

    png = b"\x89PNG\r\n\x1a\n" + b"a snapshot compare made"
    (simulated_results.parent / "snapshot_two_walls_cell_optimal.png").write_bytes(png)
    out = tmp_path / "new"
    assert main(["report", str(simulated_results), "--out", str(out)]) == 0
    assert (out / "snapshot_two_walls_cell_optimal.png").read_bytes() == png
    assert "](snapshot_two_walls_cell_optimal.png)" in (out / "report.md").read_text()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "snapshot(s) are neither in" in err[0] and "compare --simulate" in err[0]


def test_report_redraws_the_figures_of_a_compare_byte_for_byte(tmp_path, capsys):
    from iqlsim.cli import main

    world = tmp_path / "small.yaml"
    world.write_text(
        "name: small\ncell_size: 0.25\ngrid: |\n  ........G\n  ...###...\n  .....#...\n  S....#...\n"
    )
    first, again = tmp_path / "first", tmp_path / "again"
    args = [
        "compare",
        "--world",
        str(world),
        "--algos",
        "cql",
        "--runs",
        "2",
        "--protocols",
        "paper",
        "--quiet",
    ]
    assert main([*args, "--out", str(first)]) == 0
    said = capsys.readouterr().out
    assert main(["report", str(first / "results.json"), "--out", str(again)]) == 0
    # both commands count the same runs the same way
    assert "(2 learner runs and 2 reference paths" in said and "(2 learner runs and 2 reference paths)" in (
        capsys.readouterr().out
    )
    for stem in FIGURES[:3]:
        for suffix in (".png", ".svg"):
            assert (again / f"{stem}{suffix}").read_bytes() == (first / f"{stem}{suffix}").read_bytes(), (
                stem + suffix
            )


def test_report_draws_each_robots_driven_paths_on_the_cells_that_robot_drove_on(monkeypatch, tmp_path):
    import matplotlib.pyplot as plt

    import iqlsim.commands.report
    import iqlsim.io
    import iqlsim.physics  # the report command imports what it draws with from these when it runs

    drawn = []

    def record(world, group, title):
        drawn.append((title.rsplit("robot ", 1)[1], world.cell_size_m))
        return plt.figure()

    monkeypatch.setattr(iqlsim.physics, "driven_paths_figure", record)
    monkeypatch.setattr(iqlsim.io, "encode_figure", lambda figure: (plt.close(figure), (b"", b""))[1])
    physics = {"reached_goal": True, "failure": None, "driven_path_m": [[0.5, 0.5], [1.0, 1.0]]}
    runs = [
        {
            "world": "two_walls",
            "algo": "cql",
            "state": "cell",
            "seed": 0,
            "protocol": "settled",
            "world_file": "worlds/two_walls.yaml",
            "cell_size_m": 0.5,
            "physics": {"burger": physics, "husky": physics},
        }
    ]
    robots = [
        {"name": "burger", "cell_size_m": {"two_walls": 0.5}},
        {"name": "husky", "cell_size_m": {"two_walls": 1.6}},  # --cell-size fit: cells of its own
    ]
    iqlsim.commands.report._pictures(
        runs, ["two_walls"], ["cell"], ["cql"], ["settled"], robots, tmp_path, None
    )
    assert drawn == [("burger", 0.5), ("husky", 1.6)]


def test_a_torque_peak_that_every_planner_shares_is_said_to_say_nothing_about_the_paths():
    from iqlsim.physics import physics_report_section

    runs = [
        {"world": "two_walls", "algo": algo, "state": "cell", "seed": 0, "converged": True,
         "physics": physics_of(rms, 0.149)}
        for algo, rms in (("cql", 0.0065), ("iql", 0.0071))
    ]  # fmt: skip
    for run in runs:  # the burger's 0.2006 N m, whatever the path
        run["physics"]["torque_peak_nm"] = {"left": 0.2006, "right": 0.2006, "total": 0.2006}
    assert "the same for every planner here (within 1%: 0.2006 N m)" in physics_report_section(runs)
    runs[1]["physics"]["torque_peak_nm"] = {"left": 0.25, "right": 0.25, "total": 0.25}
    assert "the same for every planner here" not in physics_report_section(runs)
