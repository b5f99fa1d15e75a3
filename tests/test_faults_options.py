"""Faults and hostile input, the options' part: ranges, runs that never end, lost workers, SIGTERM,
and lines that are not the one line a refusal is. Each case failed before its fix."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
import typing
from pathlib import Path

import numpy as np
import pytest

from iqlsim.cli import main
from iqlsim.core.bounds import bounds_table, field_bound
from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.protocols import PROTOCOLS, protocol_config
from iqlsim.sim.config import SimConfig
from iqlsim.sim.errors import SimError
from iqlsim.sim.replan_config import ReplanConfig
from iqlsim.sim.robots import resolve_robot, robot_names

ROOT = Path(__file__).resolve().parent.parent
IQLSIM = [sys.executable, "-m", "iqlsim"]


def _refused(capsys, out: Path, *says: str) -> str:
    """The command's stderr, checked to be one line saying each of ``says``, with nothing written."""
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and all(text in err for text in says), err
    assert not out.exists()
    return err


# -- one range per number, declared once ------------------------------------------------------------
def _numeric_fields(cls):
    hints = typing.get_type_hints(cls)
    return [item for item in dataclasses.fields(cls) if hints[item.name] in (int, float)]


@pytest.mark.parametrize("cls", [PlannerConfig, SimConfig, ReplanConfig])
def test_every_number_of_the_configs_declares_its_range(cls):
    missing = [item.name for item in _numeric_fields(cls) if field_bound(item) is None]
    assert missing == []


def test_every_default_preset_and_protocol_lies_in_its_ranges():
    for name in robot_names():
        resolve_robot(name).config().validate()
    for protocol in PROTOCOLS:
        protocol_config(protocol).validate()
    SimConfig().validate()


@pytest.mark.parametrize(
    ("cls", "doc"),
    [(PlannerConfig, "planner.md"), (SimConfig, "simulation.md"), (ReplanConfig, "replanning.md")],
)
def test_the_docs_list_every_range_as_the_code_declares_it(cls, doc):
    assert bounds_table(cls) in (ROOT / "docs" / doc).read_text(encoding="utf-8")


def _past(item) -> str:
    bound = field_bound(item)
    # 10 x high + 1 for high >= 0, and past a negative high too (camera_pitch_deg's is -1)
    return str(int(bound.high) + 1) if bound.whole else repr(float(bound.high) + 9 * abs(bound.high) + 1)


def _option_cases():
    for item in _numeric_fields(SimConfig):
        yield pytest.param(["simulate", "--plan", "plan.json"], item, id=f"simulate-{item.name}")
    for item in _numeric_fields(PlannerConfig):
        yield pytest.param(["plan", "--world", "two_walls", "--algo", "iql"], item, id=f"plan-{item.name}")
    for item in _numeric_fields(ReplanConfig):
        yield pytest.param(["run", "--world", "two_walls", "--algo", "iql"], item, id=f"run-{item.name}")


@pytest.mark.parametrize(("command", "item"), list(_option_cases()))
def test_every_numeric_option_refuses_a_value_past_its_range_as_it_is_parsed(tmp_path, capsys, command, item):
    flag = "--" + item.name.replace("_", "-")
    out = tmp_path / "out"
    assert main([*command, "--out", str(out), flag, _past(item)]) == 2
    _refused(capsys, out, f"{flag} {_past(item)}: must be", field_bound(item).interval())


def test_the_option_and_the_config_refuse_in_the_same_words(capsys, tmp_path):
    assert main(["simulate", "--plan", "p.json", "--out", str(tmp_path / "o"), "--physics-hz", "0"]) == 2
    parsed = capsys.readouterr().err
    with pytest.raises(SimError) as caught:  # a sweep file or robot file reaches validate() instead
        dataclasses.replace(SimConfig(), physics_hz=0).validate()
    assert str(caught.value) in parsed


