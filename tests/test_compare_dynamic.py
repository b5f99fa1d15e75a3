"""The moving bodies in compare's and the sweep's reports (iqlsim.physics, iqlsim.sweep.summary).

A world with moving or unknown bodies gets a table of its own (reached the goal, the collisions
with walls and with the bodies by whose fault, the clearance to the bodies, the time near them,
the time to goal) and two claims more in each physics family; a static world's report is what
it was, byte for byte.
"""

from __future__ import annotations

import hashlib
import json
import statistics
from pathlib import Path

import pytest

from iqlsim.cli import main
from iqlsim.physics import (
    MOVING_HEADER,
    claim_values,
    claims_by_robot,
    physics_claims,
    physics_report_section,
    physics_sections,
    robots_of,
)
from iqlsim.records import protocols_in, record_problem
from iqlsim.sweep.summary import moving_table, physical_claims_table, physics_table

# A straight way from S to G with a door shut across it from the start: the planner's map does
# not show it, so every plan drives into it.
DOORWAY = """\
name: doorway
cell_size: 0.5
grid: |
  ..........
  .S......G.
  ..........
unknown:
  - name: door
    shape: box
    at: [5, 1]
    size: [0.5, 1.5]
    appears_at: 0.0
"""

MOVING_TABLE_HEADER = "| planner | " + " | ".join(MOVING_HEADER) + " |"


