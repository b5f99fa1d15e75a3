"""iqlsim: plan grid paths with the paper's IQL and its baselines, then check them in physics.

User mistakes (a malformed world, a bad option, an unknown algorithm, an unreachable goal)
end in one line on stderr naming the file, the place and the fix, with exit code 2. Nothing
else may add lines to it: opencv's own log lines are off (``OPENCV_LOG_LEVEL``, inherited by
worker processes) and a Python warning is one line (numpy's floating-point RuntimeWarnings none:
the options' ranges keep the numbers finite, and the outputs say what was measured). SIGTERM
stops a command as Ctrl-C does (exit 130, its workers ended, nothing half-written).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import warnings

from iqlsim.errors import EXIT_NO_PLAN, NoPlan, user_errors

EXIT_INTERRUPTED = 130
"""Exit code after Ctrl-C or SIGTERM: the command stopped, its worker processes ended, and no
output was half-written (each output set is written whole or not at all)."""

#: Subcommand modules; each has ``register(subparsers)`` setting ``func`` on its parser.
COMMAND_MODULES = (
    "iqlsim.commands.plan",
    "iqlsim.commands.compare",
    "iqlsim.commands.simulate",
    "iqlsim.commands.world",
    "iqlsim.commands.report",
    "iqlsim.commands.path",
    "iqlsim.commands.sweep",
    "iqlsim.commands.bag",
)


def _not_empty(convert):
    """``--out``'s type: an empty value would write into the current folder (``--out ''``)."""

    def check(text: str):
        if not text.strip():
            raise argparse.ArgumentTypeError(
                "empty: give a folder or file for the outputs, for example runs/x"
            )
        return convert(text)

    check.__name__ = getattr(convert, "__name__", "value")
    return check


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit code 2 (no usage dump), and ``--out``
    is never empty, on every command."""

    def add_argument(self, *args, **kwargs):
        if "--out" in args:
            kwargs["type"] = _not_empty(kwargs.get("type", str))
        return super().add_argument(*args, **kwargs)

    def error(self, message: str):  # noqa: D401 - argparse's signature
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="iqlsim", description=__doc__.strip().splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM (``kill``, a job scheduler's stop, ``timeout``) stops the command as Ctrl-C does:
    a KeyboardInterrupt, so every pool ends its workers (iqlsim.core.workers) on the way out."""

    def interrupt(signum, frame):  # noqa: ARG001 - signal's signature
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread (main() called from a thread): leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _one_line_warnings(name: str):
    """Show a Python warning as one line naming the command, never with a source line; numpy's
    floating-point RuntimeWarnings (overflow, invalid value) not at all."""

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ARG001
        print(f"{name}: warning: {message}", file=sys.stderr)

    warnings.showwarning = show
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="numpy")
    warnings.filterwarnings(
        "ignore", message=r"(overflow|underflow|invalid value|divide by zero) encountered"
    )


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")  # before opencv's first log line, read lazily
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # --help, or a usage error already printed as one line
        return int(exit_.code or 0)
    args.argv = argv
    action = getattr(args, "world_command", None) or getattr(args, "path_command", None)
    name = " ".join(filter(None, ["iqlsim", args.command, action]))
    from iqlsim.core.workers import EXIT_WORKER_LOST, WorkerLost

    try:
        with warnings.catch_warnings(), _sigterm_as_interrupt():
            _one_line_warnings(name)
            return int(args.func(args) or 0)
    except user_errors() as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except NoPlan as exc:  # the planner failed: a result with its own exit code, not bad input
        print(f"{name}: no plan: {exc}", file=sys.stderr)
        return EXIT_NO_PLAN
    except BrokenPipeError:  # the reader went away (``iqlsim ... | head``): nothing more to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:  # a file that cannot be read or written: the user's to fix
        where = f"{exc.filename}: " if exc.filename else ""
        print(
            f"iqlsim {args.command}: error: {where}{exc.strerror or exc} (check the path and permissions)",
            file=sys.stderr,
        )
        return 2
    except WorkerLost as exc:  # not the user's mistake: exit 1, not 2
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_WORKER_LOST
    except KeyboardInterrupt:
        print("iqlsim: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
