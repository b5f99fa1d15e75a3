"""Online replanning (sim.replan): the done-means of issue 23 on the bundled dynamic worlds, the
replanner's parts, and the command line."""

from __future__ import annotations

import functools
import json
import subprocess
import sys

import numpy as np
import pytest

from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.plan import plan
from iqlsim.replan import online_planner
from iqlsim.sim.fit import robot_world
from iqlsim.sim.replan import ReplanConfig, ReplanError, Sensing, cells_ahead
from iqlsim.sim.robots import resolve_robot
from iqlsim.sim.runner import simulate
from iqlsim.worlds import resolve_world

BURGER = resolve_robot("burger").config()


@functools.cache
def _first_plan(world_name: str, algo: str):
    world = resolve_world(world_name)
    planner = online_planner(algo, 0, PlannerConfig(), ReplanConfig().replan_episodes)
    return planner, planner.plan(robot_world(world, BURGER)).cells


def _drive(world_name: str, algo: str, mode: str, safety: str = "off"):
    world = resolve_world(world_name)
    _, cells = _first_plan(world_name, algo)
    # A fresh planner each run (a learner's table changes as it replans), its first plan the same.
    planner = online_planner(algo, 0, PlannerConfig(), ReplanConfig().replan_episodes)
    assert planner.plan(robot_world(world, BURGER)).cells == cells
    waypoints = np.array([world.cell_centre_m(x, y) for x, y in cells])
    sensing = Sensing(world, BURGER, ReplanConfig(replan=mode, safety=safety), planner)
    run = simulate(world, waypoints, BURGER, sensing=sensing)
    return run, run.result.to_dict(), sensing.document()


@pytest.mark.parametrize("algo", ["shortest", "cql", "iql"])
def test_a_person_in_the_way_is_hit_without_replanning(algo):
    """two_walls_person: the person crosses the open ground above the walls and stops in the way
    round them. Driving the first plan, sensing but never replanning, the Burger runs into them."""
    _, result, sensing = _drive("two_walls_person", algo, "none")
    assert not result["reached_goal"] and result["failure"] == "collision"
    assert result["collisions_moving"] == 1 and result["collisions_moving_robot_fault"] == 1
    assert result["collisions"] == 0  # no wall: the person
    assert sensing["triggers"] and not sensing["replans"]  # it saw the way close, and drove on


@pytest.mark.parametrize("algo", ["shortest", "cql", "iql"])
def test_a_person_in_the_way_is_planned_round_with_replanning(algo):
    _, result, sensing = _drive("two_walls_person", algo, "replan")
    assert result["reached_goal"] and result["failure"] is None
    assert result["collisions"] == 0 and result["collisions_moving"] == 0
    assert result["min_clearance_moving_m"] > 0.2
    replanned = [r for r in sensing["replans"] if r["outcome"] == "replanned"]
    assert replanned and all(r["moved_m"] > 0 for r in replanned)
    assert all(10.0 <= r["t_s"] <= 30.0 for r in replanned)  # after the person set off


def test_the_safety_layer_stops_short_of_the_person_and_says_so():
    """Without replanning but with the safety layer, the robot stops in time: no collision, a
    recorded stop, and a run that ends stuck (the person stays), not one that reached the goal."""
    _, result, sensing = _drive("two_walls_person", "shortest", "none", safety="stop")
    assert result["collisions_moving"] == 0 and result["collisions"] == 0
    assert result["failure"] == "stuck" and not result["reached_goal"]
    assert len(sensing["stops"]) == 1 and sensing["stops"][0]["until_s"] is None
    assert 0.0 < result["min_clearance_moving_m"] <= BURGER.footprint_radius_m + 0.15


@pytest.mark.parametrize("algo", ["shortest", "iql"])
def test_a_door_that_closes_is_seen_and_planned_round(algo):
    """two_walls_door: the east door, open in the map, shuts at 8 s. Without replanning the robot
    drives into it; with replanning the LiDAR sees it and the robot goes round the walls."""
    _, blind, _ = _drive("two_walls_door", algo, "none")
    assert blind["failure"] == "collision" and blind["collisions_moving_robot_fault"] == 1
    _, result, sensing = _drive("two_walls_door", algo, "replan")
    assert result["reached_goal"] and result["collisions_moving"] == 0 and result["collisions"] == 0
    first = sensing["replans"][0]
    assert first["outcome"] == "replanned" and 8.0 <= first["t_s"] < 9.0  # within a few scans
    assert first["moved_m"] >= 1.0  # round the walls, not through the doorway


