"""Issue 21, class 6: ``iqlsim report`` checks its input. results.json carries a format version
(written by compare and report, checked by report; a file without one is read as format 1, and
said so); every run is checked as a run record before anything is drawn (the fields the report
reads, finite numbers, known algorithms and states), the first one and the version before the
whole file is parsed. And class 2 for report's outputs: a link is replaced, never followed; a pipe
is refused, never opened."""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path

import pytest

import iqlsim.commands.report
from iqlsim.cli import main
from iqlsim.io import dumps_json_rows

RESULTS_FORMAT = 1
"""The format these tests read and write (iqlsim.records.RESULTS_FORMAT, checked below)."""

PAPER_SLICE = Path(__file__).parent / "fixtures" / "results" / "paper_two_walls_burger.json"
"""Written before results.json carried a version (two_walls, cell states, CQL and IQL seeds 0-2,
the references, driven by the Burger)."""
OUTPUTS = (
    "results.json",
    "results.csv",
    "report.md",
    "learning_curves.png",
    "learning_curves.svg",
    "figure_5a.png",
    "figure_5a.svg",
    "figure_5b.png",
    "figure_5b.svg",
    "driven_paths_two_walls_cell.png",
    "driven_paths_two_walls_cell.svg",
)


@pytest.fixture
def document() -> dict:
    return {**json.loads(PAPER_SLICE.read_text()), "format_version": RESULTS_FORMAT}


@pytest.fixture
def quick(monkeypatch):
    """Figures built from the runs (every value they read is read) but not encoded: fast."""
    import matplotlib.pyplot as plt

    import iqlsim.io

    monkeypatch.setattr(iqlsim.io, "encode_figure", lambda figure: (plt.close(figure), (b"png", b"svg"))[1])


def _write(tmp_path: Path, document: dict, text: str | None = None) -> Path:
    path = tmp_path / "results.json"
    path.write_text(text if text is not None else dumps_json_rows(document, "runs"))
    return path


