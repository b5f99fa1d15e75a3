"""The exceptions that mean "the user asked for something wrong", gathered for the CLI."""

from __future__ import annotations


class UsageError(Exception):
    """A command-line request that cannot be carried out; the message says how to fix it."""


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
