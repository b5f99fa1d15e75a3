"""Options bounded by what makes sense (issue 12: no upper bounds, '--out ""')."""

from __future__ import annotations

from pathlib import Path

import pytest

from iqlsim.cli import main


@pytest.mark.parametrize(
    "command",
    [
        ["compare", "--runs", "1"],
        ["plan", "--world", "two_walls", "--algo", "shortest"],
        ["simulate", "--plan", "plan.json"],
        ["world", "new", "--size", "5x5"],
    ],
)
def test_an_empty_out_is_refused_not_the_current_folder(tmp_path, monkeypatch, capsys, command):
    monkeypatch.chdir(tmp_path)
    assert main([*command, "--out", ""]) == 2
    assert "argument --out: empty: give a folder or file" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_compare_refuses_a_thousand_workers(tmp_path, capsys):
    assert main(["compare", "--runs", "1", "--jobs", "1000", "--out", str(tmp_path / "o")]) == 2
    assert "--jobs 1000: must be a whole number from 1 to 256" in capsys.readouterr().err


def test_more_workers_than_runs_start_only_as_many(monkeypatch):
    import iqlsim.core.workers as workers

    seen = []

    class Recording(workers.ProcessPoolExecutor):
        def __init__(self, max_workers=None, **kwargs):
            seen.append(max_workers)
            super().__init__(max_workers=max_workers, **kwargs)

    monkeypatch.setattr(workers, "ProcessPoolExecutor", Recording)
    from iqlsim.planner.config import PlannerConfig
    from iqlsim.planner.model import build_model
    from iqlsim.planner.train import RunSpec, train_batch
    from iqlsim.worlds import resolve_world

    model = build_model(resolve_world("two_walls"), PlannerConfig(protocol="paper").validate())
    train_batch([RunSpec(model, "cql", seed) for seed in range(2)], jobs=64)
    assert seen == [2]


# -- numbers of any size and type ----------------------------------------------------------------
HUGE = "1" + "0" * 399  # 400 digits: more than a float holds (about 1.8e308)


