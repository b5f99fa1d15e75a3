"""`iqlsim simulate` end to end on a tiny world, and every bad input it must refuse cleanly."""

from __future__ import annotations

import json

import pytest

from iqlsim.cli import main
from iqlsim.commands.simulate import OUTPUT_FILES
from iqlsim.sim.trace import TRACE_COLUMNS

pytestmark = pytest.mark.physics

TINY = """\
name: tiny
description: a 7x4 room with a two-cell wall, for the simulate command's tests
cell_size: 0.5
grid: |
  .......
  ...#...
  .S.#.G.
  .......
"""
CELLS = [[1, 1], [2, 0], [3, 0], [4, 0], [5, 1]]


def plan_dict(cells=CELLS, world="tiny", cell_size=0.5, **changes) -> dict:
    plan = {
        "world": world,
        "world_file": "tiny.yaml",
        "algo": "iql",
        "seed": 0,
        "state": "cell",
        "converged": True,
        "waypoints": cells,
        "waypoints_m": [[(x + 0.5) * cell_size, (y + 0.5) * cell_size] for x, y in cells],
        "metrics": {},
        "config": {},
    }
    plan.update(changes)
    return plan


@pytest.fixture
def files(tmp_path):
    world = tmp_path / "tiny.yaml"
    world.write_text(TINY)
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(plan_dict()))
    return world, plan


def test_simulate_writes_every_output(files, tmp_path, capsys):
    world, plan = files
    out = tmp_path / "out"
    assert main(["simulate", "--world", str(world), "--plan", str(plan), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)
    document = json.loads((out / "sim.json").read_text())
    assert document["reached_goal"] is True and document["failure"] is None
    assert document["collisions"] == 0
    for key in ("time_s", "distance_m", "min_clearance_m", "cross_track_rms_m", "heading_change_rad"):
        assert isinstance(document[key], float)
    assert set(document["energy_j"]) == {"left", "right", "total"}
    assert document["plan"]["algo"] == "iql" and document["world"]["name"] == "tiny"
    assert document["config"]["physics_hz"] == 240
    header, *rows = (out / "trace.csv").read_text().splitlines()
    assert header.split(",") == [*TRACE_COLUMNS, "frame_id"]
    assert float(rows[-1].split(",")[0]) == pytest.approx(document["time_s"])
    assert "reached the goal" in capsys.readouterr().out


def test_options_reach_the_simulation(files, tmp_path):
    world, plan = files
    out = tmp_path / "out"
    args = [
        "simulate",
        "--world",
        str(world),
        "--plan",
        str(plan),
        "--out",
        str(out),
        "--max-speed-mps",
        "0.1",
    ]
    assert main(args) == 0
    document = json.loads((out / "sim.json").read_text())
    assert document["config"]["max_speed_mps"] == 0.1
    assert document["time_s"] > document["distance_m"] / 0.1


def test_same_input_gives_the_same_sim_json_byte_for_byte(files, tmp_path):
    world, plan = files
    outputs = []
    for name in ("a", "b"):
        assert (
            main(["simulate", "--world", str(world), "--plan", str(plan), "--out", str(tmp_path / name)]) == 0
        )
        outputs.append(
            ((tmp_path / name / "sim.json").read_bytes(), (tmp_path / name / "trace.csv").read_bytes())
        )
    assert outputs[0] == outputs[1]


def bad_plan(tmp_path, content) -> str:
    path = tmp_path / "bad_plan.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return str(path)


@pytest.mark.parametrize(
    ("make_args", "message"),
    [
        (lambda t, w, p: ["--plan", str(t / "missing.json")], "no such plan file"),
        (lambda t, w, p: ["--plan", bad_plan(t, "{not json")], "not valid JSON"),
        (lambda t, w, p: ["--plan", bad_plan(t, [1, 2])], "must be a JSON object"),
        (
            lambda t, w, p: [
                "--plan",
                bad_plan(t, {k: v for k, v in plan_dict().items() if k != "waypoints_m"}),
            ],
            "lacks waypoints_m",
        ),
        (lambda t, w, p: ["--plan", bad_plan(t, plan_dict(seed="zero"))], "'seed' must be an integer"),
        (lambda t, w, p: ["--plan", bad_plan(t, plan_dict(world="two_walls"))], "made for world 'two_walls'"),
        (
            lambda t, w, p: ["--plan", bad_plan(t, plan_dict(cells=[[1, 1], [2, 1], [3, 1], [5, 1]]))],
            "on an obstacle",
        ),
        (lambda t, w, p: ["--plan", bad_plan(t, plan_dict(cells=[[1, 1], [9, 1]]))], "off the 7x4 grid"),
        (
            lambda t, w, p: ["--plan", bad_plan(t, plan_dict(cells=[[0, 0], [1, 1]]))],
            "the world's start is [1, 1]",
        ),
        (lambda t, w, p: ["--plan", bad_plan(t, plan_dict(cells=[[1, 1]]))], "nothing to drive"),
        (lambda t, w, p: ["--plan", bad_plan(t, plan_dict(cell_size=1.0))], "not the centre"),
        (lambda t, w, p: ["--plan", p, "--max-speed-mps", "-1"], "--max-speed-mps -1.0: must be in"),
        (
            lambda t, w, p: ["--plan", p, "--chassis-radius-m", "0.3"],
            "needs 0.4 m (the plan was made for a smaller",
        ),
        (lambda t, w, p: ["--plan", p, "--world", str(t / "nowhere.yaml")], "no such world file"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_no_output(files, tmp_path, capsys, make_args, message):
    world, plan = files
    out = tmp_path / "out"
    args = ["simulate", "--world", str(world), "--out", str(out), *make_args(tmp_path, str(world), str(plan))]
    assert main(args) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], captured.err
    assert "Traceback" not in captured.err
    assert not out.exists()


def test_out_that_is_a_file_is_refused(files, tmp_path, capsys):
    world, plan = files
    out = tmp_path / "taken"
    out.write_text("not a folder")
    assert main(["simulate", "--world", str(world), "--plan", str(plan), "--out", str(out)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert out.read_text() == "not a folder"


def test_video_has_a_frame_per_tenth_of_a_simulated_second(files, tmp_path):
    import cv2

    world, plan = files
    out = tmp_path / "out"
    args = [
        "simulate",
        "--world",
        str(world),
        "--plan",
        str(plan),
        "--out",
        str(out),
        "--video",
        "--video-px",
        "96",
    ]
    assert main(args) == 0
    duration = json.loads((out / "sim.json").read_text())["time_s"]
    capture = cv2.VideoCapture(str(out / "video.mp4"))
    frames = capture.get(cv2.CAP_PROP_FRAME_COUNT)
    capture.release()
    assert frames == int(duration * 10 + 1e-9) + 1
