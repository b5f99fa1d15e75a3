"""Input files read safely: regular files of a bounded size, YAML and JSON of bounded shape,
images whose size is read from their header, and values shown shortened in messages.

Every reader of a user's file (worlds, ROS maps and their images, MovingAI maps, plain images,
plans, paths, robots, sweeps) comes through here, so that a hostile file gets the same refusal
wherever it is given, as one :class:`InputError` line naming the file, the place and the fix:

- a device (``/dev/zero``), a pipe or a socket is refused before it is read (a pipe is opened
  without waiting for a writer), and a file larger than its format can be is refused by its
  size before a byte is read;
- YAML has no anchors or aliases (none of the formats needs them, and a few hundred bytes of
  them expand to gigabytes), no tags but those of YAML's own types (``!!str``, ``!!binary``;
  ``!!python/object:...`` and ``!foo`` are refused at their place), no nesting deeper than
  :data:`MAX_DEPTH`, no integer of more than :data:`MAX_INT_DIGITS` digits, and reads ``1e-5``,
  ``25e-2`` and ``1.0e300`` as numbers (YAML 1.2; YAML 1.1 takes an exponent only in a number
  with a dot and a signed exponent, such as ``2.5e-1``, and reads those three as text);
- JSON has the same bounds on depth (counted the same way) and integers;
- an image's width and height are read from its header, and a decompression bomb (a small file
  declaring a huge image) is refused before it is decoded.

This module is in ``worlds`` because the other packages may import ``worlds`` and ``worlds``
imports neither of them.
"""

from __future__ import annotations

import io
import json
import os
import re
import stat
import struct
from pathlib import Path
from typing import Any

import yaml

from iqlsim.core.text import shown  # also worlds.inputs.shown, as its importers know it

MAX_DEPTH = 50
"""Deepest nesting of lists and mappings any input format needs (a nav_path pose is 5 deep):
the outermost list or mapping is level 1, each one inside it a level more, and a scalar adds
none, in YAML and JSON alike (``[[1]]`` is 2 deep)."""
MAX_INT_DIGITS = 20
"""Longest integer any input holds (a 64-bit seed has 20 digits); longer ones are refused, so
that no reader meets Python's int-to-float overflow or its 4300-digit conversion limit."""
MAX_IMAGE_PIXELS = 4096 * 4096
"""Largest image an import decodes (its decoding and occupancy take ~40 bytes a pixel)."""
MAX_IMAGE_BYTES = 256 * 1024 * 1024


class InputError(Exception):
    """An input file that cannot be used: ``FILE[:LINE[:COL]]: message (fix)`` as one line."""

    def __init__(self, path: str, message: str, fix: str, line: int | None = None, col: int | None = None):
        self.path, self.message, self.fix, self.line, self.col = str(path), message, fix, line, col
        super().__init__(f"{self.where}: {message} ({fix})")

    @property
    def where(self) -> str:
        place = "" if self.line is None else f":{self.line}" + ("" if self.col is None else f":{self.col}")
        return self.path + place


# -- reading a file -------------------------------------------------------------------------
def file_kind(mode: int) -> str:
    """What a ``st_mode`` that is not a regular file's is, in words ('a folder', 'a pipe', ...)."""
    kinds = (
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a device"),
        (stat.S_ISBLK, "a device"),
        (stat.S_ISFIFO, "a pipe"),
        (stat.S_ISSOCK, "a socket"),
    )
    return next((name for test, name in kinds if test(mode)), "not a regular file")


def _size(n_bytes: int) -> str:
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes} bytes"