# -- the cases, through the commands ---------------------------------------------------------
RUN = ["run", "--world", "two_walls", "--algo", "shortest", "--quiet"]
PLAN = ["plan", "--world", "two_walls", "--algo", "iql", "--quiet"]


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["compare", "--runs", "100000000000000000000000"], "--runs 100000000000000000000000: must be"),
        ([*PLAN, "--heuristic-tries", "1000000000000"], "--heuristic-tries 1000000000000: must be"),
        ([*RUN, "--snapshot-px", "200000"], "--snapshot-px 200000: must be a whole number from 64 to 4,096"),
        ([*RUN, "--physics-hz", "1000000000"], "--physics-hz 1000000000: must be a whole number from 60"),
        ([*RUN, "--max-speed-mps", "1e-320"], "--max-speed-mps 1e-320: must be in [0.01, 20]"),
        ([*RUN, "--time-limit-s", "1e308"], "--time-limit-s 1e+308: must be in [0, 86,400]"),
        ([*PLAN, "--step-cost", "1e308"], "--step-cost 1e+308: must be in [0, 1,000,000]"),
        (
            [*RUN, "--video", "--video-fps", "100000"],
            "--video-fps 100000: must be a whole number from 1 to 60",
        ),
        ([*RUN, "--acceptance-radius-m", "1e300"], "--acceptance-radius-m 1e+300: must be in (0, 10]"),
        ([*RUN, "--obstacle-height-m", "1e30"], "--obstacle-height-m 1e+30: must be in (0, 10]"),
        ([*RUN, "--wall-clock-limit-s", "0"], "--wall-clock-limit-s 0.0: must be in [1, 86,400]"),
        ([*RUN, "--cell-size", "1e300"], "a cell size must be 0.001 to 1000 m"),
        (["world", "render", "two_walls", "--cell-px", "100000"], "--cell-px 100000: must be a whole number"),
        ([*PLAN, "--seed", str(10**23)], "a seed must be at most 2^63 - 1"),
        (
            [*PLAN, "--robot", "burger", "--clearance-margin-m", "1e9"],
            "--clearance-margin-m 1000000000.0: must be",
        ),
    ],
)
def test_an_absurd_number_is_refused_in_one_line_before_any_work(tmp_path, capsys, args, says):
    out = tmp_path / "out.png"
    assert main([*args, "--out", str(out)]) == 2
    err = _refused(capsys, out, says)
    assert "cannot be reached" not in err  # (--step-cost 1e308 once blamed the goal)


def test_world_render_refuses_a_picture_too_large_for_the_world(tmp_path, capsys):
    out = tmp_path / "w.png"
    assert main(["world", "render", "two_walls", "--cell-px", "500", "--out", str(out)]) == 2
    _refused(capsys, out, "10,000 px across", "give --cell-px 409 or less")


def test_an_acceptance_radius_larger_than_a_cell_is_refused_before_planning(tmp_path, capsys):
    out = tmp_path / "out"
    assert main([*RUN, "--acceptance-radius-m", "5", "--out", str(out)]) == 2
    _refused(capsys, out, "--acceptance-radius-m 5.0: must be at most the cell size of two_walls, 0.5 m")


@pytest.mark.parametrize("how", ["option", "world file"])
def test_the_simulator_refuses_cells_it_cannot_drive_before_planning(tmp_path, capsys, how):
    out = tmp_path / "out"
    if how == "option":
        args = [*RUN, "--cell-size", "50"]
    else:
        world = tmp_path / "huge.yaml"
        world.write_text("cell_size: 1000\ngrid: |\n  S....\n  .....\n  ....G\n", encoding="utf-8")
        args = ["run", "--world", str(world), "--algo", "shortest", "--quiet"]
    assert main([*args, "--out", str(out)]) == 2
    _refused(capsys, out, "are outside what the simulator drives, 0.01 to 20 m")


def _plan_file(tmp_path: Path, capsys) -> Path:
    folder = tmp_path / "p"
    assert main(["plan", "--world", "two_walls", "--algo", "shortest", "--out", str(folder), "--quiet"]) == 0
    capsys.readouterr()
    return folder / "plan.json"


def test_a_plan_recording_absurd_cells_is_refused_before_the_physics(tmp_path, capsys):
    path = _plan_file(tmp_path, capsys)
    plan = json.loads(path.read_text())
    path.write_text(json.dumps({**plan, "cell_size_m": 1e300}))  # simulate takes the plan's cells
    out = tmp_path / "out"
    assert main(["simulate", "--plan", str(path), "--out", str(out)]) == 2
    _refused(capsys, out, "cells of 1e+300 m", "outside what the simulator drives")


