"""The JSON Schemas of iqlsim's input files, generated from the declarations their readers check.

``python -m iqlsim.schemas`` writes every schema under ``docs/schema/`` (``--check`` only
compares, exit 1 if a committed file is out of date). An editor with a YAML language server
(VS Code's YAML extension, Neovim's yamlls) that is pointed at one, by a file's first line
``# yaml-language-server: $schema=PATH`` or by its ``yaml.schemas`` setting, completes the keys
and marks a wrong type, an unknown key or a number out of range as it is typed (docs/robots.md).

- ``world.schema.json``: :mod:`iqlsim.worlds.schema` makes it (``python -m iqlsim.worlds.schema``
  writes it alone);
- ``robot.schema.json``: the robot file (:mod:`iqlsim.sim.robots`). Its keys are the loader's
  :data:`~iqlsim.sim.robots.ABOUT_KEYS`, each declared in :data:`ROBOT_ABOUT` here (a key the
  loader knows without a line there stops the generator), and its
  :data:`~iqlsim.sim.robots.ROBOT_FIELDS`, each a :class:`~iqlsim.sim.config.SimConfig` field
  whose type, range (:class:`~iqlsim.core.bounds.Bound`), default and help the schema repeats.
- ``sweep.schema.json``: the sweep file (:mod:`iqlsim.sweep.sweep_file`). Its keys are the
  reader's ``KEYS`` and ``MAP_KEYS``, each declared in :func:`sweep_keys` and :func:`map_keys`
  (an undeclared one stops the generator), with the reader's own tables for the values: the
  learners, state models and protocols, ``MAX_SEEDS``, the cell-size ranges, and for
  ``planner:`` and ``sim:`` the PlannerConfig and SimConfig fields but the excluded ones.

A schema checks what a file's text shows: keys, types, ranges, the rules between keys that the
text shows (a box chassis gives its length and width; a map has exactly one of world, ros,
movingai). What needs more only the loader can tell: values that do not make a robot together
(wheels outside the chassis), a path that does not exist, a robot file that does not load, a
sweep of more than a million runs. Where the schema is stricter than the loader, it asks for
the plainer form: a number written as a number, not a quoted string; ``true``/``false``, not
``yes``/``on``; text for ``title`` and ``notes``; an ASCII ``name`` (the loader takes any letter).

This module sits on the top floor (docs/architecture.md): it reads ``sim`` and ``worlds``, and
nothing imports it but its command and the tests.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

from iqlsim.core.bounds import Bound, field_bound
from iqlsim.planner.algorithms import LEARNERS
from iqlsim.planner.config import STATE_MODELS, PlannerConfig
from iqlsim.planner.protocols import PROTOCOLS
from iqlsim.sim import robots
from iqlsim.sim.config import SIM_CELL_SIZE_RANGE_M, SimConfig
from iqlsim.sim.fit import FIT
from iqlsim.sim.replan_config import ReplanConfig
from iqlsim.sweep import sweep_file
from iqlsim.worlds import schema as world_schema_module
from iqlsim.worlds.limits import CELL_SIZE_RANGE_M, OBSTACLE_SPEED, WALKER_COUNT

DRAFT = world_schema_module.DRAFT
ROBOT_SCHEMA_PATH = Path("docs") / "schema" / "robot.schema.json"
"""Where the robot file's schema is committed, from the repository's root."""
SWEEP_SCHEMA_PATH = Path("docs") / "schema" / "sweep.schema.json"
"""Where the sweep file's schema is committed, from the repository's root."""

_TEXT = {"type": "string", "pattern": "\\S"}  # the loader refuses a blank value
ROBOT_ABOUT: dict[str, dict[str, Any]] = {
    "name": {
        "type": "string",
        "pattern": "^[A-Za-z0-9_-]{1,64}$",
        "description": "the robot's plain name (letters, digits, _ and -), as --robot and the reports show it",
    },
    "title": {**_TEXT, "description": "the robot's full name, for example ROBOTIS TurtleBot3 Burger"},
    "sources": {
        "type": "array",
        "items": {**_TEXT, "description": "a URL or a document's name"},
        "minItems": 1,
        "description": "where the numbers come from (docs/robots.md lists each bundled robot's)",
    },
    "notes": {**_TEXT, "description": "free text: what the numbers leave out, estimates, caveats"},
}
"""The robot file's keys that are not SimConfig fields, written here (the loader checks them in
code, not declarations)."""


def range_schema(bound: Bound | None, whole: bool = False) -> dict[str, Any]:
    """A number's JSON Schema: an integer for a whole :class:`Bound` (or ``whole``), its ends."""
    schema: dict[str, Any] = {"type": "integer" if whole or (bound and bound.whole) else "number"}
    if bound is not None:
        schema.update(bound.json_schema())
    return schema


