"""The sweep file: what to run, read and checked as world files are.

A sweep file is a YAML mapping (docs/sweeps.md gives the keys and an example):

* ``maps``: a list; each item a bundled world name or a mapping with one of ``world: FILE|NAME``,
  ``ros: MAP.yaml`` or ``movingai: FILE.map`` (with ``scen: FILE.scen`` and ``problems``: a
  range ``A-B``, a list, or ``all``), and optionally ``family`` (maps of one family are counted
  together in the report) and ``name``;
* ``planners``, ``states``, ``protocols``, ``robots``: lists (defaults: the four learners,
  ``cell``, ``anneal``, and with ``simulate`` the ``default`` robot; ``planners`` may also name
  the ablation's variants);
* ``seeds``: a count, or ``{first: S, count: N}``; ``simulate``: drive every plan in pybullet;
* ``cell_size``: metres a cell, or ``fit``, for the native worlds and MovingAI maps (as
  ``--cell-size``); ``planner`` and ``sim``: options of :class:`PlannerConfig` and
  :class:`SimConfig` set on top of each protocol and each robot.

Paths are relative to the sweep file. :func:`load_spec` gives a :class:`SweepSpec` or raises
:class:`SweepError`, one line ``FILE:LINE:COL: what (fix)``; the maps are only found here, not
loaded: :func:`iqlsim.sweep.spec.expand` loads them and gives the runs.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from iqlsim.errors import UsageError
from iqlsim.planner.algorithms import LEARNERS
from iqlsim.planner.config import ALGORITHMS, REFERENCES, STATE_MODELS, ConfigError, PlannerConfig
from iqlsim.planner.protocols import PROTOCOLS, parse_protocol, protocol_config, protocol_label
from iqlsim.sim.config import SIM_CELL_SIZE_RANGE_M, SimConfig
from iqlsim.sim.errors import SimError
from iqlsim.sim.fit import FIT
from iqlsim.sim.replan_config import ReplanConfig, ReplanError
from iqlsim.sim.robots import RobotError, resolve_robot
from iqlsim.worlds import WorldError
from iqlsim.worlds.inputs import InputError, compose_yaml, read_text
from iqlsim.worlds.limits import CELL_SIZE_RANGE_M

MAX_BYTES = 256 * 1024
MAX_SEEDS = 10_000
MAX_RUNS = 1_000_000
"""A sweep larger than this is a typo (``count: 1e6``), not a benchmark."""
KEYS = (
    "name",
    "description",
    "maps",
    "planners",
    "states",
    "protocols",
    "seeds",
    "robots",
    "simulate",
    "cell_size",
    "planner",
    "sim",
    "replan",
)
MAP_KINDS = ("world", "ros", "movingai")
MAP_KEYS = (*MAP_KINDS, "family", "name", "scen", "problems", "cell_size", "walkers")
WALKER_KEYS = ("count", "speed", "seeds", "first_seed")
"""A map's ``walkers:``: ``count`` seeded random walkers at ``speed`` m/s, in ``seeds`` scenarios
(walker seeds ``first_seed`` on), each a problem of its own."""
MAX_WALKER_SCENARIOS = 10_000
PLANNER_EXCLUDED = ("state", "protocol")
"""PlannerConfig fields ``planner:`` may not set: ``states`` and ``protocols`` give them."""
SIM_EXCLUDED = ("robot",)
"""SimConfig fields ``sim:`` may not set: ``robots`` gives it (iqlsim.schemas reads these too)."""


class SweepError(UsageError):
    """A sweep file that cannot be used: one line with file, place, what is wrong and the fix."""


@dataclass(frozen=True)
class MapEntry:
    """One item of ``maps``: which map, the problems on it, and its family."""

    kind: str  # "world", "ros" or "movingai"
    source: str  # as written in the file
    path: str  # resolved against the sweep file (a bundled world's name stays its name)
    family: str
    name: str | None = None
    scen: str | None = None
    problems: tuple[int, ...] | None = None  # movingai with a scen file
    cell_size: float | None = None  # ros: the import's cell size (else the robot's)
    where: str = ""  # FILE:LINE:COL of the item, for errors found when the map is loaded
    scen_source: str | None = None  # the scen file as written
    #: ``walkers:`` (count, speed m/s, scenarios, first walker seed), or None: a static map.
    walkers: tuple[int, float, int, int] | None = None

    def canonical(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "source": self.source,
            "family": self.family,
            "name": self.name,
            "scen": self.scen_source,
            "problems": None if self.problems is None else list(self.problems),
            "cell_size": self.cell_size,
            # Only where given: a store made before walkers existed resumes as it did.
            **({} if self.walkers is None else {"walkers": list(self.walkers)}),
        }


@dataclass(frozen=True)
class SweepSpec:
    path: str
    name: str
    description: str
    maps: tuple[MapEntry, ...]
    planners: tuple[str, ...]
    states: tuple[str, ...]
    protocols: tuple[str, ...]
    first_seed: int
    seeds: int
    robots: tuple[str, ...]
    simulate: bool
    cell_size: float | str | None
    planner: dict[str, Any]
    sim: dict[str, Any]
    #: ``replan:``: the options of :class:`sim.replan_config.ReplanConfig` every drive runs with
    #: ({}: no sensing, the static physics).
    replan: dict[str, Any] = dataclasses.field(default_factory=dict)

    def canonical(self) -> dict[str, Any]:
        """What the run store compares on ``--resume`` (everything but where the file is)."""
        return {
            "name": self.name,
            "description": self.description,
            "maps": [entry.canonical() for entry in self.maps],
            "planners": list(self.planners),
            "states": list(self.states),
            "protocols": list(self.protocols),
            "seeds": {"first": self.first_seed, "count": self.seeds},
            "robots": list(self.robots),
            "simulate": self.simulate,
            "cell_size": self.cell_size,
            "planner": dict(self.planner),
            "sim": dict(self.sim),
            **({"replan": dict(self.replan)} if self.replan else {}),
        }


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep file; raises :class:`SweepError`."""
    path = str(path)
    try:
        text = read_text(
            path,
            "sweep",
            MAX_BYTES,
            missing="check the path; docs/sweeps.md shows one",
            too_big="a sweep file is a short YAML mapping",
        )
    except InputError as exc:
        raise SweepError(str(exc)) from None
    return parse_spec(text, path)


