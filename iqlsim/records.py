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

from collections.abc import Sequence
from typing import Any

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
