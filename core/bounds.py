"""The range a number may take, declared once where it is defined and checked wherever it enters.

A configuration field declares its range in its metadata (``field(metadata={"bound": Bound(...)})``);
the command line (:func:`iqlsim.options.add_options`, the :class:`iqlsim.options.InRange` action)
and the dataclass's own ``validate`` both check a value against that one declaration and say the
same thing when it is out of range: the option, the value, the range and why it ends there.
Options that are not config fields (``compare --runs``, ``world render --cell-px``) declare
a :class:`Bound` beside their ``add_argument`` and use the same action.

A number is any :class:`numbers.Real` but a bool (numpy's scalars are numbers too); a whole
number is an :class:`numbers.Integral` (so 3.0 is refused where a count is asked for: the
command line and the file readers give ints, and a float would reach the kernels as one).
Integers are compared exactly, however large (a 400-digit one has no float), and a refused
value is shown shortened (:func:`shown_value`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any

from iqlsim.core.text import shown

#: An integer of at most this many bits is shown in full in a refusal (77 digits); a longer one
#: by its number of digits (its ``str`` is long, and for more than 4300 digits raises).
SHOWN_INT_BITS = 256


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

    def json_schema(self) -> dict[str, float]:
        """Its ends as JSON Schema keywords (``minimum`` or ``exclusiveMinimum``, and the same
        for the maximum), for the schema generators (worlds/schema.py, iqlsim/schemas.py)."""
        return {
            "exclusiveMinimum" if self.low_open else "minimum": self.low,
            "exclusiveMaximum" if self.high_open else "maximum": self.high,
        }

    def contains(self, value: Any) -> bool:
        if not _is_number(value):
            return False
        if isinstance(value, numbers.Integral):
            value = int(value)  # compared exactly with the float bounds, however large
        elif self.whole:
            return False
        else:
            value = _finite_float(value)
            if value is None:
                return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def problem(self, value: float) -> str | None:
        """What is wrong with ``value`` ("must be in (0, 20] (why)"), or None if it is in range."""
        if self.contains(value):
            return None
        if _is_number(value) and not isinstance(value, numbers.Integral) and _finite_float(value) is None:
            return "must be a finite number"
        return f"must be {self.interval()}" + (f" ({self.why})" if self.why else "")

    def message(self, option: str, value: float) -> str | None:
        """The one line refusing ``value`` for ``option`` (``--physics-hz 0: must be ...``)."""
        problem = self.problem(value)
        return None if problem is None else f"{option} {shown_value(value)}: {problem}"


def _is_number(value: Any) -> bool:
    # bool is an Integral, but True is no count; numpy's bool is no numbers.Real at all.
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _finite_float(value: numbers.Real) -> float | None:
    """``float(value)`` if it is finite (a Fraction too large for a float is not), else None."""
    try:
        number = float(value)
    except (OverflowError, ValueError):
        return None
    return number if math.isfinite(number) else None


def shown_value(value: Any) -> str:
    """``value`` as a refusal shows it: ``repr``, an integer of up to 77 digits in full, a
    longer one as ``<an integer of 400 digits>``, any of them at most 80 characters."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        value = int(value)
        return str(value) if value.bit_length() <= SHOWN_INT_BITS else shown(value)
    return shown(value)


def _number(value: float) -> str:
    """10,000 and 1,000,000 rather than 1e+04 and 1e+06; 0.01 and 1e-300 as they are."""
    if value == int(value) and abs(value) < 1e15:
        return f"{int(value):,}"
    return f"{value:g}"


def option(default: Any, help_text: str, bound: Bound | None = None) -> Any:
    """A config dataclass field: its default, its ``--help`` text and, for a number, its
    :class:`Bound`, in the metadata that :func:`field_bound`, ``iqlsim.options`` and the schema
    generators read back."""
    metadata = {"help": help_text} if bound is None else {"help": help_text, "bound": bound}
    return field(default=default, metadata=metadata)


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