def test_a_plan_longer_than_its_world_allows_is_refused_in_one_line(tmp_path, capsys):
    plan = json.loads(_plan_file(tmp_path, capsys).read_text())
    first, second = plan["waypoints"][:2]
    cells = [first, second] * 2000 + plan["waypoints"][2:]  # valid moves, back and forth
    size = plan["cell_size_m"]
    plan.update(waypoints=cells, waypoints_m=[[(x + 0.5) * size, (y + 0.5) * size] for x, y in cells])
    long_plan = tmp_path / "long.json"
    long_plan.write_text(json.dumps(plan))
    out = tmp_path / "out"
    assert main(["simulate", "--plan", str(long_plan), "--out", str(out)]) == 2
    _refused(capsys, out, "4,013 waypoints, more than a plan on world 'two_walls' can have (382")


def test_a_grid_plan_may_visit_each_cell_once_or_once_per_heading():
    from iqlsim.sim.errors import SimError
    from iqlsim.sim.runner import check_waypoint_count
    from iqlsim.worlds import resolve_world

    world = resolve_world("two_walls")  # 382 free cells
    check_waypoint_count(world, 382, "p", "cell")
    check_waypoint_count(world, 9 * 382, "p")
    for count, state in ((383, "cell"), (9 * 382 + 1, "cell_heading")):
        with pytest.raises(SimError, match="more than a plan"):
            check_waypoint_count(world, count, "p", state)


@pytest.mark.parametrize("pitch_deg", [0.0, 45.0, 90.0, -0.5])
def test_a_camera_pitch_at_or_above_the_horizon_is_refused(pitch_deg):
    with pytest.raises(SimError, match=r"--camera-pitch-deg .*: must be in \[-90, -1\]"):
        dataclasses.replace(SimConfig(), camera_pitch_deg=pitch_deg).validate()


@pytest.mark.parametrize("pitch_deg", [-90.0, -35.0, -1.0])
def test_every_camera_pitch_in_range_puts_the_camera_above_the_floor(pitch_deg):
    from iqlsim.sim.render import perspective_camera
    from iqlsim.sim.scene import connect

    config = dataclasses.replace(SimConfig(), camera_pitch_deg=pitch_deg).validate()
    client = connect()
    try:
        camera = perspective_camera(client, config, (1.0, 1.0, 0.3), 320, np.array([[0.5, 0.5], [5.0, 3.0]]))
    finally:
        client.disconnect()
    view = np.asarray(camera.view).reshape(4, 4).T  # world to camera: the eye is -R^T t
    eye = -view[:3, :3].T @ view[:3, 3]
    assert eye[2] > 0.01


def test_the_stop_speed_range_says_what_validate_checks():
    # It once said "at most the fastest --max-speed-mps", a pair validate() never checked: a stop
    # speed above a slow robot's top speed is allowed (the goal counts on arrival), and said so.
    why = SimConfig.field_range("stop_speed_mps").why
    assert "20 m/s" in why and "on arrival" in why, why
    dataclasses.replace(SimConfig(), max_speed_mps=0.01, stop_speed_mps=0.02).validate()


def test_the_automatic_time_limit_never_exceeds_a_day():
    slow = dataclasses.replace(SimConfig(), max_speed_mps=0.01)
    assert slow.time_limit_for(1e9) == 86_400.0
    assert SimConfig().time_limit_for(22.0) == 60.0 + 3.0 * 22.0 / 0.22  # as before


# -- a run never runs for hours; its trace is arrays -------------------------------------------------
def _shortest_run():
    from iqlsim.planner.plan import plan
    from iqlsim.sim.fit import robot_world
    from iqlsim.worlds import resolve_world

    world = resolve_world("two_walls")
    result = plan(robot_world(world, SimConfig()), "shortest", 0, PlannerConfig())
    return world, np.array([world.cell_centre_m(x, y) for x, y in result.waypoints])


def _resampled(points: np.ndarray, spacing_m: float) -> np.ndarray:
    """The same polyline sampled every ``spacing_m`` (as a planner of that resolution gives it)."""
    parts = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        steps = max(1, round(float(np.hypot(*(b - a))) / spacing_m))
        parts.append(a + np.linspace(0, 1, steps + 1)[1:, None] * (b - a))
    return np.vstack(parts)


def _csv(path: Path, points: np.ndarray) -> Path:
    path.write_text("x,y\n" + "".join(f"{x!r},{y!r}\n" for x, y in points.tolist()), encoding="utf-8")
    return path


