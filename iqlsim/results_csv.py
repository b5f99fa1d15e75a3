"""``results.csv``: every run record as one flat row (the scalar fields, then metrics, gaps,
regret, the oracle and physics, nested keys joined with dots), for a spreadsheet."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from iqlsim.records import protocol_of


def _flat(prefix: str, value: Any) -> dict[str, Any]:
    """Scalars of a nested dict as ``prefix.key`` (one level of per-wheel dicts included)."""
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for key, item in value.items():
            out.update(_flat(f"{prefix}.{key}" if prefix else key, item))
        return out
    if isinstance(value, list):
        return {}
    return {prefix: value}


def csv_rows(runs: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """Flat rows for ``results.csv``: the scalar fields, then metrics, gaps and physics (per-wheel
    figures as ``physics.torque_rms_nm.left`` and so on); lists such as paths are left out."""
    scalar = [
        "world",
        "algo",
        "protocol",
        "state",
        "seed",
        "converged",
        "episodes",
        "episodes_trained",
        "total_steps",
    ]
    flats = []
    for r in runs:
        flat = _flat("", r.get("metrics") or {})
        for group in ("gaps", "regret", "oracle", "physics"):
            flat.update(_flat(group, r.get(group) or {}))
        flats.append(flat)
    nested = sorted({k for flat in flats for k in flat}, key=lambda k: (k.count("."), k.split(".")[0], k))
    rows = []
    for r, flat in zip(runs, flats):
        row = [protocol_of(r) if k == "protocol" else r[k] for k in scalar]
        for key in nested:
            value = flat.get(key, "")
            row.append("" if value is None or (isinstance(value, float) and math.isnan(value)) else value)
        rows.append(row)
    return scalar + nested, rows
