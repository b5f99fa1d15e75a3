"""The exceptions that mean "the user asked for something wrong", gathered for the CLI."""

from __future__ import annotations


class UsageError(Exception):
    """A command-line request that cannot be carried out; the message says how to fix it."""


EXIT_NO_PLAN = 4
"""Exit code of ``plan`` and ``run`` when the learner's greedy path does not reach the goal: a
result (the planner failed), not bad input. plan.json is written all the same, marked
``plan_found: false`` with no waypoints, and nothing is driven."""


class NoPlan(Exception):
    """A learner trained its budget and its greedy path does not reach the goal; the message
    says what was tried and what would help (exit :data:`EXIT_NO_PLAN`)."""


def user_errors() -> tuple[type[Exception], ...]:
    """Every exception type that the CLI reports as one line with exit code 2.

    Each package raises its own specific error deep inside; this is the one place that knows
    them all, so the CLI never shows a traceback for a user mistake.
    """
    from iqlsim.planner.config import ConfigError
    from iqlsim.sim.errors import SimError
    from iqlsim.worlds import WorldError
    from iqlsim.worlds.inputs import InputError

    return (UsageError, WorldError, ConfigError, SimError, InputError)