def read_bytes(
    path: str | Path,
    what: str,
    max_bytes: int,
    missing: str = "check the path",
    too_big: str = "is this the right file?",
) -> bytes:
    """The bytes of the regular file ``path``, a ``what`` file of at most ``max_bytes``.

    Anything else is an :class:`InputError`: no such file (``missing`` is the fix), a folder,
    a device, a pipe, a socket, a file too large (judged by its size before reading, and again
    while reading, for files whose size the system does not know), or one that cannot be read.
    """
    source = str(path)

    def refuse(message: str, fix: str) -> InputError:
        return InputError(source, message, fix)

    def too_large(size: str) -> InputError:
        return refuse(f"is {size}, larger than the {_size(max_bytes)} a {what} file may be", too_big)

    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            kind = file_kind(info.st_mode)
            raise refuse(f"is {kind}, not a {what} file", f"give a {what} file")
        if info.st_size > max_bytes:
            raise too_large(_size(info.st_size))
        # Non-blocking: if a pipe was put here since the check, opening it does not wait.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise refuse(f"no such {what} file", missing) from None
    except NotADirectoryError:
        raise refuse(f"no such {what} file (a folder on the way is a file)", missing) from None
    except OSError as exc:
        raise refuse(f"cannot read: {exc.strerror or exc}", "check the path and permissions") from None
    except ValueError:  # a NUL character in the path
        raise refuse("cannot read: the path holds a NUL character", "check the path") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise refuse(f"is {file_kind(os.fstat(fd).st_mode)}, not a {what} file", f"give a {what} file")
        chunks, total = [], 0
        while total <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > max_bytes:
            raise too_large(f"more than {_size(max_bytes)}")
        return b"".join(chunks)
    except OSError as exc:
        raise refuse(f"cannot read: {exc.strerror or exc}", "check the path and permissions") from None
    finally:
        os.close(fd)


def decode_text(data: bytes, path: str) -> str:
    """``data`` as UTF-8 text; a byte that is not is an :class:`InputError` at its line and
    column (counted in bytes: the line cannot be decoded)."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise InputError(
            path,
            f"not UTF-8 text: byte 0x{data[exc.start]:02x} cannot be decoded",
            "save the file as UTF-8",
            line,
            col,
        ) from None


def read_text(
    path: str | Path,
    what: str,
    max_bytes: int,
    missing: str = "check the path",
    too_big: str = "is this the right file?",
) -> str:
    """:func:`read_bytes` decoded as UTF-8 (:func:`decode_text`)."""
    return decode_text(read_bytes(path, what, max_bytes, missing, too_big), str(path))


def ascii_int(text: str, max_digits: int = MAX_INT_DIGITS) -> int | None:
    """``text`` as a whole number >= 0 written in ASCII digits only, else None: ``int()`` also
    takes '٨' for 8, '1_000', ' 5' and, past 4300 digits, raises."""
    return int(text) if re.fullmatch(rf"[0-9]{{1,{max_digits}}}", text) else None


# -- YAML -----------------------------------------------------------------------------------
_YAML12_EXPONENT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


class _Loader(yaml.SafeLoader):
    """SafeLoader with the bounds of the module docstring. ``<<`` is an ordinary key: a merge
    needs an alias to be of use, and map_server's YAML reader (yaml-cpp) has no merge keys."""

    path = "<text>"
    what = "input"

    def __init__(self, stream):
        super().__init__(stream)
        self.depth = 0

    def refuse(self, mark, message: str, fix: str) -> InputError:
        return InputError(self.path, message, fix, mark.line + 1, mark.column + 1)

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            raise self.refuse(
                event.start_mark,
                f"anchors and aliases are not allowed in {self.what} files",
                "write the value out instead of &name and *name",
            )
        tag = getattr(event, "tag", None)  # None or "!" unless the file writes one
        if tag not in (None, "!") and tag not in self.yaml_constructors:
            # SafeLoader would call it a syntax error ("could not determine a constructor").
            yaml_own = "tag:yaml.org,2002:"  # what the parser makes of '!!'
            written = "!!" + tag.removeprefix(yaml_own) if tag.startswith(yaml_own) else tag
            raise self.refuse(
                event.start_mark, f"tags are not allowed here: {shown(written, 60)}", "remove the tag"
            )
        # Only lists and mappings are levels (MAX_DEPTH), as load_json counts them.
        level = int(isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)))
        self.depth += level
        if self.depth > MAX_DEPTH:
            raise self.refuse(
                event.start_mark,
                f"nested more than {MAX_DEPTH} levels deep, deeper than any {self.what} file",
                "write a flatter file",
            )
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= level

    def construct_yaml_int(self, node):
        digits = len(node.value.lstrip("+-").replace("_", ""))
        if digits > MAX_INT_DIGITS:
            raise self.refuse(
                node.start_mark,
                f"the integer {shown(node.value, 24)} has {digits} digits, more than any {self.what} "
                f"value ({MAX_INT_DIGITS} at most)",
                "write a smaller number",
            )
        return super().construct_yaml_int(node)


