"""``iqlsim report RESULTS.json --out DIR``: the report, CSV and figures again from saved results.

Nothing is trained or simulated: the runs of a ``compare`` (its ``results.json``) are read back
and every text and figure is drawn anew with the current report code. The physics sections come
from the measurements stored in the runs, and the driven-path figures (PNG and SVG, as every
figure) from the driven paths they stored; the snapshots, which need the simulator, are linked
where they already are in ``--out`` (``compare`` writes them beside results.json).

The results are checked before anything is drawn (:func:`_load_runs`). results.json carries its
layout's version, ``format_version`` (:data:`iqlsim.records.RESULTS_FORMAT`, 1); a file of
another version is refused. A file without one was written before results.json carried one, in
format 1's layout: it is read as format 1, and one line on stderr says so (the results.json that
``report`` writes beside the report carries the version). Every run must be a run record
(:func:`iqlsim.records.record_problem`), and no number may be NaN or infinite.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from iqlsim.commands.common import runs_counted
from iqlsim.errors import UsageError
from iqlsim.planner.algorithms import LEARNERS
from iqlsim.planner.config import REFERENCES
from iqlsim.worlds.inputs import InputError, load_json, read_bytes

MAX_RESULTS_BYTES = 1 << 30
HEAD_BYTES = 1 << 20
"""How much of a results file is read before the whole is parsed: enough for the members that
``compare`` writes before its runs (it sorts the keys: ``format_version`` comes before ``runs``)
and for the first run, so that a file of another format, or whose runs are not run records, is
refused at once, however large it is."""
_FIX = "give the results.json that 'iqlsim compare' wrote"
_NOT_READ = object()


def _refusal(path: Path, message: str, fix: str = _FIX) -> UsageError:
    return UsageError(f"{path}: {message} ({fix})")


def _check_version(path: Path, version) -> None:
    """Refuse a ``format_version`` other than :data:`iqlsim.records.RESULTS_FORMAT`."""
    from iqlsim.records import RESULTS_FORMAT
    from iqlsim.worlds.inputs import shown

    if type(version) is int and version == RESULTS_FORMAT:
        return
    if type(version) is int and version > RESULTS_FORMAT:
        raise _refusal(
            path,
            f"is results format {version}, newer than the format {RESULTS_FORMAT} this iqlsim reads",
            "read it with the iqlsim that wrote it, or a newer one",
        )
    raise _refusal(
        path,
        f"its format_version {shown(version, 24)} is not a results format (this iqlsim reads {RESULTS_FORMAT})",
    )


def _head(data: bytes) -> tuple[dict, object]:
    """The top-level members of ``data`` before its ``runs``, and its first run (``_NOT_READ`` if
    the head does not show one), read from the first :data:`HEAD_BYTES` without parsing the
    whole; what cannot be read there is left to the full parse."""
    import json
    import re

    text = data[:HEAD_BYTES].decode("utf-8", errors="ignore")
    space = re.compile(r"[ \t\n\r]*")
    decoder = json.JSONDecoder()
    members: dict = {}
    try:
        at = space.match(text, 0).end()
        if text[at : at + 1] != "{":
            return members, _NOT_READ
        at += 1
        while True:
            at = space.match(text, at).end()
            if text[at : at + 1] != '"':
                break
            key, at = decoder.raw_decode(text, at)
            at = space.match(text, at).end()
            if text[at : at + 1] != ":":
                break
            at = space.match(text, at + 1).end()
            if key == "runs":
                if text[at : at + 1] == "[":
                    at = space.match(text, at + 1).end()
                    if text[at : at + 1] not in ("]", ""):
                        return members, decoder.raw_decode(text, at)[0]
                break
            members[key], at = decoder.raw_decode(text, at)
            at = space.match(text, at).end()
            if text[at : at + 1] != ",":
                break
            at += 1
    except (ValueError, RecursionError):  # (JSONDecodeError is a ValueError) the full parse says where
        pass
    return members, _NOT_READ


def _may_hold_non_finite(raw: bytes) -> bool:
    """Whether JSON text can hold a number that is not finite: Python's reader takes ``NaN``,
    ``Infinity`` and ``-Infinity``, and a float too large for a double (an exponent of three
    digits, or hundreds of digits) becomes an infinity. Without any of these (as in every file
    iqlsim writes) the parsed value need not be walked."""
    import re

    return b"NaN" in raw or b"Infinity" in raw or re.search(rb"[eE]\+?[0-9]{3}|[0-9]{300}", raw) is not None


def _run_refusal(path: Path, index: int, problem: str) -> UsageError:
    place = f"runs[{index}]"
    return _refusal(path, f"{place} {problem}" if problem.startswith("is ") else f"{place}.{problem}")


def _load_runs(path: Path) -> tuple[list[dict], str | None, dict[str, str], dict]:
    """The runs of a results file and what the report needs beside them, every run checked as a
    run record (:func:`iqlsim.records.record_problem`: the fields the report reads, finite
    numbers, known algorithms and states) and the file's ``format_version`` as format 1's; a
    file without one (written before results.json carried one) is read as format 1, and said so
    in one line on stderr. The version and the first run are checked before the whole file is
    parsed (:func:`_head`)."""
    from iqlsim.records import RESULTS_FORMAT, first_non_finite, record_problem

    try:
        raw = read_bytes(path, "results", MAX_RESULTS_BYTES, missing=_FIX, too_big=_FIX)
        head, first = _head(raw)
        if "format_version" in head:
            _check_version(path, head["format_version"])
        if first is not _NOT_READ:
            problem = record_problem(first)
            if problem is None and (where := first_non_finite(first)) is not None:
                problem = f"{where[0]} is {where[1]} (JSON has no such number: not a file iqlsim wrote)"
            if problem is not None:
                raise _run_refusal(path, 0, problem)
        data = load_json(raw, str(path), "results", _FIX)
    except InputError as exc:
        raise UsageError(str(exc)) from None
    if not isinstance(data, dict):
        raise _refusal(path, "is not a results file (a JSON object with a 'runs' list)")
    if "format_version" in data:
        _check_version(path, data["format_version"])
    runs = data.get("runs")
    if not isinstance(runs, list) or not runs:
        raise _refusal(path, "has no 'runs' list")
    for i, run in enumerate(runs):
        problem = record_problem(run)
        if problem is not None:
            raise _run_refusal(path, i, problem)
    where = first_non_finite(data) if _may_hold_non_finite(raw) else None
    if where is not None:
        raise _refusal(path, f"{where[0]} is {where[1]} (JSON has no such number: not a file iqlsim wrote)")
    command = data.get("command")
    descriptions = {}
    for item in data.get("worlds") or []:
        if (
            isinstance(item, dict)
            and isinstance(item.get("name"), str)
            and isinstance(item.get("description"), str)
        ):
            descriptions[item["name"]] = item["description"]
    extras = {key: data[key] for key in ("robots", "paths") if isinstance(data.get(key), list)}
    _check_extras(path, extras)
    if "format_version" not in data:  # said once it is read: a refusal stays one line
        print(
            f"iqlsim report: {path} has no format_version (written before results.json carried one): read as "
            f"format {RESULTS_FORMAT}",
            file=sys.stderr,
        )
    return runs, command if isinstance(command, str) else None, descriptions, extras


def _check_extras(path: Path, extras: dict) -> None:
    """The robots and the other planners' paths (``compare --path``) beside the runs: the
    fields the physics sections read."""
    from iqlsim.records import PATH_FIELDS, ROBOT_FIELDS, field_problem

    for key, fields in (("robots", ROBOT_FIELDS), ("paths", PATH_FIELDS)):
        for i, item in enumerate(extras.get(key, ())):
            problem = field_problem(item, fields)
            if problem is not None:
                place = f"{key}[{i}]"
                raise _refusal(
                    path, f"{place} {problem}" if problem.startswith("is ") else f"{place}.{problem}"
                )


def _first_seen(values) -> list:
    return list(dict.fromkeys(values))


def _description(run: dict) -> str:
    """A bundled world's description (results name bundled worlds as worlds/NAME.yaml); other
    world files are not opened: a results file may come from anywhere."""
    from iqlsim.worlds.world import bundled_world_names, resolve_world

    source = run.get("world_file")
    if (
        isinstance(source, str)
        and source.startswith("worlds/")
        and Path(source).stem in bundled_world_names()
    ):
        return resolve_world(Path(source).stem).description
    return ""


def _drive_world(run: dict, robot: dict):
    """The world ``run`` was driven on by ``robot`` (a results file's robot entry), for drawing
    its driven paths: its world file (a bundled one by name, any other only if it is there to
    read and still holds a world of that name) at the cell size that robot drove on (each robot
    of ``--cell-size fit`` has its own), else the run's; None if it cannot be read (the picture
    is then linked as it is, if it is in ``--out``)."""
    from iqlsim.worlds.world import WorldError, bundled_world_names, load_world, resolve_world

    source = run.get("world_file")
    sizes = robot.get("cell_size_m")
    cell_size = sizes.get(run["world"]) if isinstance(sizes, dict) else None
    if cell_size is None:
        cell_size = run.get("cell_size_m")
    if not isinstance(source, str):
        return None
    try:
        if source.startswith("worlds/") and Path(source).stem in bundled_world_names():
            world = resolve_world(Path(source).stem)
        elif Path(source).is_file():
            world = load_world(source)
        else:
            return None
    except (WorldError, OSError):
        return None
    if world.name != run["world"]:
        return None
    if isinstance(cell_size, (int, float)) and not isinstance(cell_size, bool) and cell_size > 0:
        world = dataclasses.replace(world, cell_size_m=float(cell_size))
    return world


def _pictures(runs, worlds, states, algos, protocols, robots, out: Path, source: Path | None = None):
    """The report's snapshots section, as ``compare --simulate`` writes it, and the driven-path
    figures drawn again from the driven paths the runs saved ({file name: (PNG, SVG), or a
    snapshot's bytes}). The snapshots need the simulator: they are linked where they are already
    in ``out``, and copied from ``source`` (the results' own folder) into a new ``out``; the
    third value counts those found in neither."""
    from iqlsim.io import encode_figure
    from iqlsim.physics import driven_paths_figure, driven_paths_title, for_robot, picture_tag, snapshot_alt
    from iqlsim.progress import CountProgress
    from iqlsim.records import protocol_of

    lines = ["## Snapshots", ""]
    pictures: dict[str, tuple[bytes, bytes] | bytes] = {}
    missing = 0
    drawing = CountProgress("iqlsim report", "drawing the driven paths", None, "figures")
    several = len(protocols) > 1
    for robot in robots:
        name = robot["name"]
        mine = [r for r in for_robot(runs, name) if r.get("physics")]
        for protocol in protocols:
            tag = picture_tag(name, len(robots) > 1, protocol, several)
            for state in states:
                for world in worlds:
                    group = [
                        r
                        for r in mine
                        if protocol_of(r) == protocol and r["world"] == world and r["state"] == state
                    ]
                    if not group:
                        continue
                    picture = f"driven_paths_{tag}{world}_{state}.png"
                    title = driven_paths_title(world, state, name, protocol if several else None)
                    drawn_on = _drive_world(group[0], robot)
                    if drawn_on is not None:
                        pictures[picture] = encode_figure(driven_paths_figure(drawn_on, group, title))
                        drawing.update()
                    if picture in pictures or (out / picture).is_file():
                        lines += [f"![{title}]({picture})", ""]
                    for algo in [*algos, *REFERENCES]:
                        snapshot = f"snapshot_{tag}{world}_{state}_{algo}.png"
                        found = _snapshot(snapshot, out, source)
                        if found is None:
                            missing += any(r["algo"] == algo for r in group)
                            continue
                        if found:
                            pictures[snapshot] = found
                        lines += [f"![{snapshot_alt(algo, name, world, state)}]({snapshot})", ""]
    drawing.close()
    return ("\n".join(lines) if len(lines) > 2 else ""), pictures, missing


MAX_SNAPSHOT_BYTES = 16 * 1024 * 1024
"""Largest snapshot copied from the results' folder (a 1,024 px snapshot is about 1 MB)."""


def _snapshot(name: str, out: Path, source: Path | None) -> bytes | None:
    """``b""`` where ``out`` already holds the snapshot, its bytes where the results' folder does
    (a PNG, a regular file, not too large), else None."""
    import stat

    if (out / name).is_file():
        return b""
    if source is None:
        return None
    try:
        info = (source / name).lstat()
    except OSError:
        return None
    if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_SNAPSHOT_BYTES:
        return None
    data = (source / name).read_bytes()
    return data if data.startswith(b"\x89PNG\r\n\x1a\n") else None


def run(args: argparse.Namespace) -> int:
    from iqlsim.commands.compare import check_report_outputs, write_report_files
    from iqlsim.io import check_out_dir
    from iqlsim.physics import physics_sections, robots_of
    from iqlsim.records import protocol_of
    from iqlsim.roles import TABLE_ORDER

    path = Path(args.results)
    runs, command, descriptions, extras = _load_runs(path)
    out = check_report_outputs(check_out_dir(args.out))  # before the figures are drawn
    worlds = _first_seen(r["world"] for r in runs)
    world_pairs = [
        (w, descriptions[w] if w in descriptions else _description(next(r for r in runs if r["world"] == w)))
        for w in worlds
    ]
    states = _first_seen(r["state"] for r in runs)
    present = {r["algo"] for r in runs if r["algo"] not in REFERENCES}
    # the paper's order, then the ablation's variants in the learner table's order, then the rest
    known = [a for a in LEARNERS if a not in TABLE_ORDER]
    algos = [a for a in (*TABLE_ORDER, *known) if a in present] + sorted(present - set(LEARNERS))
    protocols = _first_seen(protocol_of(r) for r in runs)
    sections: list[str] = []
    robots = robots_of(runs, extras.get("robots"))
    pictures: dict[str, tuple[bytes, bytes]] = {}
    if any(r.get("physics") for r in runs):
        sections += physics_sections(runs, protocols, robots, extras.get("paths"))
        section, pictures, missing = _pictures(
            runs, worlds, states, algos, protocols, robots, out, path.resolve().parent
        )
        if section:
            sections.append(section)
        if missing:
            print(
                f"iqlsim report: {missing} snapshot(s) are neither in {out} nor beside {path}: the report "
                "links none of them (snapshots need the simulator: 'iqlsim compare --simulate' draws them)",
                file=sys.stderr,
            )
    write_report_files(
        out,
        runs,
        world_pairs,
        states,
        algos,
        protocols,
        command,
        sections,
        pictures,
        extras.get("robots", ()),
        extras.get("paths", ()),
    )
    print(f"wrote {out / 'report.md'}, results.json, results.csv and figures ({runs_counted(runs)})")
    return 0


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report", help="draw the report, CSV and figures again from a compare's results.json (no re-running)"
    )
    parser.add_argument("results", help="the results.json written by 'iqlsim compare'")
    parser.add_argument("--out", required=True, help="output directory (may be the results' own)")
    parser.set_defaults(func=run)
