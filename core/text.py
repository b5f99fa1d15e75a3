"""How a value from a user's input is quoted in a message: short, whatever the value.

The foundation every package stands on (``core/``): nothing here imports another part of
iqlsim, so ``worlds``, ``planner``, ``sim`` and the command line can all say what they were given.
"""

from __future__ import annotations

import re
from typing import Any

SHOWN_CHARS = 80
"""How much of a value an error message shows."""


class _Full(Exception):
    pass


def shown(value: Any, limit: int = SHOWN_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters, computed without ever building more than
    that: the repr of a value built from shared parts (YAML aliases) can be exponentially
    long, and that of an integer of more than 4300 digits raises."""
    parts: list[str] = []
    room = [limit + 1]

    def emit(text: str) -> None:
        parts.append(text[: room[0]])
        room[0] -= len(text)
        if room[0] <= 0:
            raise _Full

    def walk(item: Any) -> None:
        # Every level writes at least one character, so the walk is at most ``limit`` deep.
        if isinstance(item, (list, tuple, set, frozenset)):
            opening, closing = {list: "[]", tuple: "()"}.get(type(item), "{}")
            emit(opening)
            for index, part in enumerate(item):
                if index:
                    emit(", ")
                walk(part)
            emit(closing)
        elif isinstance(item, dict):
            emit("{")
            for index, (key, part) in enumerate(item.items()):
                if index:
                    emit(", ")
                walk(key)
                emit(": ")
                walk(part)
            emit("}")
        elif isinstance(item, (str, bytes)):
            emit(repr(item[: room[0]]))
        elif isinstance(item, int) and not isinstance(item, bool) and item.bit_length() > 64:
            emit(f"<an integer of {int(item.bit_length() * 0.30103) + 1} digits>")
        else:  # a number, None, or a date: a short repr
            emit(repr(item)[: room[0]])

    try:
        walk(value)
    except _Full:
        pass
    text = "".join(parts)
    return text if len(text) <= limit else text[: limit - 3] + "..."


_MARKDOWN_ESCAPES = str.maketrans(
    {
        "\\": "\\\\",
        "`": "\\`",
        "*": "\\*",
        "[": "\\[",
        "]": "\\]",
        "|": "\\|",
        "&": "&amp;",
        "<": "&lt;",
        ">": "&gt;",
    }
)


def markdown_text(value: Any, limit: int = 200, code: bool = False) -> str:
    """A string from a user's input (a world's name or description, a robot's title, a sweep's
    family, a recorded command, a path's label) as it may stand in report.md: on one line (line
    breaks and tabs become spaces, so it can start no heading, list or table row), with the
    characters that would make HTML, a code span, a link, emphasis or a table cell escaped, and
    cut to ``limit`` characters. A leading ``#``, ``-``, ``+`` or ``=`` is escaped too. Names
    made of letters, digits, ``_``, ``-``, ``.`` and spaces come out as they went in. With
    ``code``, the text as a code span instead (`` `iqlsim compare ...` ``: nothing inside one is
    markup), fenced with more backticks than it holds in a row. The one place every report
    escapes such text (``tests/test_report_escaping.py``)."""
    text = " ".join(str(value).split())
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    if code:
        fence = "`" * (1 + max((len(run) for run in re.findall("`+", text)), default=0))
        pad = " " if text.startswith("`") or text.endswith("`") else ""
        # GitHub's tables split a row at every |, a code span's too, unless it is written \|
        return f"{fence}{pad}{text.replace('|', chr(92) + '|')}{pad}{fence}"
    text = text.translate(_MARKDOWN_ESCAPES)
    return "\\" + text if text[:1] in ("#", "-", "+", "=") else text


def figure_text(value: Any, limit: int = 200) -> str:
    """A string from a user's input as a matplotlib title or label shows it: on one line, cut
    to ``limit``, and with ``$`` escaped so that it is never read as mathtext."""
    text = " ".join(str(value).split())
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text.replace("$", r"\$")
