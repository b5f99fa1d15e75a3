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
from iqlsim.physics import physics_report_section
from iqlsim.report import TABLE_ORDER, protocol_of
from planner.config import ALGORITHMS, REFERENCES


def _load_runs(path: Path) -> tuple[list[dict], str | None]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(
            f"{path}: no such file (give the results.json that 'iqlsim compare' wrote)"
        ) from None
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise UsageError(
            f"{path}: not a results.json ({type(exc).__name__}); give one that 'iqlsim compare' wrote"
        ) from None
    runs = data.get("runs") if isinstance(data, dict) else None
    needed = {"world", "algo", "state", "seed", "converged", "metrics"}
    if (
        not isinstance(runs, list)
        or not runs
        or not all(isinstance(r, dict) and needed <= set(r) for r in runs)
    ):
        raise UsageError(
            f"{path}: has no runs with {', '.join(sorted(needed))} (give a results.json of 'iqlsim compare')"
        )
    return runs, data.get("command")


def _first_seen(values) -> list:
    return list(dict.fromkeys(values))


def _description(run: dict) -> str:
    from worlds import resolve_world

    source = run.get("world_file") or run["world"]
    candidates = [source, Path(source).stem] if source.startswith("worlds/") else [source]
    for spec in candidates:
        try:
            return resolve_world(spec).description
        except Exception:  # noqa: BLE001 - a moved world file only costs its description
            continue
    return ""


def run(args: argparse.Namespace) -> int:
    from iqlsim.commands.compare import write_report_files

    path = Path(args.results)
    runs, command = _load_runs(path)
    out = check_out_dir(args.out)
    worlds = _first_seen(r["world"] for r in runs)
    world_pairs = [(w, _description(next(r for r in runs if r["world"] == w))) for w in worlds]
    states = _first_seen(r["state"] for r in runs)
    present = {r["algo"] for r in runs if r["algo"] not in REFERENCES}
    algos = [a for a in TABLE_ORDER if a in present] + sorted(present - set(ALGORITHMS))
    protocols = _first_seen(protocol_of(r) for r in runs)
    sections: list[str] = []
    if any(r.get("physics") for r in runs):
        several = len(protocols) > 1
        for protocol in protocols:
            section = physics_report_section([r for r in runs if protocol_of(r) == protocol])
            if several:
                section = section.replace(
                    "## Physics check (pybullet)", f"## Physics check (pybullet), protocol `{protocol}`", 1
                )
            sections.append(section)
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
        command or f"iqlsim report {path}",
        sections,
        {},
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
