"""MovingAI benchmark maps (``.map``) and scenarios (``.scen``) in and out.

A ``.map`` is ``type octile``, ``height H``, ``width W``, ``map`` and then H rows of W
characters, row 0 at the top: y points down. ``.`` and ``G`` are passable, ``S`` (swamp) is
passable too, ``@ O T W`` are blocked. A ``.scen`` line gives a problem as bucket, map, width,
height, start column, start row, goal column, goal row and the optimal octile length, in the
map's own (column, row-from-top) coordinates. A world cell (x, y) is MovingAI (x, H - 1 - y).
:func:`make_scenarios` poses problems on a map and :func:`scenario_text` writes them as a ``.scen``.
"""

from __future__ import annotations

import heapq
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iqlsim.worlds.cspace import RobotSize
from iqlsim.worlds.inputs import InputError, ascii_int, read_text, shown
from iqlsim.worlds.lattice import MOVES, N_ACTIONS, free_regions, legal_moves
from iqlsim.worlds.occupancy import build_world
from iqlsim.worlds.world import DEFAULT_CELL_SIZE_M, MAX_SIDE_CELLS, Problem, World, WorldError, safe_name

PASSABLE, BLOCKED = ".GS", "@OTW"
BUCKET_LENGTH = 4
"""MovingAI files its problems by optimal length in buckets of 4: bucket = floor(length / 4)."""
MAX_FILE_BYTES = {"map": 8 << 20, "scenario": 32 << 20}
"""Largest files read: a 2048x2048 map (refused later, but by its size in cells), and a .scen
of 100 000 problems at up to ~300 bytes a line."""
MAX_SCENARIO_PROBLEMS = 100_000
"""The most problems :func:`make_scenarios` writes: a bound on the work and on the file."""
SEARCH_BUDGET_CELLS = 1_000_000
"""Cells the searches of :func:`choose_scenarios` may settle, one search a start (a few seconds):
more starts make more varied problems, and a 256x256 map costs 65 536 cells a start."""
DIAMETER_SWEEPS = 3
"""Searches from the cell farthest from the last start, so that the map's longest problems,
which random starts rarely reach, are candidates too."""


@dataclass(frozen=True)
class Scenario:
    """One ``.scen`` problem, in MovingAI coordinates (column, row from the top)."""

    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float
    line: int


def _read_text(path: str, what: str) -> str:
    try:
        return read_text(path, what, MAX_FILE_BYTES[what])
    except InputError as exc:
        raise WorldError.single(exc.path, exc.line, exc.col, exc.message, exc.fix) from None


def read_movingai_map(path: str | Path) -> np.ndarray:
    """Obstacles bool [y, x] (y = 0 the bottom row) of a ``.map`` file."""
    path = str(path)
    lines = _read_text(path, "map").replace("\r\n", "\n").split("\n")
    header: dict[str, str] = {}
    index = 0
    for expected in ("type", "height", "width"):
        words = lines[index].split() if index < len(lines) else []
        if len(words) != 2 or words[0] != expected:
            raise WorldError.single(
                path,
                index + 1,
                1,
                f"expected '{expected} ...', found {shown(lines[index] if index < len(lines) else '', 60)}",
                "start the file with 'type octile', 'height H', 'width W', 'map'",
            )
        header[expected] = words[1]
        index += 1
    if header["type"] != "octile":
        raise WorldError.single(
            path,
            1,
            6,
            f"'type {header['type'][:40]}' is not a map this planner reads: MovingAI's format "
            "defines 'type octile' (8-connected, diagonals cost sqrt 2), the moves of its lattice",
            "give a MovingAI benchmark map, which are all 'type octile'",
        )
    sizes = {}
    for offset, key in ((1, "height"), (2, "width")):
        text = header[key]
        value = ascii_int(text, max_digits=6)  # int() also reads '٨' as 8 and raises on '²'
        if value is None or not 0 < value <= 100_000:
            raise WorldError.single(
                path,
                offset + 1,
                len(key) + 2,
                f"'{key}' must be a positive integer (1 to 100000, ASCII digits), got {shown(text, 40)}",
                f"write '{key} N'",
            )
        sizes[key] = value
    if index >= len(lines) or lines[index].strip() != "map":
        raise WorldError.single(
            path, index + 1, 1, "expected the line 'map' before the rows", "add a line 'map'"
        )
    height, width = sizes["height"], sizes["width"]
    if width > MAX_SIDE_CELLS or height > MAX_SIDE_CELLS:
        raise WorldError.single(
            path,
            2,
            1,
            f"the map is {width}x{height}, more than the {MAX_SIDE_CELLS} cells a side a world may have",
            "crop the map, or pick a smaller benchmark map",
        )
    rows = lines[index + 1 :]
    while rows and rows[-1].strip() == "":
        rows.pop()
    first_row_line = index + 2
    problems: list[Problem] = []
    if len(rows) != height:
        problems.append(
            Problem(
                first_row_line + min(len(rows), height),
                1,
                f"the header says {height} rows, the file has {len(rows)}",
                "make 'height' match the rows",
            )
        )
    obstacles = np.zeros((height, width), dtype=bool)
    for r, row in enumerate(rows[:height]):
        row = row.rstrip("\r")
        line = first_row_line + r
        if len(row) != width:
            problems.append(
                Problem(
                    line,
                    1,
                    f"row {r} has {len(row)} cells, the header says width {width}",
                    "make every row 'width' characters",
                )
            )
            continue
        for c, char in enumerate(row):
            if char in BLOCKED:
                obstacles[height - 1 - r, c] = True
            elif char not in PASSABLE:
                problems.append(
                    Problem(
                        line,
                        c + 1,
                        f"unknown map character {char!r}",
                        "use . G S (passable) or @ O T W (blocked)",
                    )
                )
        if len(problems) > 50:
            break  # a binary file would list every byte; fifty are enough to see what is wrong
    if problems:
        raise WorldError(path, problems)
    return obstacles


