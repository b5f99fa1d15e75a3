"""``iqlsim world scenarios``: MovingAI ``.scen`` files with MovingAI's lengths and buckets."""

from __future__ import annotations

import itertools
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from iqlsim.cli import main
from iqlsim.worlds.movingai import (
    choose_scenarios,
    octile_distances,
    octile_length,
    read_movingai_map,
    read_scenario,
    scenario_bucket,
    to_world_cell,
)
from iqlsim.worlds.world import load_world

MOVINGAI = Path(__file__).parent / "fixtures" / "maps" / "movingai"
ARENA = MOVINGAI / "arena.map"
ARENA_SCEN = MOVINGAI / "arena.map.scen"
# A Dijkstra from every one of arena.map's 2054 free cells finds its longest problem 65.57 long
# (bucket 16); 59 of its 2.1 million problems are in that bucket.
ARENA_LONGEST_BUCKET = 16


def _scenarios(tmp_path: Path, map_file: Path, *args: str, out_name: str = "out.scen"):
    out = tmp_path / out_name
    code = main(["world", "scenarios", str(map_file), *args, "--out", str(out)])
    return code, out


def _lines(scen: Path) -> list[list[str]]:
    text = scen.read_text(encoding="utf-8")
    assert text.startswith("version 1\n") and text.endswith("\n")
    return [line.split("\t") for line in text.splitlines()[1:]]


