"""The physics helpers of `compare --simulate` (iqlsim.physics) and the `run` command."""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import grid_world

from iqlsim.cli import main
from iqlsim.physics import (
    driven_paths_figure,
    median_run,
    physics_report_section,
    simulate_runs,
)
from iqlsim.sim.config import SimConfig
from iqlsim.stats import bootstrap_difference

WORLD = grid_world(
    "........",
    "........",
    ".S....G.",
    "........",
    name="room",
)


def run_dict(algo, seed, cells, world="room"):
    return {
        "world": world,
        "algo": algo,
        "state": "cell",
        "seed": seed,
        "waypoints": cells,
        "waypoints_m": [list(WORLD.cell_centre_m(x, y)) for x, y in cells],
    }


@pytest.mark.physics
def test_simulate_runs_is_in_input_order_and_independent_of_jobs():
    runs = [
        run_dict("cql", 0, [[1, 1], [2, 1], [3, 1], [4, 1], [5, 1], [6, 1]]),
        run_dict("iql", 0, [[1, 1], [2, 2], [3, 2], [4, 2], [5, 2], [6, 1]]),
        run_dict("iql", 1, [[1, 1]]),  # no path to drive
    ]
    serial = simulate_runs({"room": WORLD}, runs, SimConfig(), jobs=1)
    parallel = simulate_runs({"room": WORLD}, runs, SimConfig(), jobs=2)
    assert serial == parallel
    assert serial[0]["reached_goal"] and serial[1]["reached_goal"]
    # The straight run drives less far than the detour: the order is the input's.
    assert serial[0]["distance_m"] < serial[1]["distance_m"]
    assert serial[2]["failure"] == "no_path" and serial[2]["torque_rms_nm"] is None
    assert len(serial[0]["driven_path_m"]) > 10
    figure = driven_paths_figure(WORLD, [dict(run, physics=physics) for run, physics in zip(runs, serial)])
    # a panel per planner that drove: CQL's one run, IQL's one (its other had no path)
    assert [ax.get_title() for ax in figure.axes if ax.get_visible()] == [
        "CQL: 1 run, 1 converged",
        "IQL: 1 run, 1 converged",
    ]


def fake_runs(iql_torque, cql_torque, iql_clearance, cql_clearance):
    runs = []
    for algo, torques, clearances in (("iql", iql_torque, iql_clearance), ("cql", cql_torque, cql_clearance)):
        for seed, (torque, clearance) in enumerate(zip(torques, clearances)):
            physics = {
                "reached_goal": True,
                "failure": None,
                "time_s": 50.0 + seed,
                "torque_rms_nm": {"left": torque, "right": torque, "total": torque * 2**0.5},
                "torque_peak_nm": {"left": 2 * torque, "right": 2 * torque, "total": 3 * torque},
                "energy_j": {"left": torque * 100, "right": torque * 100, "total": torque * 200},
                "min_clearance_m": clearance,
                "mean_clearance_m": clearance + 0.5,
                "time_near_obstacle_s": 1.0,
                "collisions": 0,
            }
            runs.append({"world": "room", "algo": algo, "state": "cell", "seed": seed, "physics": physics})
    return runs


def test_report_says_held_when_the_interval_excludes_zero_in_the_claimed_direction():
    rng = np.random.default_rng(0)
    runs = fake_runs(
        iql_torque=0.010 + 0.0005 * rng.standard_normal(30),
        cql_torque=0.020 + 0.0005 * rng.standard_normal(30),
        iql_clearance=0.30 + 0.01 * rng.standard_normal(30),
        cql_clearance=0.10 + 0.01 * rng.standard_normal(30),
    )
    section = physics_report_section(runs)
    claims = _claim_row(section, "CQL")
    assert len(claims) == 3 and all(cell.startswith("**held**") for cell in claims)
    assert "| IQL | 30/30 |" in section and "| CQL | 30/30 |" in section


def test_report_says_not_shown_when_the_planners_cannot_be_told_apart_and_reversed_when_opposite():
    rng = np.random.default_rng(1)
    same = 0.01 + 0.001 * rng.standard_normal(30)
    runs = fake_runs(
        iql_torque=same,
        cql_torque=same[::-1].copy(),
        iql_clearance=0.10 + 0.01 * rng.standard_normal(30),
        cql_clearance=0.30 + 0.01 * rng.standard_normal(30),
    )
    claims = _claim_row(physics_report_section(runs), "CQL")
    assert claims[0].startswith("**not shown**") and claims[1].startswith("**not shown**")
    assert claims[2].startswith("**opposite**")


