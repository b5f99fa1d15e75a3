"""World files: a human-authored YAML grid becomes a validated :class:`World`.

The loader collects every problem it can find rather than stopping at the first, so that
``iqlsim world validate`` can list them all; :class:`WorldError` carries that list and its
``str`` is the first problem as one ``FILE:LINE:COL: what (fix)`` line.
"""

from __future__ import annotations

import math
import re
import shlex
import stat
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from iqlsim.worlds.dynamics import DYNAMIC_KEYS, NO_DYNAMICS, Dynamics, parse_dynamics
from iqlsim.worlds.inputs import InputError, load_yaml, read_text, shown
from iqlsim.worlds.lattice import reachable
from iqlsim.worlds.limits import CELL_SIZE_RANGE_M, DEFAULT_CELL_SIZE_M, MAX_SIDE_CELLS

OBSTACLE, FREE, START, GOAL = "#", ".", "S", "G"
GRID_CHARS = OBSTACLE + FREE + START + GOAL
KNOWN_KEYS = ("name", "description", "cell_size", "grid", "start", "goal", "metadata", *DYNAMIC_KEYS)
UNKNOWN_KEYS_SHOWN = 5
"""Unknown keys listed one by one; past them one line counts the rest (a file of another kind,
a sweep or robot file, given by mistake, would otherwise be echoed key by key)."""
MAX_WORLD_BYTES = 1 << 20
"""Largest world file read: a 256x256 grid is 66 KiB, so a larger file is refused by its size
before it is parsed."""


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a world file, with where it is (1-based) and how to fix it."""

    line: int | None
    col: int | None
    message: str
    fix: str
    severity: str = "error"
    """``"error"`` makes the world unusable; ``"warning"`` marks a legal but suspicious world."""

    def format(self, path: str) -> str:
        where = path
        if self.line is not None:
            where += f":{self.line}"
            if self.col is not None:
                where += f":{self.col}"
        label = "warning: " if self.severity == "warning" else ""
        return f"{where}: {label}{self.message} ({self.fix})"


class WorldError(Exception):
    """A world that cannot be used; ``problems`` lists every problem found."""

    def __init__(self, path: str, problems: list[Problem]):
        if not problems:
            raise ValueError("WorldError needs at least one problem")
        self.path = path
        self.problems = list(problems)
        super().__init__(self.problems[0].format(path))

    @classmethod
    def single(cls, path: str, line: int | None, col: int | None, message: str, fix: str):
        return cls(path, [Problem(line, col, message, fix)])

    def lines(self) -> list[str]:
        return [problem.format(self.path) for problem in self.problems]


@dataclass(frozen=True, eq=False)
class World:
    """A validated grid world.

    ``obstacles`` is a boolean array indexed ``[y, x]`` with ``y = 0`` the bottom row, so that
    cell ``(x, y)`` has its centre at ``((x + 0.5) * cell_size_m, (y + 0.5) * cell_size_m)``.
    """

    name: str
    description: str
    cell_size_m: float
    obstacles: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]
    source: str = "<memory>"
    metadata: dict[str, Any] = field(default_factory=dict)
    dynamics: Dynamics = NO_DYNAMICS
    """Moving and unknown obstacles (worlds/dynamics.py); empty unless the file declares them.
    The planner plans on ``obstacles`` alone."""

    @property
    def width(self) -> int:
        return int(self.obstacles.shape[1])

    @property
    def height(self) -> int:
        return int(self.obstacles.shape[0])

    def cell_centre_m(self, x: int, y: int) -> tuple[float, float]:
        return ((x + 0.5) * self.cell_size_m, (y + 0.5) * self.cell_size_m)

    def grid_rows(self) -> list[str]:
        """The grid as text rows, top (north) row first, with S and G marked."""
        rows = []
        for y in range(self.height - 1, -1, -1):
            chars = [OBSTACLE if self.obstacles[y, x] else FREE for x in range(self.width)]
            if y == self.start[1]:
                chars[self.start[0]] = START
            if y == self.goal[1]:
                chars[self.goal[0]] = GOAL
            rows.append("".join(chars))
        return rows

    def to_yaml(self) -> str:
        """The world as world-file text that :func:`parse_world` reads back unchanged."""
        doc: dict[str, Any] = {"name": self.name}
        if self.description:
            doc["description"] = self.description
        doc["cell_size"] = self.cell_size_m
        if self.metadata:
            doc["metadata"] = self.metadata
        head = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
        grid = "".join(f"  {row}\n" for row in self.grid_rows())
        return head + "grid: |\n" + grid + self.dynamics.to_yaml()


IMAGE_SUFFIXES = (".png", ".pgm", ".ppm", ".pbm", ".bmp", ".jpg", ".jpeg", ".tif", ".tiff")
_ROS_MAP_KEY = re.compile(
    r"^(image|resolution|origin|occupied_thresh|free_thresh|negate|mode)\s*:", re.MULTILINE
)
_WORLD_KEY = re.compile(r"^grid\s*:", re.MULTILINE)


def _map_to_import(path: str | Path, text: str | None) -> WorldError | None:
    """The one-line error for a map of another tool given where a world file is wanted (a ROS
    map_server map.yaml, a MovingAI .map, an image): what it is and the command that imports it.
    None if ``text`` (None: unreadable as text) does not look like one."""
    suffix = Path(path).suffix.lower()
    if suffix == ".map" or (text is not None and text.lstrip().startswith("type ")):
        what = "a MovingAI map"
    elif (
        text is not None
        and "image" in {m[1] for m in _ROS_MAP_KEY.finditer(text)}
        and not _WORLD_KEY.search(text)
    ):
        what = "a ROS map_server map"
    elif suffix in IMAGE_SUFFIXES:
        what = "an image"
    else:
        return None
    source = Path(path)
    if what == "an image":  # the map.yaml beside it that names it, if any: it holds the resolution and origin
        source = _map_yaml_naming(source) or source
        if source != Path(path):
            what = f"the image of the ROS map {source.name}"
    stem = safe_name(source.stem)
    command = f"iqlsim world import {shlex.quote(str(source))} --out {stem}_world.yaml"
    return WorldError.single(
        str(path),
        None,
        None,
        f"this is {what}, not an iqlsim world file",
        f"import it first: {command}, with --robot NAME for the robot it is for",
    )


def _map_yaml_naming(image: Path, most: int = 100) -> Path | None:
    """A map_server map.yaml in ``image``'s folder whose ``image:`` is that file (the first, by
    name, of at most ``most`` small YAML files), else None."""
    try:
        candidates = sorted(p for p in image.parent.iterdir() if p.suffix.lower() in (".yaml", ".yml"))[:most]
    except OSError:
        return None
    for candidate in candidates:
        try:
            info = candidate.lstat()
            if not stat.S_ISREG(info.st_mode) or info.st_size > 65_536:
                continue
            text = candidate.read_text(encoding="utf-8", errors="replace")
        except OSError:
            continue
        for match in re.finditer(r"^image\s*:\s*['\"]?([^'\"\n#]+?)['\"]?\s*(?:#.*)?$", text, re.MULTILINE):
            if (candidate.parent / match[1]).resolve() == image.resolve():
                return candidate
    return None


def _read_world_text(path: str | Path) -> str:
    try:
        return read_text(path, "world", MAX_WORLD_BYTES, missing="check the path, or name a bundled world")
    except InputError as exc:
        hint = _map_to_import(path, None) if Path(path).is_file() else None
        if hint is not None:
            raise hint from None
        raise WorldError.single(exc.path, exc.line, exc.col, exc.message, exc.fix) from None


def _load(path: str | Path, parse):
    """``parse(text, path)`` of the world file at ``path``; a :class:`WorldError` from a map of
    another tool is replaced by the one naming the command that imports it."""
    text = _read_world_text(path)
    try:
        return parse(text, str(path))
    except WorldError:
        hint = _map_to_import(path, text)
        if hint is not None:
            raise hint from None
        raise


def load_world(path: str | Path) -> World:
    """Read and validate a world file; raises :class:`WorldError` naming the file (for a map of
    another tool, the command that imports it)."""
    return _load(path, parse_world)


def load_world_checked(path: str | Path) -> tuple[World, list[Problem]]:
    """Like :func:`load_world`, also returning the warnings of :func:`worlds.check.check_world`."""
    return _load(path, parse_world_checked)


NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def safe_name(text: str) -> str:
    """``text`` made a plain name: other characters become '_', at most 64, never empty."""
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", text).replace("..", "_")[:64].lstrip("._-")
    return name or "world"


def bundled_world_names() -> list[str]:
    """Names of the worlds shipped in this package."""
    return sorted(p.name[:-5] for p in resources.files("iqlsim.worlds").iterdir() if p.name.endswith(".yaml"))


def bundled_world_path(name: str) -> Path:
    return Path(str(resources.files("iqlsim.worlds").joinpath(f"{name}.yaml")))


def portable_source(source: str) -> str:
    """``source`` as recorded in results: a bundled world as ``worlds/NAME.yaml`` (the same on
    every machine and checkout), any other path as it was given."""
    package = Path(str(resources.files("iqlsim.worlds"))).resolve()
    try:
        return str(Path("worlds") / Path(source).resolve().relative_to(package))
    except (ValueError, OSError):
        return source


def resolve_world(spec: str) -> World:
    """Load ``spec`` as a file path, or else as the name of a bundled world."""
    if Path(spec).exists() or spec.endswith((".yaml", ".yml")) or "/" in spec:
        return load_world(spec)
    if spec in bundled_world_names():
        return load_world(bundled_world_path(spec))
    raise WorldError.single(
        spec,
        None,
        None,
        "no such world file or bundled world",
        "give a path to a .yaml world file or one of: " + ", ".join(bundled_world_names()),
    )


def _mark(node: yaml.Node | None) -> tuple[int | None, int | None]:
    if node is None:
        return None, None
    return node.start_mark.line + 1, node.start_mark.column + 1


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class _Parser:
    """Validates one world document, appending to ``problems`` instead of raising."""

    def __init__(self, text: str, path: str):
        self.text = text
        self.path = path
        self.problems: list[Problem] = []
        self.endpoint_marks: dict[str, tuple[int | None, int | None]] = {}
        """Where the start and the goal are written, for warnings about them."""
        self.grid_read_cleanly = False
        """True once every grid row was read without a ragged row or an unknown character."""

    def add(self, line, col, message, fix):
        self.problems.append(Problem(line, col, message, fix))

    def parse(self) -> World:
        try:
            data, root = load_yaml(self.text, self.path, "world")
        except InputError as exc:
            self.add(exc.line, exc.col, exc.message, exc.fix)
            raise WorldError(self.path, self.problems) from None
        if root is None or not isinstance(root, yaml.MappingNode) or not isinstance(data, dict):
            line, col = _mark(root)
            self.add(
                line or 1,
                col or 1,
                "a world file must be a YAML mapping",
                "write keys such as 'name:', 'cell_size:' and 'grid: |'",
            )
            raise WorldError(self.path, self.problems)
        nodes: dict[str, yaml.Node] = {}
        unknown: list[yaml.Node] = []
        summary_at = None  # where in ``problems`` the first unknown key not listed went
        for key_node, value_node in root.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
            if key not in KNOWN_KEYS:
                unknown.append(key_node)
                if len(unknown) == UNKNOWN_KEYS_SHOWN + 1:
                    summary_at = len(self.problems)
                if len(unknown) <= UNKNOWN_KEYS_SHOWN + 1:
                    line, col = _mark(key_node)
                    self.add(
                        line, col, f"unknown key {shown(key, 30)}", "known keys: " + ", ".join(KNOWN_KEYS)
                    )
            elif key in nodes:
                line, col = _mark(key_node)
                self.add(line, col, f"duplicate key {shown(key, 40)}", "give each key once")
            else:
                nodes[key] = value_node
        if len(unknown) > UNKNOWN_KEYS_SHOWN + 1:
            # A file of another kind (a sweep file, a robot file) would otherwise be echoed key by
            # key: past the first few, one line counts the rest (in place of the first of them).
            line, col = _mark(unknown[UNKNOWN_KEYS_SHOWN])
            last, _ = _mark(unknown[-1])
            self.problems[summary_at] = Problem(
                line,
                col,
                f"and {len(unknown) - UNKNOWN_KEYS_SHOWN:,} more unknown keys"
                + (f" to line {last}" if last is not None else "")
                + ", not listed",
                "is this a world file? A world's keys are named on the lines above",
            )
        # Only the known keys go on, each with the node every check below reports the place of
        # (the unknown ones, '<<' among them, were reported above: the loader has no merge keys).
        # A known key's text tagged to another type ('!!binary name:') has no value of that
        # name in ``data`` and is left out.
        data = {key: data[key] for key in nodes if key in data}
        return self._build(data, nodes)

    def _string(self, data, nodes, key, default):
        value = data.get(key, default)
        if value is None:
            return default
        if not isinstance(value, str):
            line, col = _mark(nodes.get(key))
            self.add(line, col, f"'{key}' must be a string, got {type(value).__name__}", f"quote the {key}")
            return default
        return value

    def _cell_size(self, data, nodes) -> float:
        if "cell_size" not in data:
            return DEFAULT_CELL_SIZE_M
        value = data["cell_size"]
        line, col = _mark(nodes.get("cell_size"))
        low, high = CELL_SIZE_RANGE_M
        fix = "write metres per cell, e.g. 0.5"
        if not _is_number(value):
            self.add(line, col, f"'cell_size' must be a number, got {shown(value)}", fix)
            return DEFAULT_CELL_SIZE_M
        if not math.isfinite(value) or value <= 0:
            self.add(line, col, f"'cell_size' must be positive and finite, got {shown(value)}", fix)
            return DEFAULT_CELL_SIZE_M
        if not low <= value <= high:
            self.add(
                line, col, f"'cell_size' {value:g} m is out of range: a cell is {low:g} to {high:g} m", fix
            )
            return DEFAULT_CELL_SIZE_M
        return float(value)

    def _grid_rows(self, data, nodes) -> list[tuple[str, int | None, int | None]] | None:
        """The grid rows with the (line, column) of each row's first character."""
        if "grid" not in data:
            self.add(None, None, "missing 'grid'", "add 'grid: |' followed by rows of . # S G")
            return None
        value, node = data["grid"], nodes["grid"]
        line, col = _mark(node)
        if isinstance(value, list):
            if not value:
                self.add(line, col, "the grid is empty", "add rows of . # S G")
                return None
            rows = []
            for item, item_node in zip(value, node.value, strict=True):
                item_line, item_col = _mark(item_node)
                if not isinstance(item, str):
                    self.add(
                        item_line, item_col, f"grid rows must be strings, got {shown(item)}", "quote the row"
                    )
                    return None
                rows.append((item, item_line, item_col))
            return rows
        if not isinstance(value, str):
            self.add(
                line,
                col,
                f"'grid' must be text, got {type(value).__name__}",
                "write 'grid: |' followed by rows",
            )
            return None
        style = getattr(node, "style", None)
        raw_lines = value.split("\n")
        while raw_lines and raw_lines[-1] == "":
            raw_lines.pop()
        if not any(row.strip() for row in raw_lines):
            self.add(line, col, "the grid is empty", "add rows of . # S G under 'grid: |'")
            return None
        rows = []
        source = self.text.splitlines()
        if style in ("|", ">"):
            first = node.start_mark.line + 1  # content starts on the line after the indicator
            for offset, row in enumerate(raw_lines):
                index = first + offset
                src = source[index] if index < len(source) else ""
                indent = len(src) - len(src.lstrip(" "))
                rows.append((row, index + 1, indent + 1))
        else:
            rows = [(row, line, None) for row in raw_lines]
        return rows

    def _point(self, data, nodes, key, width, height):
        if key not in data:
            return None
        value = data[key]
        line, col = _mark(nodes.get(key))
        if (
            not isinstance(value, list)
            or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
        ):
            self.add(
                line,
                col,
                f"'{key}' must be a list of two integers [x, y], got {shown(value)}",
                f"write e.g. '{key}: [0, 0]'",
            )
            return None
        x, y = value
        if width is not None and not (0 <= x < width and 0 <= y < height):
            self.add(
                line,
                col,
                f"'{key}' {value} is off the {width}x{height} grid",
                f"use 0 <= x < {width} and 0 <= y < {height}, the origin is the bottom-left cell",
            )
            return None
        return (x, y)

    def _name(self, data, nodes) -> str:
        """The world's name: it becomes part of output file names, so it must be a plain word
        (letters, digits, '_', '-', '.'; at most 64; no '..'). A name taken from the file name
        is made one; a written one that is not is an error."""
        written = data.get("name")
        if written is None:
            return safe_name(Path(self.path).stem)
        name = self._string(data, nodes, "name", "world")
        if not isinstance(written, str):
            return name
        if not NAME_PATTERN.fullmatch(name) or ".." in name:
            line, col = _mark(nodes.get("name"))
            shown = name if len(name) <= 40 else name[:40] + "..."
            self.add(
                line,
                col,
                f"'name' {shown!r} is not a plain name (it names output files)",
                f"use up to 64 letters, digits, '_', '-' or '.', for example {safe_name(name)!r}",
            )
            return safe_name(name)
        return name

    def _build(self, data, nodes) -> World:
        name = self._name(data, nodes)
        description = self._string(data, nodes, "description", "")
        cell_size = self._cell_size(data, nodes)
        metadata = data.get("metadata") or {}
        if not isinstance(metadata, dict):
            line, col = _mark(nodes.get("metadata"))
            self.add(line, col, "'metadata' must be a mapping", "write 'metadata:' with key: value lines")
            metadata = {}
        rows = self._grid_rows(data, nodes)
        obstacles = None
        marks: dict[str, list[tuple[int, int, int | None, int | None]]] = {START: [], GOAL: []}
        width = height = None
        if rows is not None:
            width = len(rows[0][0])
            height = len(rows)
            grid_line, grid_col = _mark(nodes.get("grid"))
            if width == 0:
                self.add(
                    rows[0][1],
                    rows[0][2],
                    "the first grid row is empty",
                    "remove blank lines inside the grid",
                )
            elif width > MAX_SIDE_CELLS or height > MAX_SIDE_CELLS:
                self.add(
                    grid_line,
                    grid_col,
                    f"the grid is {width}x{height}, larger than {MAX_SIDE_CELLS} cells a side",
                    f"crop or resample the map to at most {MAX_SIDE_CELLS}x{MAX_SIDE_CELLS}",
                )
            else:
                obstacles = np.zeros((height, width), dtype=bool)
                ragged = False
                for r, (row, row_line, row_col) in enumerate(rows):
                    y = height - 1 - r
                    if len(row) != width:
                        self.add(
                            row_line,
                            row_col,
                            f"grid row {r + 1} has {len(row)} cells, the first row has {width}",
                            "make every row the same length",
                        )
                        ragged = True
                        continue
                    for x, char in enumerate(row):
                        char_col = None if row_col is None else row_col + x
                        if char not in GRID_CHARS:
                            self.add(
                                row_line,
                                char_col,
                                f"unknown grid character {char!r}",
                                "use '.' free, '#' obstacle, 'S' start, 'G' goal",
                            )
                        elif char == OBSTACLE and obstacles is not None:
                            obstacles[y, x] = True
                        elif char in marks:
                            marks[char].append((x, y, row_line, char_col))
                if ragged:
                    obstacles = None
                unknown_chars = any(p.message.startswith("unknown grid character") for p in self.problems)
                # A missing S or G is only news when every row was read: otherwise it may sit in
                # a ragged row or be the very character reported as unknown.
                self.grid_read_cleanly = not ragged and not unknown_chars
        start = self._endpoint(data, nodes, "start", START, marks[START], width, height)
        goal = self._endpoint(data, nodes, "goal", GOAL, marks[GOAL], width, height)
        if obstacles is not None:
            for key, point in (("start", start), ("goal", goal)):
                if point is not None and obstacles[point[1], point[0]]:
                    line, col = _mark(nodes.get(key))
                    self.add(
                        line,
                        col,
                        f"the {key} {list(point)} is on an obstacle",
                        f"move the {key} to a free cell",
                    )
            if start is not None and goal is not None and start == goal:
                line, col = _mark(nodes.get("goal"))
                self.add(line, col, "the start and the goal are the same cell", "put the goal elsewhere")
        dynamics = parse_dynamics(
            data,
            nodes,
            self.add,
            obstacles=obstacles,
            start=start,
            goal=goal,
            cell_size_m=cell_size,
            metadata=metadata,
        )
        if self.problems:
            raise WorldError(self.path, self.problems)
        assert obstacles is not None and start is not None and goal is not None
        if not reachable(obstacles, start)[goal[1], goal[0]]:
            line, col = self.endpoint_marks.get("goal", _mark(nodes.get("grid")))
            self.add(
                line,
                col,
                f"the goal {list(goal)} cannot be reached from the start {list(start)}",
                "open a gap in the obstacles; diagonal moves may not cut corners",
            )
            raise WorldError(self.path, self.problems)
        return World(
            name=name,
            description=description,
            cell_size_m=cell_size,
            obstacles=obstacles,
            start=start,
            goal=goal,
            source=self.path,
            metadata=metadata,
            dynamics=dynamics,
        )

    def _endpoint(self, data, nodes, key, char, marked, width, height):
        point = self._point(data, nodes, key, width, height)
        if point is not None and marked:
            line, col = _mark(nodes.get(key))
            self.add(
                line, col, f"the {key} is given both by '{key}:' and by '{char}' in the grid", "keep only one"
            )
            return None
        if len(marked) > 1:
            _, _, line, col = marked[1]
            self.add(line, col, f"more than one '{char}' in the grid", f"mark the {key} once")
            return None
        if marked:
            self.endpoint_marks[key] = marked[0][2:]
            return marked[0][:2]
        if point is not None:
            self.endpoint_marks[key] = _mark(nodes.get(key))
        if point is None and key not in data and self.grid_read_cleanly:
            line, col = _mark(nodes.get("grid"))  # where the missing mark would go
            self.add(line, col, f"no {key}", f"mark it with '{char}' in the grid or add '{key}: [x, y]'")
        return point


def parse_world(text: str, path: str = "<text>") -> World:
    """Validate world-file text; raises :class:`WorldError` listing every problem found."""
    return _Parser(text, path).parse()


def parse_world_checked(text: str, path: str = "<text>") -> tuple[World, list[Problem]]:
    """Like :func:`parse_world`, also returning warnings for a legal but suspicious world."""
    from iqlsim.worlds.check import check_world  # check builds on World; imported here to avoid a cycle

    parser = _Parser(text, path)
    world = parser.parse()
    return world, check_world(world, parser.endpoint_marks)