def _back_and_forth(world, turns: int) -> np.ndarray:
    start, goal = world.cell_centre_m(*world.start), world.cell_centre_m(*world.goal)
    return np.array([start, goal] * turns)


def test_a_metric_path_is_bounded_by_its_length_not_its_number_of_poses():
    from iqlsim.sim.path_file import MAX_POSES
    from iqlsim.sim.runner import check_path_length

    world, points = _shortest_run()  # 382 free cells of 0.5 m: at most 9 x 382 diagonals, 2,431 m
    for spacing_m in (0.005, 0.001, 0.0001):  # 1,688, 8,450 and 84,498 poses: the same 8.45 m
        check_path_length(world, _resampled(points, spacing_m), "p")
    long = _back_and_forth(world, 300)  # 600 poses, far fewer than 9 x 382, but 3.6 km
    with pytest.raises(
        SimError, match=r"p: a path of [\d,.]+ m, longer than a plan on world 'two_walls' can be \(2,431"
    ):
        check_path_length(world, long, "p")
    with pytest.raises(SimError, match="1,000,001 points, more than a path may have"):
        check_path_length(world, np.zeros((MAX_POSES + 1, 2)) + 1.0, "p")


@pytest.mark.physics
def test_a_dense_path_from_another_planner_drives(tmp_path, capsys):
    world, points = _shortest_run()
    # 1 mm: 8,450 poses, more than 9 x 382 cells, which was once the limit on a path's poses
    dense = _csv(tmp_path / "dense.csv", _resampled(points, 0.001))
    out = tmp_path / "out"
    assert main(["simulate", "--world", "two_walls", "--path", str(dense), "--out", str(out)]) == 0, (
        capsys.readouterr()
    )
    document = json.loads((out / "sim.json").read_text())
    assert document["reached_goal"] and document["path"]["poses"] == 8_450


def test_a_path_longer_than_its_world_allows_is_refused_before_any_training(tmp_path, capsys, monkeypatch):
    import iqlsim.planner.plan as planner  # compare imports plan_many from it when it runs

    def no_training(*args, **kwargs):
        raise AssertionError("trained before the path was checked")

    world, _ = _shortest_run()  # plans the path's route: before training is forbidden
    monkeypatch.setattr(planner, "plan_many", no_training)
    long = _csv(tmp_path / "long.csv", _back_and_forth(world, 300))
    says = "long.csv: a path of", "m, longer than a plan on world 'two_walls' can be"
    for command in (
        ["simulate", "--world", "two_walls", "--path", str(long)],
        ["compare", "--world", "two_walls", "--runs", "1", "--simulate", "--path", str(long), "--quiet"],
    ):
        out = tmp_path / "out"
        assert main([*command, "--out", str(out)]) == 2
        _refused(capsys, out, *says)


def test_a_path_file_is_refused_by_its_pose_count_or_yaml_size_before_it_is_all_read(tmp_path, monkeypatch):
    import iqlsim.sim.path_file as path_file
    from iqlsim.worlds import resolve_world

    world = resolve_world("two_walls")
    monkeypatch.setattr(path_file, "MAX_POSES", 100)
    points = np.full((101, 2), 1.25)
    with pytest.raises(SimError, match="more than 100 points, more than a path may have"):
        path_file.read_path(_csv(tmp_path / "many.csv", points), world)
    assert len(path_file.read_path(_csv(tmp_path / "enough.csv", points[:100]), world).waypoints_m) == 100
    # A nav_path past its size is refused unparsed (PyYAML would take minutes over it).
    pose = "- pose:\n    position: {x: 1.25, y: 1.25}\n"
    (tmp_path / "big.yaml").write_text("header: {frame_id: grid}\nposes:\n" + pose * 70_000, encoding="utf-8")
    started = time.monotonic()
    with pytest.raises(
        SimError, match=r"big.yaml: a nav_path of [\d.]+ MB, more than the 2 MB .* give the path as a CSV"
    ):
        path_file.read_path(tmp_path / "big.yaml", world)
    assert time.monotonic() - started < 5


