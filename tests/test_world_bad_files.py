"""Every malformed world file gives its specific message, at its place, with exit code 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from iqlsim.cli import main
from iqlsim.worlds.world import WorldError, load_world

BAD = Path(__file__).parent / "fixtures" / "bad_worlds"

# file, "LINE:COL" of the first problem (None: the file as a whole), what the message must say.
CASES = [
    ("yaml_unclosed_bracket.yaml", "3:5", "YAML syntax error: expected ',' or ']'"),
    ("yaml_bad_indent.yaml", "2:12", "YAML syntax error: mapping values are not allowed here"),
    ("yaml_control_char.yaml", "1:10", "the character '\\x07' is not allowed in YAML"),
    ("not_utf8.yaml", "1:10", "not UTF-8 text: byte 0xe9 cannot be decoded"),
    ("not_a_mapping.yaml", "1:1", "a world file must be a YAML mapping"),
    ("scalar_document.yaml", "1:1", "a world file must be a YAML mapping"),
    ("empty_file.yaml", "1:1", "a world file must be a YAML mapping"),
    ("comments_only.yaml", "1:1", "a world file must be a YAML mapping"),
    ("unknown_key.yaml", "3:1", "unknown key 'size'"),
    ("duplicate_key.yaml", "3:1", "duplicate key 'name'"),
    ("merge_key.yaml", "3:1", "unknown key '<<'"),
    ("merge_key_only_grid.yaml", "3:1", "unknown key '<<'"),
    ("name_not_string.yaml", "1:7", "'name' must be a string, got list"),
    ("description_number.yaml", "2:14", "'description' must be a string, got int"),
    ("cell_size_word.yaml", "2:12", "'cell_size' must be a number, got 'big'"),
    ("cell_size_bool.yaml", "2:12", "'cell_size' must be a number, got True"),
    ("cell_size_zero.yaml", "2:12", "'cell_size' must be positive and finite, got 0"),
    ("cell_size_negative.yaml", "2:12", "'cell_size' must be positive and finite, got -0.5"),
    ("cell_size_infinite.yaml", "2:12", "'cell_size' must be positive and finite, got inf"),
    ("metadata_list.yaml", "3:11", "'metadata' must be a mapping"),
    ("missing_grid.yaml", None, "missing 'grid'"),
    ("grid_number.yaml", "3:7", "'grid' must be text, got int"),
    ("grid_empty_block.yaml", "3:7", "the grid is empty"),
    ("grid_empty_list.yaml", "3:7", "the grid is empty"),
    ("grid_list_non_string.yaml", "5:5", "grid rows must be strings, got 1234"),
    ("grid_first_row_empty.yaml", "3", "the first grid row is empty"),
    ("ragged_rows.yaml", "5:3", "grid row 2 has 4 cells, the first row has 5"),
    ("unknown_character.yaml", "5:6", "unknown grid character 'x'"),
    ("lowercase_goal.yaml", "7:6", "unknown grid character 'g'"),
    ("tab_in_grid.yaml", "5:6", "unknown grid character '\\t'"),
    ("missing_start.yaml", "3:7", "no start"),
    ("missing_goal.yaml", "3:7", "no goal"),
    ("duplicate_start.yaml", "6:6", "more than one 'S' in the grid"),
    ("duplicate_goal.yaml", "7:6", "more than one 'G' in the grid"),
    ("start_key_and_mark.yaml", "3:8", "the start is given both by 'start:' and by 'S' in the grid"),
    ("start_not_a_list.yaml", "3:8", "'start' must be a list of two integers [x, y], got '1, 2'"),
    ("start_three_numbers.yaml", "3:8", "'start' must be a list of two integers [x, y], got [1, 2, 3]"),
    ("start_fraction.yaml", "3:8", "'start' must be a list of two integers [x, y], got [1.5, 2]"),
    ("start_off_grid.yaml", "3:8", "'start' [5, 0] is off the 5x4 grid"),
    ("goal_negative.yaml", "3:7", "'goal' [-1, 3] is off the 5x4 grid"),
    ("start_on_obstacle.yaml", "3:8", "the start [2, 1] is on an obstacle"),
    ("start_is_goal.yaml", "4:7", "the start and the goal are the same cell"),
    ("unreachable_goal.yaml", "6:6", "the goal [3, 1] cannot be reached from the start [1, 2]"),
    ("unreachable_corner_cut.yaml", "4:7", "the goal [4, 3] cannot be reached from the start [1, 0]"),
    ("huge_width.yaml", "3:7", "the grid is 300x2, larger than 256 cells a side"),
    ("huge_height.yaml", "3:7", "the grid is 2x257, larger than 256 cells a side"),
]


def test_every_fixture_has_an_expectation():
    assert sorted(path.name for path in BAD.glob("*.yaml")) == sorted(name for name, _, _ in CASES)
    assert len(CASES) >= 30


@pytest.mark.parametrize(("name", "where", "fragment"), CASES, ids=[case[0] for case in CASES])
def test_validate_reports_the_problem_and_exits_2(name, where, fragment, capsys):
    path = str(BAD / name)
    assert main(["world", "validate", path]) == 2
    lines = capsys.readouterr().out.splitlines()
    prefix = f"{path}:{where}: " if where else f"{path}: "
    first = lines[0]
    assert first.startswith(prefix + fragment), first
    # The fix follows in parentheses, and nothing is printed as "ok".
    assert first.endswith(")") and " (" in first
    assert not any(line.endswith(": ok") for line in lines)


@pytest.mark.parametrize(("name", "where", "fragment"), CASES, ids=[case[0] for case in CASES])
def test_loader_raises_world_error_with_the_same_first_problem(name, where, fragment):
    with pytest.raises(WorldError) as caught:
        load_world(BAD / name)
    problem = caught.value.problems[0]
    place = (
        None
        if problem.line is None
        else ":".join(str(v) for v in (problem.line, problem.col) if v is not None)
    )
    assert (place, fragment in problem.message) == (where, True)


def test_a_file_lists_every_problem_not_just_the_first(tmp_path, capsys):
    world_file = tmp_path / "many.yaml"
    world_file.write_text("name: [1]\ncell_size: -1\nsize: 3\ngrid: |\n  .S..\n  ..x\n  ..G.\n")
    assert main(["world", "validate", str(world_file)]) == 2
    lines = capsys.readouterr().out.splitlines()
    messages = [line.split(": ", 1)[1] for line in lines]
    assert len(lines) == 4
    assert messages[0].startswith("unknown key 'size'")
    assert any(m.startswith("'name' must be a string") for m in messages)
    assert any(m.startswith("'cell_size' must be positive") for m in messages)
    assert any(m.startswith("grid row 2 has 3 cells") for m in messages)


def test_validate_mixes_good_and_bad_files_and_still_exits_2(capsys):
    good = Path(__file__).parents[1] / "worlds" / "two_walls.yaml"
    bad = BAD / "ragged_rows.yaml"
    assert main(["world", "validate", str(good), str(bad)]) == 2
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{good}: ok"
    assert out[1].startswith(f"{bad}:5:3: grid row 2")


def test_all_good_files_exit_0(capsys):
    worlds_dir = Path(__file__).parents[1] / "worlds"
    files = sorted(str(p) for p in worlds_dir.glob("*.yaml"))
    assert main(["world", "validate", *files]) == 0
    assert capsys.readouterr().out.splitlines() == [f"{f}: ok" for f in files]


@pytest.mark.parametrize("name", ["yaml_control_char.yaml", "not_utf8.yaml", "huge_width.yaml"])
def test_no_traceback_from_the_real_command(name):
    result = subprocess.run(
        [sys.executable, "-m", "iqlsim.cli", "world", "validate", str(BAD / name)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stdout + result.stderr
    assert result.stdout.startswith(str(BAD / name) + ":")