def test_a_replanned_run_is_the_same_bit_for_bit():
    one, _, doc_one = _drive("two_walls_person", "iql", "replan")
    two, _, doc_two = _drive("two_walls_person", "iql", "replan")
    assert one.trace.to_csv(None) == two.trace.to_csv(None)
    assert json.dumps(doc_one, sort_keys=True) == json.dumps(doc_two, sort_keys=True)


@pytest.mark.parametrize("algo", ["iql", "cql"])
def test_a_learners_first_plan_is_the_one_iqlsim_plan_makes(algo):
    world = robot_world(resolve_world("two_walls"), BURGER)
    _, cells = _first_plan("two_walls", algo)
    assert cells == plan(world, algo, 0, PlannerConfig()).waypoints


def test_a_learner_replans_from_its_own_table():
    """The warm start: the second plan trains from the first's Q-table (a replan on the same map
    from it needs no exploration to keep the path), within the replan budget."""
    world = robot_world(resolve_world("two_walls"), BURGER)
    planner = online_planner("iql", 0, PlannerConfig(), 50)
    first = planner.plan(world)
    table = planner.q.copy()
    again = planner.plan(world)
    assert again.episodes == 50 and again.cells == first.cells
    assert not np.array_equal(planner.q, table)  # it trained


def test_the_way_ahead_is_sampled_along_the_path_up_to_the_lookahead():
    world = resolve_world("two_walls")
    c = world.cell_size_m
    ahead = [world.cell_centre_m(5, 5), world.cell_centre_m(9, 5)]
    cells = cells_ahead(world, *world.cell_centre_m(4, 5), ahead, lookahead_m=3 * c + 1e-9)
    assert cells == [(5, 5), (6, 5), (7, 5)]  # three cells of driving, from half a cell on
    assert cells_ahead(world, *world.cell_centre_m(4, 5), ahead, lookahead_m=100.0)[-1] == (9, 5)


@pytest.mark.parametrize(
    "options, words",
    [
        ({"lookahead_m": 0.0}, "--lookahead-m 0.0: must be in [0.05, 100]"),
        ({"replan_episodes": 0}, "--replan-episodes 0: must be a whole number from 1"),
        ({"lidar": "velodyne"}, "'velodyne': no such sensor"),
        ({"safety": "stop"}, "--safety stop needs the LiDAR"),
        ({"replan": "sometimes"}, "--replan 'sometimes'"),
    ],
)
def test_bad_replan_options_are_refused_in_one_line(options, words):
    with pytest.raises(ReplanError, match=None) as refused:
        ReplanConfig(**options).validate()
    assert words in str(refused.value) and "\n" not in str(refused.value)