@pytest.mark.physics
def test_a_run_past_its_wall_clock_limit_ends_as_wall_clock(monkeypatch):
    import iqlsim.sim.runner as runner

    class Clock:  # an hour passes whenever the clock is read
        now = 0.0

        @classmethod
        def monotonic(cls):
            cls.now += 3600.0
            return cls.now

    monkeypatch.setattr(runner, "time", Clock)
    world, points = _shortest_run()
    run = runner.simulate(world, points, SimConfig())
    assert run.result.failure == "wall_clock" and not run.result.reached_goal
    assert len(run.trace) == runner.CLOCK_EVERY_STEPS + 1
    assert run.result.to_dict()["failure"] == "wall_clock"


@pytest.mark.physics
def test_the_trace_in_arrays_is_the_trace_of_rows_it_replaced(monkeypatch):
    import iqlsim.sim.runner as runner
    from iqlsim.sim.diffdrive_env import OBS, DiffDriveEnv, PDPolicy
    from iqlsim.sim.trace import Trace, TraceRecorder

    def rows_of(world, points, config):
        """(observation, info) of every row, PDPolicy driving the env's own step: the rows
        simulate() kept before it kept arrays (and drove the env's advance)."""
        env, policy = DiffDriveEnv(world, points, config), PDPolicy(config)
        try:
            _, info = env.reset()
            seen, done = [], False
            while True:
                seen.append((env.unclipped_observation.copy(), dict(info)))
                if done:
                    return seen
                _, _, terminated, truncated, info = env.step(policy(env.unclipped_observation))
                done = terminated or truncated
        finally:
            env.close()

    def old_row(observation, info):  # the dict per row of before
        return {
            "t": info["time_s"],
            "x": observation[OBS["x_m"]],
            "y": observation[OBS["y_m"]],
            "yaw": observation[OBS["yaw_rad"]],
            "v": observation[OBS["v_mps"]],
            "omega": observation[OBS["omega_radps"]],
            "wheel_speed_left": observation[OBS["wheel_left_radps"]],
            "wheel_speed_right": observation[OBS["wheel_right_radps"]],
            "torque_left": info["torque_left_nm"],
            "torque_right": info["torque_right_nm"],
            "clearance": info["clearance_m"],
            "in_contact": info["in_contact"],
        }

    monkeypatch.setattr(TraceRecorder, "FIRST_ROWS", 7)  # the table grows many times
    world, points = _shortest_run()
    run = runner.simulate(world, points, SimConfig())
    before = Trace.from_rows([old_row(*pair) for pair in rows_of(world, points, SimConfig())])
    assert run.result.reached_goal and len(run.trace) == len(before) > 7
    assert run.trace.to_csv() == before.to_csv()
    assert np.array_equal(run.trace.in_contact, before.in_contact)


# -- worker processes: a lost one loses nothing, SIGTERM ends them all --------------------------------
def _specs(n: int):
    from iqlsim.planner.model import build_model
    from iqlsim.planner.train import RunSpec
    from iqlsim.worlds import resolve_world

    model = build_model(resolve_world("two_walls"), protocol_config("paper").validate())
    return [RunSpec(model, "cql", seed) for seed in range(n)]


MARKER = "IQLSIM_TEST_KILL_MARKER"


def _train_share_killed_once(specs):
    """A worker that the OOM killer takes the first time it trains seed 1 (a marker file says)."""
    from iqlsim.planner.train import train_batch

    marker = Path(os.environ[MARKER])
    if any(spec.seed == 1 for spec in specs) and not marker.exists():
        marker.write_text("killed")
        os.kill(os.getpid(), signal.SIGKILL)
    return train_batch(specs)


def _train_share_always_killed(specs):
    from iqlsim.planner.train import train_batch

    if any(spec.seed == 1 for spec in specs):
        os.kill(os.getpid(), signal.SIGKILL)
    return train_batch(specs)


def test_a_killed_worker_loses_no_training(tmp_path, monkeypatch):
    import iqlsim.planner.train as train

    specs = _specs(4)
    alone = train.train_batch(specs)
    monkeypatch.setenv(MARKER, str(tmp_path / "killed"))
    monkeypatch.setattr(train, "_train_share", _train_share_killed_once)
    arrived = []
    shared = train.train_batch(specs, on_run_done=lambda i, r: arrived.append(i), jobs=2)
    assert (tmp_path / "killed").exists()  # the worker did die
    assert shared == alone and sorted(arrived) == [0, 1, 2, 3]


