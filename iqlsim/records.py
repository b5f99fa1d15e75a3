"""What a run record (a ``results.json`` run, a ``plan.json``) says, read one way everywhere.

The reports, the claims, the figures and the sweep summary all ask the same questions of a run:
its protocol, whether it counts in a table, and the value of a metric. They are answered here,
once:

* **Which runs count.** Under a protocol with a stop rule (``paper``, ``settled``, ...) a run
  counts when it converged: an unconverged run only hit its episode limit, and its last greedy
  path is not a learned result. Under a fixed-budget protocol (``anneal``) every run trains its
  whole budget and its final greedy path *is* its result: a run counts when that path reaches
  the goal (it has a plan).
* **Episodes and moves.** Under a stop rule, ``episodes`` is when it fired. Under a fixed budget
  it is the oracle's episodes to the learner's own optimum (:mod:`planner.oracle`), and every
  run counts (one with no plan never got there either); a run that never got there is
  *censored* at its budget, the least value consistent with "not within the budget". A mean over
  such values is a *restricted mean*: the mean time to the optimum with every run's time cut at
  a common horizon, and a lower bound on the mean with no cut. The comparisons cut both sides at
  one horizon (:func:`common_horizon`): the budget for episodes (the same for every learner of a
  block); for moves the fewest moves any censored run of either side made, since a censored run's
  moves are those of its whole budget, which depend on how long its episodes were.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from iqlsim.core.text import shown
from iqlsim.planner.config import REFERENCES

PAPER_PROTOCOL = "paper"
"""The protocol of a run that names none (results made before protocols existed)."""


def protocol_of(run: dict[str, Any]) -> str:
    """The run's protocol: its ``protocol`` key, else its configuration's, else the paper's."""
    return run.get("protocol") or (run.get("config") or {}).get("protocol") or PAPER_PROTOCOL


def protocols_in(runs: Sequence[dict[str, Any]]) -> list[str]:
    """The protocols of ``runs`` in first-seen order."""
    return list(dict.fromkeys(protocol_of(r) for r in runs))


def fixed_budget(run: dict[str, Any]) -> bool:
    """True when the run trained a fixed budget with no stop rule (judged by the oracle alone)."""
    return (run.get("config") or {}).get("stop_rule") == "none"


def has_plan(run: dict[str, Any]) -> bool:
    """The run's final greedy path reaches the goal (an exact reference always does)."""
    return bool(run.get("waypoints")) or run.get("metrics") is not None


def counted(run: dict[str, Any]) -> bool:
    """Whether the run's path enters a table (module docstring): converged under a stop rule,
    a plan under a fixed budget; every exact reference."""
    if run["algo"] in REFERENCES:
        return True
    return has_plan(run) if fixed_budget(run) else bool(run["converged"])


#: The metrics that count learning effort rather than measure a path.
EFFORT_METRICS = ("episodes", "total_steps")


def effort(run: dict[str, Any], key: str) -> tuple[float, bool] | None:
    """``episodes`` or ``total_steps`` of a run and whether it is censored (module docstring);
    None when the run does not count (an unconverged run under a stop rule)."""
    if fixed_budget(run):
        oracle = run.get("oracle") or {}
        reached = oracle.get("episodes_to_optimal")
        if reached is None:
            return float(run["episodes_trained" if key == "episodes" else "total_steps"]), True
        return float(reached if key == "episodes" else oracle["moves_to_optimal"]), False
    if not run["converged"]:
        return None
    return float(run[key]), False


def efforts(runs: Sequence[dict[str, Any]], key: str) -> list[tuple[float, bool]]:
    """(value, censored) of ``episodes`` or ``total_steps`` over the learner runs that count
    (:func:`effort`)."""
    return [e for r in runs if r["algo"] not in REFERENCES and (e := effort(r, key)) is not None]


def common_horizon(*sides: Sequence[tuple[float, bool]]) -> float:
    """The horizon at which efforts of several samples are comparable: the least value at which
    any of them is censored (infinity if none is)."""
    cut = [value for side in sides for value, censored in side if censored]
    return min(cut) if cut else float("inf")