def test_a_real_difference_below_the_least_that_matters_is_negligible():
    rng = np.random.default_rng(4)
    base = 0.020 + 0.0001 * rng.standard_normal(30)
    runs = fake_runs(
        iql_torque=base * 0.98,  # 2% less torque: real (tiny spread), below the 5% that matters
        cql_torque=base,
        iql_clearance=0.105 + 0.0005 * rng.standard_normal(30),  # 5 mm more: below 1 cm
        cql_clearance=0.100 + 0.0005 * rng.standard_normal(30),
    )
    claims = _claim_row(physics_report_section(runs), "CQL")
    assert claims[0].startswith("**negligible**") and claims[2].startswith("**negligible**")


def test_identical_paths_are_a_deterministic_difference_not_an_interval():
    runs = fake_runs([0.010] * 10, [0.020] * 10, [0.30] * 10, [0.10] * 10)
    claims = _claim_row(physics_report_section(runs), "CQL")
    assert all("deterministic" in cell and "[" not in cell for cell in claims)
    assert claims[0].startswith("**held**") and claims[2].startswith("**held**")


def _claim_row(section: str, baseline: str) -> list[str]:
    """The cells of the physical claims table's row of IQL against ``baseline``."""
    rows = [line for line in section.splitlines() if line.startswith(f"| {baseline} | ")]
    claims = [row for row in rows if "**" in row]
    return [cell.strip() for cell in claims[-1].strip("|").split("|")[1:]] if claims else []


def test_report_is_deterministic_and_cannot_test_without_cql():
    rng = np.random.default_rng(2)
    runs = fake_runs(rng.random(5), rng.random(5), rng.random(5), rng.random(5))
    assert physics_report_section(runs) == physics_report_section(runs)
    only_iql = [run for run in runs if run["algo"] == "iql"]
    assert "claims on room" not in physics_report_section(only_iql)  # no baseline: no claims table


def test_bootstrap_interval_brackets_the_difference():
    rng = np.random.default_rng(3)
    a, b = 1.0 + rng.standard_normal(200), rng.standard_normal(200)
    diff = bootstrap_difference(a, b)
    assert diff.low < diff.mean < diff.high
    assert diff.low > 0.6 and diff.high < 1.4  # about 1 +- 2 * sqrt(2 / 200)
    assert diff.excludes_zero_above() and not diff.excludes_zero_below()
    assert bootstrap_difference(a, []) is None


def test_median_run_picks_the_middle_by_torque_among_finished_runs():
    runs = fake_runs([0.03, 0.01, 0.02, 0.05, 0.04], [0.1] * 5, [0.1] * 5, [0.1] * 5)[:5]
    runs[3]["physics"]["reached_goal"] = False  # the 0.05 run failed: not a candidate
    assert median_run(runs)["physics"]["torque_rms_nm"]["left"] == 0.02


@pytest.mark.physics
def test_run_command_plans_then_simulates(tmp_path, capsys):
    world = tmp_path / "room.yaml"
    world.write_text(WORLD.to_yaml())
    out = tmp_path / "out"
    assert main(["run", "--world", str(world), "--algo", "shortest", "--seed", "0", "--out", str(out)]) == 0
    plan = json.loads((out / "plan.json").read_text())
    sim = json.loads((out / "sim.json").read_text())
    assert sim["plan"]["waypoints"] == plan["waypoints"]
    assert sim["reached_goal"] is True and sim["collisions"] == 0
    assert {"snapshot_top.png", "trace.csv", "torque.png"} <= {p.name for p in out.iterdir()}


def test_run_command_refuses_a_bad_sim_option_before_planning(tmp_path, capsys):
    world = tmp_path / "room.yaml"
    world.write_text(WORLD.to_yaml())
    out = tmp_path / "out"
    args = [
        "run",
        "--world",
        str(world),
        "--algo",
        "iql",
        "--seed",
        "0",
        "--out",
        str(out),
        "--physics-hz",
        "0",
    ]
    assert main(args) == 2
    assert "--physics-hz 0: must be a whole number from 60 to 10,000" in capsys.readouterr().err
    assert not out.exists()