def scenario_count(path: str | Path) -> int:
    """How many problems a ``.scen`` file holds (its problem lines after 'version')."""
    lines = _read_text(str(path), "scenario").splitlines()
    if not lines or not lines[0].startswith("version"):
        raise WorldError.single(
            str(path),
            1,
            1,
            "a .scen file starts with 'version 1'",
            "check that this is a MovingAI scenario file",
        )
    return sum(1 for line in lines[1:] if line.strip())


def read_scenario(path: str | Path, index: int) -> Scenario:
    """Problem ``index`` (0-based, counting problem lines after 'version') of a ``.scen`` file."""
    path = str(path)
    lines = _read_text(path, "scenario").splitlines()
    if not lines or not lines[0].startswith("version"):
        raise WorldError.single(
            path, 1, 1, "a .scen file starts with 'version 1'", "check that this is a MovingAI scenario file"
        )
    problems = [(number, line) for number, line in enumerate(lines[1:], start=2) if line.strip()]
    if not 0 <= index < len(problems):
        raise WorldError.single(
            path,
            None,
            None,
            f"--index {index} is out of range, the file has {len(problems)} problems",
            f"use --index 0 to {len(problems) - 1}"
            if problems
            else "use a scenario file with problems in it",
        )
    number, line = problems[index]
    # Map names may contain spaces; the fields are tab-separated, so split on tabs when present.
    fields = line.split("\t") if "\t" in line else line.split()
    if len(fields) != 9:
        raise WorldError.single(
            path,
            number,
            1,
            f"expected 9 fields, found {len(fields)}",
            "write bucket, map, width, height, sx, sy, gx, gy, length",
        )
    numbers = [ascii_int(v.strip(), max_digits=6) for v in fields[2:8]]
    length_text = fields[8].strip()
    if None in numbers or not re.fullmatch(r"[0-9]{1,9}(\.[0-9]{1,20})?", length_text):
        raise WorldError.single(
            path,
            number,
            1,
            "the sizes and coordinates must be whole numbers and the length a decimal, in ASCII digits",
            "check the line",
        )
    width, height, sx, sy, gx, gy = numbers
    length = float(length_text)
    return Scenario(fields[1], width, height, (sx, sy), (gx, gy), length, number)


def to_world_cell(point: tuple[int, int], height: int) -> tuple[int, int]:
    """MovingAI (column, row from the top) to world (x, y up)."""
    return (point[0], height - 1 - point[1])


def from_world_cell(cell: tuple[int, int], height: int) -> tuple[int, int]:
    """World (x, y up) to MovingAI (column, row from the top); the flip is its own inverse."""
    return to_world_cell(cell, height)