@pytest.mark.parametrize(
    "command",
    [
        ["compare", "--runs", HUGE],
        ["plan", "--world", "two_walls", "--algo", "iql", "--max-episodes", HUGE],
        ["simulate", "--plan", "plan.json", "--physics-hz", HUGE],
        ["world", "render", "two_walls", "--cell-px", HUGE],
    ],
)
def test_a_whole_number_too_large_for_a_float_is_refused_in_one_short_line(tmp_path, capsys, command):
    out = tmp_path / "out"
    assert main([*command, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "<an integer of 400 digits>: must be a whole number from" in err and len(err) < 400, err
    assert not out.exists()


@pytest.mark.parametrize(
    ("option", "text", "says"),
    [
        ("--runs", "9" * 5000, "a whole number of 5,000 digits, more than any option takes"),
        ("--runs", "x" * 5000, "expected a whole number, got 'xxx"),
        (
            "--seed",
            "9" * 5000,
            "a seed must be at most 2^63 - 1 = 9223372036854775807, got a whole number of 5,000",
        ),
        ("--seed", "-" + "9" * 5000, "a seed must be >= 0, got a whole number of 5,000 digits"),
        (
            "--seed",
            str(10**4000),
            "a seed must be at most 2^63 - 1 = 9223372036854775807, got <an integer of 4001",
        ),
        ("--seed", "x" * 5000, "expected a whole number >= 0, got 'xxx"),
    ],
)
def test_a_long_number_is_named_for_what_it_is_and_shown_shortened(tmp_path, capsys, option, text, says):
    out = tmp_path / "out"
    assert main(["compare", option, text, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and says in err and len(err) < 400, err


def test_a_long_text_for_a_generated_number_option_is_shown_shortened(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", "--plan", "p.json", "--out", str(out), "--max-speed-mps", "x" * 5000]) == 2
    err = capsys.readouterr().err
    assert "argument --max-speed-mps: expected a number, got 'xxx" in err and len(err) < 400, err


def test_a_config_refuses_an_integer_of_any_size_in_one_short_line():
    from iqlsim.planner.config import ConfigError, PlannerConfig

    for huge in (10**400, 10**5000):  # the second has no str() at all (Python's 4300-digit limit)
        with pytest.raises(
            ConfigError, match=r"^--max-episodes <an integer of \d+ digits>: must be"
        ) as caught:
            PlannerConfig(max_episodes=huge).validate()
        assert len(str(caught.value)) < 200


def test_numpy_scalars_are_numbers_and_a_whole_number_must_be_an_integer():
    import dataclasses

    import numpy as np

    from iqlsim.planner.config import ConfigError, PlannerConfig
    from iqlsim.sim.config import SimConfig
    from iqlsim.sim.errors import SimError

    PlannerConfig(max_episodes=np.int64(100), alpha=np.float32(0.5)).validate()
    dataclasses.replace(SimConfig(), physics_hz=np.int32(240), max_speed_mps=np.float32(0.5)).validate()
    for wrong, says in (
        (240.0, "must be a whole number"),
        (True, "must be a whole number"),
        (np.bool_(1), "must be"),
    ):
        with pytest.raises(SimError, match=says):
            dataclasses.replace(SimConfig(), physics_hz=wrong).validate()
    with pytest.raises(ConfigError, match=r"--max-episodes 3.0: must be a whole number"):
        PlannerConfig(max_episodes=3.0).validate()
    with pytest.raises(SimError, match=r"--max-speed-mps np.float32\(nan\): must be a finite number"):
        dataclasses.replace(SimConfig(), max_speed_mps=np.float32("nan")).validate()


# -- a ROS map's origin ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("origin", "says"),
    [
        ("[1.0e308, -1.0e308, 1.0e308]", "'origin' x 1e+308 m is out of range"),
        ("[0.0, -2.0e7, 0.0]", "'origin' y -2e+07 m is out of range"),
        ("[0.0, 0.0, 1.0e308]", "'origin' yaw 1e+308 rad is out of range"),
    ],
)
def test_a_map_origin_past_any_map_frame_is_refused_in_one_line(tmp_path, capsys, origin, says):
    import shutil

    fixture = Path(__file__).parent / "fixtures" / "maps" / "ros"
    shutil.copy(fixture / "testmap.pgm", tmp_path / "testmap.pgm")
    text = (fixture / "testmap.yaml").read_text(encoding="utf-8").replace("[2.0, 3.0, 1.0]", origin)
    (tmp_path / "map.yaml").write_text(text, encoding="utf-8")
    out = tmp_path / "world.yaml"
    assert main(["world", "import", str(tmp_path / "map.yaml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"map.yaml:3:9: {says}" in err, err
    assert not out.exists()


def test_a_utm_map_origin_imports(tmp_path):
    import shutil

    from iqlsim.worlds.ros import read_ros_map

    fixture = Path(__file__).parent / "fixtures" / "maps" / "ros"
    shutil.copy(fixture / "testmap.pgm", tmp_path / "testmap.pgm")
    text = (fixture / "testmap.yaml").read_text(encoding="utf-8")
    (tmp_path / "map.yaml").write_text(text.replace("[2.0, 3.0, 1.0]", "[500000.0, 9999999.0, -3.1]"))
    assert read_ros_map(tmp_path / "map.yaml").origin == (500000.0, 9999999.0, -3.1)


@pytest.mark.parametrize(
    ("cell_size", "robots", "says"),
    [
        ("1e-9", "", "0.001 to 1000 m (a world may have)"),
        ("1500", "", "0.001 to 1000 m (a world may have)"),
        ("0.005", "robots: [burger]\n", "0.01 to 20 m (the simulator drives)"),
        ("25", "robots: [burger]\n", "0.01 to 20 m (the simulator drives)"),
    ],
)
def test_a_sweeps_cell_size_has_the_bounds_world_files_and_the_simulator_declare(
    tmp_path, capsys, cell_size, robots, says
):
    from iqlsim.cli import main
    from iqlsim.sim.config import SIM_CELL_SIZE_RANGE_M
    from iqlsim.worlds.limits import CELL_SIZE_RANGE_M

    assert str(CELL_SIZE_RANGE_M[0]) in says or str(SIM_CELL_SIZE_RANGE_M[0]) in says
    (tmp_path / "tiny.yaml").write_text("name: tiny\ngrid: |\n  S..\n  ..G\n")
    spec = tmp_path / "sweep.yaml"
    spec.write_text(f"maps: [tiny.yaml]\nplanners: [cql]\nseeds: 1\ncell_size: {cell_size}\n{robots}")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err and "sweep.yaml:4:" in err
    assert not (tmp_path / "out").exists()  # refused before anything was made
