"""``iqlsim report RESULTS.json --out DIR``: the report, CSV and figures again from saved results.

Nothing is trained or simulated: the runs of a ``compare`` (its ``results.json``) are read back
and every text and figure is drawn anew with the current report code. The physics sections come
from the measurements stored in the runs; the snapshots, which need the simulator, are linked
where they already are in ``--out`` (``compare`` writes them beside results.json).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from iqlsim.errors import UsageError
from iqlsim.io import check_out_dir
from iqlsim.physics import physics_sections, robots_of
from iqlsim.planner.config import ALGORITHMS, REFERENCES
from iqlsim.report import TABLE_ORDER, protocol_of

MAX_RESULTS_BYTES = 1 << 30


_RUN_FIELDS = {"world": str, "algo": str, "state": str, "seed": int, "converged": bool}


def _load_runs(path: Path) -> tuple[list[dict], str | None, dict[str, str], dict]:
    if not path.is_file():
        what = "no such file" if not path.exists() else "not a regular file"
        raise UsageError(f"{path}: {what} (give the results.json that 'iqlsim compare' wrote)")
    if path.stat().st_size > MAX_RESULTS_BYTES:
        raise UsageError(
            f"{path}: larger than {MAX_RESULTS_BYTES // 2**20} MiB, not a results.json of 'iqlsim compare'"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise UsageError(
            f"{path}: not a results.json ({type(exc).__name__}); give one that 'iqlsim compare' wrote"
        ) from None
    runs = data.get("runs") if isinstance(data, dict) else None
    if not isinstance(runs, list) or not runs:
        raise UsageError(f"{path}: has no 'runs' list (give a results.json of 'iqlsim compare')")
    for i, run in enumerate(runs):
        bad = [
            k
            for k, kind in _RUN_FIELDS.items()
            if not isinstance(run, dict) or not isinstance(run.get(k), kind)
        ]
        if not bad and not (isinstance(run.get("config"), dict) and "metrics" in run):
            bad = ["config", "metrics"]
        if bad:
            raise UsageError(
                f"{path}: run {i} lacks or mistypes {', '.join(bad)} (give a results.json of 'iqlsim compare')"
            )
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
    return runs, command if isinstance(command, str) else None, descriptions, extras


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


def run(args: argparse.Namespace) -> int:
    from iqlsim.commands.compare import write_report_files

    path = Path(args.results)
    runs, command, descriptions, extras = _load_runs(path)
    out = check_out_dir(args.out)
    worlds = _first_seen(r["world"] for r in runs)
    world_pairs = [
        (w, descriptions[w] if w in descriptions else _description(next(r for r in runs if r["world"] == w)))
        for w in worlds
    ]
    states = _first_seen(r["state"] for r in runs)
    present = {r["algo"] for r in runs if r["algo"] not in REFERENCES}
    algos = [a for a in TABLE_ORDER if a in present] + sorted(present - set(ALGORITHMS))
    protocols = _first_seen(protocol_of(r) for r in runs)
    sections: list[str] = []
    robots = robots_of(runs, extras.get("robots"))
    if any(r.get("physics") for r in runs):
        sections += physics_sections(runs, protocols, robots, extras.get("paths"))
        pictures = sorted(p.name for p in out.glob("driven_paths_*.png")) + sorted(
            p.name for p in out.glob("snapshot_*.png")
        )
        if pictures:
            sections.append(
                "\n".join(["## Snapshots", ""] + [f"![{name[:-4]}]({name})\n" for name in pictures])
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
        {},
        extras.get("robots", ()),
        extras.get("paths", ()),
    )
    print(f"wrote {out / 'report.md'}, results.json, results.csv and figures from {len(runs)} saved runs")
    return 0


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report", help="draw the report, CSV and figures again from a compare's results.json (no re-running)"
    )
    parser.add_argument("results", help="the results.json written by 'iqlsim compare'")
    parser.add_argument("--out", required=True, help="output directory (may be the results' own)")
    parser.set_defaults(func=run)
