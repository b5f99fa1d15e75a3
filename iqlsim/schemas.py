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

A schema checks what a file's text shows: keys, types, ranges, one rule between keys (a box
chassis gives its length and width). Values that do not make a robot together (wheels outside
the chassis, no mass left for the chassis) only the loader can tell. Where the schema is
stricter than the loader, it asks for the plainer form: a number written as a number, not a
quoted string; text for ``title`` and ``notes``; an ASCII ``name`` (the loader takes any letter).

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
from iqlsim.sim import robots
from iqlsim.sim.config import SimConfig
from iqlsim.worlds import schema as world_schema_module

DRAFT = world_schema_module.DRAFT
ROBOT_SCHEMA_PATH = Path("docs") / "schema" / "robot.schema.json"
"""Where the robot file's schema is committed, from the repository's root."""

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
        schema["exclusiveMinimum" if bound.low_open else "minimum"] = bound.low
        schema["exclusiveMaximum" if bound.high_open else "maximum"] = bound.high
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


SCHEMAS: dict[Path, Callable[[], dict[str, Any]]] = {
    world_schema_module.SCHEMA_PATH: world_schema_module.world_schema,
    ROBOT_SCHEMA_PATH: robot_schema,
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