class _Reader:
    def __init__(self, path: str):
        self.path = path
        self.folder = Path(path).parent

    def where(self, node: yaml.Node | None) -> str:
        if node is None:
            return self.path
        return f"{self.path}:{node.start_mark.line + 1}:{node.start_mark.column + 1}"

    def fail(self, node: yaml.Node | None, message: str, fix: str) -> SweepError:
        return SweepError(f"{self.where(node)}: {message} ({fix})")

    def scalar(self, node: yaml.Node, key: str) -> str:
        if not isinstance(node, yaml.ScalarNode) or not node.value.strip():
            raise self.fail(node, f"'{key}' must be a single value", "write one word, number or path")
        if len(node.value) > 500:
            raise self.fail(node, f"'{key}' is longer than 500 characters", "shorten it")
        return node.value.strip()

    def items(self, node: yaml.Node, key: str, allowed: tuple[str, ...] | None = None) -> list[str]:
        """A list of words (or one word), none twice, each in ``allowed`` when given."""
        example = f"write for example {key}: [{(allowed or ('a',))[0]}]"
        empty = (isinstance(node, yaml.ScalarNode) and not node.value.strip()) or (
            isinstance(node, yaml.SequenceNode) and not node.value
        )
        if empty:
            raise self.fail(node, f"'{key}' is empty", f"{example}, or leave the key out for the default")
        if not isinstance(node, (yaml.ScalarNode, yaml.SequenceNode)):
            raise self.fail(node, f"'{key}' must be a list", example)
        nodes = [node] if isinstance(node, yaml.ScalarNode) else node.value
        values = []
        for item in nodes:
            value = self.scalar(item, key)
            if allowed is not None and value not in allowed:
                raise self.fail(
                    item,
                    f"unknown {key[:-1] if key.endswith('s') else key} {value!r}",
                    f"choose from {', '.join(allowed)}",
                )
            if value in values:
                raise self.fail(item, f"{value!r} is given twice in '{key}'", "give each once")
            values.append(value)
        return values

    def whole(self, node: yaml.Node, key: str, low: int, high: int) -> int:
        text = self.scalar(node, key)
        try:
            value = int(text) if len(text) <= 12 else None
        except ValueError:
            value = None
        if value is None or not low <= value <= high:
            raise self.fail(
                node,
                f"'{key}' must be a whole number from {low} to {high}, got {text[:40]!r}",
                f"write for example {key}: {max(low, 1)}",
            )
        return value

    def cell_size(self, node: yaml.Node, key: str, simulated: bool) -> float:
        """A cell size in metres: what a world may have (worlds.limits.CELL_SIZE_RANGE_M, the
        one declaration world files, --cell-size and sweeps share), and with robots to drive it
        what the simulator drives (sim.config.SIM_CELL_SIZE_RANGE_M)."""
        text = self.scalar(node, key)
        try:
            value = float(text) if len(text) <= 40 else float("nan")
        except ValueError:
            value = float("nan")
        low, high = SIM_CELL_SIZE_RANGE_M if simulated else CELL_SIZE_RANGE_M
        what = "the simulator drives" if simulated else "a world may have"
        if not (np.isfinite(value) and low <= value <= high):
            raise self.fail(
                node,
                f"'{key}' must be {low:g} to {high:g} m ({what}), got {text[:40]!r}",
                f"write for example {key}: 0.5",
            )
        return value

    def file(self, node: yaml.Node, key: str) -> tuple[str, str]:
        """(as written, resolved against the sweep file's folder)."""
        text = self.scalar(node, key)
        resolved = Path(text) if Path(text).is_absolute() else self.folder / text
        return text, str(resolved)


