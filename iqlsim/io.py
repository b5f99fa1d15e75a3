"""Atomic output: every file is written to a temporary sibling and renamed into place, and a
command's files as one set (:func:`write_files_atomic`)."""

from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import shutil
import stat
import tempfile
from pathlib import Path
from typing import Any

from iqlsim.worlds.inputs import file_kind


def check_out_dir(out: str | Path) -> Path:
    """``out`` as a folder that outputs can go to; refused before any work if it is a file."""
    from iqlsim.errors import UsageError

    out = Path(out)
    for folder in (out, *out.parents):
        if folder.exists():
            if not folder.is_dir():
                raise UsageError(
                    f"--out {out}: {folder} is a file, not a folder (give a folder for the outputs)"
                )
            if not os.access(folder, os.W_OK | os.X_OK):
                raise UsageError(f"--out {out}: {folder} is not writable (choose another --out)")
            break
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class NotARegularFile(OSError):
    """An output path names something other than a regular file (a device, a pipe, a socket, a
    folder): renaming over it would destroy it (``--out /dev/null`` as root), so it is refused."""


def refuse_special(path: Path) -> None:
    """Raise :class:`NotARegularFile` if ``path`` exists and is not a regular file (a symlink is
    judged by itself: renaming replaces the link, never its target)."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    if stat.S_ISREG(mode) or stat.S_ISLNK(mode):
        return
    kind = file_kind(mode)
    # No fix in the message: whoever reports it adds one (write_files_atomic: _write_failed).
    raise NotARegularFile(errno.EEXIST, f"is {kind}, not a regular file: refusing to replace it", str(path))


def check_outputs(out_dir: str | Path, names) -> None:
    """Refuse, before any work, an output of ``names`` in ``out_dir`` that names something other
    than a regular file (:func:`refuse_special`): the same line the write would give at the end."""
    for name in names:
        try:
            refuse_special(Path(out_dir) / name)
        except NotARegularFile as exc:
            raise _write_failed(Path(out_dir) / name, exc) from None


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the whole new one. Only a
    regular file (or nothing) is ever replaced."""
    path = Path(path)
    write_files_atomic(path.parent, {path.name: data})


def _write_failed(path: Path, exc: OSError) -> Exception:
    """A file that could not be written, as one line naming it and the fix: the one place that
    words the fix of an output that fails (callers add none)."""
    from iqlsim.errors import UsageError

    full = exc.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC), errno.EFBIG)
    fix = "free some space on that disk, or choose another --out" if full else "choose another --out"
    return UsageError(f"cannot write {path}: {exc.strerror or exc} ({fix})")