_Loader.yaml_implicit_resolvers = {
    first: [(tag, regex) for tag, regex in resolvers if tag != "tag:yaml.org,2002:merge"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _YAML12_EXPONENT, list("-+0123456789."))
_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)


def _yaml_error(exc: Exception, text: str, path: str, what: str) -> InputError:
    if isinstance(exc, yaml.reader.ReaderError):
        # The reader reports a character offset, not a mark: turn it into line and column.
        line = text.count("\n", 0, exc.position) + 1
        col = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        return InputError(
            path,
            f"the character {chr(exc.character)!r} is not allowed in YAML",
            f"delete it; {what} files are plain text",
            line,
            col,
        )
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "malformed YAML"
        line, col = (mark.line + 1, mark.column + 1) if mark else (None, None)
        return InputError(
            path, f"YAML syntax error: {problem}", "fix the YAML syntax at that place", line, col
        )
    return InputError(
        path, f"YAML cannot be read: {shown(str(exc), 200)}", f"write the {what} file as plain YAML"
    )


def _documents(text: str, path: str, what: str, construct: bool) -> list[tuple[yaml.Node, Any]]:
    """(node, value) of every document; ``value`` is None unless ``construct``."""
    loader = None
    documents = []
    try:
        loader = _Loader(text)  # (checks the characters first)
        loader.path, loader.what = path, what
        while loader.check_node():
            node = loader.get_node()
            documents.append((node, loader.construct_document(node) if construct else None))
    except InputError:
        raise
    except (yaml.YAMLError, RecursionError, ValueError, TypeError, OverflowError) as exc:
        raise _yaml_error(exc, text, path, what) from None
    finally:
        if loader is not None:
            loader.dispose()
    return documents


def compose_yaml(text: str, path: str, what: str) -> yaml.Node | None:
    """The one YAML document in ``text`` as nodes (None for an empty file), within the bounds."""
    documents = _documents(text, path, what, construct=False)
    if len(documents) > 1:
        mark = documents[1][0].start_mark
        raise InputError(
            path, "more than one YAML document ('---')", f"keep one {what}", mark.line + 1, mark.column + 1
        )
    return documents[0][0] if documents else None


def load_yaml(text: str, path: str, what: str) -> tuple[Any, yaml.Node | None]:
    """The one YAML document in ``text`` as (value, node), both from one parse; (None, None)
    for an empty file."""
    documents = _documents(text, path, what, construct=True)
    if len(documents) > 1:
        mark = documents[1][0].start_mark
        raise InputError(
            path, "more than one YAML document ('---')", f"keep one {what}", mark.line + 1, mark.column + 1
        )
    return (documents[0][1], documents[0][0]) if documents else (None, None)


def load_yaml_documents(text: str, path: str, what: str) -> list[Any]:
    """Every YAML document in ``text``, within the bounds."""
    return [value for _, value in _documents(text, path, what, construct=True)]


# -- JSON -----------------------------------------------------------------------------------
class _LongInteger(Exception):
    def __init__(self, digits: int):
        self.digits = digits


def _bounded_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise _LongInteger(digits)
    return int(text)