def test_a_run_that_always_kills_its_worker_ends_compare_in_one_line(tmp_path, monkeypatch, capsys):
    import iqlsim.planner.train as train

    monkeypatch.setattr(train, "_train_share", _train_share_always_killed)
    out = tmp_path / "out"
    args = ["compare", "--world", "two_walls", "--algos", "cql", "--runs", "3", "--jobs", "2", "--quiet"]
    assert main([*args, "--protocols", "paper", "--out", str(out)]) == 1
    _refused(
        capsys,
        out,
        "the worker process training cql seed 1 died 2 times running alone",
        "nothing was written",
    )


def _simulate_killed_on_short_plans(task):
    from iqlsim.physics import _no_path

    if task[1] is not None and len(task[1]) == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    return _no_path()  # (the physics itself is not what this test is about)


def test_a_run_whose_worker_always_dies_is_named_in_the_report_and_left_out(monkeypatch):
    import iqlsim.physics as physics
    from iqlsim.worlds import resolve_world

    world = resolve_world("two_walls")
    start, goal = list(world.start), list(world.goal)
    runs = [
        {"world": "two_walls", "algo": "cql", "seed": 0, "state": "cell", "waypoints": [start, goal]},
        {"world": "two_walls", "algo": "cql", "seed": 1, "state": "cell", "waypoints": [start, start, goal]},
    ]
    monkeypatch.setattr(physics, "_simulate_one", _simulate_killed_on_short_plans)
    measured = physics.simulate_runs({"two_walls": world}, runs, SimConfig(), jobs=2)
    assert [m["failure"] for m in measured] == ["no_path", physics.LOST]
    text = physics.physics_report_section([{**r, "physics": m} for r, m in zip(runs, measured)])
    assert "Left out: the physics of 1 run(s) was lost" in text and "cql seed 1 on two_walls (cell)" in text


def _children(pid: int) -> list[int]:
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            found += [int(child) for child in (task / "children").read_text().split()]
        except OSError:
            pass
    return found


@pytest.mark.physics
def test_sigterm_stops_compare_simulate_its_workers_and_frees_the_pipes(tmp_path):
    out = tmp_path / "out"
    # Enough runs that the command is still at work when its workers are seen (4 runs were
    # trained and driven within that moment once the physics got faster).
    args = ["compare", "--world", "two_walls", "--algos", "cql", "--runs", "16", "--simulate", "--jobs", "2"]
    process = subprocess.Popen(
        [*IQLSIM, *args, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path
    )
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while len(workers) < 2 and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.05)
            workers = _children(process.pid)
        assert len(workers) >= 2, "the workers never started"
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)  # returns only once no process holds the pipes
    finally:
        for pid in [*workers, process.pid]:
            try:
                os.kill(pid, signal.SIGKILL)  # (only after a failure: a test leaves no orphans)
            except ProcessLookupError:
                pass
    assert process.returncode == 130
    assert err.decode().strip().splitlines()[-1] == "iqlsim: interrupted"
    assert not out.exists()
    for pid in workers:
        assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]


# -- nothing but the one line --------------------------------------------------------------------
def test_opencv_log_lines_never_reach_the_terminal(tmp_path):
    (tmp_path / "cut.pgm").write_bytes(b"P5\n3 3\n255\n\x00\x00")  # the header promises 9 pixels
    (tmp_path / "map.yaml").write_text(
        "image: cut.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
    )
    env = {key: value for key, value in os.environ.items() if key != "OPENCV_LOG_LEVEL"}
    result = subprocess.run(
        [*IQLSIM, "world", "import", "map.yaml", "--out", "w.yaml"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "[ERROR" not in result.stderr and "[ WARN" not in result.stderr


def test_a_warning_is_one_line_and_numpys_overflow_none(tmp_path):
    script = (
        "import sys, warnings, numpy as np\n"
        "import iqlsim.commands.plan as plan\n"
        "def describe(record):\n"
        "    np.float64(1e308) * np.float64(10.0)\n"
        "    np.array([1e308]) * 10\n"
        "    warnings.warn('a library changed its mind')\n"
        "    return 'described'\n"
        "plan.describe = describe\n"
        "from iqlsim.cli import main\n"
        "sys.exit(main(['plan', '--world', 'two_walls', '--algo', 'shortest', '--out', 'p', '--quiet']))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr.strip().splitlines() == ["iqlsim plan: warning: a library changed its mind"]
