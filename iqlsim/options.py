"""Command-line options generated from configuration dataclasses, so defaults live in one place.

Each field of a config dataclass carries its one-line documentation in
``field(metadata={"help": ...})`` and, for a number, its range (``"bound"``, an
:class:`iqlsim.core.bounds.Bound`); :func:`add_options` turns every field into ``--field-name``, its
range checked as it is parsed (:class:`InRange`), and :func:`from_args` builds the dataclass
back from the parsed namespace. Numbers are parsed by :func:`whole_number` and
:func:`real_number`, which show a refused text shortened (argparse's own ``invalid int value``
echoes all of it) and call a whole number too long for ``int()`` what it is.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from typing import Any, TypeVar

from iqlsim.core.bounds import Bound, field_bound, shown_value
from iqlsim.worlds.inputs import shown

T = TypeVar("T")


def _long_digits(text: str) -> int | None:
    """The number of digits of ``text`` if it is a whole number (``-123``, ``1_000``), else None."""
    digits = text.strip().removeprefix("-").removeprefix("+").replace("_", "")
    return len(digits) if digits.isascii() and digits.isdigit() else None


def whole_number(text: str) -> int:
    """argparse type of a whole number (the range is the option's :class:`InRange`)."""
    try:
        return int(text)
    except ValueError:
        digits = _long_digits(text)
    if digits is None:  # int() refuses a whole number only for its length (4300 digits)
        raise argparse.ArgumentTypeError(f"expected a whole number, got {shown(text)}")
    raise argparse.ArgumentTypeError(
        f"{shown(text, 24)} is a whole number of {digits:,} digits, more than any option takes"
    )


def real_number(text: str) -> float:
    """argparse type of a number (the range is the option's :class:`InRange`)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {shown(text)}") from None


#: The bounded form of argparse's number types: ``add_argument(type=int)`` becomes
#: ``type=whole_number`` wherever the option is ranged (:class:`InRange`) or generated.
_NUMBER_TYPES = {int: whole_number, float: real_number}


class InRange(argparse.Action):
    """Store a number only if it lies in its ``bound`` (an :class:`iqlsim.core.bounds.Bound`), else
    the usage error is the line the config's own validation gives: ``--physics-hz 0: must be
    a whole number from 60 to 10,000 (why)``. ``add_argument(..., action=InRange, bound=B)``."""

    def __init__(self, option_strings, dest, bound: Bound, **kwargs):
        self.bound = bound
        kind = kwargs.get("type")
        if kind in _NUMBER_TYPES:  # argparse parses with the action's type: the bounded one
            kwargs["type"] = _NUMBER_TYPES[kind]
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        refusal = self.bound.message(option_string or self.dest, values)
        if refusal is not None:
            parser.error(refusal)
        setattr(namespace, self.dest, values)


def _flag(prefix: str, name: str) -> str:
    return "--" + (prefix + name).replace("_", "-")


def _dest(prefix: str, name: str) -> str:
    return (prefix + name).replace("-", "_")


def _bool(text: str) -> bool:
    lowered = text.lower()
    if lowered in ("1", "true", "yes", "on"):
        return True
    if lowered in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {shown(text)}")


MAX_SEED = 2**63 - 1
"""The largest seed: every tool that reads results.json or a sweep's SQLite store back holds it
exactly (numpy would take any size; a longer one is a typo)."""


def seed(text: str) -> int:
    """argparse type of a run's seed: a whole number from 0 to :data:`MAX_SEED` (numpy's
    generators need one >= 0)."""
    try:
        value = int(text)
    except ValueError:
        digits = _long_digits(text)
        if digits is None:
            raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {shown(text)}") from None
        # A whole number, too long for int() (4300 digits): far past MAX_SEED either way.
        value = -1 if text.strip().startswith("-") else MAX_SEED + 1
        got = f"a whole number of {digits:,} digits"
    else:
        got = shown_value(value)
    if value < 0:
        raise argparse.ArgumentTypeError(f"a seed must be >= 0, got {got}")
    if value > MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed must be at most 2^63 - 1 = {MAX_SEED}, got {got}")
    return value


_METAVARS = {whole_number: "N", real_number: "X", str: "TEXT"}


def _converter(hint: Any):
    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        return str, [str(choice) for choice in typing.get_args(hint)]
    if hint is bool:
        return _bool, None
    if hint in _NUMBER_TYPES:
        return _NUMBER_TYPES[hint], None
    if hint is str:
        return str, None
    raise TypeError(f"no command-line form for {hint!r}")


def add_options(
    parser: argparse.ArgumentParser, cls: type, prefix: str = "", exclude: tuple[str, ...] = ()
) -> None:
    """Add one option per field of dataclass ``cls`` (help from the field's metadata), but for
    the fields in ``exclude``, which the command defines itself."""
    hints = typing.get_type_hints(cls)
    # The group is titled by what the options are (the class's first doc line), not by its name.
    title = (cls.__doc__ or cls.__name__).strip().splitlines()[0].rstrip(".")
    group = parser.add_argument_group(title[:1].lower() + title[1:])
    for item in dataclasses.fields(cls):
        if not item.init or item.name in exclude:
            continue
        convert, choices = _converter(hints[item.name])
        help_text = item.metadata.get("help", "")
        bound = field_bound(item)
        ranged = {} if bound is None else {"action": InRange, "bound": bound}
        interval = "" if bound is None else f"; {bound.interval()}"
        group.add_argument(
            _flag(prefix, item.name),
            dest=_dest(prefix, item.name),
            type=convert,
            choices=choices,
            default=None,
            metavar=None if choices else ("BOOL" if convert is _bool else _METAVARS[convert]),
            # argparse formats help with %: a "3 %" in the text is a literal per cent sign
            help=f"{help_text} (default: {item.default}{interval})".replace("%", "%%"),
            **ranged,
        )


def from_args(
    cls: type[T],
    args: argparse.Namespace,
    prefix: str = "",
    base: T | None = None,
    exclude: tuple[str, ...] = (),
) -> T:
    """The dataclass ``cls`` with the fields given on the command line overriding ``base``."""
    changes = {}
    for item in dataclasses.fields(cls):
        if item.name in exclude:
            continue
        value = getattr(args, _dest(prefix, item.name), None)
        if value is not None:
            changes[item.name] = value
    return dataclasses.replace(base if base is not None else cls(), **changes)