def _mapping(reader: _Reader, node: yaml.Node, what: str, fix: str) -> dict[str, tuple[yaml.Node, yaml.Node]]:
    if not isinstance(node, yaml.MappingNode):
        raise reader.fail(node, f"{what} must be a YAML mapping", fix)
    out: dict[str, tuple[yaml.Node, yaml.Node]] = {}
    for key_node, value_node in node.value:
        if not isinstance(key_node, yaml.ScalarNode):
            raise reader.fail(key_node, "a key must be a plain word", fix)
        if key_node.value in out:
            raise reader.fail(key_node, f"'{key_node.value[:60]}' is given twice", "keep one")
        out[key_node.value] = (key_node, value_node)
    return out


def parse_spec(text: str, path: str = "<text>") -> SweepSpec:
    """Check a sweep file's text (see the module docstring); raises :class:`SweepError`."""
    reader = _Reader(path)
    try:
        root = compose_yaml(text, path, "sweep")
    except InputError as exc:
        raise SweepError(str(exc)) from None
    if root is None:
        raise SweepError(f"{path}: the file is empty (docs/sweeps.md shows a sweep file)")
    keys = _mapping(reader, root, "a sweep file", "write keys such as 'maps:' and 'planners:'")
    for key, (key_node, _) in keys.items():
        if key not in KEYS:
            raise reader.fail(
                key_node, f"unknown key '{key[:60]}'", f"a sweep file may set: {', '.join(KEYS)}"
            )
    if "maps" not in keys:
        raise reader.fail(root, "'maps' is missing", "list the maps to sweep under 'maps:' (docs/sweeps.md)")

    def value(key: str) -> yaml.Node | None:
        return keys[key][1] if key in keys else None

    name = reader.scalar(value("name"), "name") if "name" in keys else Path(path).stem
    if len(name) > 64 or not all(c.isalnum() or c in "_-." for c in name):
        raise reader.fail(
            value("name"),
            "'name' must be a plain name (letters, digits, _ - .)"
            + ("" if "name" in keys else f", and the file's name {name[:40]!r} is not"),
            "write for example name: arena-50",
        )
    description = reader.scalar(value("description"), "description") if "description" in keys else ""
    planners = (
        reader.items(value("planners"), "planners", LEARNERS) if "planners" in keys else list(ALGORITHMS)
    )
    states = reader.items(value("states"), "states", STATE_MODELS) if "states" in keys else ["cell"]
    protocols = reader.items(value("protocols"), "protocols") if "protocols" in keys else ["anneal"]
    for item, protocol in zip(_nodes(value("protocols")), protocols):
        if "+" in protocol:
            raise reader.fail(
                item,
                f"protocol {protocol!r}: '+option' is what a run records",
                "set options under 'planner:'",
            )
        try:
            parse_protocol(protocol)
            protocol_config(protocol)
        except ConfigError as exc:
            raise reader.fail(item, str(exc), f"protocols are {', '.join(PROTOCOLS)}, or NAME@K") from None
    first, count = _seeds(reader, value("seeds"))
    simulate = _bool(reader, value("simulate"), "simulate") if "simulate" in keys else False
    robots = (
        reader.items(value("robots"), "robots") if "robots" in keys else (["default"] if simulate else [])
    )
    robot_names: dict[str, str] = {}
    presets = {}  # each robot read once, for the 'sim:' check below
    for item, robot in zip(_nodes(value("robots")), robots):
        try:
            loaded = presets[robot] = resolve_robot(robot_file(path, robot))
        except RobotError as exc:
            raise reader.fail(
                item, str(exc).replace("--robot ", ""), "name a bundled robot or a robot file"
            ) from None
        if robot_names.setdefault(loaded.name, robot) != robot:
            raise reader.fail(
                item,
                f"{robot!r} is the robot named {loaded.name!r}, as {robot_names[loaded.name]!r} is",
                "give each robot file its own 'name:'",
            )
    cell_size: float | str | None = None
    if "cell_size" in keys:
        cell_size = (
            FIT
            if reader.scalar(value("cell_size"), "cell_size") == FIT
            else reader.cell_size(value("cell_size"), "cell_size", simulated=bool(robots))
        )
    planner = _options(reader, value("planner"), "planner", PlannerConfig, exclude=PLANNER_EXCLUDED)
    sim = _options(reader, value("sim"), "sim", SimConfig, exclude=SIM_EXCLUDED)
    for robot, preset in (presets or {"default": resolve_robot("default")}).items():
        try:  # the options on top of each robot must make a valid config
            dataclasses.replace(preset.config(), **sim).validate()
        except SimError as exc:
            message = re.sub(r"--([a-z0-9-]+)", lambda m: m.group(1).replace("-", "_"), str(exc))
            raise reader.fail(
                value("sim"), f"robot {Path(robot).stem}: {message}", "change the option under 'sim:'"
            ) from None
    if cell_size == FIT and not robots:
        raise reader.fail(
            value("cell_size"), "'cell_size: fit' fits the cells to a robot", "add robots: [NAME]"
        )
    replan = _options(reader, value("replan"), "replan", ReplanConfig, exclude=(), help_command="iqlsim run")
    if "replan" in keys:
        if not simulate:
            raise reader.fail(value("replan"), "'replan' options drive the plans", "add simulate: true")
        if replan.get("replan", "off") == "off" and not set(replan) - {"replan"}:
            raise reader.fail(
                value("replan"),
                "'replan' without a mode is the static physics",
                "write replan: {replan: replan} (or none), or remove 'replan:'",
            )
        try:
            ReplanConfig(**replan).validate()
        except ReplanError as exc:
            message = re.sub(r"--([a-z0-9-]+)", lambda m: m.group(1).replace("-", "_"), str(exc))
            # At the option it is about (the first name the message gives), else the mapping.
            named = re.match(r"([a-z0-9_]+)", message)
            place = _option_node(value("replan"), named.group(1) if named else "") or value("replan")
            raise reader.fail(place, message, "change the option under 'replan:'") from None
    maps = _maps(reader, value("maps"))
    spec = SweepSpec(
        path,
        name,
        description,
        tuple(maps),
        tuple(planners),
        tuple(states),
        tuple(protocols),
        first,
        count,
        tuple(robots),
        simulate,
        cell_size,
        planner,
        sim,
        replan,
    )
    for protocol in protocols:  # the options on top of each protocol must make a valid config
        try:
            planner_config(spec, protocol, states[0])
        except ConfigError as exc:
            node = value("planner") if "planner" in keys else value("protocols")
            raise reader.fail(node, str(exc), "change the option under 'planner:' or the protocol") from None
    n_runs = (
        sum(len(entry.problems or (0,)) * (entry.walkers[2] if entry.walkers else 1) for entry in maps)
        * len(states)
        * len(protocols)
        * (count * len(planners) + len(REFERENCES))
    )
    if n_runs > MAX_RUNS:
        raise reader.fail(
            root,
            f"the sweep defines {n_runs:,} runs, more than {MAX_RUNS:,}",
            "split it, or use fewer seeds or problems",
        )
    return spec


