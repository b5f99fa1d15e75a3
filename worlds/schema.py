"""The world file's JSON Schema, generated from the declarations the loader checks files against.

``python -m iqlsim.worlds.schema`` writes ``docs/schema/world.schema.json`` (``--check`` only
compares); the bundled world files name it in their first line
(``# yaml-language-server: $schema=../docs/schema/world.schema.json``), so an editor with a YAML
language server completes and checks their keys as they are typed.

Where each part comes from, so that the schema cannot drift from the loader:

- the top-level keys are :data:`worlds.world.KNOWN_KEYS` (a key the loader knows without a line
  in :data:`BASE_KEYS` or :data:`worlds.dynamics.ENTRY_SPECS` stops the generator);
- the sizes are :mod:`worlds.limits`' (the cell size, the grid side, the obstacles' numbers);
- every key of a ``moving:``, ``walkers:`` or ``unknown:`` entry is a field of its spec in
  :mod:`worlds.dynamics`, with the kind, range, default and meaning the reader uses.

The schema checks what a file's text can show: keys, types, ranges, which keys go together.
What needs the map (a path through a wall, an obstacle on the start, a goal out of reach) only
``iqlsim world validate`` can tell.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from iqlsim.core.bounds import Bound
from iqlsim.worlds.dynamics import (
    BOX,
    CYLINDER,
    ENTRY_SPECS,
    MAX_ENTRIES,
    MAX_PATH_POINTS,
    Key,
    declared_keys,
)
from iqlsim.worlds.limits import CELL_SIZE_RANGE_M, DEFAULT_CELL_SIZE_M, MAX_SIDE_CELLS
from iqlsim.worlds.world import GRID_CHARS, KNOWN_KEYS, NAME_PATTERN

SCHEMA_PATH = Path("docs") / "schema" / "world.schema.json"
"""Where the schema is committed, from the repository's root."""
DRAFT = "https://json-schema.org/draft/2020-12/schema"

_CELL = {"type": "array", "items": {"type": "integer"}, "minItems": 2, "maxItems": 2}
BASE_KEYS: dict[str, dict[str, Any]] = {
    "name": {
        "type": "string",
        "pattern": f"^{NAME_PATTERN.pattern}$",
        "description": "shown in reports and output file names (default: the file name)",
    },
    "description": {"type": "string", "description": "one line saying what the world is for"},
    "cell_size": {
        "type": "number",
        "minimum": CELL_SIZE_RANGE_M[0],
        "maximum": CELL_SIZE_RANGE_M[1],
        "default": DEFAULT_CELL_SIZE_M,
        "description": "metres per cell",
    },
    "grid": {
        "description": f"rows from the top (north), '.' free, '#' obstacle, 'S' start, 'G' goal; "
        f"at most {MAX_SIDE_CELLS} cells a side",
        "anyOf": [
            {"type": "string", "pattern": f"^[{GRID_CHARS}\\n]*$"},
            {
                "type": "array",
                "items": {"type": "string", "pattern": f"^[{GRID_CHARS}]*$"},
                "minItems": 1,
                "maxItems": MAX_SIDE_CELLS,
            },
        ],
    },
    "start": {**_CELL, "description": "the start cell [x, y], or 'S' in the grid"},
    "goal": {**_CELL, "description": "the goal cell [x, y], or 'G' in the grid"},
    "metadata": {"type": "object", "description": "free-form; importers keep the source map's data here"},
}
"""The static world's keys, written here (the loader checks them in code, not declarations)."""


def _bounded(schema: dict[str, Any], bound: Bound | None) -> dict[str, Any]:
    return schema if bound is None else {**schema, **bound.json_schema()}


def _pair(bound: Bound | None) -> dict[str, Any]:
    return {"type": "array", "items": _bounded({"type": "number"}, bound), "minItems": 2, "maxItems": 2}


def key_schema(key: Key, default: Any) -> dict[str, Any]:
    """The JSON Schema of one declared key."""
    if key.kind == "number":
        schema = _bounded({"type": "number"}, key.bound)
    elif key.kind == "integer":
        schema = _bounded({"type": "integer"}, key.bound)
    elif key.kind == "choice":
        schema = {"enum": list(key.choices)}
    elif key.kind == "name":
        schema = {"type": "string", "pattern": f"^{NAME_PATTERN.pattern}$"}
    elif key.kind in ("point", "pair"):
        schema = _pair(key.bound)
    elif key.kind == "points":
        schema = {"type": "array", "items": _pair(key.bound), "minItems": 2, "maxItems": MAX_PATH_POINTS}
    elif key.kind == "region":
        schema = {"type": "array", "items": _CELL, "minItems": 2, "maxItems": 2}
    else:
        raise ValueError(f"no JSON Schema for a key of kind {key.kind!r}")
    unit = f" ({key.unit})" if key.unit else ""
    schema["description"] = key.doc + unit
    if default is not dataclasses.MISSING and default is not None and default != "":
        schema["default"] = default
    return schema