def _row(text: str, first_cell: str, after: str) -> list[str]:
    """The cells of the table row starting ``| first_cell |`` after the line holding ``after``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if after in line)
    line = next(line for line in lines[start:] if line.startswith(f"| {first_cell} |"))
    return [cell.strip() for cell in line.strip("|").split("|")]


# -- a compare --simulate on a world with a door -----------------------------------------------
@pytest.fixture(scope="module")
def door_compare(tmp_path_factory):
    folder = tmp_path_factory.mktemp("door")
    world = folder / "doorway.yaml"
    world.write_text(DOORWAY)
    out = folder / "out"
    argv = ["compare", "--world", str(world), "--algos", "iql", "--runs", "2", "--simulate"]
    code = main([*argv, "--robot", "burger", "--out", str(out), "--jobs", "1", "--quiet"])
    assert code == 0
    return out


@pytest.mark.physics
def test_a_door_met_is_a_moving_collision_of_the_robots_fault_not_a_wall_one(door_compare):
    runs = json.loads((door_compare / "results.json").read_text())["runs"]
    assert {r["algo"] for r in runs} == {"iql", "shortest", "optimal"}
    for run in runs:
        physics = run["physics"]["burger"]
        assert physics["failure"] == "collision" and not physics["reached_goal"]
        assert physics["collisions"] == 0  # the walls': the door is not one
        assert physics["collisions_moving"] == physics["collisions_moving_robot_fault"] == 1
        assert physics["collisions_moving_body_fault"] == 0
    report = (door_compare / "report.md").read_text()
    assert "collisions with walls (all runs)" in report  # the first table's are said to be the walls'
    assert MOVING_TABLE_HEADER in report
    # reached the goal, walls, moving, robot's fault, body's fault, min/mean clearance, time near, to goal
    iql = _row(report, "IQL", MOVING_TABLE_HEADER)
    assert iql[1:6] == ["0/2 (0%)", "0", "2", "2", "0"]
    assert float(iql[6]) <= 0.005  # touching the door
    assert iql[9] == "–"  # no run reached the goal
    assert _row(report, "shortest", MOVING_TABLE_HEADER)[1:6] == ["0/1 (0%)", "0", "1", "1", "0"]


@pytest.mark.physics
def test_report_redraws_the_moving_table_from_results_json_and_checks_its_keys(
    door_compare, tmp_path, capsys
):
    again = tmp_path / "again"
    assert main(["report", str(door_compare / "results.json"), "--out", str(again)]) == 0
    assert (again / "report.md").read_text() == (door_compare / "report.md").read_text()
    document = json.loads((door_compare / "results.json").read_text())
    run = document["runs"][0]
    assert record_problem(run) is None
    # A results file from before the bodies were measured (no moving keys) is still read, and
    # its report has no moving table; a moving key of the wrong kind is refused in one line.
    old = json.loads(json.dumps(document))
    for item in old["runs"]:
        for key in [k for k in item["physics"]["burger"] if "moving" in k]:
            del item["physics"]["burger"][key]
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert main(["report", str(tmp_path / "old.json"), "--out", str(tmp_path / "old")]) == 0
    assert "Moving and unknown bodies" not in (tmp_path / "old" / "report.md").read_text()
    bad = json.loads(json.dumps(document))
    bad["runs"][0]["physics"]["burger"]["collisions_moving_robot_fault"] = "one"
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    capsys.readouterr()
    assert main(["report", str(tmp_path / "bad.json"), "--out", str(tmp_path / "bad")]) == 2
    assert (
        "runs[0].physics.burger.collisions_moving_robot_fault is text, not a count" in capsys.readouterr().err
    )


# -- made-up physics: the claims and the tables ------------------------------------------------
def _physics(reached=True, moving_min=0.3, robot_fault=0, body_fault=0, walls=0, torque=0.01, **extra):
    physics = {
        "reached_goal": reached,
        "failure": None if reached else "collision",
        "time_s": 20.0 if reached else 8.0,
        "torque_rms_nm": {"left": torque, "right": torque, "total": torque},
        "torque_peak_nm": {"left": 0.1, "right": 0.1, "total": 0.1},
        "energy_j": {"left": torque * 10, "right": torque * 10, "total": torque * 20},
        "min_clearance_m": 0.2,
        "mean_clearance_m": 0.5,
        "time_near_obstacle_s": 1.0,
        "collisions": walls,
        **extra,
    }
    if moving_min is not None:
        physics.update(
            min_clearance_moving_m=moving_min,
            mean_clearance_moving_m=moving_min + 0.4,
            time_near_moving_s=0.5,
            collisions_moving=robot_fault + body_fault,
            collisions_moving_robot_fault=robot_fault,
            collisions_moving_body_fault=body_fault,
            moving_collisions=[],
        )
    return physics


def _runs(world="crossing", iql=(), cql=()):
    return [
        {"world": world, "algo": algo, "state": "cell", "seed": seed, "physics": physics}
        for algo, side in (("iql", iql), ("cql", cql))
        for seed, physics in enumerate(side)
    ]


def _crossing(iql_gap=0.05):
    """IQL keeps ``iql_gap`` more clearance from the walker and never drives into it; CQL drives
    into it in 6 of its 10 runs (stopped there) and is walked into once."""
    iql = [_physics(moving_min=0.25 + iql_gap + 0.01 * (k % 3)) for k in range(10)]
    cql = [_physics(moving_min=0.25 + 0.01 * (k % 3)) for k in range(4)]
    cql += [_physics(reached=False, moving_min=-0.001, robot_fault=1) for _ in range(6)]
    cql[0] = _physics(moving_min=0.26, body_fault=1)
    return _runs(iql=iql, cql=cql)


def test_moving_claims_read_every_run_driven_but_torque_only_the_runs_that_arrived():
    runs = _crossing()
    cql = [r for r in runs if r["algo"] == "cql"]
    assert len(claim_values(cql, "collisions_moving_robot_fault", False)) == 10
    assert len(claim_values(cql, "min_clearance_moving_m", False)) == 10
    assert len(claim_values(cql, "torque_rms_nm", True)) == 4
    # a run with no path to drive (no figures) is in no sample
    cql.append({**cql[0], "physics": {"reached_goal": False, "failure": "no_path", "time_s": None}})
    assert len(claim_values(cql, "collisions_moving_robot_fault", False)) == 10


def test_moving_claims_join_the_holm_family_and_say_their_effect():
    runs = _crossing()
    by_algo = {"iql": runs[:10], "cql": runs[10:]}
    verdicts = physics_claims(by_algo)
    assert set(verdicts) == {
        (key, "cql")
        for key in (
            "torque_rms_nm",
            "energy_j",
            "min_clearance_m",
            "min_clearance_moving_m",
            "collisions_moving_robot_fault",
        )
    }
    clearance = verdicts[("min_clearance_moving_m", "cql")]
    faults = verdicts[("collisions_moving_robot_fault", "cql")]
    assert clearance.word == "held" and clearance.difference.mean > 0.01
    assert faults.word == "held" and faults.difference.mean == pytest.approx(-0.6)
    assert faults.p_holm is not None  # bootstrapped, in the family (not deterministic)
    section = physics_report_section(runs)
    cells = _row(section, "CQL", "The paper's physical claims on crossing")
    assert cells[4].startswith("**held** +0.") and "%" not in cells[4]  # metres, no share
    assert cells[5].startswith("**held** -0.60 [") and "p_H" in cells[5]
    # every run arriving, IQL 4 mm further from the walker each time: real, but below the least
    # effect that matters (1 cm)
    near = [_physics(moving_min=0.25 + 0.001 * (k % 3)) for k in range(10)]
    far = [_physics(moving_min=0.254 + 0.001 * (k % 3)) for k in range(10)]
    small = physics_claims({"iql": _runs(iql=far)[:10], "cql": _runs(cql=near)})
    assert small[("min_clearance_moving_m", "cql")].word == "negligible"
    assert small[("min_clearance_moving_m", "cql")].difference.mean == pytest.approx(0.004)


def test_the_moving_table_counts_each_collision_by_whose_fault():
    section = physics_report_section(_crossing())
    assert MOVING_TABLE_HEADER in section
    cql = _row(section, "CQL", MOVING_TABLE_HEADER)
    # 4 of 10 reached; 0 walls; 7 moving: 6 the robot's, 1 the walker's; clearance over all 10
    assert cql[1:6] == ["4/10 (40%)", "0", "7", "6", "1"]
    clearances = [0.26, 0.26, 0.27, 0.25] + [-0.001] * 6  # the runs stopped by the walker too
    assert cql[6] == f"{statistics.mean(clearances):.3f} ± {statistics.stdev(clearances):.3f}"
    assert cql[9] == "20.00"  # time to goal: the runs that reached it
    assert _row(section, "IQL", MOVING_TABLE_HEADER)[1:6] == ["10/10 (100%)", "0", "0", "0", "0"]
    robots = [{"name": "default", "title": "default"}]
    summary = claims_by_robot(
        [{**r, "physics": {"default": r["physics"]}} for r in _crossing()], ["paper"], robots
    )
    assert "larger clearance to moving bodies (min)" in summary and "two claims more" in summary


def test_a_static_world_has_no_moving_table_claim_or_words():
    static = _runs(
        world="room",
        iql=[_physics(moving_min=None, torque=0.01 + 0.001 * k) for k in range(5)],
        cql=[_physics(moving_min=None, torque=0.02 + 0.001 * k) for k in range(5)],
    )
    section = physics_report_section(static)
    assert "moving" not in section
    assert "| collisions (all runs) |" in section
    assert set(physics_claims({"iql": static[:5], "cql": static[5:]})) == {
        ("torque_rms_nm", "cql"),
        ("energy_j", "cql"),
        ("min_clearance_m", "cql"),
    }
    # beside a world with bodies, the static world's table and claims are what they are alone
    mixed = physics_report_section(static + _crossing())
    assert mixed.split("### room")[1].split("### crossing")[0].strip() == section.split("### room")[1].strip()


#: sha256 of physics_sections over the committed static slice (two_walls: both protocols and
#: state models, every planner), for the Burger, as the code before the moving bodies' tables
#: wrote it (commit 5abcc81): a static world's physics report must stay byte for byte the same.
STATIC_SLICE = Path(__file__).parent / "fixtures" / "results" / "verdicts_two_walls.json"
STATIC_SECTIONS_SHA256 = "c9789db1e2faf17d3057f98183da05c1bf799b45c13f68930f52515884170a8c"


def test_a_static_worlds_physics_report_is_byte_for_byte_what_it_was():
    document = json.loads(STATIC_SLICE.read_text())
    runs = document["runs"]
    robots = [r for r in robots_of(runs, document.get("robots")) if r["name"] == "burger"]
    text = "\n".join(physics_sections(runs, protocols_in(runs), robots))
    assert "moving" not in text
    assert hashlib.sha256(text.encode()).hexdigest() == STATIC_SECTIONS_SHA256


def test_a_replans_count_gets_a_column_only_where_a_run_has_one():
    runs = _crossing()
    assert "replans" not in physics_report_section(runs)
    runs[0]["physics"]["replans"] = 3
    runs[1]["physics"]["replans"] = 2
    section = physics_report_section(runs)
    assert section.count("| replans (all runs) |") == 1
    assert _row(section, "IQL", "### crossing")[-1] == "5"
    assert _row(section, "CQL", "### crossing")[-1] == "0"


# -- the sweep's report -----------------------------------------------------------------------
def _sweep_records(runs, problem, robot="burger"):
    return [
        {
            **run,
            "family": "mixed",
            "problem": problem,
            "map": problem,
            "protocol": "paper",
            "converged": True,
            "physics": {robot: run["physics"]},
        }
        for run in runs
    ]


def test_a_sweep_shows_the_moving_bodies_of_the_maps_that_have_them_only():
    static = _runs(
        world="room",
        iql=[_physics(moving_min=None, torque=0.01 + 0.001 * k) for k in range(5)],
        cql=[_physics(moving_min=None, torque=0.02 + 0.001 * k) for k in range(5)],
    )
    records = _sweep_records(static, "room") + _sweep_records(_crossing(), "crossing")
    table = moving_table(records)
    assert table.startswith(
        "| family (map) | state / protocol | robot | planner | " + " | ".join(MOVING_HEADER)
    )
    assert "mixed: room" not in table and "mixed: crossing" in table
    cql = _row(table, "mixed: crossing", "| family (map)")  # CQL's row comes first
    assert cql[3:9] == ["CQL", "4/10 (40%)", "0", "7", "6", "1"]
    claims = physical_claims_table(records)
    cells = _row(claims, "mixed", "| family")
    # torque over both problems; the moving claims over the one with bodies, where both held
    assert cells[3].startswith("**") and cells[3].split("/")[1].startswith("2**")
    assert cells[6].startswith("**1/1** held") and cells[7].startswith("**1/1** held")
    assert "collisions (walls)" in physics_table(records)
    # a set of static maps: no moving table, no moving claims, the columns as they were
    only_static = _sweep_records(static, "room")
    assert moving_table(only_static) == ""
    assert "moving" not in physical_claims_table(only_static) + physics_table(only_static)
    assert "| reached (of plans) | collisions | min clearance (m) |" in physics_table(only_static)