def _nodes(node: yaml.Node | None) -> list[yaml.Node]:
    if node is None:
        return []
    return [node] if isinstance(node, yaml.ScalarNode) else list(node.value)


def _bool(reader: _Reader, node: yaml.Node, key: str) -> bool:
    text = reader.scalar(node, key).lower()
    if text in ("true", "yes", "on"):
        return True
    if text in ("false", "no", "off"):
        return False
    raise reader.fail(node, f"'{key}' must be true or false, got {text[:40]!r}", f"write {key}: true")


def _seeds(reader: _Reader, node: yaml.Node | None) -> tuple[int, int]:
    if node is None:
        return 0, 30
    if isinstance(node, yaml.ScalarNode):
        return 0, reader.whole(node, "seeds", 1, MAX_SEEDS)
    keys = _mapping(reader, node, "'seeds'", "write seeds: 30, or seeds: {first: 0, count: 30}")
    for key, (key_node, _) in keys.items():
        if key not in ("first", "count"):
            raise reader.fail(key_node, f"unknown key '{key[:60]}' in 'seeds'", "give 'first' and 'count'")
    first = reader.whole(keys["first"][1], "first", 0, 2**32 - 1) if "first" in keys else 0
    if "count" not in keys:
        raise reader.fail(node, "'seeds' needs 'count'", "write seeds: {first: 0, count: 30}")
    return first, reader.whole(keys["count"][1], "count", 1, MAX_SEEDS)