def import_movingai(
    path: str | Path,
    scen_path: str | Path | None = None,
    index: int = 0,
    start: tuple[int, int] | None = None,
    goal: tuple[int, int] | None = None,
    cell_size_m: float = DEFAULT_CELL_SIZE_M,
    name: str | None = None,
    robot: RobotSize | None = None,
    made_for_robot: bool = True,
) -> tuple[World, list[str]]:
    """A world from a ``.map``; start and goal from a ``.scen`` problem or in map coordinates.
    With a ``robot``, picked endpoints are cells it fits (:func:`worlds.occupancy.build_world`);
    a world ``made_for_robot`` records it (``metadata.imported_for``) and holds given ones to it."""
    path = str(path)
    obstacles = read_movingai_map(path)
    height, width = obstacles.shape
    metadata: dict = {"source": path, "format": "movingai"}
    if robot is not None and made_for_robot:
        metadata["imported_for"] = robot.name
    given = {}
    if scen_path is not None:
        scenario = read_scenario(scen_path, index)
        if (scenario.width, scenario.height) != (width, height):
            raise WorldError.single(
                str(scen_path),
                scenario.line,
                1,
                f"the problem is for a {scenario.width}x{scenario.height} map, {Path(path).name} is {width}x{height}",
                "use the scenario file made for this map",
            )
        start, goal = scenario.start, scenario.goal
        given = {
            key: f"{scen_path}:{scenario.line}: the {key} {list(point)} (column, row)"
            for key, point in (("start", start), ("goal", goal))
        }
        metadata.update(scen=str(scen_path), scen_index=index, scen_optimal_length=scenario.optimal_length)
    else:
        given = {
            key: f"--{key} {point[0]},{point[1]} (column, row)"
            for key, point in (("start", start), ("goal", goal))
            if point is not None
        }
    world, notes = build_world(
        path,
        obstacles,
        None if start is None else to_world_cell(start, height),
        None if goal is None else to_world_cell(goal, height),
        given,
        robot=robot,
        robot_strict=made_for_robot,
        name=name or safe_name(Path(path).stem),
        description=f"MovingAI map {Path(path).name} ({width}x{height})",
        cell_size_m=float(cell_size_m),
        metadata=metadata,
    )
    return world, notes