def entry_schema(spec: type) -> dict[str, Any]:
    """The schema of one entry of a dynamic key: its declared keys, the required ones, and the
    keys that go together (one of ``path``/``path_m``, ``at``/``at_m``; a box's ``size``)."""
    keys = declared_keys(spec)
    schema: dict[str, Any] = {
        "type": "object",
        "description": (spec.__doc__ or "").strip().splitlines()[0],
        "properties": {name: key_schema(key, default) for name, key, default in keys},
        "required": [name for name, _, default in keys if default is dataclasses.MISSING],
        "additionalProperties": False,
    }
    names = {name for name, _, _ in keys}
    together = [(one, f"{one}_m") for one in ("path", "at") if one in names]
    shape_default = dict((name, default) for name, _, default in keys)["shape"]
    box = {"required": ["size"], "not": {"required": ["radius"]}}
    cylinder = {"not": {"required": ["size"]}}
    other = CYLINDER if shape_default == BOX else BOX
    rules = [{"oneOf": [{"required": [one]}, {"required": [metres]}]} for one, metres in together]
    rules.append(
        {
            "if": {"properties": {"shape": {"const": other}}, "required": ["shape"]},
            "then": box if other == BOX else cylinder,
            "else": box if shape_default == BOX else cylinder,
        }
    )
    schema["allOf"] = rules
    return schema


KIND_TEXT = {
    "number": "number",
    "integer": "whole number",
    "choice": "one of",
    "name": "plain name",
    "point": "[x, y]",
    "pair": "[length, width]",
    "points": "list of [x, y]",
    "region": "[[x0, y0], [x1, y1]]",
}


def entry_table(spec: type) -> str:
    """Markdown: every key of an entry with its kind, default, range and meaning, as
    docs/worlds.md holds it (a test keeps the page equal to the declarations)."""
    lines = ["| key | value | default | range | meaning |", "|---|---|---|---|---|"]
    for name, key, default in declared_keys(spec):
        kind = KIND_TEXT[key.kind] + (" " + ", ".join(f"`{c}`" for c in key.choices) if key.choices else "")
        if default is dataclasses.MISSING:
            shown_default = "required"
        elif default is None or default == "":
            shown_default = "-"
        else:
            shown_default = f"`{default}`"
        interval = (
            key.bound.interval().removeprefix("in ").removeprefix("a whole number from ") if key.bound else ""
        )
        unit = f" {key.unit}" if key.unit and interval else ""
        lines.append(f"| `{name}` | {kind} | {shown_default} | {interval}{unit} | {key.doc} |")
    return "\n".join(lines) + "\n"


def world_schema() -> dict[str, Any]:
    """The world file's JSON Schema (draft 2020-12)."""
    missing = [key for key in KNOWN_KEYS if key not in BASE_KEYS and key not in ENTRY_SPECS]
    if missing:
        raise ValueError(f"the loader knows keys the schema does not declare: {', '.join(missing)}")
    properties: dict[str, Any] = {}
    for key in KNOWN_KEYS:
        if key in BASE_KEYS:
            properties[key] = BASE_KEYS[key]
        else:
            properties[key] = {
                "type": ["array", "null"],
                "items": {"$ref": f"#/$defs/{key}"},
                "maxItems": MAX_ENTRIES,
                "description": ENTRY_SPECS[key].__doc__.strip().splitlines()[0],
            }
    return {
        "$schema": DRAFT,
        "title": "iqlsim world file",
        "description": "A grid world for iqlsim (docs/worlds.md), generated by python -m iqlsim.worlds.schema.",
        "type": "object",
        "properties": properties,
        "required": ["grid"],
        "additionalProperties": False,
        "$defs": {key: entry_schema(spec) for key, spec in ENTRY_SPECS.items()},
    }


def schema_text() -> str:
    """The schema as the committed file holds it: sorted by nothing but declaration order, two
    spaces, a final newline (the same declarations give the same bytes)."""
    return json.dumps(world_schema(), indent=2, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m iqlsim.worlds.schema", description="write the world file's JSON Schema"
    )
    parser.add_argument("--out", default=str(SCHEMA_PATH), help=f"where to write it ({SCHEMA_PATH})")
    parser.add_argument(
        "--check", action="store_true", help="only say whether the file is up to date (exit 1 if not)"
    )
    args = parser.parse_args(argv)
    out = Path(args.out)
    text = schema_text()
    if args.check:
        current = out.read_text(encoding="utf-8") if out.is_file() else None
        if current != text:
            print(f"{out}: out of date (python -m iqlsim.worlds.schema writes it)", file=sys.stderr)
            return 1
        print(f"{out}: up to date")
        return 0
    out.parent.mkdir(parents=True, exist_ok=True)
    temporary = out.with_name(f".{out.name}.tmp")
    temporary.write_text(text, encoding="utf-8")
    temporary.replace(out)  # atomic: an editor never reads half a schema
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