def field_schema(item: dataclasses.Field, hint: Any) -> dict[str, Any]:
    """A config field's JSON Schema: its type (float, int, bool or a Literal's choices), its
    range, its help as the description and its default."""
    if typing.get_origin(hint) is typing.Literal:
        schema: dict[str, Any] = {"enum": list(typing.get_args(hint))}
    elif hint is bool:
        schema = {"type": "boolean"}
    elif hint in (float, int):
        schema = range_schema(field_bound(item), whole=hint is int)
    elif hint is str:
        schema = {"type": "string"}
    else:
        raise ValueError(f"no JSON Schema for the field {item.name!r} of type {hint!r}")
    bound = field_bound(item)
    why = f"; {bound.interval()}: {bound.why}" if bound is not None and bound.why else ""
    schema["description"] = item.metadata.get("help", "") + why
    schema["default"] = item.default
    return schema


def robot_schema() -> dict[str, Any]:
    """The robot file's JSON Schema (draft 2020-12)."""
    missing = [key for key in robots.ABOUT_KEYS if key not in ROBOT_ABOUT]
    fields = {item.name: item for item in dataclasses.fields(SimConfig)}
    missing += [key for key in robots.ROBOT_FIELDS if key not in fields]
    if missing:
        raise ValueError(f"the loader knows keys the schema does not declare: {', '.join(missing)}")
    hints = typing.get_type_hints(SimConfig)
    properties = {key: ROBOT_ABOUT[key] for key in robots.ABOUT_KEYS}
    properties.update({key: field_schema(fields[key], hints[key]) for key in robots.ROBOT_FIELDS})
    # SimConfig.validate: a box chassis needs its length and width, both > 0 (their default is 0).
    positive = {"exclusiveMinimum": 0}
    box = {
        "if": {"properties": {"chassis_shape": {"const": "box"}}, "required": ["chassis_shape"]},
        "then": {
            "required": ["chassis_length_m", "chassis_width_m"],
            "properties": {"chassis_length_m": positive, "chassis_width_m": positive},
        },
    }
    return {
        "$schema": DRAFT,
        "title": "iqlsim robot file",
        "description": "A robot preset for iqlsim (docs/robots.md), generated by python -m iqlsim.schemas.",
        "type": "object",
        "properties": properties,
        "required": list(robots.REQUIRED_KEYS),
        "additionalProperties": False,
        "allOf": [box],
    }


def _words(one: dict[str, Any], description: str) -> dict[str, Any]:
    """A list of words, none twice, or one word alone (as the sweep reader's ``items`` takes)."""
    many = {"type": "array", "items": one, "minItems": 1, "uniqueItems": True}
    return {"description": description, "anyOf": [one, many]}


def _options(cls: type, excluded: tuple[str, ...], description: str) -> dict[str, Any]:
    """``planner:`` or ``sim:``: the config's fields but ``excluded``, each with its type and range."""
    hints = typing.get_type_hints(cls)
    fields = [item for item in dataclasses.fields(cls) if item.name not in excluded]
    return {
        "type": "object",
        "description": description,
        "properties": {item.name: field_schema(item, hints[item.name]) for item in fields},
        "additionalProperties": False,
    }


def _cell_size(description: str, ranges: list[tuple[float, float]]) -> dict[str, Any]:
    return {
        "type": "number",
        "minimum": min(low for low, _ in ranges),
        "maximum": max(high for _, high in ranges),
        "description": description,
    }