def octile_length(obstacles: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Shortest 8-connected length (diagonal sqrt 2, no corner cutting), as ``.scen`` gives it."""
    height, width = obstacles.shape
    legal = legal_moves(obstacles)
    best = np.full(obstacles.shape, np.inf)
    best[start[1], start[0]] = 0.0
    queue = [(0.0, start)]
    while queue:
        cost, (x, y) = heapq.heappop(queue)
        if (x, y) == goal:
            return cost
        if cost > best[y, x]:
            continue
        for action, (dx, dy) in enumerate(MOVES):
            if legal[action, y, x]:
                step = math.sqrt(2.0) if dx and dy else 1.0
                if cost + step < best[y + dy, x + dx]:
                    best[y + dy, x + dx] = cost + step
                    heapq.heappush(queue, (cost + step, (x + dx, y + dy)))
    return math.inf


def scenario_bucket(length: float) -> int:
    """MovingAI's bucket of a problem: its optimal length in steps of 4 (Sturtevant 2012,
    "Benchmarks for Grid-Based Pathfinding"; every ``.scen`` on movingai.com follows it)."""
    return math.floor(length / BUCKET_LENGTH)


def _octile_graph(obstacles: np.ndarray) -> list[list[tuple[int, float]]]:
    """For each cell ``y * width + x``, its legal moves as (target cell, move length)."""
    height, width = obstacles.shape
    legal = legal_moves(obstacles).reshape(N_ACTIONS, -1)
    graph: list[list[tuple[int, float]]] = [[] for _ in range(height * width)]
    for action, (dx, dy) in enumerate(MOVES):
        step = math.sqrt(2.0) if dx and dy else 1.0
        offset = dx + dy * width
        for cell in np.flatnonzero(legal[action]).tolist():
            graph[cell].append((cell + offset, step))
    return graph


def _octile_search(graph: list[list[tuple[int, float]]], origin: int) -> np.ndarray:
    """Dijkstra from ``origin`` over every cell: flat lengths, inf where unreachable."""
    best = [math.inf] * len(graph)
    best[origin] = 0.0
    queue = [(0.0, origin)]
    while queue:
        cost, cell = heapq.heappop(queue)
        if cost > best[cell]:
            continue
        for target, step in graph[cell]:
            if cost + step < best[target]:
                best[target] = cost + step
                heapq.heappush(queue, (cost + step, target))
    return np.array(best)


def octile_distances(obstacles: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """The :func:`octile_length` from ``start`` to every cell, float [y, x], inf where unreachable:
    one search for all goals, where ``octile_length`` stops at its one goal."""
    height, width = obstacles.shape
    return _octile_search(_octile_graph(obstacles), start[1] * width + start[0]).reshape(height, width)


def _spread(total: int, capacity: np.ndarray) -> np.ndarray:
    """``total`` shared evenly over bins (``total // bins`` each, the rest to bins spaced evenly
    from the first to the last), no bin over its ``capacity``: a full bin's surplus is shared
    over the others the same way. Needs ``capacity.sum() >= total``."""
    quota = np.zeros(len(capacity), dtype=np.int64)
    while (left := total - int(quota.sum())) > 0:
        open_bins = np.flatnonzero(quota < capacity)
        share = np.full(len(open_bins), left // len(open_bins))
        extra = left % len(open_bins)
        if extra == 1:
            share[len(open_bins) // 2] += 1  # one problem: a middle length, not the shortest
        elif extra:
            share[np.arange(extra) * (len(open_bins) - 1) // (extra - 1)] += 1
        quota[open_bins] = np.minimum(quota[open_bins] + share, capacity[open_bins])
    return quota


def _occurrence(values: np.ndarray) -> np.ndarray:
    """For each entry, how many equal values come before it (0 for the first of each value)."""
    order = np.argsort(values, kind="stable")
    ranked = values[order]
    first = np.r_[0, np.flatnonzero(np.diff(ranked)) + 1]
    occurrence = np.empty(len(values), dtype=np.int64)
    occurrence[order] = np.arange(len(values)) - np.repeat(first, np.diff(np.r_[first, len(values)]))
    return occurrence


def choose_scenarios(
    path: str, obstacles: np.ndarray, count: int, rng: np.random.Generator
) -> list[tuple[tuple[int, int], tuple[int, int], float]]:
    """``count`` distinct problems (start, goal, optimal length; world cells) spread evenly over
    the map's buckets of length, sorted by bucket.

    Random pairs are mostly of middle length (few pairs are very short or very long), so a set
    drawn uniformly would hardly test short or long paths; spreading the set evenly over the
    buckets, shortest to longest, exercises every length the map has. Candidates are the
    pairs from one search per start: random starts (one per problem, within
    :data:`SEARCH_BUDGET_CELLS`), and first a few sweeps to the farthest cell, so that the
    longest buckets are found. Within a bucket the problems are drawn at random, each start
    used as rarely as possible. A problem and its reverse count as one.
    """
    height, width = obstacles.shape
    _, labels = free_regions(obstacles)
    region = labels.reshape(-1)
    sizes = np.bincount(region)
    sizes[0] = 0  # label 0 is the obstacles
    exist = sum(size * (size - 1) // 2 for size in sizes.tolist())
    if exist == 0:
        raise WorldError.single(
            path,
            None,
            None,
            "no two free cells of the map are connected, so it has no problem to pose",
            "use a map with at least 2 connected free cells",
        )
    if count > exist:
        raise WorldError.single(
            path,
            None,
            None,
            f"the map has only {exist} distinct problems (pairs of connected free cells), "
            f"--count {count} asks for more",
            f"use --count {exist} or less",
        )
    cells = np.flatnonzero(sizes[region] >= 2)
    order = rng.permutation(cells).tolist()
    wanted_starts = min(len(cells), max(2, min(count, SEARCH_BUDGET_CELLS // len(cells))))
    graph = _octile_graph(obstacles)
    searched = np.zeros(height * width, dtype=bool)
    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    lengths: list[np.ndarray] = []

    def search(start: int) -> np.ndarray:
        distance = _octile_search(graph, start)
        searched[start] = True
        # A goal that was a start already has this pair, reversed: a problem counts once.
        reached = np.flatnonzero(np.isfinite(distance) & ~searched)
        starts.append(np.full(len(reached), start))
        goals.append(reached)
        lengths.append(distance[reached])
        return distance

    largest = int(np.argmax(sizes))
    distance = search(next(cell for cell in order if region[cell] == largest))
    for _ in range(DIAMETER_SWEEPS):
        farthest = int(np.argmax(np.where(np.isfinite(distance), distance, -1.0)))
        if searched[farthest]:
            break
        distance = search(farthest)
    for cell in order:
        if len(starts) >= wanted_starts and sum(len(g) for g in goals) >= count:
            break
        if not searched[cell]:
            search(cell)
    start_of, goal_of, length_of = (np.concatenate(parts) for parts in (starts, goals, lengths))

    bucket_of = np.floor(length_of / BUCKET_LENGTH).astype(np.int64)
    buckets, capacity = np.unique(bucket_of, return_counts=True)
    quota = _spread(count, capacity)
    uses = np.zeros(height * width, dtype=np.int64)
    chosen = []
    # Longest buckets first: fewest starts reach them, so they pick their starts before the others.
    for bucket, wanted in reversed(list(zip(buckets.tolist(), quota.tolist()))):
        members = np.flatnonzero(bucket_of == bucket)
        members = members[rng.permutation(len(members))]
        # Round robin over starts in random order, the least used ones first.
        spread = uses[start_of[members]] + _occurrence(start_of[members])
        picked = members[np.argsort(spread, kind="stable")[:wanted]]
        np.add.at(uses, start_of[picked], 1)
        chosen.extend(picked.tolist())
    problems = [
        (
            (int(start_of[i]) % width, int(start_of[i]) // width),
            (int(goal_of[i]) % width, int(goal_of[i]) // width),
            float(length_of[i]),
        )
        for i in chosen
    ]
    return sorted(problems, key=lambda problem: (scenario_bucket(problem[2]), problem[2], problem[:2]))


def make_scenarios(path: str | Path, count: int, rng: np.random.Generator) -> list[Scenario]:
    """``count`` problems on the ``.map`` at ``path`` (:func:`choose_scenarios`), as the lines of
    a ``.scen`` naming the map by its file name."""
    path = str(path)
    if not 1 <= count <= MAX_SCENARIO_PROBLEMS:
        raise ValueError(f"count must be 1 to {MAX_SCENARIO_PROBLEMS}, got {count}")
    map_name = Path(path).name
    if "\t" in map_name or "\n" in map_name:
        raise WorldError.single(
            path,
            None,
            None,
            "a .scen line cannot name a map whose file name holds a tab or a line break",
            "rename the map",
        )
    obstacles = read_movingai_map(path)
    height, width = obstacles.shape
    return [
        Scenario(
            map_name,
            width,
            height,
            from_world_cell(start, height),
            from_world_cell(goal, height),
            length,
            line,
        )
        for line, (start, goal, length) in enumerate(choose_scenarios(path, obstacles, count, rng), start=2)
    ]


def scenario_text(scenarios: list[Scenario]) -> str:
    """A ``.scen`` file: 'version 1', then one tab-separated line a problem, length to 8 decimals."""
    return "version 1\n" + "".join(
        f"{scenario_bucket(s.optimal_length)}\t{s.map_name}\t{s.width}\t{s.height}\t"
        f"{s.start[0]}\t{s.start[1]}\t{s.goal[0]}\t{s.goal[1]}\t{s.optimal_length:.8f}\n"
        for s in scenarios
    )


def export_movingai(world: World, stem: str | None = None) -> dict[str, bytes]:
    """``{stem}.map`` and ``{stem}.map.scen`` (one problem: the world's start and goal)."""
    stem = stem or world.name
    height, width = world.obstacles.shape
    rows = ["".join("@" if blocked else "." for blocked in row) for row in world.obstacles[::-1]]
    map_text = f"type octile\nheight {height}\nwidth {width}\nmap\n" + "".join(row + "\n" for row in rows)
    (sx, sy), (gx, gy) = from_world_cell(world.start, height), from_world_cell(world.goal, height)
    length = octile_length(world.obstacles, world.start, world.goal)
    scen_text = scenario_text([Scenario(f"{stem}.map", width, height, (sx, sy), (gx, gy), length, 2)])
    return {f"{stem}.map": map_text.encode("ascii"), f"{stem}.map.scen": scen_text.encode("utf-8")}