def _refused(capsys, path: Path, out: Path, *says: str) -> str:
    capsys.readouterr()
    assert main(["report", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith(f"iqlsim report: error: {path}: "), err
    for text in says:
        assert text in err, err
    assert not out.exists()  # nothing written
    return err


# -- NaN and infinities ------------------------------------------------------------------------
@pytest.mark.parametrize(
    "where, text, says",
    [
        ("metrics.cost", "NaN", "runs[0].metrics.cost is NaN"),
        (
            "metrics.min_clearance_cells",
            "Infinity",
            "runs[0].metrics.min_clearance_cells is Infinity (JSON has no",
        ),
        ("gaps.length_over_shortest_cells", "-Infinity", "is -Infinity"),
        ("metrics.length_cells", "1e999", "runs[0].metrics.length_cells is Infinity"),
        ("metrics.length_cells", "1" * 400 + ".0", "runs[0].metrics.length_cells is Infinity"),
        ("config.alpha", "NaN", "runs[0].config.alpha is NaN"),
        ("physics.burger.energy_j.total", "NaN", "runs[0].physics.burger.energy_j.total is NaN"),
        ("physics.burger.driven_path_m", "[[0.5, NaN]]", "runs[0].physics.burger.driven_path_m[0][1] is NaN"),
    ],
)
def test_a_number_json_has_not_is_one_line_naming_its_place(tmp_path, capsys, document, where, text, says):
    marker = 123456.789
    run = document["runs"][0]
    *parents, last = where.split(".")
    for key in parents:
        run = run[key]
    run[last] = marker
    path = _write(tmp_path, document, dumps_json_rows(document, "runs").replace(str(marker), text, 1))
    _refused(capsys, path, tmp_path / "out", says)


def test_a_nan_beside_the_runs_is_refused_too(tmp_path, capsys, document):
    document["robots"][0]["motor_torque_limit_nm"] = 123456.789
    path = _write(tmp_path, document, dumps_json_rows(document, "runs").replace("123456.789", "NaN"))
    _refused(capsys, path, tmp_path / "out", "robots[0].motor_torque_limit_nm is")


# -- what the report reads of a run ----------------------------------------------------------------
@pytest.mark.parametrize(
    "change, says",
    [
        (lambda r: r.update(algo="dqn"), "runs[0].algo 'dqn' is not one iqlsim knows"),
        (lambda r: r.update(algo="cql+eq9"), "runs[0].algo 'cql+eq9' is not one iqlsim knows"),
        (
            lambda r: r.update(state="cell_speed"),
            "runs[0].state 'cell_speed' is not one of cell, cell_heading",
        ),
        (lambda r: r.pop("total_steps"), "runs[0].total_steps is missing"),
        (lambda r: r.pop("episodes_trained"), "runs[0].episodes_trained is missing"),
        (lambda r: r.update(episodes="x"), "runs[0].episodes is text, not a count"),
        (lambda r: r.update(seed=True), "runs[0].seed is true or false, not a whole number"),
        (lambda r: r["metrics"].pop("turns_90"), "runs[0].metrics.turns_90 is missing"),
        (lambda r: r.update(metrics=[]), "runs[0].metrics is a list, not a mapping"),
        (lambda r: r["gaps"].pop("cost_over_optimal"), "runs[0].gaps.cost_over_optimal is missing"),
        (lambda r: r["config"].pop("max_steps"), "runs[0].config.max_steps is missing"),
        (
            lambda r: r["steps_per_episode"].insert(0, -1),
            "runs[0].steps_per_episode[0] is a number, not a count",
        ),
        (
            lambda r: r["physics"]["burger"].pop("reached_goal"),
            "runs[0].physics.burger.reached_goal is missing",
        ),
        (
            lambda r: r["physics"]["burger"].update(driven_path_m=[[1.0]]),
            "driven_path_m[0] has 1 items, not 2",
        ),
        (lambda r: r["physics"].update(burger="fast"), "runs[0].physics.burger is text, not a mapping"),
        (lambda r: r.update(waypoints=[[1, 2, 3]]), "runs[0].waypoints[0] has 3 items, not 2"),
        (lambda r: r.update(gaps=None), "runs[0].gaps is missing or null, though the run has a path"),
        (
            lambda r: r["regret"].update(relative_regret=None),
            "regret.relative_regret and regret.regret are not",
        ),
        (
            lambda r: r.update(oracle={"curve": {"episodes": [1], "moves": [], "relative_regret": [0.0]}}),
            "runs[0].oracle.episodes_to_optimal is missing",
        ),
        (
            lambda r: r["config"].update(stop_rule="none", epsilon_schedule="anneal"),
            "config.anneal_start is missing",
        ),
        (lambda r: r["config"].update(alpha="fast"), "runs[0].config.alpha is text, not a number"),
    ],
)
def test_a_run_that_is_not_a_run_record_is_one_line_naming_the_field(
    tmp_path, capsys, document, change, says
):
    change(document["runs"][0])
    _refused(capsys, _write(tmp_path, document), tmp_path / "out", says, "give the results.json")


@pytest.mark.parametrize(
    "change, says",
    [
        (lambda robot: robot.pop("title"), "robots[0].title is missing"),
        (lambda robot: robot.update(cell_size_m=None), "robots[0].cell_size_m is null, not a mapping"),
        (lambda robot: robot.update(name=7), "robots[0].name is a number, not text"),
    ],
)
def test_a_robot_beside_the_runs_that_is_not_one_is_one_line(tmp_path, capsys, document, change, says):
    change(document["robots"][0])
    _refused(capsys, _write(tmp_path, document), tmp_path / "out", says)


def test_a_bad_run_deep_in_the_file_is_found_after_the_parse(tmp_path, capsys, document):
    document["runs"][-1]["metrics"] = {"cost": 1.0}
    _refused(capsys, _write(tmp_path, document), tmp_path / "out", "runs[7].metrics.length_cells is missing")


def test_every_field_of_a_run_mistyped_is_refused_or_read_never_a_traceback(
    tmp_path, capsys, document, quick
):
    """The fields of a learner run with physics, one at a time: deleted, null, text, a list."""
    run = document["runs"][0]
    fields = [[key] for key in run] + [
        [key, inner] for key in ("metrics", "gaps", "regret") for inner in run[key]
    ]
    fields += [["physics", "burger", key] for key in run["physics"]["burger"]]
    tried = 0
    for field in fields:
        for value in ("delete", None, "x", []):
            changed = copy.deepcopy(document)
            parent = changed["runs"][0]
            for key in field[:-1]:
                parent = parent[key]
            if value == "delete":
                del parent[field[-1]]
            else:
                parent[field[-1]] = value
            path = _write(tmp_path, changed)
            capsys.readouterr()
            code = main(["report", str(path), "--out", str(tmp_path / "out")])
            err = capsys.readouterr().err.strip().splitlines()
            assert code == 0 or (code == 2 and len(err) == 1), (field, value, err)
            tried += 1
    assert tried == 4 * len(fields) > 200


# -- the format version ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "version, says",
    [
        (2, "is results format 2, newer than the format 1 this iqlsim reads"),
        (99, "is results format 99"),
        (0, "its format_version 0 is not a results format (this iqlsim reads 1)"),
        ("1", "its format_version '1' is not a results format"),
        (True, "its format_version True is not a results format"),
        (None, "its format_version None is not a results format"),
    ],
)
def test_a_format_this_iqlsim_does_not_know_is_refused(tmp_path, capsys, document, version, says):
    document["format_version"] = version
    _refused(capsys, _write(tmp_path, document), tmp_path / "out", says)


def test_a_file_without_a_version_is_read_as_format_1_and_said_so(tmp_path, capsys, quick):
    out = tmp_path / "out"
    assert main(["report", str(PAPER_SLICE), "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    said = [line for line in err if "format_version" in line]
    assert said == [
        f"iqlsim report: {PAPER_SLICE} has no format_version (written before results.json carried one): read "
        f"as format {RESULTS_FORMAT}"
    ], err
    assert json.loads((out / "results.json").read_text())["format_version"] == RESULTS_FORMAT


def test_the_format_is_declared_once_beside_the_run_record():
    import iqlsim.records

    assert iqlsim.records.RESULTS_FORMAT == RESULTS_FORMAT


def test_compare_writes_the_format_version(tmp_path, capsys):
    world = tmp_path / "small.yaml"
    world.write_text("name: small\ngrid: |\n  S...G\n")
    out = tmp_path / "c"
    args = ["compare", "--world", str(world), "--algos", "cql", "--runs", "1", "--protocols", "paper"]
    assert main([*args, "--quiet", "--out", str(out)]) == 0
    text = (out / "results.json").read_text()
    assert (
        text.splitlines()[:3][-1] == f'  "format_version": {RESULTS_FORMAT},'
    )  # before the runs: read first
    capsys.readouterr()
    assert main(["report", str(out / "results.json"), "--out", str(tmp_path / "again")]) == 0
    assert "format_version" not in capsys.readouterr().err


# -- a large file ------------------------------------------------------------------------------------
@pytest.fixture
def no_whole_parse(monkeypatch):
    def parsed_whole(*args, **kwargs):
        raise AssertionError("the whole file was parsed")

    monkeypatch.setattr(iqlsim.commands.report, "load_json", parsed_whole)


def _large(document: dict, copies: int = 400) -> dict:
    runs = document["runs"]
    document["runs"] = [{**run, "seed": run["seed"] + 1000 * i} for i in range(copies) for run in runs]
    return document


def test_a_large_file_of_another_format_is_refused_before_it_is_parsed(
    tmp_path, capsys, document, no_whole_parse
):
    document = _large(document)
    document["format_version"] = 2
    path = _write(tmp_path, document)
    assert path.stat().st_size > 20 * 1024 * 1024
    _refused(capsys, path, tmp_path / "out", "is results format 2")


def test_a_large_file_whose_runs_are_not_records_is_refused_before_it_is_parsed(
    tmp_path, capsys, document, no_whole_parse
):
    document = _large(document)
    for run in document["runs"]:
        del run["total_steps"]  # an older layout: every run lacks it
    path = _write(tmp_path, document)
    _refused(capsys, path, tmp_path / "out", "runs[0].total_steps is missing")


def test_a_version_written_after_the_runs_is_checked_all_the_same(tmp_path, capsys, document):
    document["format_version"] = 2
    text = json.dumps({"runs": document.pop("runs"), **document})  # not compare's (sorted) layout
    _refused(capsys, _write(tmp_path, document, text), tmp_path / "out", "is results format 2")


# -- class 2: report's outputs -----------------------------------------------------------------------
@pytest.mark.parametrize("name", OUTPUTS)
def test_a_link_at_an_output_of_report_is_replaced_and_its_target_kept(tmp_path, document, quick, name):
    out, target = tmp_path / "out", tmp_path / "target"
    out.mkdir()
    target.write_text("the user's file")
    (out / name).symlink_to(target)
    assert main(["report", str(_write(tmp_path, document)), "--out", str(out)]) == 0
    assert target.read_text() == "the user's file"
    assert (out / name).is_file() and not (out / name).is_symlink()


@pytest.mark.parametrize("name", OUTPUTS)
def test_a_fifo_at_an_output_of_report_is_refused_and_nothing_written(
    tmp_path, capsys, document, quick, name
):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / name)
    capsys.readouterr()
    assert main(["report", str(_write(tmp_path, document)), "--out", str(out)]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert errors == [
        f"iqlsim report: error: cannot write {out / name}: is a pipe, not a regular file: refusing to replace it (choose another --out)"
    ], errors
    assert os.listdir(out) == [name]