def _temporary_copy(target: Path, data: bytes, mode: int) -> Path:
    """``data`` in a new temporary sibling of ``target``, flushed to the disk."""
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        finally:
            os.close(fd)
        # mkstemp makes the file private (0600); give it the mode an ordinary open() would.
        os.chmod(tmp, mode)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def _backup(target: Path) -> Path | None:
    """A copy of the file at ``target`` beside it (None if there is none), so that a set whose
    renaming fails half-way can be put back: a hard link, else (a file system without them,
    vfat or SMB) a copy; None too if neither can be made. The copy is a new file (``O_EXCL``,
    ``O_NOFOLLOW``): never written through a link or into a file already there, and the old
    file is read without following a link or waiting on a pipe put in its place."""
    if not os.path.lexists(target):
        return None
    backup = target.with_name(f".{target.name}.{os.getpid()}.{os.urandom(8).hex()}.old")
    try:
        os.link(target, backup, follow_symlinks=False)
        return backup
    except FileExistsError:  # a random name taken: something put there, not ours to touch
        return None
    except OSError:
        pass
    made = False
    try:
        if os.path.islink(target):
            os.symlink(os.readlink(target), backup)
            made = True
        else:
            source = os.open(target, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
            try:
                if not stat.S_ISREG(os.fstat(source).st_mode):
                    return None
                flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
                copy = os.open(backup, flags, 0o600)
                made = True
                with open(copy, "wb") as written, open(source, "rb", closefd=False) as read:
                    shutil.copyfileobj(read, written)
            finally:
                os.close(source)
            shutil.copystat(target, backup, follow_symlinks=False)
    except BaseException as exc:
        if made:
            backup.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            return None
        raise
    return backup


def _put_back(replaced: list[Path], backups: dict[Path, Path], existed: set[Path]) -> None:
    """Undo the renames of ``replaced``, last first: each old file from its backup, each file
    that was not there before removed. A file that was there but has no backup keeps its new
    content (removing it would lose the user's file); best effort, the failure is the news."""
    for done in reversed(replaced):
        with contextlib.suppress(OSError):
            if done in backups:
                backup = backups.pop(done)  # (one that cannot be put back stays beside it)
                os.replace(backup, done)
                # Renaming a link onto the file it links to does nothing (``done`` had not
                # been replaced yet): remove the link.
                backup.unlink(missing_ok=True)
            elif done not in existed:
                done.unlink()


def write_files_atomic(folder: str | Path, files: dict[str, bytes]) -> list[Path]:
    """Write ``files`` ({name: bytes}) into ``folder`` as one set: once this returns, all are
    new; after a failure or an interrupt (Ctrl-C, SIGTERM), the old set is whole.

    Each file is written to a temporary sibling and flushed to the disk; only when all of them
    are there are they renamed into place, one after another in the order given (a report
    last, so that it never names a file not yet there): a reader looking during those renames
    can see some new files beside old ones. A failure before the renames (a full disk) removes
    the temporary files and leaves the old set untouched. A rename that fails or is
    interrupted puts back the files already replaced, from a hard link (or, where the file
    system has none, a copy) made of each old file before the first rename; an old file of
    which neither could be made keeps its new content rather than being removed. Only regular
    files (or nothing) are replaced (:func:`refuse_special`), and every failure is one
    :class:`~iqlsim.errors.UsageError` line naming the file and the fix (:func:`_write_failed`).
    """
    folder = Path(folder)
    targets = [folder / name for name in files]
    for target in targets:  # all or nothing: refused before the first file is written
        try:
            refuse_special(target)
        except OSError as exc:  # NotARegularFile, or a path that cannot be looked at
            raise _write_failed(target, exc) from None
    for parent in dict.fromkeys(target.parent for target in targets):
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _write_failed(parent, exc) from None
    mode = 0o666 & ~_umask()
    temps: list[Path] = []
    backups: dict[Path, Path] = {}
    existed: set[Path] = set()
    replaced: list[Path] = []
    try:
        for target, data in zip(targets, files.values()):
            try:
                temps.append(_temporary_copy(target, data, mode))
            except OSError as exc:
                raise _write_failed(target, exc) from None
        for target in targets:
            if os.path.lexists(target):
                existed.add(target)
            backup = _backup(target)
            if backup is not None:
                backups[target] = backup
        try:
            for target, temp in zip(targets, temps):
                # Noted before the rename: an interrupt just after it still puts it back.
                replaced.append(target)
                os.replace(temp, target)
        except BaseException as exc:  # an OSError, or Ctrl-C / SIGTERM between two renames
            failed = replaced[-1] if replaced else None  # (an OSError is always os.replace's)
            _put_back(replaced, backups, existed)
            replaced.clear()
            if isinstance(exc, OSError) and failed is not None:
                raise _write_failed(failed, exc) from None
            raise
        replaced.clear()  # the new set is whole
        with contextlib.suppress(OSError):  # the renames themselves reach the disk
            dir_fd = os.open(folder, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
        return targets
    finally:
        for leftover in temps:
            leftover.unlink(missing_ok=True)
        if not replaced:  # (a rollback cut short by a second interrupt keeps its backups)
            for backup in backups.values():
                backup.unlink(missing_ok=True)


def write_text_atomic(path: str | Path, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def dumps_json(value: Any) -> str:
    """Stable JSON: sorted keys, two-space indent, trailing newline (byte-identical reruns)."""
    return json.dumps(value, indent=2, sort_keys=True, allow_nan=False) + "\n"


def dumps_json_rows(document: dict[str, Any], rows: str) -> str:
    """Stable JSON for a document holding a long list (``rows``): sorted keys, every value on
    one compact line and the list one item a line, so that a file of thousands of runs stays a
    third of its indented size and still diffs run by run."""

    def compact(value: Any) -> str:
        return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)

    lines = []
    for key in sorted(document):
        if key == rows:
            items = ",\n".join(f"    {compact(item)}" for item in document[key])
            lines.append(f"  {compact(key)}: [\n{items}\n  ]" if items else f"  {compact(key)}: []")
        else:
            lines.append(f"  {compact(key)}: {compact(document[key])}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def write_json_atomic(path: str | Path, value: Any) -> None:
    write_text_atomic(path, dumps_json(value))


def encode_png(image_rgb) -> bytes:
    """An RGB uint8 image as PNG bytes (opencv, which stores BGR)."""
    import cv2
    import numpy as np

    ok, buffer = cv2.imencode(".png", np.ascontiguousarray(image_rgb[..., ::-1]))
    if not ok:
        raise OSError("could not encode an image as PNG")
    return buffer.tobytes()


def write_png_atomic(path: str | Path, image_rgb) -> None:
    """Encode an RGB uint8 image as PNG and write it atomically."""
    write_bytes_atomic(path, encode_png(image_rgb))


SVG_HASH_SALT = "iqlsim"
"""matplotlib names an SVG's clip paths and glyphs by hashes salted with a random value unless
``svg.hashsalt`` fixes it: fixed, the same figure gives the same SVG bytes every time."""


def figure_svg_path(path: str | Path) -> Path:
    """The SVG written beside a figure's PNG: the same name, ``.svg``."""
    return Path(path).with_suffix(".svg")


def encode_figure(figure) -> tuple[bytes, bytes]:
    """A matplotlib figure as (PNG, SVG) bytes, with fixed metadata (no date, no version) so
    the same figure gives the same bytes; then closed, so that figures made in a loop do not
    pile up in pyplot's memory. The SVG is the one to scale or edit; the PNG shows on GitHub."""
    import matplotlib
    import matplotlib.pyplot as plt

    png, svg = io.BytesIO(), io.BytesIO()
    try:
        figure.savefig(png, format="png", dpi=110, metadata={"Software": None})
        with matplotlib.rc_context({"svg.hashsalt": SVG_HASH_SALT}):
            figure.savefig(svg, format="svg", metadata={"Date": None, "Creator": None})
    finally:
        plt.close(figure)
    return png.getvalue(), svg.getvalue()


def write_figure_atomic(path: str | Path, figure) -> None:
    """Save a matplotlib figure as the PNG ``path`` and the SVG beside it
    (:func:`figure_svg_path`), each atomically (:func:`encode_figure`)."""
    write_encoded_figure_atomic(path, encode_figure(figure))


def write_encoded_figure_atomic(path: str | Path, encoded: tuple[bytes, bytes]) -> None:
    """Write :func:`encode_figure`'s (PNG, SVG) as ``path`` and the SVG beside it, both
    refused before either is written if one would replace something not a regular file."""
    path = Path(path)
    write_files_atomic(path.parent, figure_files(path.name, encoded))


def figure_files(name: str, encoded: tuple[bytes, bytes]) -> dict[str, bytes]:
    """A figure's files for :func:`write_files_atomic`: {name: PNG, the SVG's name: SVG}."""
    png, svg = encoded
    return {name: png, figure_svg_path(name).name: svg}