def _deeper_than(value: Any, limit: int) -> bool:
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        children = item.values() if isinstance(item, dict) else item
        if depth > limit:
            return True
        stack.extend((child, depth + 1) for child in children if isinstance(child, (dict, list)))
    return False


def load_json(data: bytes, path: str, what: str, fix: str) -> Any:
    """``data`` (UTF-8 JSON) as a value, within the bounds; ``fix`` ends every refusal."""
    text = decode_text(data, path)
    try:
        value = json.loads(text, parse_int=_bounded_int)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"not valid JSON: {exc.msg}", fix, exc.lineno, exc.colno) from None
    except _LongInteger as exc:
        raise InputError(
            path,
            f"holds an integer of {exc.digits} digits, more than any {what} value ({MAX_INT_DIGITS} at most)",
            fix,
        ) from None
    except RecursionError:
        deep = True
    else:
        deep = isinstance(value, (dict, list)) and _deeper_than(value, MAX_DEPTH)
    if deep:
        raise InputError(path, f"nested more than {MAX_DEPTH} levels deep, deeper than any {what} file", fix)
    return value


# -- images ---------------------------------------------------------------------------------
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _netpbm_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PBM/PGM/PPM header: magic, then whitespace-separated fields, with
    '#' comments to the end of a line."""
    fields = []
    for token in re.finditer(rb"#[^\n\r]*|[^\s#]+", data[2 : 1 << 16]):
        if not token.group().startswith(b"#"):
            fields.append(token.group())
            if len(fields) == 2:
                break
    if len(fields) < 2 or not all(re.fullmatch(rb"[0-9]{1,9}", f) for f in fields):
        return None
    return int(fields[0]), int(fields[1])


def image_size_px(data: bytes) -> tuple[int, int] | None:
    """(width, height) an image file declares, read from its header without decoding it:
    PNG (IHDR), PBM/PGM/PPM, and any other format Pillow knows; None if unknown."""
    if data.startswith(_PNG_SIGNATURE):
        if len(data) >= 24 and data[12:16] == b"IHDR":
            return struct.unpack(">II", data[16:24])
        return None
    if data[:1] == b"P" and data[1:2] in (b"1", b"2", b"3", b"4", b"5", b"6"):
        return _netpbm_size(data)
    try:
        import warnings

        from PIL import Image  # matplotlib's dependency; reads a header lazily

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(io.BytesIO(data)) as image:
                return tuple(image.size)
    except Exception as exc:  # noqa: BLE001 - any failure means "size unknown"
        if type(exc).__name__ == "DecompressionBombError":
            return (1 << 30, 1 << 30)
        return None


def read_image(path: str | Path, what: str = "image", max_pixels: int = MAX_IMAGE_PIXELS):
    """The pixels of the image file ``path`` as opencv decodes it (``IMREAD_UNCHANGED``), once
    its header shows it is at most ``max_pixels``; anything else is an :class:`InputError`."""
    import cv2
    import numpy as np

    source = str(path)
    data = read_bytes(path, what, MAX_IMAGE_BYTES, too_big="give a map image, a few MiB at most")
    size = image_size_px(data)
    if size is None:
        raise InputError(
            source, "not an image whose size can be read from its header", "give a PNG or PGM image"
        )
    width, height = size
    if width == 0 or height == 0:
        raise InputError(
            source, f"the image is {width}x{height} px: it is empty", "give an image with pixels in it"
        )
    if width * height > max_pixels:
        side = int(max_pixels**0.5)
        raise InputError(
            source,
            f"the image is {width}x{height} px, more than the {max_pixels:,} px ({side}x{side}) an import decodes",
            "crop or scale the image down first",
        )
    try:
        pixels = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except (cv2.error, ValueError):
        pixels = None
    if pixels is None:
        raise InputError(
            source, "opencv cannot decode this image", "check that it is a PNG or PGM that is not damaged"
        )
    return pixels