def sweep_keys() -> dict[str, dict[str, Any]]:
    """The sweep file's top-level keys, from the reader's tables (the learners, state models,
    protocols, seed count and cell sizes it checks against)."""
    protocol = {"type": "string", "pattern": f"^({'|'.join(PROTOCOLS)})(@[1-9][0-9]*)?$"}
    count = {"type": "integer", "minimum": 1, "maximum": sweep_file.MAX_SEEDS}
    return {
        "name": {
            "type": "string",
            "pattern": "^[A-Za-z0-9_.-]{1,64}$",
            "description": "the report's title, a plain name (default: the file's name)",
        },
        "description": {**_TEXT, "description": "the report's one line"},
        "maps": {
            "type": "array",
            "minItems": 1,
            "items": {
                "anyOf": [
                    {**_TEXT, "description": "a bundled world's name or a world file"},
                    {"$ref": "#/$defs/map"},
                ]
            },
            "description": "the maps to sweep: bundled world names, or world:/ros:/movingai: items (docs/sweeps.md)",
        },
        "planners": _words(
            {"enum": list(LEARNERS)}, "learners and the ablation's variants (default: the four learners)"
        ),
        "states": _words({"enum": list(STATE_MODELS)}, "state models (default: [cell])"),
        "protocols": _words(
            protocol, "training protocols, NAME or NAME@K (default: [anneal]); options go under planner:"
        ),
        "seeds": {
            "description": "a count (seeds 0 to N-1), or {first: S, count: N} (default: 30)",
            "anyOf": [
                count,
                {
                    "type": "object",
                    "properties": {
                        "first": {"type": "integer", "minimum": 0, "maximum": 2**32 - 1},
                        "count": count,
                    },
                    "required": ["count"],
                    "additionalProperties": False,
                },
            ],
        },
        "robots": _words(
            {**_TEXT}, "bundled robots or robot files (default: [default] with simulate, else none)"
        ),
        "simulate": {"type": "boolean", "default": False, "description": "drive every plan in pybullet"},
        "cell_size": {
            "description": "metres a cell, or fit (needs robots), for native worlds and MovingAI maps",
            "anyOf": [
                _cell_size("metres a cell", [CELL_SIZE_RANGE_M, SIM_CELL_SIZE_RANGE_M]),
                {"const": FIT},
            ],
        },
        "planner": _options(
            PlannerConfig, sweep_file.PLANNER_EXCLUDED, "PlannerConfig options set on top of each protocol"
        ),
        "sim": _options(SimConfig, sweep_file.SIM_EXCLUDED, "SimConfig options set on top of each robot"),
        "replan": _options(
            ReplanConfig,
            (),
            "sensing and online replanning for every drive (needs simulate; docs/replanning.md)",
        ),
    }


def map_keys() -> dict[str, dict[str, Any]]:
    """The keys of a ``maps`` item that is a mapping."""
    index = {"type": "integer", "minimum": 0, "maximum": 10**6}
    kinds = {
        "world": "a world file or a bundled world's name: one problem",
        "ros": "a map_server map (MAP.yaml), imported for each robot",
        "movingai": "a MovingAI .map file, with scen: and problems:",
    }
    return {
        **{kind: {**_TEXT, "description": kinds[kind]} for kind in sweep_file.MAP_KINDS},
        "family": {
            **_TEXT,
            "description": "maps of one family are counted together (default: the file's stem)",
        },
        "name": {**_TEXT, "description": "the problem's name (default: the file's stem)"},
        "scen": {**_TEXT, "description": "a MovingAI .scen file (movingai only)"},
        "problems": {
            "description": "the scen file's problems: all, A-B, or a list of indices (movingai only)",
            "anyOf": [
                {"const": "all"},
                {"type": "string", "pattern": "^\\s*[0-9]+\\s*-\\s*[0-9]+\\s*$"},
                index,
                {"type": "array", "items": index, "minItems": 1, "uniqueItems": True},
            ],
        },
        "cell_size": _cell_size("metres a cell of the imported ros map (ros only)", [CELL_SIZE_RANGE_M]),
        "walkers": {
            "type": "object",
            "description": "seeded random walkers: each problem once per walker seed, named NAME-wK",
            "properties": {
                "count": {
                    "type": "integer",
                    **WALKER_COUNT.json_schema(),
                    "description": "walkers a scenario",
                },
                "speed": {
                    "type": "number",
                    **OBSTACLE_SPEED.json_schema(),
                    "description": "their speed (m/s)",
                },
                "seeds": {
                    "type": "integer",
                    "minimum": 1,
                    "maximum": sweep_file.MAX_WALKER_SCENARIOS,
                    "description": "scenarios: walker seeds first_seed to first_seed + seeds - 1",
                },
                "first_seed": {
                    "type": "integer",
                    "minimum": 0,
                    "maximum": 2**32 - 1,
                    "description": "default 0",
                },
            },
            "required": ["count", "speed", "seeds"],
            "additionalProperties": False,
        },
    }


