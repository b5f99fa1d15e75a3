"""The fault suite, input and output sets ("Faults and hostile input"): every bad input gets one
line naming the file, the place and the fix, exit code 2, no traceback and nothing half-written.
Each case failed before its fix.

Hostile files are run in a child process bounded in memory and time (:func:`_cli_many`), so
that a regression fails the test instead of taking the machine; the child reports its peak memory.
"""

from __future__ import annotations

import errno
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from iqlsim.cli import main
from iqlsim.io import write_files_atomic
from iqlsim.worlds.inputs import MAX_DEPTH, InputError, load_json, load_yaml, shown
from iqlsim.worlds.world import load_world

GRID = "grid: |\n  S...\n  ...G\n"
BIG = "1" + "0" * 400  # 401 digits: too large for a float, and its repr is 401 characters
CHILD_MEMORY_BYTES = 3 << 30
PEAK_LIMIT_MIB = 600  # importing the CLI (numpy, opencv) takes ~160 MiB


def _cli_many(
    commands: list[list[str]], cwd: Path, timeout: float
) -> tuple[list[tuple[int, list[str]]], float]:
    """Each of ``commands`` in one child limited to 3 GiB: [(exit code, output lines)], peak MiB."""
    code = (
        "import contextlib, io, json, resource, sys\n"
        "from iqlsim.cli import main\n"
        "results = []\n"
        "for args in json.loads(sys.argv[1]):\n"
        "    out = io.StringIO()\n"
        "    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):\n"
        "        results.append((main(args), out.getvalue().strip().splitlines()))\n"
        "print(json.dumps([results, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss]))\n"
    )

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (CHILD_MEMORY_BYTES, CHILD_MEMORY_BYTES))

    result = subprocess.run(
        [sys.executable, "-c", code, json.dumps(commands)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=limit,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    results, peak_kb = json.loads(result.stdout.strip().splitlines()[-1])
    return [(code, lines) for code, lines in results], peak_kb / 1024


def _cli(args: list[str], cwd: Path, timeout: float = 60) -> tuple[int, list[str], float]:
    """``iqlsim ARGS`` in a child limited to 3 GiB: (exit code, output lines, peak MiB)."""
    [(code, lines)], peak = _cli_many([args], cwd, timeout)
    return code, lines, peak


def _one_line(code: int, lines: list[str], *fragments: str) -> str:
    assert code == 2, lines
    assert len(lines) == 1 and "Traceback" not in lines[0], lines
    for fragment in fragments:
        assert fragment in lines[0], lines
    assert len(lines[0]) < 400, lines
    return lines[0]


def _world(tmp_path: Path, text: str, name: str = "w.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _laughs(levels: int = 30) -> list[str]:
    """Anchors doubling ``levels`` times: a few hundred bytes naming 2**levels strings."""
    return ["[lol, lol]" if i == 0 else f"[*l{i - 1}, *l{i - 1}]" for i in range(levels)]


def _ros_map(tmp_path: Path, extra: str = "", image: str = "map.pgm", resolution: str = "0.05") -> Path:
    if image == "map.pgm" and not (tmp_path / image).exists():
        cv2.imwrite(str(tmp_path / image), np.full((8, 8), 254, np.uint8))
    return _world(
        tmp_path, f"image: {image}\nresolution: {resolution}\norigin: [0.0, 0.0, 0.0]\n{extra}", "map.yaml"
    )


# -- 3: billion laughs ------------------------------------------------------------------------
def _world_laughs(tmp_path):
    anchors = "".join(f"  l{i}: &l{i} {value}\n" for i, value in enumerate(_laughs()))
    path = _world(tmp_path, f"cell_size: 0.5\nmetadata:\n{anchors}start: *l29\ngrid: |\n  ....\n  ...G\n")
    return ["world", "validate", str(path)], f"{path}:3:7: "


def _ros_laughs(tmp_path):
    anchors = "".join(f"  l{i}: &l{i} {value}\n" for i, value in enumerate(_laughs()))
    path = _ros_map(tmp_path, f"laughs:\n{anchors}").with_name("map.yaml")
    text = path.read_text().replace("origin: [0.0, 0.0, 0.0]\n", "") + "origin: *l29\n"
    path.write_text(text)
    return ["world", "import", str(path), "--out", str(tmp_path / "w.yaml")], f"{path}:4:"


def _nav_path_laughs(tmp_path):
    anchors = "".join(f"  - &l{i} {value}\n" for i, value in enumerate(_laughs()))
    path = _world(
        tmp_path,
        f"header:\n  frame_id: grid\nlaughs:\n{anchors}poses:\n  - pose:\n      position: {{x: *l29, y: 0.5}}\n",
        "path.yaml",
    )
    return [
        "simulate",
        "--world",
        "two_walls",
        "--path",
        str(path),
        "--out",
        str(tmp_path / "o"),
    ], f"{path}:4:5:"


@pytest.mark.parametrize(
    "make", [_world_laughs, _ros_laughs, _nav_path_laughs], ids=["world", "ros", "nav_path"]
)
def test_yaml_anchors_that_expand_to_gigabytes_are_refused_in_one_line(tmp_path, make):
    args, place = make(tmp_path)
    code, lines, peak = _cli(args, tmp_path)
    _one_line(code, lines, place, "anchors and aliases are not allowed", "write the value out")
    assert peak < PEAK_LIMIT_MIB, f"peaked at {peak:.0f} MiB"


@pytest.mark.parametrize(
    "make",
    [
        lambda: (lambda shared: [shared] * 3)(
            __import__("functools").reduce(lambda a, _: [a, a], range(200), [1])
        ),
        lambda: 10**5000,
        lambda: "x" * 10**7,
        lambda: {"k" * 10**6: [1] * 10**6},
        lambda: (lambda a: (a.append(a), a)[1])([]),  # a list holding itself
    ],
    ids=["shared_2^200", "int_5000_digits", "long_string", "long_key", "cycle"],
)
def test_a_value_in_a_message_is_shown_within_80_characters_however_it_is_built(make):
    value = make()
    started = time.perf_counter()
    text = shown(value)
    assert len(text) <= 80 and time.perf_counter() - started < 0.1


# -- 4: image bombs ---------------------------------------------------------------------------
def _chunk(kind: bytes, data: bytes) -> bytes:
    return len(data).to_bytes(4, "big") + kind + data + zlib.crc32(kind + data).to_bytes(4, "big")


def _png_bomb(path: Path, side: int = 20_000) -> Path:
    """A real, decodable 1-bit PNG of side x side white pixels: ~60 KiB that decode to 400 MB."""
    row = b"\x00" + b"\xff" * ((side + 7) // 8)
    packer = zlib.compressobj(9)
    body = b"".join(packer.compress(row) for _ in range(side)) + packer.flush()
    header = side.to_bytes(4, "big") * 2 + bytes([1, 0, 0, 0, 0])
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", body) + _chunk(b"IEND", b"")
    )
    return path


def _pgm_bomb(path: Path, side: int = 20_000) -> Path:
    path.write_bytes(b"P5\n# made by hand\n%d %d\n255\n" % (side, side) + b"\xfe" * 4096)
    return path


@pytest.mark.parametrize("kind", ["png", "ros_png", "ros_pgm"])
def test_an_image_declaring_20000x20000_pixels_is_refused_from_its_header(tmp_path, kind):
    if kind == "png":
        source = _png_bomb(tmp_path / "bomb.png")
    else:
        image = _png_bomb(tmp_path / "bomb.png") if kind == "ros_png" else _pgm_bomb(tmp_path / "bomb.pgm")
        source = _ros_map(tmp_path, image=image.name)
    assert source.stat().st_size < 500_000
    code, lines, peak = _cli(["world", "import", str(source), "--out", str(tmp_path / "w.yaml")], tmp_path)
    _one_line(code, lines, "20000x20000 px", "crop or scale the image down")
    assert peak < PEAK_LIMIT_MIB, f"peaked at {peak:.0f} MiB"
    assert not (tmp_path / "w.yaml").exists()


# -- 8: numbers, unicode digits, deep JSON, devices and pipes ---------------------------------
@pytest.mark.parametrize(
    "text, fragment",
    [
        (f"cell_size: {BIG}\n{GRID}", "w.yaml:1:12: the integer"),
        (f"start: [{BIG}, 0]\ngrid: |\n  ....\n  ...G\n", "w.yaml:1:9: the integer"),
    ],
    ids=["cell_size", "start"],
)
def test_a_401_digit_number_in_a_world_is_one_short_line(tmp_path, capsys, text, fragment):
    path = _world(tmp_path, text)
    assert main(["plan", "--world", str(path), "--algo", "shortest", "--out", str(tmp_path / "o")]) == 2
    _one_line(2, capsys.readouterr().err.strip().splitlines(), fragment, "401 digits")


@pytest.mark.parametrize(
    "field", [f"resolution: {BIG}", f"origin: [{BIG}, 0.0, 0.0]", f"negate: {'9' * 5000}"], ids=str.split
)
def test_a_huge_number_in_a_ros_map_is_one_line(tmp_path, capsys, field):
    key = field.split(":")[0]
    path = _ros_map(tmp_path)
    path.write_text(
        "\n".join(line for line in path.read_text().splitlines() if not line.startswith(key)) + f"\n{field}\n"
    )
    assert main(["world", "import", str(path), "--out", str(tmp_path / "w.yaml")]) == 2
    line = len(path.read_text().splitlines())  # the field is the last line
    _one_line(2, capsys.readouterr().err.strip().splitlines(), f"map.yaml:{line}:", "digits")


@pytest.mark.parametrize(
    "height",
    ["\u00b2", "\u0668", "8\u0668", "1" * 30],
    ids=["superscript_2", "arabic_indic_8", "mixed", "30_digits"],
)
def test_a_movingai_size_must_be_ascii_digits(tmp_path, capsys, height):
    path = tmp_path / "m.map"
    path.write_text(f"type octile\nheight {height}\nwidth 1\nmap\n" + ".\n" * 8, encoding="utf-8")
    assert main(["world", "import", str(path), "--out", str(tmp_path / "w.yaml")]) == 2
    _one_line(2, capsys.readouterr().err.strip().splitlines(), "m.map:2:8:", "ASCII digits")
    assert not (tmp_path / "w.yaml").exists()


def test_a_scenario_coordinate_must_be_ascii_digits(tmp_path, capsys):
    (tmp_path / "m.map").write_text("type octile\nheight 4\nwidth 4\nmap\n" + "....\n" * 4)
    (tmp_path / "m.scen").write_text(
        "version 1\n0\tm.map\t4\t4\t0\t0\t\u0663\t3\t4.24264069\n", encoding="utf-8"
    )
    args = ["world", "import", str(tmp_path / "m.map"), "--scen", str(tmp_path / "m.scen")]
    assert main([*args, "--out", str(tmp_path / "w.yaml")]) == 2
    _one_line(2, capsys.readouterr().err.strip().splitlines(), "m.scen:2:1:", "ASCII digits")


def _plan_text(tmp_path: Path) -> str:
    assert (
        main(["plan", "--world", "two_walls", "--algo", "shortest", "--quiet", "--out", str(tmp_path / "p")])
        == 0
    )
    return (tmp_path / "p" / "plan.json").read_text()


@pytest.mark.parametrize("kind", ["deep", "long_seed"])
@pytest.mark.parametrize("command", ["simulate", "path_export"])
def test_a_hostile_plan_json_is_one_line(tmp_path, capsys, kind, command):
    plan = tmp_path / "plan.json"
    if kind == "deep":
        plan.write_text("[" * 100_000 + "]" * 100_000)
    else:
        document = json.loads(_plan_text(tmp_path))
        plan.write_text(json.dumps(document).replace(f'"seed": {document["seed"]}', '"seed": ' + "7" * 5000))
    capsys.readouterr()
    out = tmp_path / "o"
    args = (
        ["simulate", "--world", "two_walls", "--plan", str(plan), "--out", str(out)]
        if command == "simulate"
        else ["path", "export", str(plan), "--format", "csv", "--out", str(tmp_path / "p.csv")]
    )
    assert main(args) == 2
    fragment = "nested more than 50 levels" if kind == "deep" else "5000 digits"
    _one_line(2, capsys.readouterr().err.strip().splitlines(), str(plan), fragment)
    assert not out.exists() and not (tmp_path / "p.csv").exists()


def _special_args(tmp_path: Path, special: str) -> dict[str, list[str]]:
    out = str(tmp_path / "out")
    folder = tmp_path / f"map_for_{Path(special).name}"
    folder.mkdir()
    image_map = _ros_map(folder, image=special)
    return {
        "world": ["plan", "--world", special, "--algo", "shortest", "--out", out],
        "plan": ["simulate", "--world", "two_walls", "--plan", special, "--out", out],
        "plan_alone": ["simulate", "--plan", special, "--out", out],
        "path": ["simulate", "--world", "two_walls", "--path", special, "--out", out],
        "ros_map": ["world", "import", special, "--format", "ros", "--out", out],
        "ros_image": ["world", "import", str(image_map), "--out", out],
        "movingai": ["world", "import", special, "--format", "movingai", "--out", out],
        "png": ["world", "import", special, "--format", "png", "--out", out],
        "robot": ["plan", "--world", "two_walls", "--algo", "shortest", "--robot", special, "--out", out],
        "sweep": ["sweep", special, "--out", out],
        "results": ["report", special, "--out", out],
    }


INPUTS = [
    "world",
    "plan",
    "plan_alone",
    "path",
    "ros_map",
    "ros_image",
    "movingai",
    "png",
    "robot",
    "sweep",
    "results",
]


def test_dev_zero_as_any_input_is_refused_unread(tmp_path):
    commands = _special_args(tmp_path, "/dev/zero")
    results, peak = _cli_many([commands[what] for what in INPUTS], tmp_path, timeout=120)
    for what, (code, lines) in zip(INPUTS, results):
        assert code == 2, (what, lines)
        _one_line(code, lines, "/dev/zero", "is a device, not a")
    assert len(results) == len(INPUTS) == 11
    assert peak < PEAK_LIMIT_MIB and not (tmp_path / "out").exists()


def test_a_pipe_as_any_input_is_refused_without_waiting_for_a_writer(tmp_path):
    commands = []
    for what in INPUTS:
        pipe = tmp_path / f"{what}_pipe{'.yaml' if what in ('world', 'robot', 'sweep', 'ros_map') else ''}"
        os.mkfifo(pipe)
        commands.append(_special_args(tmp_path, str(pipe))[what])
    results, _ = _cli_many(commands, tmp_path, timeout=120)
    for what, (code, lines) in zip(INPUTS, results):
        assert code == 2, (what, lines)
        _one_line(code, lines, f"{what}_pipe", "is a pipe, not a")
    assert len(results) == len(INPUTS) and not (tmp_path / "out").exists()


# -- 9: a large file is refused by its size -------------------------------------------------
@pytest.mark.parametrize("name", ["w.yaml", "map.yaml"])
def test_a_large_input_is_refused_by_its_size_before_it_is_parsed(tmp_path, capsys, name):
    path = tmp_path / name
    path.write_text("metadata:\n" + "".join(f"  k{i}: [{i}, {i}, {i}]\n" for i in range(400_000)))
    assert path.stat().st_size > 8 << 20
    args = (
        ["world", "validate", str(path)]
        if name == "w.yaml"
        else ["world", "import", str(path), "--out", "o.yaml"]
    )
    started = time.perf_counter()
    code = main(args)
    elapsed = time.perf_counter() - started
    captured = capsys.readouterr()
    _one_line(code, (captured.out + captured.err).strip().splitlines(), str(path), "MiB, larger than the")
    assert elapsed < 2


# -- 10: advice that works ------------------------------------------------------------------
@pytest.mark.parametrize(
    "given", [[], ["--cell-size", "1"], ["--cell-size", "2"]], ids=["none", "cell1", "cell2"]
)
def test_the_advice_for_a_large_image_works_when_followed(tmp_path, capsys, given):
    image = tmp_path / "big.png"
    cv2.imwrite(str(image), np.full((300, 300), 255, np.uint8))
    out = str(tmp_path / "w.yaml")
    assert main(["world", "import", str(image), *given, "--out", out]) == 2
    line = _one_line(2, capsys.readouterr().err.strip().splitlines(), "--resolution")
    advice = line.split("give ", 1)[1].split(" or larger")[0].split()  # "--resolution R --cell-size C"
    assert main(["world", "import", str(image), *advice, "--out", out]) == 0, advice
    assert Path(out).exists()


@pytest.mark.parametrize("value", ["1.0e300", "1e300", "1.0e-300", "2e3"])
def test_a_cell_size_out_of_range_says_so_with_the_range(tmp_path, capsys, value):
    path = _world(tmp_path, f"cell_size: {value}\n{GRID}")
    assert main(["world", "validate", str(path)]) == 2
    _one_line(
        2, capsys.readouterr().out.strip().splitlines(), f"{path}:1:12:", "out of range", "0.001 to 1000"
    )


def test_a_ros_resolution_out_of_range_says_so_with_the_range(tmp_path, capsys):
    path = _ros_map(tmp_path, resolution="1.0e300")
    assert main(["world", "import", str(path), "--out", str(tmp_path / "w.yaml")]) == 2
    _one_line(
        2, capsys.readouterr().err.strip().splitlines(), "map.yaml:2:13:", "out of range", "0.001 to 1000 m"
    )


@pytest.mark.parametrize("value", ["1e-1", "25e-2"])  # no dot: YAML 1.1 reads them as text
def test_a_cell_size_with_an_exponent_and_no_dot_is_a_number(tmp_path, capsys, value):
    assert yaml.safe_load(f"cell_size: {value}")["cell_size"] == value  # what the resolver changes
    path = _world(tmp_path, f"cell_size: {value}\n{GRID}")
    assert main(["world", "validate", str(path)]) == 0
    assert load_world(path).cell_size_m == float(value)


@pytest.mark.parametrize(
    "tag, col", [("!!python/object:os.system", 7), ("!foo", 7), ("!!python/name:os.system", 7)]
)
def test_an_unknown_yaml_tag_is_refused_at_its_place(tmp_path, capsys, tag, col):
    path = _world(tmp_path, f"cell_size: 0.5\nname: {tag} x\n{GRID}")
    assert main(["world", "validate", str(path)]) == 2
    line = _one_line(
        2, capsys.readouterr().out.strip().splitlines(), f"{path}:2:{col}:", "tags are not allowed here"
    )
    assert line.endswith("(remove the tag)") and "syntax" not in line


@pytest.mark.parametrize("inside_a_mapping", [False, True])
def test_yaml_and_json_count_the_same_depth(inside_a_mapping):
    """MAX_DEPTH counts lists and mappings alike in both (a scalar is no level)."""

    def text(levels: int) -> str:
        nested = "[" * levels + "1" + "]" * levels
        return '{"a": ' + nested + "}" if inside_a_mapping else nested

    def accepted(levels: int) -> tuple[bool, bool]:
        verdicts = []
        for load in (
            lambda t: load_yaml(t, "f.yaml", "plan"),
            lambda t: load_json(t.encode(), "f.json", "plan", "fix"),
        ):
            try:
                load(text(levels))
                verdicts.append(True)
            except InputError as exc:
                assert "nested more than 50 levels deep" in str(exc)
                verdicts.append(False)
        return tuple(verdicts)

    most = MAX_DEPTH - int(inside_a_mapping)
    assert accepted(most) == (True, True) and accepted(most + 1) == (False, False)


def test_an_empty_image_is_called_empty(tmp_path, capsys):
    header = (0).to_bytes(4, "big") + (8).to_bytes(4, "big") + bytes([8, 0, 0, 0, 0])
    image = tmp_path / "empty.png"
    image.write_bytes(b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IEND", b""))
    args = ["world", "import", str(image), "--resolution", "0.05", "--out", str(tmp_path / "w.yaml")]
    assert main(args) == 2
    line = _one_line(2, capsys.readouterr().err.strip().splitlines(), "0x8 px", "empty")
    assert "more than" not in line


# -- 11: only octile MovingAI maps ------------------------------------------------------------
@pytest.mark.parametrize("kind", ["grid", "tile", "Octile"])
def test_a_movingai_map_that_is_not_octile_is_refused(tmp_path, capsys, kind):
    path = tmp_path / "m.map"
    path.write_text(f"type {kind}\nheight 2\nwidth 2\nmap\n..\n..\n")
    assert main(["world", "import", str(path), "--out", str(tmp_path / "w.yaml")]) == 2
    _one_line(2, capsys.readouterr().err.strip().splitlines(), "m.map:1:6:", f"'type {kind}'", "type octile")


# -- 6: a command's outputs appear together or not at all -------------------------------------
@pytest.fixture
def full_disk(monkeypatch):
    """``full_disk("NAME")``: the temporary file of output NAME sits on a full disk (its writes
    fail with the kernel's own ENOSPC, from /dev/full), whatever the writer's buffering."""
    real = tempfile.mkstemp

    def arm(name: str) -> None:
        def mkstemp(*args, **kwargs):
            fd, path = real(*args, **kwargs)
            if Path(path).name.startswith(f".{name}."):
                full = os.open("/dev/full", os.O_WRONLY)
                os.dup2(full, fd)
                os.close(full)
            return fd, path

        monkeypatch.setattr(tempfile, "mkstemp", mkstemp)

    if not os.path.exists("/dev/full"):
        pytest.skip("needs /dev/full")
    return arm


def _mark_old(folder: Path, names) -> dict[str, bytes]:
    """Make each file tell old from new, and return the old contents."""
    old = {}
    for name in names:
        path = folder / name
        path.write_bytes(path.read_bytes() + b"\nOLD")
        old[name] = path.read_bytes()
    return old


def _no_temporary_files(folder: Path) -> bool:
    return not [
        p.name for p in folder.iterdir() if p.name.startswith(".") and p.name.endswith((".tmp", ".old"))
    ]


@pytest.mark.parametrize("failing", [0, 1, 2])
def test_a_full_disk_leaves_the_old_set_whole(tmp_path, full_disk, failing):
    names = ["results.json", "results.csv", "report.md"]
    old = {}
    for name in names:
        (tmp_path / name).write_bytes(b"old " + name.encode())
        old[name] = (tmp_path / name).read_bytes()
    full_disk(names[failing])
    with pytest.raises(Exception, match=f"cannot write {tmp_path / names[failing]}: No space left on device"):
        write_files_atomic(tmp_path, {name: b"new " + name.encode() for name in names})
    assert {name: (tmp_path / name).read_bytes() for name in names} == old
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)


def test_a_rename_that_fails_half_way_puts_the_old_set_back(tmp_path, monkeypatch):
    import iqlsim.io as output

    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "c.txt").write_text("old c")
    real = os.replace
    calls = []

    def replace(src, dst):
        calls.append(dst)
        if Path(dst).name == "c.txt" and Path(src).name.endswith(".tmp"):
            raise OSError(errno.EIO, "Input/output error")
        return real(src, dst)

    monkeypatch.setattr(output.os, "replace", replace)
    with pytest.raises(Exception, match="cannot write .*c.txt: Input/output error"):
        write_files_atomic(tmp_path, {"a.txt": b"new a", "b.txt": b"new b", "c.txt": b"new c"})
    assert (tmp_path / "a.txt").read_text() == "old a" and (tmp_path / "c.txt").read_text() == "old c"
    assert not (tmp_path / "b.txt").exists() and _no_temporary_files(tmp_path)


def _flaky_replace(monkeypatch, failing_call: int, failure: BaseException) -> None:
    """``os.replace`` in iqlsim.io raises ``failure`` on its ``failing_call``-th call."""
    import iqlsim.io as output

    real, calls = os.replace, []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == failing_call:
            raise failure
        return real(src, dst)

    monkeypatch.setattr(output.os, "replace", replace)


def test_an_interrupt_between_two_renames_leaves_the_old_set_whole(tmp_path, monkeypatch):
    # SIGTERM arrives as a KeyboardInterrupt (iqlsim.cli), at any point of the renames.
    old = {"a.txt": b"old a", "b.txt": b"old b"}
    for name, data in old.items():
        (tmp_path / name).write_bytes(data)
    _flaky_replace(monkeypatch, 2, KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        write_files_atomic(tmp_path, {"a.txt": b"new a", "b.txt": b"new b"})
    assert {name: (tmp_path / name).read_bytes() for name in old} == old
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(old)  # no .tmp, no .old left


def test_without_hard_links_a_failed_rename_still_keeps_every_old_file(tmp_path, monkeypatch):
    import iqlsim.io as output

    def no_links(*args, **kwargs):  # vfat, SMB: no hard links
        raise OSError(errno.EPERM, "Operation not permitted")

    old = {"a.txt": b"old a", "b.txt": b"old b"}
    for name, data in old.items():
        (tmp_path / name).write_bytes(data)
    monkeypatch.setattr(output.os, "link", no_links)
    _flaky_replace(monkeypatch, 2, OSError(errno.EIO, "Input/output error"))
    with pytest.raises(Exception, match="cannot write .*b.txt: Input/output error"):
        write_files_atomic(tmp_path, {"a.txt": b"new a", "b.txt": b"new b"})
    assert {name: (tmp_path / name).read_bytes() for name in old} == old
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(old)


def test_plan_on_a_full_disk_keeps_the_old_plan_and_picture(tmp_path, capsys, full_disk):
    out = tmp_path / "p"
    args = ["plan", "--world", "two_walls", "--algo", "shortest", "--quiet", "--out", str(out)]
    assert main(args) == 0
    old = _mark_old(out, ["plan.json", "plan.png"])
    full_disk("plan.json")
    capsys.readouterr()
    assert main(args) == 2
    _one_line(
        2, capsys.readouterr().err.strip().splitlines(), f"cannot write {out / 'plan.json'}", "No space left"
    )
    assert {name: (out / name).read_bytes() for name in old} == old and _no_temporary_files(out)


def test_world_export_on_a_full_disk_keeps_the_old_map(tmp_path, capsys, full_disk):
    args = ["world", "export", "two_walls", "--format", "ros", "--out", str(tmp_path)]
    assert main(args) == 0
    old = _mark_old(tmp_path, ["map.pgm", "map.yaml"])
    full_disk("map.yaml")
    capsys.readouterr()
    assert main(args) == 2
    _one_line(
        2, capsys.readouterr().err.strip().splitlines(), f"cannot write {tmp_path / 'map.yaml'}", "No space"
    )
    assert {name: (tmp_path / name).read_bytes() for name in old} == old and _no_temporary_files(tmp_path)


def test_report_on_a_full_disk_keeps_the_old_report_set(tmp_path, capsys, full_disk):
    out = tmp_path / "c"
    compare = [
        "compare",
        "--world",
        "two_walls",
        "--algos",
        "iql",
        "--runs",
        "1",
        "--quiet",
        "--out",
        str(out),
    ]
    assert main([*compare, "--max-episodes", "50"]) == 0
    names = sorted(p.name for p in out.iterdir() if p.name != "results.json")
    old = _mark_old(out, names)
    full_disk("report.md")  # the last of the set
    capsys.readouterr()
    assert main(["report", str(out / "results.json"), "--out", str(out)]) == 2
    _one_line(
        2, capsys.readouterr().err.strip().splitlines(), f"cannot write {out / 'report.md'}", "No space"
    )
    assert {name: (out / name).read_bytes() for name in names} == old and _no_temporary_files(out)


@pytest.mark.physics
def test_simulate_on_a_full_disk_keeps_the_old_sim_and_trace(tmp_path, capsys, full_disk):
    plan = tmp_path / "p"
    assert main(["plan", "--world", "two_walls", "--algo", "shortest", "--quiet", "--out", str(plan)]) == 0
    out = tmp_path / "s"
    args = ["simulate", "--world", "two_walls", "--plan", str(plan / "plan.json"), "--out", str(out)]
    assert main(args) == 0
    old = _mark_old(out, ["sim.json", "trace.csv", "torque.png"])
    full_disk("trace.csv")
    capsys.readouterr()
    assert main(args) == 2
    _one_line(
        2, capsys.readouterr().err.strip().splitlines(), f"cannot write {out / 'trace.csv'}", "No space"
    )
    assert {name: (out / name).read_bytes() for name in old} == old and _no_temporary_files(out)
