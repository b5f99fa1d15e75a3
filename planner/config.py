"""Every hyper-parameter of the four learners, in one typed and documented configuration.

The paper gives none of these values; ``docs/planner.md`` explains each default. Every field is
also a command-line option (``--field-name``), generated from this dataclass, and every number
declares its range here once (``iqlsim.core.bounds.Bound``), which the option, the sweep file and
:meth:`PlannerConfig.validate` all check.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from iqlsim.core.bounds import Bound, field_bound
from iqlsim.core.bounds import option as _f
from iqlsim.worlds.limits import MAX_SIDE_CELLS

ALGORITHMS = ("cql", "sarsa", "nnql", "iql")
REFERENCES = ("shortest", "optimal")
STATE_MODELS = ("cell", "cell_heading")


#: The largest episode or step count a run may ask for (the kernel counts in int64; a run of
#: 10 M episodes of 10 M moves is far past anything useful).
MAX_COUNT = 10_000_000
#: The least Boltzmann temperature: log2(e) / tau (planner.fastexp) stays finite above it.
MIN_TEMPERATURE = 1e-300
#: The largest reward, cost or potential scale: the Q values reach it / (1 - gamma), and float64
#: keeps the differences between them (what the greedy path follows) only so far; the paper's
#: are below 100. Beyond it, a cost of 1e308 overflowed to infinity and made the goal look unreachable.
MAX_REWARD = 1e6

_PROBABILITY = Bound(0.0, 1.0, "a probability")
_SHARE = Bound(0.0, 1.0, "a share of the episode budget")
_FACTOR = Bound(0.0, 1.0, "a factor per episode", low_open=True)
_TEMPERATURE = Bound(
    MIN_TEMPERATURE,
    MAX_REWARD,
    "below it Eq. 4's 1 / tau overflows; above it every move is equally likely",
)
_COST = Bound(0.0, MAX_REWARD, "a cost or a scale, at most a million: the Q values reach it / (1 - gamma)")
_REWARD = Bound(-MAX_REWARD, MAX_REWARD, "at most a million either way: the Q values reach it / (1 - gamma)")
_AUTO_COUNT = Bound(0, MAX_COUNT, "0 derives it from the map; 10 M is far past any run", whole=True)
_PER_UNIT = Bound(0.0, MAX_COUNT, "a budget per move or cell, at most the largest count", low_open=True)


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names the option and the fix."""