def restricted(side: Sequence[tuple[float, bool]], horizon: float) -> list[float]:
    """``side``'s values cut at ``horizon`` (min(value, horizon)): comparable restricted means."""
    return [min(value, horizon) for value, _ in side]


def values(runs: Sequence[dict[str, Any]], key: str) -> list[float]:
    """A metric over the runs that count: ``episodes``/``total_steps`` (:func:`effort`,
    censored ones included), ``gap:NAME`` (the gaps to the references) or a path metric."""
    if key in EFFORT_METRICS:
        return [value for value, _ in efforts(runs, key)]
    chosen = [r for r in runs if counted(r)]
    if key.startswith("gap:"):
        return [float(r["gaps"][key[4:]]) for r in chosen if r.get("gaps") is not None]
    return [float(r["metrics"][key]) for r in chosen if r.get("metrics") is not None]


def censored(runs: Sequence[dict[str, Any]], key: str = "episodes") -> int:
    """How many of the learner runs of ``runs`` enter ``key`` censored at their budget."""
    return sum(1 for _, cut in efforts(runs, key) if cut)


# -- the format of a run record ---------------------------------------------------------------
RESULTS_FORMAT = 1
"""The version of ``results.json``'s layout, its ``format_version`` (written by ``compare`` and
``report``, checked by ``report``). Files written before it existed have none; their layout is
format 1's, so ``iqlsim report`` reads them as format 1 and says so in one line on stderr
(:mod:`iqlsim.commands.report`). A format it does not know is refused."""


def _finite(values) -> bool:
    """Whether the floats among ``values`` (a list, or a mapping's values) are all finite: their
    sum is (a NaN or an infinity makes it so; an overflow to infinity is checked one by one)."""
    kinds = set(map(type, values))
    if float not in kinds:
        return True
    total = sum(values) if kinds <= {int, float} else sum(x for x in values if type(x) is float)
    return math.isfinite(total) or all(math.isfinite(x) for x in values if type(x) is float)


def first_non_finite(value: Any, where: str = "") -> tuple[str, str] | None:
    """(where, ``NaN``/``Infinity``/``-Infinity``) of the first number in ``value`` (JSON data)
    that is not finite: JSON has none, so a file holding one was not written by iqlsim. A
    results file of hundreds of MB is mostly lists of numbers: each list is judged at once
    (:func:`_finite`), and the place is looked for only in one that is not."""
    stack = [(value, where)]
    while stack:
        item, place = stack.pop()
        if type(item) is dict:
            values, pairs = item.values(), list(item.items())
        elif type(item) is list:
            values, pairs = item, list(enumerate(item))
        else:
            if type(item) is float and not math.isfinite(item):
                return place, _non_finite_name(item)
            continue
        if not _finite(values):
            for key, child in pairs:
                if type(child) is float and not math.isfinite(child):
                    return _place(place, key), _non_finite_name(child)
        stack.extend(
            (child, _place(place, key)) for key, child in reversed(pairs) if type(child) in (dict, list)
        )
    return None


def _place(parent: str, key: Any) -> str:
    if isinstance(key, int):
        return f"{parent}[{key}]"
    return f"{parent}.{key}" if parent else str(key)


def _non_finite_name(number: float) -> str:
    return "NaN" if number != number else ("Infinity" if number > 0 else "-Infinity")


class _Nullable:
    def __init__(self, kind: Any):
        self.kind = kind


class _ListOf:
    def __init__(self, kind: Any, length: int | None = None):
        self.kind, self.length = kind, length


class _MapOf:
    """A mapping of any keys (a robot's name) to values of one kind."""

    def __init__(self, kind: Any):
        self.kind = kind


class _Optional:
    """A key that may be absent (files written before it existed)."""

    def __init__(self, kind: Any):
        self.kind = kind


