"""The fault suite: hostile input and special files (issue 12). Each case failed before its fix."""

from __future__ import annotations

import os
import re
import stat
import subprocess
import sys

import pytest

from iqlsim.cli import main
from iqlsim.errors import UsageError
from iqlsim.io import NotARegularFile, refuse_special, write_bytes_atomic
from iqlsim.worlds.world import load_world, safe_name

GRID = "grid: |\n  S...\n  ...G\n"


def _world(tmp_path, name_line: str, filename: str = "w.yaml"):
    path = tmp_path / filename
    path.write_text(f"{name_line}cell_size: 0.5\n{GRID}", encoding="utf-8")
    return path


@pytest.mark.parametrize(
    "name",
    [
        '"../../../../tmp/X/evil"',
        '"a/b"',
        '"with\\0nul"',
        '"$\\\\alpha$ math"',
        '"' + "n" * 250 + '"',
        '".hidden"',
        '"two..dots"',
    ],
)
def test_a_world_name_that_is_not_a_plain_name_is_refused_at_load_time(tmp_path, capsys, name):
    path = _world(tmp_path, f"name: {name}\n")
    assert main(["world", "validate", str(path)]) == 2
    lines = capsys.readouterr().out.strip().splitlines()  # validate lists problems on stdout
    assert len(lines) == 1 and f"{path}:1:" in lines[0] and "plain name" in lines[0], lines
    assert len(lines[0].replace(str(path), "")) < 240  # a long name is shown shortened


def test_a_name_taken_from_the_file_name_is_made_plain(tmp_path):
    path = _world(tmp_path, "", filename="my lab (v2).yaml")
    assert load_world(path).name == "my_lab__v2_"
    assert safe_name("../../etc/passwd") == "etc_passwd"


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_an_output_never_replaces_what_is_not_a_regular_file(tmp_path, kind):
    target = tmp_path / "plan.json"
    if kind == "fifo":
        os.mkfifo(target)
    else:
        target.mkdir()
    with pytest.raises(NotARegularFile, match="not a regular file"):
        refuse_special(target)
    with pytest.raises(UsageError, match="not a regular file"):
        write_bytes_atomic(target, b"{}")
    mode = os.lstat(target).st_mode
    assert stat.S_ISFIFO(mode) if kind == "fifo" else stat.S_ISDIR(mode)
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]  # no temp file left


def test_a_device_as_an_output_stays_a_device(tmp_path):
    # A null device node of our own (root can make one), so that a regression cannot destroy
    # the machine's /dev/null.
    device = tmp_path / "null"
    try:
        os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except PermissionError:
        pytest.skip("making a device node needs root")
    with pytest.raises(UsageError, match="a device"):
        write_bytes_atomic(device, b"x")
    assert stat.S_ISCHR(os.lstat(device).st_mode)


def test_world_new_makes_a_plain_name_from_any_file_name(tmp_path, capsys):
    out = tmp_path / "my map (v2).yaml"
    assert main(["world", "new", "--size", "5x5", "--out", str(out)]) == 0
    assert load_world(out).name == "my_map__v2_"


def test_the_cli_refuses_a_special_file_in_one_line_and_leaves_it(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "plan.png")
    assert main(["plan", "--world", "two_walls", "--algo", "shortest", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plan.png" in err[0] and "not a regular file" in err[0], err
    assert stat.S_ISFIFO(os.lstat(out / "plan.png").st_mode)
    assert not (out / "plan.json").exists()


@pytest.mark.parametrize(
    "command, folder",
    [
        (["plan", "--world", "two_walls", "--algo", "shortest", "--quiet"], "plan.json"),
        (["world", "export", "two_walls", "--format", "ros"], "map.pgm"),
        (["world", "render", "two_walls"], "x.png"),
        (["world", "new", "--size", "4x4"], "w.yaml"),
    ],
    ids=["plan", "world_export", "world_render", "world_new"],
)
def test_an_output_that_is_a_folder_gets_one_fix(tmp_path, capsys, command, folder):
    out = tmp_path / "out"
    (out / folder).mkdir(parents=True)
    where = out if command[0] == "plan" or command[1] == "export" else out / folder
    assert main([*command, "--out", str(where)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{out / folder}: is a folder" in err[0], err
    assert re.findall(r"\([^()]*\)", err[0].replace(str(tmp_path), "")) == ["(choose another --out)"], err
    assert [p.name for p in out.iterdir()] == [folder] and (out / folder).is_dir()


def test_a_lost_worker_without_a_description_is_named_by_its_item():
    from iqlsim.core.workers import WorkerLost

    message = str(WorkerLost(3, 2, 5, 8))
    assert "the worker process of item 3 (counting from 0) died 2 times" in message, message
    assert "after 5 of 8 items had finished" in message and "process item" not in message


def test_a_lost_share_of_many_runs_names_a_few_and_counts_the_rest(monkeypatch):
    import iqlsim.planner.train as train
    from iqlsim.core.workers import WorkerLost
    from iqlsim.planner.model import build_model
    from iqlsim.planner.protocols import protocol_config
    from iqlsim.worlds import resolve_world

    def lost(function, items, jobs, on_result=None):
        raise WorkerLost(0, 2, 0, len(items))

    model = build_model(resolve_world("two_walls"), protocol_config("paper").validate())
    specs = [train.RunSpec(model, "cql", seed) for seed in range(400)]  # compare --runs 400
    monkeypatch.setattr(train, "map_in_workers", lost)
    with pytest.raises(WorkerLost) as caught:
        train.train_batch(specs, jobs=2)  # 8 shares of 50 runs
    message = str(caught.value)
    assert "training cql seed 0, cql seed 8, cql seed 16 and 47 more runs died" in message, message
    assert message.count("seed") == 3 and len(message) < 400


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_worker_dies_with_its_parent_without_looking_for_libc():
    # ctypes.util.find_library("c") runs ldconfig: once in every worker as it started.
    code = (
        "import ctypes, ctypes.util, threading\n"
        "ctypes.util.find_library = lambda name: (_ for _ in ()).throw(AssertionError(name))\n"
        "from iqlsim.core.workers import die_with_parent\n"
        "die_with_parent()\n"
        "signal = ctypes.c_int()\n"
        "ctypes.CDLL(None).prctl(2, ctypes.byref(signal), 0, 0, 0)  # PR_GET_PDEATHSIG\n"
        "print(signal.value, threading.active_count())\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["9", "1"]  # SIGKILL with the parent, and no watching thread


@pytest.mark.physics
def test_a_video_never_replaces_a_pipe_and_nothing_is_half_written(tmp_path, capsys):
    planned = tmp_path / "plan"
    assert main(["plan", "--world", "two_walls", "--algo", "shortest", "--quiet", "--out", str(planned)]) == 0
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "video.mp4")
    capsys.readouterr()
    args = ["simulate", "--world", "two_walls", "--plan", str(planned / "plan.json"), "--out", str(out)]
    assert main([*args, "--video", "--video-px", "64"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "video.mp4" in err[0] and "not a regular file" in err[0], err
    assert stat.S_ISFIFO(os.lstat(out / "video.mp4").st_mode)
    assert sorted(p.name for p in out.iterdir()) == ["video.mp4"]  # no sim.json, no pictures
