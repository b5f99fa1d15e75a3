"""The fault suite, smaller faults (issue 21, class 9): what a message echoes of its input, and
a heading that is not a number. Each case failed before its fix."""

from __future__ import annotations

import json

import pytest

from iqlsim.cli import main
from iqlsim.sim.errors import SimError
from iqlsim.sim.path_file import read_path
from iqlsim.sim.plan_file import plan_from_dict
from iqlsim.worlds import resolve_world
from iqlsim.worlds.frames import Frame
from iqlsim.worlds.world import UNKNOWN_KEYS_SHOWN

#: Two points of two_walls' route, so a path that is read is driven for a moment only.
TWO_POINTS = [(2.25, 4.75), (2.75, 5.25)]


def _validate(tmp_path, capsys, text: str) -> tuple[int, list[str]]:
    path = tmp_path / "file.yaml"
    path.write_text(text)
    status = main(["world", "validate", str(path)])
    captured = capsys.readouterr()
    return status, (captured.out + captured.err).strip().splitlines()


def test_validate_of_a_long_key_value_file_lists_a_few_unknown_keys_and_counts_the_rest(tmp_path, capsys):
    # A sweep file, a robot file or any config given by mistake: 200 keys, each 100 characters.
    text = "".join(f"key_{i}_{'x' * 100}: value {i}\n" for i in range(200))
    status, lines = _validate(tmp_path, capsys, text)
    assert status == 2
    unknown = [line for line in lines if "unknown key" in line]
    assert len(unknown) == UNKNOWN_KEYS_SHOWN + 1, lines
    assert all(":1:" in unknown[0] and f":{i + 1}:1: unknown key 'key_{i}_" in unknown[i] for i in range(5))
    assert f":{UNKNOWN_KEYS_SHOWN + 1}:1: and 195 more unknown keys to line 200, not listed" in unknown[-1]
    assert "is this a world file?" in unknown[-1]
    assert len(lines) <= UNKNOWN_KEYS_SHOWN + 2  # and the missing grid
    assert all(len(line) < 240 for line in lines)


def test_validate_lists_every_unknown_key_when_one_line_would_count_only_one(tmp_path, capsys):
    keys = "".join(f"k{i}: {i}\n" for i in range(UNKNOWN_KEYS_SHOWN + 1))
    status, lines = _validate(tmp_path, capsys, keys + "grid: |\n  S..G\n")
    assert status == 2
    assert [line.split(": ", 1)[1].split(" (")[0] for line in lines] == [
        f"unknown key 'k{i}'" for i in range(UNKNOWN_KEYS_SHOWN + 1)
    ]


def test_validate_counts_the_unknown_keys_of_a_sweep_file_but_keeps_other_problems(tmp_path, capsys):
    text = "maps: [a]\nplanners: [iql]\nstates: [cell]\nprotocols: [paper]\nseeds: 3\nrobots: [burger]\n"
    text += "sim: {}\nname: x\nname: y\ngrid: |\n  S..G\n"
    status, lines = _validate(tmp_path, capsys, text)
    assert status == 2
    assert any(":6:1: and 2 more unknown keys to line 7" in line for line in lines), lines
    assert any(":9:1: duplicate key 'name'" in line for line in lines), lines


def _plan(frame) -> dict:
    plan = {
        "world": "two_walls",
        "algo": "shortest",
        "seed": 0,
        "state": "cell",
        "converged": True,
        "waypoints": [[4, 9], [5, 10]],
        "waypoints_m": [[2.25, 4.75], [2.75, 5.25]],
    }
    if frame is not None:
        plan["frame"] = frame
    return plan


GRID_FRAME = Frame("grid").to_dict()


@pytest.mark.parametrize(
    ("frame", "says"),
    [
        ({**GRID_FRAME, "frame_id": "map"}, "the plan is in frame 'map', world 'two_walls' in 'grid'"),
        (
            {**GRID_FRAME, "grid_origin": [1.5, 0.0, 0.0]},
            "the plan puts the grid's corner at [1.5, 0, 0] in frame 'grid', world 'two_walls' at [0, 0, 0]",
        ),
        (
            {**GRID_FRAME, "grid_origin": [0.0, 0.0]},
            "the plan's frame has grid_origin [0.0, 0.0], not [x, y, yaw] numbers",
        ),
        ("grid", "the plan's 'frame' must be an object with frame_id and grid_origin, got 'grid'"),
    ],
    ids=["frame-id", "origin", "origin-shape", "not-an-object"],
)
def test_a_plan_in_another_frame_says_what_differs_in_a_few_words(frame, says):
    with pytest.raises(SimError) as caught:
        plan_from_dict(_plan(frame), resolve_world("two_walls"), "plan.json")
    message = str(caught.value)
    assert message == f"plan.json: {says} (plan again on this world)"
    assert "about" not in message and len(message) <= 140  # was 320 characters: the whole dict