@dataclass(frozen=True)
class PlannerConfig:
    """Hyper-parameters of the grid learners (CQL, SARSA, NNQL, IQL) and their rewards."""

    protocol: str = _f(
        "anneal",
        "training protocol (exploration, budget and stop rule), see planner/protocols.py: anneal, settled, "
        "paper, factorial, constant, or NAME@K with window K; sets the protocol's fields, which explicit "
        "options override",
    )
    state: Literal["cell", "cell_heading"] = _f(
        "cell", "learner state: the grid cell (the paper's) or the cell plus the previous move"
    )
    alpha: float = _f(
        0.5,
        "learning rate of the Bellman update (Eq. 1)",
        Bound(0.0, 1.0, "a step size: 1 replaces the old value", low_open=True),
    )
    alpha_decay: float = _f(
        0.0,
        "step size of the n-th update of a pair is alpha / n^alpha_decay (0: constant alpha, Eq. 1)",
        Bound(0.0, 1.0, "1 averages the targets; 0.5-1 meets Robbins-Monro"),
    )
    gamma: float = _f(
        0.95,
        "discount factor (Eq. 1, Eq. 3)",
        Bound(
            0.0, 1.0, "the exact optimum (value iteration) needs discounting", low_open=True, high_open=True
        ),
    )
    epsilon: float = _f(1.0, "exploration probability of the first episode (Alg. 3)", _PROBABILITY)
    epsilon_schedule: Literal["anneal", "harmonic", "factorial", "constant", "exponential"] = _f(
        "anneal",
        "epsilon in episode i: anneal (epsilon until anneal_start of the budget, linear to epsilon_min by "
        "anneal_end, then epsilon_min), harmonic eps/i, factorial (Alg. 3's 'eps = eps/i' applied "
        "cumulatively), constant, exponential eps * epsilon_decay^(i-1)",
    )
    epsilon_decay: float = _f(
        0.995, "exponential schedule: epsilon is multiplied by this after every episode", _FACTOR
    )
    epsilon_min: float = _f(
        0.0, "exploration floor: epsilon never falls below this (0: exploration may die)", _PROBABILITY
    )
    anneal_start: float = _f(
        0.4,
        "anneal schedules: the share of the episode budget explored at epsilon (and tau) before they fall",
        _SHARE,
    )
    anneal_end: float = _f(
        0.8,
        "anneal schedules: the share of the budget by which epsilon is at epsilon_min and tau at "
        "temperature_min; the rest of the budget is the greedy tail",
        _SHARE,
    )
    temperature: float = _f(2.0, "Boltzmann temperature tau of the first episode (Eq. 4)", _TEMPERATURE)
    temperature_schedule: Literal["anneal", "episode"] = _f(
        "anneal",
        "tau in episode i: anneal (tau until anneal_start of the budget, geometric to temperature_min by "
        "anneal_end, as epsilon's anneal) or episode (tau * temperature_decay^(i-1))",
    )
    temperature_decay: float = _f(
        0.9, "temperature_schedule episode: tau is multiplied by this after every episode", _FACTOR
    )
    temperature_min: float = _f(0.05, "tau never falls below this", _TEMPERATURE)
    heuristic_tries: int = _f(
        3,
        "Alg. 2: heuristic (Alg. 1) tries before falling back to a uniform legal move",
        Bound(1, 100, "Alg. 2 uses 3; each try is a random draw per step", whole=True),
    )
    goal_reward: float = _f(100.0, "reward for the move that reaches the goal", _REWARD)
    collision_reward: float = _f(
        -10.0, "reward for a move into an obstacle, off the grid or across a corner", _REWARD
    )
    step_cost: float = _f(1.0, "cost per cell travelled (a diagonal move costs sqrt(2) times this)", _COST)
    turn_cost_45: float = _f(0.5, "Alg. 4 (IQL only): extra cost of a 45-degree turn", _COST)
    turn_cost_90: float = _f(2.0, "Alg. 4 (IQL only): extra cost of a 90-degree turn", _COST)
    turn_cost_135: float = _f(4.0, "Alg. 4 (IQL only): extra cost of a 135-degree turn", _COST)
    turn_cost_180: float = _f(8.0, "Alg. 4 (IQL only): extra cost of a 180-degree turn", _COST)
    near_obstacle_cost: float = _f(
        1.0, "Alg. 4 (IQL only): extra cost of moving into a cell near an obstacle", _COST
    )
    near_obstacle_cells: float = _f(
        2.0,
        "Alg. 4: a cell is near an obstacle when its clearance is below this",
        Bound(0.0, MAX_SIDE_CELLS, "a world is at most 256 cells a side"),
    )
    field_attraction: float = _f(20.0, "Eq. 2: scale of the attractive potential k/(d_goal + 1)", _COST)
    field_repulsion: float = _f(2.0, "Eq. 2: scale of the repulsive potential -k/d_obstacle", _COST)
    field_repels_border: bool = _f(True, "Eq. 2: the cells just outside the grid repel like obstacles")
    nn_prior: Literal["reward", "free"] = _f(
        "reward",
        "NNQL's prior scale: reward = Song et al.'s settled activity as the discounted goal reward along the "
        "shortest route (goal_reward * gamma^(moves-1)); free = nn_scale * nn_decay^(length)",
    )
    nn_decay: float = _f(
        0.9,
        "NNQL (nn_prior free): activity kept per cell of wave travel in the wave-expansion network",
        Bound(0.0, 1.0, "a share kept per cell", low_open=True, high_open=True),
    )
    nn_scale: float = _f(20.0, "NNQL (nn_prior free): Q0(s,a) = r(s,a) + gamma * nn_scale * x(s')", _COST)
    exploring_starts: float = _f(
        0.0,
        "probability that an episode starts at a uniformly drawn free cell instead of the start (exploring "
        "starts; 0: every episode starts at the start, as in the paper)",
        _PROBABILITY,
    )
    max_episodes: int = _f(
        0,
        "the episode budget: a run stops after this many episodes, or earlier if its stop rule fires (0: from "
        "the map, episodes_per_move per move of the start-goal route, planner/budget.py)",
        _AUTO_COUNT,
    )
    episodes_per_move: float = _f(
        400.0,
        "max_episodes 0: episodes allowed per move of the route from start to goal (at least 25 moves)",
        _PER_UNIT,
    )
    max_derived_episodes: int = _f(
        20_000,
        "max_episodes 0: at most this many episodes however long the route (0: no cap); the anneal protocol "
        "caps at 20,000, twice the paper's worlds, where uniform exploration's long episodes on a large map "
        "would cost minutes for nothing (docs/planner.md, 'Budgets')",
        Bound(0, MAX_COUNT, "0 is no cap; 10 M is far past any run", whole=True),
    )
    max_steps: int = _f(
        0,
        "an episode is cut (truncated, not terminal) after this many moves (0: from the map, "
        "steps_per_free_cell per free cell, at least 1000)",
        _AUTO_COUNT,
    )
    steps_per_free_cell: float = _f(
        8.0, "max_steps 0: moves an episode may take per free cell of the map", _PER_UNIT
    )
    convergence_window: int = _f(
        30,
        "K: converged once the greedy path reaches the goal unchanged K episodes running",
        Bound(1, MAX_COUNT, "episodes, at most the largest count", whole=True),
    )
    stop_rule: Literal["path", "path_values", "return", "none"] = _f(
        "none",
        "none = train the whole budget (judged by the oracle, optimum_tolerance); or stop early, converged, "
        "when K episodes running: path = the same goal-reaching greedy path; path_values = that and no Q entry "
        "at its states moved more than value_tolerance; return = the greedy path's discounted return (an "
        "evaluation rollout) stayed within value_tolerance",
    )
    value_tolerance: float = _f(
        0.05,
        "stop rules path_values and return: the largest change allowed within the window (reward units)",
        Bound(0.0, MAX_REWARD, "in reward units, at most the largest reward", low_open=True),
    )

    optimum_tolerance: float = _f(
        0.01,
        "the oracle: a greedy path whose return is within this share of its learner's own exact optimum "
        "counts as optimal (episodes_to_optimal: the first episode from which it stays so to the end)",
        Bound(0.0, 1.0, "a share of the optimum's return", low_open=True),
    )

    def validate(self) -> PlannerConfig:
        """Raise :class:`ConfigError` for values no learner can use (a number outside its
        field's range, or an unknown protocol); returns self."""
        from iqlsim.planner.protocols import parse_protocol  # protocols builds on this module

        parse_protocol(self.protocol)
        for item in dataclasses.fields(self):
            bound = field_bound(item)
            if bound is not None:
                refusal = bound.message("--" + item.name.replace("_", "-"), getattr(self, item.name))
                if refusal:
                    raise ConfigError(refusal)
        annealed = "anneal" in (self.epsilon_schedule, self.temperature_schedule)
        if annealed and self.anneal_end < self.anneal_start:
            raise ConfigError(
                f"--anneal-end {self.anneal_end:g} is before --anneal-start {self.anneal_start:g}: the anneal "
                "phase must end after it starts (give --anneal-end at least --anneal-start)"
            )
        return self

    @property
    def turn_costs(self) -> tuple[float, float, float, float, float]:
        """Cost by turn class 0..4 (straight, 45, 90, 135, 180 degrees)."""
        return (0.0, self.turn_cost_45, self.turn_cost_90, self.turn_cost_135, self.turn_cost_180)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PlannerConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(
                f"unknown planner option(s) {', '.join(unknown)}: known are {', '.join(sorted(known))}"
            )
        return cls(**values).validate()