def _option_node(node: yaml.Node, name: str) -> yaml.Node | None:
    """The value node of option ``name`` in a mapping node, None if it is not there."""
    for key_node, value_node in getattr(node, "value", ()) if isinstance(node, yaml.MappingNode) else ():
        if getattr(key_node, "value", None) == name:
            return value_node
    return None


def _options(
    reader: _Reader,
    node: yaml.Node | None,
    key: str,
    cls,
    exclude: tuple[str, ...],
    help_command: str = "",
) -> dict[str, Any]:
    """``planner:`` or ``sim:``: fields of ``cls`` with values of their types."""
    if node is None:
        return {}
    hints = typing.get_type_hints(cls)
    fields = [f.name for f in dataclasses.fields(cls) if f.name not in exclude]
    values: dict[str, Any] = {}
    for name, (key_node, value_node) in _mapping(
        reader, node, f"'{key}'", f"write {key} options as 'name: value'"
    ).items():
        if name not in fields:
            raise reader.fail(
                key_node, f"unknown {key} option '{name[:60]}'", f"'{key}' may set: {', '.join(fields)}"
            )
        text = reader.scalar(value_node, name)
        hint = hints[name]
        try:
            if typing.get_origin(hint) is typing.Literal:
                if text not in typing.get_args(hint):
                    raise ValueError
                values[name] = text
            elif hint is bool:
                values[name] = _bool(reader, value_node, name)
            elif hint is int:
                values[name] = int(text) if len(text) <= 12 else int("x")
            elif hint is float:
                number = float(text) if len(text) <= 40 else float("nan")
                if not np.isfinite(number):
                    raise ValueError
                values[name] = number
            else:
                values[name] = text
        except ValueError:
            kind = (
                " or ".join(typing.get_args(hint))
                if typing.get_origin(hint) is typing.Literal
                else hint.__name__
            )
            raise reader.fail(
                value_node,
                f"'{name}' must be {kind}, got {text[:40]!r}",
                f"see --{name.replace('_', '-')} in '{help_command} --help'"
                if help_command
                else f"see --{name.replace('_', '-')} in 'iqlsim plan --help' or 'iqlsim simulate --help'",
            ) from None
    return values