def test_a_plan_in_the_world_frame_or_with_none_recorded_is_read():
    world = resolve_world("two_walls")
    for frame in (GRID_FRAME, None):
        assert plan_from_dict(_plan(frame), world, "plan.json").waypoints == ((4, 9), (5, 10))


def test_a_waypoint_off_its_cells_centre_is_named_with_plain_numbers():
    plan = _plan(None)
    plan["waypoints_m"][1] = [2.9, 5.25]
    with pytest.raises(SimError) as caught:
        plan_from_dict(plan, resolve_world("two_walls"), "plan.json")
    message = str(caught.value)
    assert "waypoints_m[1] [2.9, 5.25] is not the centre [2.75, 5.25] of cell" in message, message
    assert "np." not in message  # numpy 2 writes np.float64(2.75) for a float64


def test_simulate_of_a_plan_in_another_frame_is_one_short_line_and_writes_nothing(tmp_path, capsys):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(_plan({**GRID_FRAME, "frame_id": "map"})))
    out = tmp_path / "out"
    assert main(["simulate", "--world", "two_walls", "--plan", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(
        "the plan is in frame 'map', world 'two_walls' in 'grid' (plan again on this world)"
    )
    assert not out.exists()


def _csv(yaws: list[str]) -> str:
    rows = "".join(f"{x!r},{y!r},{yaw},grid\n" for (x, y), yaw in zip(TWO_POINTS, yaws))
    return "x,y,yaw,frame_id\n" + rows


def _nav_path(orientations: list[object]) -> str:
    poses = []
    for (x, y), orientation in zip(TWO_POINTS, orientations):
        pose = {"position": {"x": x, "y": y, "z": 0.0}}
        if orientation is not None:
            pose["orientation"] = orientation
        poses.append({"header": {"frame_id": "grid"}, "pose": pose})
    return json.dumps({"header": {"frame_id": "grid"}, "poses": poses}) + "\n---\n"


QUATERNION = {"x": 0.0, "y": 0.0, "z": 0.3826834323650898, "w": 0.9238795325112867}


@pytest.mark.parametrize(
    ("text", "says"),
    [
        (_csv(["0.785", "nan"]), "path.txt:3: yaw 'nan' is not a finite number"),
        (_csv(["-inf", "0.785"]), "path.txt:2: yaw '-inf' is not a finite number"),
        (_csv(["0.785", "north"]), "path.txt:3: yaw 'north' is not a finite number"),
        (_nav_path([QUATERNION, {**QUATERNION, "w": float("nan")}]), "poses[1].pose.orientation.w is nan"),
        (_nav_path([{**QUATERNION, "z": float("inf")}, None]), "poses[0].pose.orientation.z is inf"),
        (_nav_path([QUATERNION, {**QUATERNION, "x": "0"}]), "poses[1].pose.orientation.x is '0'"),
        (_nav_path([QUATERNION, [0, 0, 0, 1]]), "poses[1].pose.orientation must be a quaternion"),
    ],
    ids=[
        "csv-nan",
        "csv-inf",
        "csv-text",
        "quaternion-nan",
        "quaternion-inf",
        "quaternion-text",
        "not-a-mapping",
    ],
)
def test_a_heading_that_is_not_a_number_is_refused_in_one_line(tmp_path, capsys, text, says):
    # json.dumps writes NaN and Infinity, which YAML reads as strings; write YAML's own .nan.
    path = tmp_path / "path.txt"
    path.write_text(text.replace("NaN", ".nan").replace("Infinity", ".inf"))
    out = tmp_path / "out"
    assert main(["simulate", "--world", "two_walls", "--path", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0] and str(path) in err[0], err
    assert "radians" in err[0] or "quaternion about z" in err[0]  # the fix
    assert not out.exists()


def test_a_path_without_headings_or_with_a_blank_yaw_is_read(tmp_path):
    world = resolve_world("two_walls")
    for name, text in (
        ("blank.csv", _csv(["0.785", ""])),
        ("plain.csv", "x,y\n2.25,4.75\n2.75,5.25\n"),
        ("headings.yaml", _nav_path([QUATERNION, None])),
    ):
        path = tmp_path / name
        path.write_text(text)
        assert read_path(path, world).waypoints_m.tolist() == [list(p) for p in TWO_POINTS]