_NUMBER = "a number"
_COUNT = "a count"
_WHEELS = {"left": _NUMBER, "right": _NUMBER, "total": _NUMBER}
_PHYSICS = {
    "reached_goal": bool,
    "failure": _Nullable(str),
    "collisions": _Optional(_Nullable(_COUNT)),
    "time_s": _Optional(_Nullable(_NUMBER)),
    "min_clearance_m": _Optional(_Nullable(_NUMBER)),
    "mean_clearance_m": _Optional(_Nullable(_NUMBER)),
    "distance_m": _Optional(_Nullable(_NUMBER)),
    "cross_track_max_m": _Optional(_Nullable(_NUMBER)),
    "cross_track_rms_m": _Optional(_Nullable(_NUMBER)),
    "heading_change_rad": _Optional(_Nullable(_NUMBER)),
    "time_at_torque_limit_s": _Optional(_Nullable(_NUMBER)),
    "time_near_obstacle_s": _Optional(_Nullable(_NUMBER)),
    "energy_j": _Optional(_Nullable(_WHEELS)),
    "torque_abs_integral_nms": _Optional(_Nullable(_WHEELS)),
    "torque_limit_used": _Optional(_Nullable(_WHEELS)),
    "torque_peak_nm": _Optional(_Nullable(_WHEELS)),
    "torque_rms_nm": _Optional(_Nullable(_WHEELS)),
    "driven_path_m": _Optional(_ListOf(_ListOf(_NUMBER, 2))),
    # A world's moving and unknown bodies (sim.result.MOVING_METRIC_KEYS): only for a world with
    # some, so results of a static world, and those from before the bodies were simulated, lack them.
    "min_clearance_moving_m": _Optional(_Nullable(_NUMBER)),
    "mean_clearance_moving_m": _Optional(_Nullable(_NUMBER)),
    "time_near_moving_s": _Optional(_Nullable(_NUMBER)),
    "collisions_moving": _Optional(_Nullable(_COUNT)),
    "collisions_moving_robot_fault": _Optional(_Nullable(_COUNT)),
    "collisions_moving_body_fault": _Optional(_Nullable(_COUNT)),
    "replans": _Optional(_Nullable(_COUNT)),  # an online replanner's count, where a run has one
}
_METRICS = {
    key: _NUMBER for key in ("cost", "length_cells", "mean_clearance_cells", "min_clearance_cells")
} | {
    key: _COUNT for key in ("near_obstacle_cells", "steps", "turns_45", "turns_90", "turns_135", "turns_180")
}
_ORACLE = {
    "curve": {
        "episodes": _ListOf(_COUNT),
        "moves": _ListOf(_COUNT),
        "relative_regret": _ListOf(_Nullable(_NUMBER)),
    },
    "episodes_to_optimal": _Nullable(_COUNT),
    "moves_to_optimal": _Nullable(_COUNT),
    "episodes_to_exact_optimal": _Optional(_Nullable(_COUNT)),
    "moves_to_exact_optimal": _Optional(_Nullable(_COUNT)),
    "final_relative_regret": _Nullable(_NUMBER),
    "reached_optimal": bool,
    "reached_exact_optimal": bool,
    "tolerance": _Optional(_NUMBER),
}
_REGRET = {
    "markov": bool,
    "optimal": bool,
    "optimum_reaches_goal": _Optional(bool),
    "optimum_return": _Nullable(_NUMBER),
    "path_return": _Nullable(_NUMBER),
    "regret": _Nullable(_NUMBER),
    "relative_regret": _Nullable(_NUMBER),
}


def _config_fields() -> dict[str, Any]:
    """A run's ``config``: every planner option of its declared kind where it is there (results
    written before an option existed lack it), the episode and step limits always."""
    import dataclasses

    from iqlsim.planner.config import PlannerConfig

    kinds = {"float": _NUMBER, "int": int, "bool": bool}
    fields = {f.name: _Optional(kinds.get(str(f.type), str)) for f in dataclasses.fields(PlannerConfig)}
    return {**fields, "max_episodes": _COUNT, "max_steps": _COUNT}