def _problems(reader: _Reader, node: yaml.Node) -> tuple[int, ...] | None:
    """``all`` (None), ``A-B`` or a list of problem indices."""
    if isinstance(node, yaml.ScalarNode):
        text = node.value.strip()
        if text == "all":
            return None
        first, dash, last = text.partition("-")
        if dash and first.strip().isdigit() and last.strip().isdigit() and len(text) < 20:
            low, high = int(first), int(last)
            if low <= high and high - low < 100_000:
                return tuple(range(low, high + 1))
        if text.isdigit() and len(text) < 7:
            return (int(text),)
        raise reader.fail(
            node,
            f"'problems' must be all, A-B or a list of indices, got {text[:40]!r}",
            "write problems: 0-49",
        )
    if isinstance(node, yaml.SequenceNode) and node.value:
        values = [reader.whole(item, "problems", 0, 10**6) for item in node.value]
        if len(set(values)) != len(values):
            raise reader.fail(node, "'problems' names a problem twice", "give each once")
        return tuple(values)
    raise reader.fail(node, "'problems' must be all, A-B or a list of indices", "write problems: 0-49")


def _maps(reader: _Reader, node: yaml.Node) -> list[MapEntry]:
    if not isinstance(node, yaml.SequenceNode) or not node.value:
        raise reader.fail(
            node,
            "'maps' must be a list of maps",
            "write maps: [two_walls] or a list of 'world:'/'ros:'/'movingai:' items",
        )
    entries = []
    total = [0]  # problems so far, bounded before anything large is built
    for item in node.value:
        if isinstance(item, yaml.ScalarNode):
            source, path = _world_source(reader, item)
            entries.append(MapEntry("world", source, path, Path(source).stem, where=reader.where(item)))
            continue
        keys = _mapping(reader, item, "a map", "write world: NAME, ros: MAP.yaml or movingai: FILE.map")
        for key, (key_node, _) in keys.items():
            if key not in MAP_KEYS:
                raise reader.fail(
                    key_node, f"unknown key '{key[:60]}' in a map", f"a map may set: {', '.join(MAP_KEYS)}"
                )
        kinds = [k for k in MAP_KINDS if k in keys]
        if len(kinds) != 1:
            raise reader.fail(
                item,
                "a map needs exactly one of world, ros, movingai",
                "write world: NAME, ros: MAP.yaml or movingai: FILE.map",
            )
        kind = kinds[0]
        value_node = keys[kind][1]
        source, path = _world_source(reader, value_node) if kind == "world" else reader.file(value_node, kind)
        if kind != "world" and not Path(path).exists():  # (a folder or a pipe: refused when read)
            raise reader.fail(
                value_node,
                f"no such {kind} file {source!r} (paths are relative to the sweep file)",
                "check the path",
            )
        scen = scen_written = problems = None
        if "scen" in keys or "problems" in keys:
            if kind != "movingai":
                raise reader.fail(
                    keys.get("scen", keys.get("problems"))[0],
                    "'scen' and 'problems' belong to a movingai map",
                    "remove them, or use movingai: FILE.map",
                )
            if "scen" not in keys:
                raise reader.fail(item, "'problems' needs a 'scen' file", "add scen: FILE.scen")
            scen_source, scen = reader.file(keys["scen"][1], "scen")
            scen_written = scen_source
            if not Path(scen).exists():
                raise reader.fail(
                    keys["scen"][1],
                    f"no such scen file {scen_source!r} (paths are relative to the sweep file)",
                    "check the path, or make one with 'iqlsim world scenarios'",
                )
            problems = _problems(reader, keys["problems"][1]) if "problems" in keys else None
            if problems is None:
                from iqlsim.worlds.movingai import scenario_count

                try:
                    problems = tuple(range(scenario_count(scen)))
                except WorldError as exc:
                    raise reader.fail(keys["scen"][1], str(exc), "use a MovingAI .scen file") from None
            if not problems:
                raise reader.fail(
                    keys["scen"][1], "the scen file has no problems", "use a .scen file with problems"
                )
            total[0] += len(problems)
            if total[0] > MAX_RUNS:
                raise reader.fail(item, f"more than {MAX_RUNS:,} problems", "sweep fewer problems")
        cell_size = None
        if "cell_size" in keys:
            if kind != "ros":
                raise reader.fail(
                    keys["cell_size"][0],
                    "a map's own 'cell_size' is for a ros map",
                    "use the sweep's 'cell_size' for worlds and movingai maps",
                )
            cell_size = reader.cell_size(keys["cell_size"][1], "cell_size", simulated=False)
        name = reader.scalar(keys["name"][1], "name") if "name" in keys else None
        walkers = _walkers(reader, keys["walkers"][1]) if "walkers" in keys else None
        family = (
            reader.scalar(keys["family"][1], "family")
            if "family" in keys
            else (name or Path(source).stem.removesuffix(".map"))
        )
        entries.append(
            MapEntry(
                kind,
                source,
                path,
                family,
                name,
                scen,
                problems,
                cell_size,
                reader.where(item),
                scen_written,
                walkers,
            )
        )
    return entries