def sweep_schema() -> dict[str, Any]:
    """The sweep file's JSON Schema (draft 2020-12)."""
    top, entry = sweep_keys(), map_keys()
    missing = [key for key in sweep_file.KEYS if key not in top]
    missing += [f"maps: {key}" for key in sweep_file.MAP_KEYS if key not in entry]
    if missing:
        raise ValueError(f"the loader knows keys the schema does not declare: {', '.join(missing)}")
    only_with = [
        {
            "if": {"not": {"required": ["movingai"]}},
            "then": {"not": {"anyOf": [{"required": ["scen"]}, {"required": ["problems"]}]}},
        },
        {"if": {"not": {"required": ["ros"]}}, "then": {"not": {"required": ["cell_size"]}}},
    ]
    return {
        "$schema": DRAFT,
        "title": "iqlsim sweep file",
        "description": "A sweep for iqlsim (docs/sweeps.md), generated by python -m iqlsim.schemas.",
        "type": "object",
        "properties": {key: top[key] for key in sweep_file.KEYS},
        "required": ["maps"],
        "additionalProperties": False,
        "$defs": {
            "map": {
                "type": "object",
                "description": "one map: exactly one of world, ros, movingai",
                "properties": {key: entry[key] for key in sweep_file.MAP_KEYS},
                "additionalProperties": False,
                "oneOf": [{"required": [kind]} for kind in sweep_file.MAP_KINDS],
                "dependentRequired": {"problems": ["scen"]},
                "allOf": only_with,
            }
        },
    }


SCHEMAS: dict[Path, Callable[[], dict[str, Any]]] = {
    world_schema_module.SCHEMA_PATH: world_schema_module.world_schema,
    ROBOT_SCHEMA_PATH: robot_schema,
    SWEEP_SCHEMA_PATH: sweep_schema,
}
"""Every schema, by where it is committed from the repository's root."""


def schema_text(make: Callable[[], dict[str, Any]]) -> str:
    """A schema as the committed file holds it: declaration order, two spaces, a final newline
    (the same declarations give the same bytes)."""
    return json.dumps(make(), indent=2, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m iqlsim.schemas",
        description="write the JSON Schemas of the world, robot and sweep files",
    )
    parser.add_argument("--root", default=".", help="the repository's root (default: here)")
    parser.add_argument(
        "--check", action="store_true", help="only say whether the files are up to date (exit 1 if not)"
    )
    args = parser.parse_args(argv)
    stale = 0
    for relative, make in SCHEMAS.items():
        out = Path(args.root) / relative
        text = schema_text(make)
        if args.check:
            current = out.read_text(encoding="utf-8") if out.is_file() else None
            if current != text:
                print(f"{out}: out of date (python -m iqlsim.schemas writes it)", file=sys.stderr)
                stale += 1
            else:
                print(f"{out}: up to date")
            continue
        out.parent.mkdir(parents=True, exist_ok=True)
        temporary = out.with_name(f".{out.name}.tmp")
        temporary.write_text(text, encoding="utf-8")
        temporary.replace(out)  # atomic: an editor never reads half a schema
        print(f"wrote {out}")
    return 1 if stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