_CONFIG = _config_fields()
RUN_FIELDS: dict[str, Any] = {
    "world": str,
    "algo": str,
    "state": str,
    "seed": int,
    "converged": bool,
    "config": _CONFIG,
    "metrics": _Nullable(_METRICS),
    "episodes": _COUNT,
    "total_steps": _COUNT,
    "steps_per_episode": _ListOf(_COUNT),
    "protocol": _Optional(str),
    "episodes_trained": _COUNT,
    "plan_found": _Optional(bool),
    "gaps": _Optional(_Nullable({"cost_over_optimal": _NUMBER, "length_over_shortest_cells": _NUMBER})),
    "regret": _Optional(_Nullable(_REGRET)),
    "oracle": _Optional(_Nullable(_ORACLE)),
    "physics": _Optional(_Nullable(_MapOf(_PHYSICS))),
    "waypoints": _Optional(_ListOf(_ListOf(int, 2))),
    "waypoints_m": _Optional(_ListOf(_ListOf(_NUMBER, 2))),
    "cell_size_m": _Optional(_Nullable(_NUMBER)),
    "world_file": _Optional(_Nullable(str)),
}
"""The fields of a run record that the reports read, with their kinds: the run of a
``results.json`` (a :class:`planner.plan.PlanResult` dict, with ``physics`` by robot)."""
SWEEP_FIELDS: dict[str, Any] = {
    "key": str,
    "family": str,
    "problem": str,
    "map": _Optional(_Nullable(str)),
    "scen_optimal_length": _Optional(_Nullable(_NUMBER)),
}
"""What a sweep's record adds to a run's (docs/sweeps.md, "The run store")."""
ROBOT_FIELDS: dict[str, Any] = {
    "name": str,
    "title": str,
    "cell_size_m": _Optional(_MapOf(_Nullable(_NUMBER))),
    "clearance_needed_m": _Optional(_Nullable(_NUMBER)),
    "motor_torque_limit_nm": _Optional(_Nullable(_NUMBER)),
}
"""A robot of ``results.json``'s ``robots`` (:func:`iqlsim.physics.robot_entry`)."""
PATH_FIELDS: dict[str, Any] = {"label": str, "world": str, "physics": _MapOf(_PHYSICS)}
"""A path of another planner (``compare --path``) in ``results.json``'s ``paths``."""


def _kind_problem(value: Any, kind: Any, where: str) -> str | None:
    """What is wrong with ``value`` as a ``kind`` (None if nothing), naming the place."""
    if isinstance(kind, _Optional):
        kind = kind.kind
    if isinstance(kind, _Nullable):
        if value is None:
            return None
        kind = kind.kind
    if isinstance(kind, dict):
        if not isinstance(value, dict):
            return f"{where} is {_what(value)}, not a mapping"
        for key, inner in kind.items():
            place = f"{where}.{key}"
            if key not in value:
                if isinstance(inner, _Optional):
                    continue
                return f"{place} is missing"
            found = _kind_problem(value[key], inner, place)
            if found:
                return found
        return None
    if isinstance(kind, _MapOf):
        if not isinstance(value, dict):
            return f"{where} is {_what(value)}, not a mapping"
        for key, inner in value.items():
            found = _kind_problem(inner, kind.kind, f"{where}.{key}")
            if found:
                return found
        return None
    if isinstance(kind, _ListOf):
        if not isinstance(value, list):
            return f"{where} is {_what(value)}, not a list"
        if kind.length is not None and len(value) != kind.length:
            return f"{where} has {len(value)} items, not {kind.length}"
        if _plain_numbers(value, kind.kind):
            return None
        for index, item in enumerate(value):
            found = _kind_problem(item, kind.kind, f"{where}[{index}]")
            if found:
                return found
        return None
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if number and isinstance(value, float) and not math.isfinite(value):
        return f"{where} is {_non_finite_name(value)} (JSON has no such number: not a file iqlsim wrote)"
    if kind == _NUMBER:
        ok = number and value == value and value not in (float("inf"), float("-inf"))
    elif kind == _COUNT:
        ok = isinstance(value, int) and not isinstance(value, bool) and value >= 0
    elif kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, kind)
    if ok:
        return None
    name = (
        kind if isinstance(kind, str) else {str: "text", bool: "true or false", int: "a whole number"}[kind]
    )
    return f"{where} is {_what(value)}, not {name}"