def _write_map(tmp_path: Path, *rows: str, name: str = "tiny.map") -> Path:
    path = tmp_path / name
    path.write_text(f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n" + "\n".join(rows) + "\n")
    return path


@pytest.fixture(scope="module")
def arena_50(tmp_path_factory) -> Path:
    code, out = _scenarios(tmp_path_factory.mktemp("arena"), ARENA, "--count", "50", "--seed", "0")
    assert code == 0
    return out


def test_every_problem_reads_back_with_octile_length_and_bucket(arena_50):
    obstacles = read_movingai_map(ARENA)
    lines = _lines(arena_50)
    assert len(lines) == 50
    for index, fields in enumerate(lines):
        scenario = read_scenario(arena_50, index)
        assert (scenario.map_name, scenario.width, scenario.height) == ("arena.map", 49, 49)
        start, goal = to_world_cell(scenario.start, 49), to_world_cell(scenario.goal, 49)
        assert start != goal
        assert not obstacles[start[1], start[0]] and not obstacles[goal[1], goal[0]]
        assert scenario.optimal_length == pytest.approx(octile_length(obstacles, start, goal), abs=1e-8)
        assert fields[8] == f"{scenario.optimal_length:.8f}"
        assert int(fields[0]) == math.floor(scenario.optimal_length / 4)


def test_problems_are_sorted_by_bucket_and_spread_evenly_over_every_bucket(arena_50):
    buckets = [int(fields[0]) for fields in _lines(arena_50)]
    assert buckets == sorted(buckets)
    histogram = Counter(buckets)
    # 50 problems over buckets 0..16: 2 or 3 a bucket, none missing, the longest found too.
    assert sorted(histogram) == list(range(ARENA_LONGEST_BUCKET + 1))
    assert set(histogram.values()) == {2, 3}


@pytest.mark.parametrize("count", [1, 2, 5, 17, 120])
def test_the_count_is_honoured_with_distinct_problems(count, tmp_path, capsys):
    code, out = _scenarios(tmp_path, ARENA, "--count", str(count))
    assert code == 0
    lines = _lines(out)
    assert len(lines) == count
    assert len({frozenset([tuple(f[4:6]), tuple(f[6:8])]) for f in lines}) == count  # reversed = same
    buckets = [int(f[0]) for f in lines]
    if count >= 2:  # a handful of problems still span the lengths: the shortest and the longest
        assert (buckets[0], buckets[-1]) == (0, ARENA_LONGEST_BUCKET)
    assert f"wrote {out}: {count} problems on arena.map (49x49)" in capsys.readouterr().out


def test_same_seed_same_bytes_other_seed_other_problems(tmp_path, capsys):
    args = [ARENA, "--count", "40", "--seed", "7"]
    assert _scenarios(tmp_path, *args, out_name="a.scen")[0] == 0
    assert _scenarios(tmp_path, *args, out_name="b.scen")[0] == 0
    assert _scenarios(tmp_path, ARENA, "--count", "40", "--seed", "8", out_name="c.scen")[0] == 0
    assert (tmp_path / "a.scen").read_bytes() == (tmp_path / "b.scen").read_bytes()
    problems = [{tuple(f[4:8]) for f in _lines(tmp_path / name)} for name in ("a.scen", "c.scen")]
    assert problems[0] != problems[1]


def _reference_lengths(obstacles: np.ndarray) -> dict[frozenset, float]:
    """Every connected pair's length by Floyd-Warshall, with the moves written out afresh."""
    height, width = obstacles.shape
    free = [(x, y) for y in range(height) for x in range(width) if not obstacles[y, x]]
    index = {cell: i for i, cell in enumerate(free)}
    dist = np.full((len(free), len(free)), np.inf)
    np.fill_diagonal(dist, 0.0)
    for (x, y), i in index.items():
        for dx, dy in itertools.product((-1, 0, 1), repeat=2):
            target = (x + dx, y + dy)
            if target == (x, y) or target not in index:
                continue
            if dx and dy and ((x + dx, y) not in index or (x, y + dy) not in index):
                continue  # no cutting a corner
            dist[i, index[target]] = math.sqrt(2.0) if dx and dy else 1.0
    for k in range(len(free)):
        dist = np.minimum(dist, dist[:, [k]] + dist[[k], :])
    return {
        frozenset([free[i], free[j]]): dist[i, j]
        for i, j in itertools.combinations(range(len(free)), 2)
        if np.isfinite(dist[i, j])
    }


SMALL_MAPS = {
    # A diagonal gap (no corner cutting: the two halves are apart) and a pocket behind a corner.
    "corner": ("..@...", ".@@.@.", "@...@.", "..@...", "......"),
    "two_rooms": ("...@...", "...@...", ".......", "...@...", "@@@@...", "......."),
    "split": ("..@..", ".@...", "@....", "..@@@", "...@."),
}


@pytest.mark.parametrize("name", sorted(SMALL_MAPS))
def test_asking_for_every_problem_gives_each_pair_once_with_its_reference_length(name, tmp_path, capsys):
    map_file = _write_map(tmp_path, *SMALL_MAPS[name])
    obstacles = read_movingai_map(map_file)
    reference = _reference_lengths(obstacles)
    code, out = _scenarios(tmp_path, map_file, "--count", str(len(reference)))
    assert code == 0
    written = {}
    for fields in _lines(out):
        start = to_world_cell((int(fields[4]), int(fields[5])), obstacles.shape[0])
        goal = to_world_cell((int(fields[6]), int(fields[7])), obstacles.shape[0])
        written[frozenset([start, goal])] = float(fields[8])
        assert int(fields[0]) == scenario_bucket(float(fields[8]))
    assert written.keys() == reference.keys()
    for pair, length in reference.items():
        assert written[pair] == pytest.approx(length, abs=1e-8)
    # One more than exist is refused, naming the map and the most it can have.
    code, more = _scenarios(tmp_path, map_file, "--count", str(len(reference) + 1), out_name="more.scen")
    assert code == 2 and not more.exists()
    assert f"the map has only {len(reference)} distinct problems" in capsys.readouterr().err


def test_octile_distances_is_octile_length_to_every_cell():
    obstacles = read_movingai_map(MOVINGAI / "room-32-32-4.map")
    start = tuple(int(v) for v in np.argwhere(~obstacles)[0][::-1])
    distances = octile_distances(obstacles, start)
    rng = np.random.default_rng(3)
    for y, x in rng.permutation(np.argwhere(np.ones(obstacles.shape, dtype=bool)))[:40]:
        assert distances[y, x] == pytest.approx(octile_length(obstacles, start, (int(x), int(y))), abs=1e-9)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_the_shipped_arena_scenarios_have_our_optimal_lengths(index):
    obstacles = read_movingai_map(ARENA)
    scenario = read_scenario(ARENA_SCEN, index)
    start, goal = to_world_cell(scenario.start, 49), to_world_cell(scenario.goal, 49)
    assert octile_distances(obstacles, start)[goal[1], goal[0]] == pytest.approx(
        scenario.optimal_length, abs=1e-6
    )
    assert octile_length(obstacles, start, goal) == pytest.approx(scenario.optimal_length, abs=1e-6)


def test_the_shipped_arena_scenarios_have_movingai_buckets():
    lines = [line.split("\t") for line in ARENA_SCEN.read_text().splitlines()[1:]]
    assert [int(f[0]) for f in lines] == [scenario_bucket(float(f[8])) for f in lines]


def test_a_generated_problem_imports_as_a_world(arena_50, tmp_path, capsys):
    for index in (0, 25, 49):
        out = tmp_path / f"world{index}.yaml"
        problem = ["--scen", str(arena_50), "--index", str(index)]
        code = main(["world", "import", str(ARENA), *problem, "--out", str(out)])
        assert code == 0, capsys.readouterr().err
        scenario = read_scenario(arena_50, index)
        world = load_world(out)
        assert world.start == to_world_cell(scenario.start, 49)
        assert world.goal == to_world_cell(scenario.goal, 49)
        assert world.metadata["scen_optimal_length"] == scenario.optimal_length


def test_choice_is_a_function_of_the_generator_alone():
    obstacles = read_movingai_map(MOVINGAI / "maze-32-32-2.map")
    first = choose_scenarios("maze", obstacles, 30, np.random.default_rng(11))
    again = choose_scenarios("maze", obstacles, 30, np.random.default_rng(11))
    assert first == again


@pytest.mark.parametrize(
    ("make_map", "args", "message"),
    [
        (lambda tmp: tmp / "missing.map", [], "missing.map: no such map file (check the path)"),
        (
            lambda tmp: _write_map(tmp, "@@@", "@.@", "@@@"),
            [],
            "tiny.map: no two free cells of the map are connected",
        ),
        (lambda tmp: _write_map(tmp, ".@", "@."), [], "use a map with at least 2 connected free cells"),
        (
            lambda tmp: _write_map(tmp, "...", "@@@"),
            ["--count", "4"],
            "tiny.map: the map has only 3 distinct problems (pairs of connected free cells), "
            "--count 4 asks for more (use --count 3 or less)",
        ),
        (lambda tmp: _write_map(tmp, "..", ".x"), [], "tiny.map:6:2: unknown map character 'x'"),
        (
            lambda tmp: _write_map(tmp, "...", name="a\tb.map"),
            [],
            "a .scen line cannot name a map whose file name holds a tab or a line break (rename the map)",
        ),
        (lambda tmp: ARENA, ["--count", "0"], "argument --count: expected a number of problems from 1"),
        (lambda tmp: ARENA, ["--count", "100001"], "from 1 to 100000, got '100001'"),
        (lambda tmp: ARENA, ["--count", "ten"], "got 'ten'"),
        (lambda tmp: ARENA, ["--seed", "-1"], "argument --seed"),
        (
            lambda tmp: Path(__file__).parents[1] / "worlds" / "two_walls.yaml",
            [],
            "two_walls.yaml: scenarios are posed on a MovingAI .map file",
        ),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(make_map, args, message, tmp_path, capsys):
    inputs = tmp_path / "in"
    inputs.mkdir()
    map_file = make_map(inputs)
    out = tmp_path / "out" / "problems.scen"
    code = main(["world", "scenarios", str(map_file), *args, "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2
    assert message in captured.err
    assert len(captured.err.splitlines()) == 1 and "Traceback" not in captured.err
    assert captured.err.startswith("iqlsim world scenarios: error: ")
    assert captured.out == ""
    assert not (tmp_path / "out").exists()


def test_an_output_that_is_a_folder_is_refused_and_a_file_is_replaced_whole(tmp_path, capsys):
    folder = tmp_path / "taken.scen"
    folder.mkdir()
    code = main(["world", "scenarios", str(ARENA), "--count", "3", "--out", str(folder)])
    captured = capsys.readouterr()
    assert code == 2 and len(captured.err.splitlines()) == 1
    assert f"cannot write {folder}: is a folder" in captured.err
    assert list(folder.iterdir()) == []
    out = tmp_path / "problems.scen"
    out.write_text("old\n")
    assert _scenarios(tmp_path, ARENA, "--count", "3", out_name="problems.scen")[0] == 0
    assert len(_lines(out)) == 3
    assert sorted(path.name for path in tmp_path.iterdir()) == ["problems.scen", "taken.scen"]  # no temp file