def _iqlsim(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "iqlsim", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_run_replan_writes_the_sensing_record_and_the_scans(tmp_path):
    out = tmp_path / "run"
    done = _iqlsim(
        "run",
        "--world",
        "two_walls_door",
        "--algo",
        "shortest",
        "--robot",
        "burger",
        "--out",
        str(out),
        "--replan",
        "replan",
        "--quiet",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    document = json.loads((out / "sim.json").read_text())
    sensing = document["sensing"]
    assert document["reached_goal"] and sensing["replanned"] >= 1
    scans = np.load(out / "scans.npy")
    assert scans.shape == (sensing["scans"], 1 + sensing["lidar"]["beams"])
    assert np.all(np.diff(scans[:, 0]) > 0)  # one row a scan, in time order
    timing = json.loads((out / "timing.json").read_text())
    assert len(timing["replan_wall_ms"]) == sum(r["from_cell"] is not None for r in sensing["replans"])


def test_a_run_without_replan_writes_nothing_new(tmp_path):
    out = tmp_path / "run"
    done = _iqlsim(
        "run",
        "--world",
        "two_walls",
        "--algo",
        "shortest",
        "--robot",
        "burger",
        "--out",
        str(out),
        "--quiet",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert "sensing" not in json.loads((out / "sim.json").read_text())
    assert not (out / "scans.npy").exists() and not (out / "timing.json").exists()


@pytest.mark.parametrize(
    "option, says",
    [
        (["--safety", "stop"], "--safety stop needs the LiDAR"),
        (["--lookahead-m", "3"], "--lookahead-m is an option of sensing"),  # (without a sensor)
    ],
)
def test_a_bad_replan_option_on_the_command_line_is_one_line_and_exit_2(tmp_path, option, says):
    command = ["run", "--world", "two_walls", "--algo", "shortest", "--out", str(tmp_path / "x")]
    done = _iqlsim(*command, *option, cwd=tmp_path)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert says in done.stderr and not (tmp_path / "x").exists()


def test_compare_simulate_replans_and_reports_the_moving_figures(tmp_path):
    """compare --simulate --replan replan on two_walls_door: every run reaches the goal round the
    door (driven blind, each drives into it), the replans counted in results.json and report.md."""
    out = tmp_path / "cmp"
    done = _iqlsim(
        "compare",
        "--world",
        "two_walls_door",
        "--algos",
        "iql",
        "--runs",
        "1",
        "--simulate",
        "--robots",
        "burger",
        "--replan",
        "replan",
        "--out",
        str(out),
        "--quiet",
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    runs = json.loads((out / "results.json").read_text())["runs"]
    physics = [run["physics"]["burger"] for run in runs]
    assert len(physics) == 3 and all(p["reached_goal"] and p["collisions_moving"] == 0 for p in physics)
    assert all(p["replans"] >= 1 and p["sensing"]["mode"] == "replan" for p in physics)
    by_algo = {run["algo"]: run["physics"]["burger"] for run in runs}
    # The references share a first path but replan by their own costs (they were driven once).
    assert by_algo["shortest"]["time_s"] != by_algo["optimal"]["time_s"]
    assert "replans (all runs)" in (out / "report.md").read_text()


def test_compare_refuses_replan_without_simulate(tmp_path):
    done = _iqlsim(
        "compare", "--world", "two_walls", "--replan", "replan", "--out", str(tmp_path / "c"), cwd=tmp_path
    )
    assert done.returncode == 2 and "add --simulate" in done.stderr and not (tmp_path / "c").exists()


ONE_GAP = """\
name: one_gap
cell_size: 0.5
grid: |
  ..........
  ..........
  .....#....
  .S...#..G.
  .....#....
  ..........
  ..........
unknown:
  - name: across
    shape: box
    at_m: [2.75, 2.0]
    size: [0.5, 4.0]
    appears_at: 3.0
"""
"""A wall with a free way round it (a 2 m gap above and below); at 3 s a box the planner's map
does not show closes the column from the gap below to the gap above: no way is left."""


@pytest.mark.parametrize("algo", ["shortest", "iql"])
def test_a_belief_with_no_way_left_holds_the_robot_and_says_so(algo):
    """Every way closed: a reference's replan is no_path as a learner's is (it raised: the run
    ended as bad input), and the robot holds until the stuck detector ends the run."""
    from iqlsim.worlds import parse_world

    world = parse_world(ONE_GAP, "<one gap>")
    planner = online_planner(algo, 0, PlannerConfig(), 50)
    cells = planner.plan(robot_world(world, BURGER)).cells
    waypoints = np.array([world.cell_centre_m(x, y) for x, y in cells])
    sensing = Sensing(world, BURGER, ReplanConfig(replan="replan"), planner)
    result = simulate(world, waypoints, BURGER, sensing=sensing).result.to_dict()
    document = sensing.document()
    assert result["failure"] == "stuck" and result["collisions_moving"] == 0
    assert {r["outcome"] for r in document["replans"]} == {"no_path"} and document["holds"]


def test_the_safety_layer_does_not_stop_for_the_maps_own_walls_or_border():
    from iqlsim.sim.replan import wall_distance_m
    from iqlsim.worlds import parse_world

    world = parse_world(
        "name: edge\ncell_size: 0.5\ngrid: |\n  S.........G\n  ...........\n  ...#.......\n", "<edge>"
    )
    # Inside an obstacle cell or past the border: 0; beside the wall's face: its gap.
    points = np.array([[1.75, 0.25], [-0.01, 1.0], [1.45, 0.25]])
    distances = wall_distance_m(world, points)
    assert distances[0] == 0.0 and distances[1] == 0.0 and distances[2] == pytest.approx(0.05)
    waypoints = np.array([world.cell_centre_m(x, 2) for x in range(11)])
    sensing = Sensing(world, BURGER, ReplanConfig(replan="none", safety="stop", safety_margin_m=0.3))
    result = simulate(world, waypoints, BURGER, sensing=sensing).result.to_dict()
    assert result["reached_goal"] and sensing.document()["stops"] == []  # along the border row


def test_a_short_lookahead_still_looks_at_the_next_cell():
    world = resolve_world("two_walls")
    ahead = [world.cell_centre_m(5, 5)]
    assert cells_ahead(world, *world.cell_centre_m(4, 5), ahead, lookahead_m=0.05) == [(5, 5)]


def test_a_run_without_sensing_leaves_no_earlier_scans_behind(tmp_path):
    out = tmp_path / "run"
    common = [
        "run",
        "--world",
        "two_walls_door",
        "--algo",
        "shortest",
        "--robot",
        "burger",
        "--out",
        str(out),
    ]
    assert _iqlsim(*common, "--replan", "none", "--quiet", "--allow-failure", cwd=tmp_path).returncode == 0
    assert (out / "scans.npy").exists()
    assert json.loads((out / "sim.json").read_text())["sensing"]["frame_id"] == "grid"
    assert _iqlsim(*common, "--quiet", "--allow-failure", cwd=tmp_path).returncode == 0
    assert not (out / "scans.npy").exists() and not (out / "timing.json").exists()


def test_the_tracker_follows_a_moving_cluster_and_blocks_its_sweep_not_a_standing_one():
    from iqlsim.sim.replan import Tracker

    world = resolve_world("two_walls")
    arc = np.column_stack([np.cos(np.linspace(2, 4, 9)), np.sin(np.linspace(2, 4, 9))]) * 0.25
    walker, standing = Tracker(world, 0.2, 2.0), Tracker(world, 0.2, 2.0)
    for k in range(5):  # 0.5 m/s along +y, a scan every 0.2 s
        t = 0.2 * k
        walker.update(t, arc + [2.0, 1.0 + 0.5 * t])
        standing.update(t, arc + [2.0, 1.0])
    (track,) = walker.tracks
    assert track["velocity"] == pytest.approx([0.0, 0.5], abs=0.02)
    swept = walker.predicted()
    ahead, behind = world.cell_centre_m(3, 5), world.cell_centre_m(3, 0)
    c = world.cell_size_m
    assert swept[int(ahead[1] / c), int(ahead[0] / c)] and not swept[int(behind[1] / c), int(behind[0] / c)]
    assert not standing.predicted().any()


@pytest.mark.parametrize("algo", ["shortest", "cql", "iql"])
def test_a_person_walking_across_the_way_is_waited_for_with_prediction(algo):
    """two_walls_passerby: the person walks across the way round the walls without stopping.
    Replanning on the belief alone, shortest and CQL still meet them (the way is open until the
    person is in it); with --predict-s 2 the robot tracks the person, yields until they have
    passed and reaches the goal without a collision."""
    world = resolve_world("two_walls_passerby")
    planner, cells = _first_plan("two_walls_passerby", algo)
    waypoints = np.array([world.cell_centre_m(x, y) for x, y in cells])

    def drive(predict_s: float):
        fresh = online_planner(algo, 0, PlannerConfig(), ReplanConfig().replan_episodes)
        assert fresh.plan(robot_world(world, BURGER)).cells == cells
        sensing = Sensing(world, BURGER, ReplanConfig(replan="replan", predict_s=predict_s), fresh)
        return simulate(world, waypoints, BURGER, sensing=sensing).result.to_dict(), sensing.document()

    result, document = drive(2.0)
    assert result["reached_goal"] and result["collisions_moving"] == 0 and result["collisions"] == 0
    if algo != "iql":  # IQL's route meets the person neither way
        assert document["yields"]
        blind, _ = drive(0.0)
        assert blind["collisions_moving"] == 1
