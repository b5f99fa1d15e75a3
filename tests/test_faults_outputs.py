"""No command writes through a symbolic link or opens a FIFO at any of its outputs (issue 21,
class 2). Each command below is run once to find every file it writes; then a link (to a file
outside, or to a path that does not exist yet) is planted at every one of those names, and a
FIFO at each name in turn:

- a link is replaced by the new file (renamed over, never opened): the file it points to is
  untouched and nothing appears where a dangling one points;
- a FIFO is refused in one line naming it, stays a FIFO, and the command writes nothing else.

The files a command writes are found by running it, not listed here, so an output added later
is covered without touching this file. The run store and the sweep's lock have their own tests
(tests/test_faults_store.py); the temporary files pybullet and ffmpeg read (URDFs, the video
before it is read back) are made in a private folder of their own (``tempfile``)."""

from __future__ import annotations

import os
import signal
import stat
from pathlib import Path

import pytest

from iqlsim.cli import main

MAPS = Path(__file__).parent / "fixtures" / "maps"
TINY = "name: tiny\ngrid: |\n  #######\n  #S....#\n  #.##..#\n  #....G#\n  #######\n"


def _inputs(tmp: Path) -> Path:
    """The inputs the commands read, made once per test in ``tmp/in``."""
    folder = tmp / "in"
    if folder.exists():
        return folder
    folder.mkdir()
    (folder / "tiny.yaml").write_text(TINY)
    assert main(["plan", "--world", "two_walls", "--algo", "shortest", "--quiet", "--out", str(folder)]) == 0
    (folder / "sweep.yaml").write_text(
        "maps:\n  - world: tiny.yaml\nplanners: [cql]\nprotocols: [paper]\nseeds: 1\nplanner: {max_episodes: 10}\n"
    )
    return folder


def _compare(tmp: Path) -> list[str]:
    tiny = str(_inputs(tmp) / "tiny.yaml")
    return ["compare", "--world", tiny, "--algos", "cql", "--runs", "1", "--protocols", "paper"]


def _report_input(tmp: Path) -> Path:
    results = _inputs(tmp) / "compared"
    if not results.exists():
        assert main([*_compare(tmp), "--max-episodes", "10", "--quiet", "--out", str(results)]) == 0
    return results / "results.json"


# name: (the command without --out, given the test's folder; whether --out names a file, not a folder)
COMMANDS = {
    "plan": (lambda t: ["plan", "--world", "two_walls", "--algo", "shortest", "--quiet"], False),
    "simulate": (
        lambda t: ["simulate", "--world", "two_walls", "--plan", str(_inputs(t) / "plan.json"), "--quiet"],
        False,
    ),
    "run": (
        lambda t: ["run", "--world", str(_inputs(t) / "tiny.yaml"), "--algo", "shortest", "--quiet"],
        False,
    ),
    "compare": (lambda t: [*_compare(t), "--max-episodes", "10", "--quiet"], False),
    "report": (lambda t: ["report", str(_report_input(t))], False),
    "sweep": (lambda t: ["sweep", str(_inputs(t) / "sweep.yaml"), "--quiet"], False),
    "world_new": (lambda t: ["world", "new", "--size", "6x6"], True),
    "world_render": (lambda t: ["world", "render", "two_walls"], True),
    "world_export": (lambda t: ["world", "export", "two_walls", "--format", "ros"], False),
    "world_import": (lambda t: ["world", "import", str(MAPS / "movingai" / "empty-16-16.map")], True),
    "world_scenarios": (
        lambda t: ["world", "scenarios", str(MAPS / "movingai" / "empty-16-16.map"), "--count", "2"],
        True,
    ),
    "path_export": (
        lambda t: ["path", "export", str(_inputs(t) / "plan.json"), "--format", "nav_path"],
        True,
    ),
}
OUTPUT_FILE = {"world_new": "w.yaml", "world_render": "w.png", "world_import": "w.yaml"}
OUTPUT_FILE |= {"world_scenarios": "w.scen", "path_export": "path.yaml"}


#: Files a command opens where they are rather than replaces (a run store, which a resumed sweep
#: goes on writing): a link there is refused in one line, never followed.
OPENED_IN_PLACE = {"sweep": ("runs.sqlite",)}


def _argv(name: str, tmp: Path, out: Path) -> list[str]:
    command, to_file = COMMANDS[name]
    return [*command(tmp), "--out", str(out / OUTPUT_FILE[name] if to_file else out)]


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if not p.is_dir())


class _Hung(Exception):
    pass


def _guarded(argv: list[str]) -> int:
    """``main(argv)``, failed (not hung) if it blocks on a FIFO for a minute."""

    def hung(signum, frame):
        raise _Hung(f"{argv[0]} blocked on a FIFO")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(60)
    try:
        return main(argv)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _outputs(name: str, tmp: Path, capsys) -> list[str]:
    first = tmp / "first"
    first.mkdir()
    assert main(_argv(name, tmp, first)) == 0
    capsys.readouterr()
    outputs = _files(first)
    assert outputs, f"{name} wrote nothing"
    return outputs


@pytest.mark.physics
@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_a_link_at_every_output_is_replaced_never_followed(tmp_path, capsys, name):
    outputs = [o for o in _outputs(name, tmp_path, capsys) if o not in OPENED_IN_PLACE.get(name, ())]
    outside = tmp_path / "outside"
    outside.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    for index, output in enumerate(outputs):
        (out / output).parent.mkdir(parents=True, exist_ok=True)
        target = outside / f"file{index}"
        if index % 2 == 0:  # a link to somebody's file
            target.write_text("not yours")
        (out / output).symlink_to(target)  # odd ones dangle: following them would make a file
    assert main(_argv(name, tmp_path, out)) == 0, capsys.readouterr().err
    assert {p.name for p in outside.iterdir()} == {f"file{i}" for i in range(0, len(outputs), 2)}
    assert all(p.read_text() == "not yours" for p in outside.iterdir())
    for output in outputs:
        assert stat.S_ISREG(os.lstat(out / output).st_mode), f"{output} is still a link"


@pytest.mark.physics
@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_a_fifo_at_any_output_is_refused_in_one_line_and_nothing_is_written(tmp_path, capsys, name):
    outputs = _outputs(name, tmp_path, capsys)
    for index, output in enumerate(outputs):
        out = tmp_path / f"out{index}"
        (out / output).parent.mkdir(parents=True, exist_ok=True)
        os.mkfifo(out / output)
        assert _guarded(_argv(name, tmp_path, out)) == 2, f"{name} with a FIFO at {output}"
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and Path(output).name in err[-1] and "a pipe" in err[-1], (output, err)
        assert stat.S_ISFIFO(os.lstat(out / output).st_mode)
        assert _files(out) == [output], f"{name} wrote {_files(out)} beside a FIFO at {output}"


@pytest.mark.parametrize("name, output", [(n, o) for n, files in OPENED_IN_PLACE.items() for o in files])
def test_a_link_at_a_file_opened_in_place_is_refused_never_followed(tmp_path, capsys, name, output):
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "outside"
    target.write_text("not yours")
    (out / output).symlink_to(target)
    assert main(_argv(name, tmp_path, out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and output in err[0] and "symbolic link" in err[0], err
    assert target.read_text() == "not yours" and (out / output).is_symlink()
    assert _files(out) == [output]
