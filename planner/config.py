"""Every hyper-parameter of the four learners, in one typed and documented configuration.

The paper gives none of these values; ``docs/planner.md`` explains each default. Every field is
also a command-line option (``--field-name``), generated from this dataclass.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

ALGORITHMS = ("cql", "sarsa", "nnql", "iql")
REFERENCES = ("shortest", "optimal")
STATE_MODELS = ("cell", "cell_heading")


#: The largest episode or step count a run may ask for (the kernel counts in int64; a run of
#: 10 M episodes of 10 M moves is far past anything useful).
MAX_COUNT = 10_000_000
#: The least Boltzmann temperature: log2(e) / tau (planner.fastexp) stays finite above it.
MIN_TEMPERATURE = 1e-300


class ConfigError(ValueError):
    """A configuration value that cannot be used; the message names the option and the fix."""


def _f(default: Any, help_text: str) -> Any:
    return field(default=default, metadata={"help": help_text})


@dataclass(frozen=True)
class PlannerConfig:
    """Hyper-parameters of the grid learners (CQL, SARSA, NNQL, IQL) and their rewards."""

    protocol: str = _f(
        "settled",
        "training protocol (exploration and stop rule), see planner/protocols.py: settled, paper, factorial, "
        "constant, or NAME@K with window K; sets the protocol's fields, which explicit options override",
    )
    state: Literal["cell", "cell_heading"] = _f(
        "cell", "learner state: the grid cell (the paper's) or the cell plus the previous move"
    )
    alpha: float = _f(0.5, "learning rate of the Bellman update (Eq. 1)")
    alpha_decay: float = _f(
        0.0, "step size of the n-th update of a pair is alpha / n^alpha_decay (0: constant alpha, Eq. 1)"
    )
    gamma: float = _f(0.95, "discount factor (Eq. 1, Eq. 3)")
    epsilon: float = _f(1.0, "exploration probability of the first episode (Alg. 3)")
    epsilon_schedule: Literal["harmonic", "factorial", "constant", "exponential"] = _f(
        "constant",
        "epsilon in episode i: harmonic eps/i, factorial (Alg. 3's 'eps = eps/i' applied cumulatively), "
        "constant, exponential eps * epsilon_decay^(i-1)",
    )
    epsilon_decay: float = _f(
        0.995, "exponential schedule: epsilon is multiplied by this after every episode"
    )
    epsilon_min: float = _f(0.0, "exploration floor: epsilon never falls below this (0: exploration may die)")
    temperature: float = _f(2.0, "Boltzmann temperature tau of the first episode (Eq. 4)")
    temperature_decay: float = _f(0.9, "tau is multiplied by this after every episode (annealing)")
    temperature_min: float = _f(0.05, "tau never falls below this")
    heuristic_tries: int = _f(
        3, "Alg. 2: heuristic (Alg. 1) tries before falling back to a uniform legal move"
    )
    goal_reward: float = _f(100.0, "reward for the move that reaches the goal")
    collision_reward: float = _f(-10.0, "reward for a move into an obstacle, off the grid or across a corner")
    step_cost: float = _f(1.0, "cost per cell travelled (a diagonal move costs sqrt(2) times this)")
    turn_cost_45: float = _f(0.5, "Alg. 4 (IQL only): extra cost of a 45-degree turn")
    turn_cost_90: float = _f(2.0, "Alg. 4 (IQL only): extra cost of a 90-degree turn")
    turn_cost_135: float = _f(4.0, "Alg. 4 (IQL only): extra cost of a 135-degree turn")
    turn_cost_180: float = _f(8.0, "Alg. 4 (IQL only): extra cost of a 180-degree turn")
    near_obstacle_cost: float = _f(
        1.0, "Alg. 4 (IQL only): extra cost of moving into a cell near an obstacle"
    )
    near_obstacle_cells: float = _f(
        2.0, "Alg. 4: a cell is near an obstacle when its clearance is below this"
    )
    field_attraction: float = _f(20.0, "Eq. 2: scale of the attractive potential k/(d_goal + 1)")
    field_repulsion: float = _f(2.0, "Eq. 2: scale of the repulsive potential -k/d_obstacle")
    field_repels_border: bool = _f(True, "Eq. 2: the cells just outside the grid repel like obstacles")
    nn_prior: Literal["reward", "free"] = _f(
        "reward",
        "NNQL's prior scale: reward = Song et al.'s settled activity as the discounted goal reward along the "
        "shortest route (goal_reward * gamma^(moves-1)); free = nn_scale * nn_decay^(length)",
    )
    nn_decay: float = _f(
        0.9, "NNQL (nn_prior free): activity kept per cell of wave travel in the wave-expansion network"
    )
    nn_scale: float = _f(20.0, "NNQL (nn_prior free): Q0(s,a) = r(s,a) + gamma * nn_scale * x(s')")
    exploring_starts: float = _f(
        0.0,
        "probability that an episode starts at a uniformly drawn free cell instead of the start (exploring "
        "starts; 0: every episode starts at the start, as in the paper)",
    )
    max_episodes: int = _f(
        0,
        "a run that has not converged after this many episodes stops, unconverged (0: from the map, "
        "episodes_per_move per move of the start-goal route, planner/budget.py)",
    )
    episodes_per_move: float = _f(
        200.0, "max_episodes 0: episodes allowed per move of the route from start to goal (at least 25 moves)"
    )
    max_steps: int = _f(
        0,
        "an episode is cut (truncated, not terminal) after this many moves (0: from the map, "
        "steps_per_free_cell per free cell, at least 1000)",
    )
    steps_per_free_cell: float = _f(8.0, "max_steps 0: moves an episode may take per free cell of the map")
    convergence_window: int = _f(
        30, "K: converged once the greedy path reaches the goal unchanged K episodes running"
    )
    stop_rule: Literal["path", "path_values", "return"] = _f(
        "path_values",
        "converged when, K episodes running: path = the same goal-reaching greedy path; path_values = that and "
        "no Q entry at its states moved more than value_tolerance; return = the greedy path's discounted "
        "return (an evaluation rollout) stayed within value_tolerance",
    )
    value_tolerance: float = _f(
        0.05, "stop rules path_values and return: the largest change allowed within the window (reward units)"
    )

    def validate(self) -> PlannerConfig:
        """Raise :class:`ConfigError` for values no learner can use; returns self."""

        def bad(name: str, why: str) -> ConfigError:
            value = getattr(self, name)
            return ConfigError(f"--{name.replace('_', '-')} {value!r}: {why}")

        from iqlsim.planner.protocols import parse_protocol  # protocols builds on this module

        parse_protocol(self.protocol)

        if not (0.0 < self.alpha <= 1.0) or not math.isfinite(self.alpha):
            raise bad("alpha", "must be in (0, 1]")
        if not (0.0 < self.gamma < 1.0):
            raise bad("gamma", "must be in (0, 1): the exact optimum (value iteration) needs discounting")
        if not (0.0 <= self.epsilon <= 1.0):
            raise bad("epsilon", "must be in [0, 1]")
        if not (0.0 <= self.alpha_decay <= 1.0):
            raise bad("alpha_decay", "must be in [0, 1] (1 averages the targets; 0.5-1 meets Robbins-Monro)")
        if not (0.0 <= self.exploring_starts <= 1.0):
            raise bad("exploring_starts", "must be a probability in [0, 1]")
        if not (0.0 < self.epsilon_decay <= 1.0):
            raise bad("epsilon_decay", "must be in (0, 1]")
        if not (0.0 <= self.epsilon_min <= 1.0):
            raise bad("epsilon_min", "must be in [0, 1]")
        if not (self.value_tolerance > 0.0 and math.isfinite(self.value_tolerance)):
            raise bad("value_tolerance", "must be a positive number")
        for name in ("temperature", "temperature_min"):
            if not (MIN_TEMPERATURE <= getattr(self, name) and math.isfinite(getattr(self, name))):
                raise bad(
                    name,
                    f"must be a number of at least {MIN_TEMPERATURE:g} (below it Eq. 4's 1 / tau overflows)",
                )
        if not (0.0 < self.temperature_decay <= 1.0):
            raise bad("temperature_decay", "must be in (0, 1]")
        if not (0.0 < self.nn_decay < 1.0):
            raise bad("nn_decay", "must be in (0, 1)")
        for name in ("heuristic_tries", "convergence_window"):
            if getattr(self, name) < 1:
                raise bad(name, "must be a whole number of at least 1")
        for name in ("max_episodes", "max_steps"):
            if getattr(self, name) < 0:
                raise bad(name, "must be a whole number >= 0 (0 derives it from the map)")
        for name in ("episodes_per_move", "steps_per_free_cell"):
            if not (0.0 < getattr(self, name) <= MAX_COUNT):
                raise bad(name, f"must be a number in (0, {MAX_COUNT:,}]")
        for name in ("max_episodes", "max_steps", "convergence_window"):
            if getattr(self, name) > MAX_COUNT:
                raise bad(name, f"must be at most {MAX_COUNT:,}")
        if self.heuristic_tries > 100:
            raise bad(
                "heuristic_tries", "must be at most 100 (Alg. 2 uses 3; each try is a random draw per step)"
            )
        for name in (
            "step_cost",
            "turn_cost_45",
            "turn_cost_90",
            "turn_cost_135",
            "turn_cost_180",
            "near_obstacle_cost",
            "near_obstacle_cells",
            "field_attraction",
            "field_repulsion",
            "nn_scale",
        ):
            value = getattr(self, name)
            if not (value >= 0.0 and math.isfinite(value)):
                raise bad(name, "must be a finite number >= 0 (it is a cost or a scale)")
        for name in ("goal_reward", "collision_reward"):
            if not math.isfinite(getattr(self, name)):
                raise bad(name, "must be a finite number")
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