def _plain_numbers(values: list, kind: Any) -> bool:
    """True when ``values`` are all of ``kind`` and ``kind`` is a plain number (a count, a whole
    number, a finite number, or one of these or null): judged for the whole list at once."""
    nullable = isinstance(kind, _Nullable)
    kind = kind.kind if nullable else kind
    kinds = set(map(type, values)) - ({type(None)} if nullable else set())
    numbers = [x for x in values if x is not None] if nullable else values
    if kind == _COUNT or kind is int:
        return kinds <= {int} and (kind is int or not numbers or min(numbers) >= 0)
    if kind == _NUMBER:
        return kinds <= {int, float} and _finite(numbers)
    return False


def _what(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true or false"
    if isinstance(value, (int, float)):
        return "NaN" if value != value else ("a number" if abs(value) != float("inf") else "infinite")
    if isinstance(value, str):
        return "text"
    return "a list" if isinstance(value, list) else "a mapping"


def field_problem(item: Any, fields: dict[str, Any]) -> str | None:
    """What keeps ``item`` from being a mapping of ``fields`` (the first field missing or of the
    wrong kind, as ``name is ...``), None if nothing."""
    if not isinstance(item, dict):
        return f"is {_what(item)}, not a mapping"
    found = _kind_problem(item, fields, "")
    return None if found is None else found.removeprefix(".")


def record_problem(run: Any, sweep: bool = False) -> str | None:
    """What keeps ``run`` from being read as a run record (:data:`RUN_FIELDS`, and with
    ``sweep`` :data:`SWEEP_FIELDS`): the first field missing or of the wrong kind, a number
    that is not finite, an algorithm or state model iqlsim does not know; None if nothing."""
    from iqlsim.planner.algorithms import ALL_ALGOS
    from iqlsim.planner.config import STATE_MODELS

    found = field_problem(run, {**RUN_FIELDS, **SWEEP_FIELDS} if sweep else RUN_FIELDS)
    if found:
        return found
    config = run["config"]
    if config.get("stop_rule") == "none" and config.get("epsilon_schedule") == "anneal":
        for key in ("anneal_start", "anneal_end"):
            if key not in config:
                return f"config.{key} is missing (a fixed budget with an annealed epsilon has it)"
    oracle = run.get("oracle") or {}
    if (oracle.get("episodes_to_optimal") is None) != (oracle.get("moves_to_optimal") is None):
        return "oracle.episodes_to_optimal and oracle.moves_to_optimal are not both counts, or both null"
    curve = oracle.get("curve")
    if (
        curve is not None
        and not len(curve["episodes"]) == len(curve["moves"]) == len(curve["relative_regret"]) > 0
    ):
        return (
            "oracle.curve's episodes, moves and relative_regret are not lists of one same length (at least 1)"
        )
    if run["metrics"] is not None and run.get("gaps") is None:  # a path has both (planner.plan)
        return "gaps is missing or null, though the run has a path (metrics)"
    regret = run.get("regret")
    if regret and (regret["regret"] is None) != (regret["relative_regret"] is None):  # None together
        return "regret.relative_regret and regret.regret are not both numbers, or both null"
    if run["algo"] not in ALL_ALGOS:
        return f"algo {shown(run['algo'], 40)} is not one iqlsim knows ({', '.join(ALL_ALGOS[:6])}, ...)"
    if run["state"] not in STATE_MODELS:
        return f"state {shown(run['state'], 40)} is not one of {', '.join(STATE_MODELS)}"
    return None
