"""The range a number may take, declared once where it is defined and checked wherever it enters.

A configuration field declares its range in its metadata (``field(metadata={"bound": Bound(...)})``);
the command line (:func:`iqlsim.options.add_options`, the :class:`iqlsim.options.InRange` action)
and the dataclass's own ``validate`` both check a value against that one declaration and say the
same thing when it is out of range: the option, the value, the range and why it ends there.
Options that are not config fields (``compare --runs``, ``world render --cell-px``) declare
a :class:`Bound` beside their ``add_argument`` and use the same action.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Bound:
    """``low`` <= value <= ``high`` (``low_open``: ``low`` < value, ``high_open``: value <
    ``high``); ``whole``: an integer.
    ``why`` is the reason the range ends where it does, shown with a refusal and in the docs."""

    low: float
    high: float
    why: str = ""
    low_open: bool = False
    high_open: bool = False
    whole: bool = False

    def interval(self) -> str:
        """``in [0.01, 20]``, ``in (0, 1)``; a whole number's as ``a whole number from 60 to 10,000``."""
        if self.whole:
            return f"a whole number from {_number(self.low)} to {_number(self.high)}"
        opening, closing = "(" if self.low_open else "[", ")" if self.high_open else "]"
        return f"in {opening}{_number(self.low)}, {_number(self.high)}{closing}"

    def contains(self, value: float) -> bool:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if not math.isfinite(value) or (self.whole and value != int(value)):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def problem(self, value: float) -> str | None:
        """What is wrong with ``value`` ("must be in (0, 20] (why)"), or None if it is in range."""
        if self.contains(value):
            return None
        if isinstance(value, float) and not math.isfinite(value):
            return "must be a finite number"
        return f"must be {self.interval()}" + (f" ({self.why})" if self.why else "")

    def message(self, option: str, value: float) -> str | None:
        """The one line refusing ``value`` for ``option`` (``--physics-hz 0: must be ...``)."""
        problem = self.problem(value)
        return None if problem is None else f"{option} {value!r}: {problem}"


def _number(value: float) -> str:
    """10,000 and 1,000,000 rather than 1e+04 and 1e+06; 0.01 and 1e-300 as they are."""
    if value == int(value) and abs(value) < 1e15:
        return f"{int(value):,}"
    return f"{value:g}"


def field_bound(item) -> Bound | None:
    """The :class:`Bound` a dataclass field declares in its metadata, if any."""
    return item.metadata.get("bound")


def bounds_table(cls: type) -> str:
    """Markdown: every ranged field of dataclass ``cls`` as ``--option``, its default, its
    range and why (docs/planner.md and docs/simulation.md hold these tables; a test keeps them
    equal to the code)."""
    import dataclasses

    lines = ["| option | default | range | why |", "| --- | --- | --- | --- |"]
    for item in dataclasses.fields(cls):
        bound = field_bound(item)
        if bound is not None:
            interval = bound.interval().removeprefix("in ").removeprefix("a whole number from ")
            lines.append(f"| `--{item.name.replace('_', '-')}` | {item.default} | {interval} | {bound.why} |")
    return "\n".join(lines) + "\n"