def _walkers(reader: _Reader, node: yaml.Node) -> tuple[int, float, int, int]:
    """A map's ``walkers: {count: N, speed: S, seeds: K, first_seed: F}``, in the world file's
    own ranges for the count and speed (worlds.dynamics)."""
    from iqlsim.worlds.limits import OBSTACLE_SPEED, WALKER_COUNT

    keys = _mapping(reader, node, "'walkers'", "write walkers: {count: 3, speed: 0.5, seeds: 10}")
    for key, (key_node, _) in keys.items():
        if key not in WALKER_KEYS:
            raise reader.fail(
                key_node,
                f"unknown key '{key[:60]}' in 'walkers'",
                f"'walkers' may set: {', '.join(WALKER_KEYS)}",
            )
    for needed in ("count", "speed", "seeds"):
        if needed not in keys:
            raise reader.fail(
                node, f"'walkers' needs '{needed}'", "write walkers: {count: 3, speed: 0.5, seeds: 10}"
            )
    count = reader.whole(keys["count"][1], "count", int(WALKER_COUNT.low), int(WALKER_COUNT.high))
    text = reader.scalar(keys["speed"][1], "speed")
    try:
        speed = float(text) if len(text) <= 40 else float("nan")
    except ValueError:
        speed = float("nan")
    problem = OBSTACLE_SPEED.problem(speed) if speed == speed else "must be a number"
    if problem:
        raise reader.fail(keys["speed"][1], f"walkers' speed {text[:40]!r} {problem}", "give metres a second")
    seeds = reader.whole(keys["seeds"][1], "seeds", 1, MAX_WALKER_SCENARIOS)
    first = reader.whole(keys["first_seed"][1], "first_seed", 0, 2**32 - 1) if "first_seed" in keys else 0
    return count, speed, seeds, first


def _world_source(reader: _Reader, node: yaml.Node) -> tuple[str, str]:
    text = reader.scalar(node, "world")
    if text.endswith((".yaml", ".yml")) or "/" in text:
        return reader.file(node, "world")
    return text, text  # a bundled world's name


def robot_file(spec_path: str, robot: str) -> str:
    """A ``robots`` item: a bundled name as it is, a robot file relative to the sweep file."""
    if not robot.endswith((".yaml", ".yml")) or Path(robot).is_absolute():
        return robot
    return str(Path(spec_path).parent / robot)


def planner_config(spec: SweepSpec, protocol: str, state: str) -> PlannerConfig:
    """A run's planner options: ``protocol``'s, the file's ``planner:`` on top, for ``state``."""
    config = dataclasses.replace(protocol_config(protocol), **spec.planner, state=state).validate()
    return dataclasses.replace(config, protocol=protocol_label(protocol, config))
