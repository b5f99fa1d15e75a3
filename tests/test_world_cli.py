"""``iqlsim world new``, ``render`` and the warnings of ``validate``."""

from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from iqlsim.cli import main
from iqlsim.worlds.lattice import reachable
from iqlsim.worlds.world import load_world, parse_world_checked


def test_new_empty_world(tmp_path, capsys):
    out = tmp_path / "empty.yaml"
    assert main(["world", "new", "--size", "7x4", "--out", str(out)]) == 0
    world = load_world(out)
    assert world.obstacles.shape == (4, 7) and not world.obstacles.any()
    assert (world.start, world.goal) == ((0, 0), (6, 3))
    assert world.name == "empty"
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("density", [0.0, 0.25, 0.45, 0.7, 0.95])
@pytest.mark.parametrize("seed", [0, 1, 17])
def test_random_worlds_are_always_solvable(density, seed, tmp_path, capsys):
    out = tmp_path / "w.yaml"
    args = ["world", "new", "--size", "24x16", "--random", "--density", str(density), "--seed", str(seed)]
    assert main([*args, "--out", str(out)]) == 0
    world = load_world(out)
    assert reachable(world.obstacles, world.start)[world.goal[1], world.goal[0]]
    assert world.metadata["seed"] == seed and world.metadata["density"] == density


def test_same_seed_same_file_byte_for_byte(tmp_path, capsys):
    args = ["world", "new", "--size", "30x20", "--random", "--density", "0.3", "--seed", "9", "--name", "r"]
    assert main([*args, "--out", str(tmp_path / "a.yaml")]) == 0
    assert main([*args, "--out", str(tmp_path / "b.yaml")]) == 0
    assert (tmp_path / "a.yaml").read_bytes() == (tmp_path / "b.yaml").read_bytes()
    other = ["world", "new", "--size", "30x20", "--random", "--density", "0.3", "--seed", "10", "--name", "r"]
    assert main([*other, "--out", str(tmp_path / "c.yaml")]) == 0
    assert (tmp_path / "a.yaml").read_bytes() != (tmp_path / "c.yaml").read_bytes()


def test_random_density_is_roughly_what_was_asked(tmp_path, capsys):
    out = tmp_path / "w.yaml"
    assert main(["world", "new", "--size", "100x100", "--random", "--density", "0.2", "--out", str(out)]) == 0
    assert load_world(out).obstacles.mean() == pytest.approx(0.2, abs=0.02)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--size", "20"], "expected WIDTHxHEIGHT such as 20x20, got '20'"),
        (["--size", "0x5"], "each side must be 1 to 256 cells"),
        (["--size", "300x5"], "each side must be 1 to 256 cells"),
        (["--size", "1x1"], "at least 2 cells"),
        (["--size", "5x5", "--random", "--density", "1"], "0 <= D < 1, got '1'"),
        (["--size", "5x5", "--random", "--density", "lots"], "expected a fraction such as 0.2"),
        (["--size", "5x5", "--density", "0.3"], "--density and --seed only apply to a random world"),
        (["--size", "5x5", "--cell-size", "-1"], "expected a positive number"),
    ],
)
def test_bad_new_options_are_one_line_and_exit_2(args, message, tmp_path, capsys):
    out = tmp_path / "w.yaml"
    with pytest.raises(SystemExit) as caught:
        code = main(["world", "new", *args, "--out", str(out)])
        raise SystemExit(code)
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_render_writes_a_png_with_north_at_the_top(tmp_path, capsys):
    world_file = tmp_path / "w.yaml"
    world_file.write_text("name: w\ngrid: |\n  #...\n  ....\n  S..G\n")
    assert (
        main(["world", "render", str(world_file), "--out", str(tmp_path / "w.png"), "--cell-px", "10"]) == 0
    )
    image = cv2.imread(str(tmp_path / "w.png"))
    assert image.shape == (30, 40, 3)
    assert image[5, 5].max() < 100  # the obstacle (x=0, y=2) is in the top-left corner
    assert image[15, 5].min() > 200  # the cell below it is free


def test_render_field_adds_a_colour_bar(tmp_path, capsys):
    pytest.importorskip("iqlsim.planner.field")
    out = tmp_path / "f.png"
    assert main(["world", "render", "two_walls", "--field", "--out", str(out), "--cell-px", "12"]) == 0
    image = cv2.imread(str(out))
    assert image.shape[0] == 240 and image.shape[1] > 240


def test_validate_prints_warnings_for_suspicious_but_valid_worlds(tmp_path, capsys):
    world_file = tmp_path / "odd.yaml"
    world_file.write_text("name: odd\ngrid: |\n  #.....\n  SG....\n  #.....\n")
    assert main(["world", "validate", str(world_file)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"{world_file}: ok"
    assert lines[1].startswith(f"{world_file}:4:4: warning: the goal [1, 1] is next to the start [0, 1]")
    assert lines[2].startswith(
        f"{world_file}:4:3: warning: the start [0, 1] is boxed in: 1 of its 8 moves is legal"
    )
    assert len(lines) == 3


@pytest.mark.parametrize(
    ("grid", "boxed"),
    [
        ("  ###...\n  #S#...\n  #....G\n", True),  # only down is open
        ("  ........\n  .S......\n  .......G\n", False),  # all eight moves open
        ("  S......G\n  ........\n", False),  # a corner has three moves, all open
    ],
)
def test_boxed_in_warning(grid, boxed):
    _, warnings = parse_world_checked("name: b\ngrid: |\n" + grid)
    assert any("start" in w.message and "boxed in" in w.message for w in warnings) == boxed
    assert all(w.severity == "warning" for w in warnings)


def test_bundled_worlds_have_no_warnings():
    from iqlsim.worlds.world import bundled_world_names, bundled_world_path, load_world_checked

    for name in bundled_world_names():
        assert load_world_checked(bundled_world_path(name))[1] == [], name


def test_export_refuses_an_output_that_is_a_file(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["world", "export", "two_walls", "--format", "ros", "--out", str(blocker)]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_import_errors_are_lines_not_tracebacks_in_a_real_process(tmp_path):
    bad = tmp_path / "map.yaml"
    bad.write_text("image: missing.pgm\nresolution: -1\norigin: [0, 0]\n")
    result = subprocess.run(
        [sys.executable, "-m", "iqlsim.cli", "world", "import", str(bad), "--out", str(tmp_path / "w.yaml")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert f"{bad}:2:13: 'resolution' must be a positive number, got -1" in result.stderr


def test_render_world_is_deterministic_and_draws_the_path():
    from iqlsim.worlds.render import PATH_RGB, cell_centre_px, render_world

    world = load_world_from_text("name: r\ngrid: |\n  ....\n  ....\n  S..G\n")
    path = [(0, 0), (1, 1), (2, 1), (3, 0)]
    first = render_world(world, cell_px=20, path=path)
    second = render_world(world, cell_px=20, path=path)
    assert first.dtype == np.uint8 and first.shape == (60, 80, 3)
    assert (first == second).all()
    x, y = cell_centre_px(world, 1, 1, 20)
    assert tuple(first[y, x]) == PATH_RGB
    assert tuple(render_world(world, cell_px=20)[y, x]) != PATH_RGB


def load_world_from_text(text):
    from iqlsim.worlds.world import parse_world

    return parse_world(text)


def test_the_reference_page_shows_each_bundled_world_as_it_is():
    from pathlib import Path

    from iqlsim.worlds.world import bundled_world_names, bundled_world_path

    page = (Path(__file__).parents[1] / "docs" / "worlds.md").read_text()
    for name in bundled_world_names():
        grid = "\n".join(load_world(bundled_world_path(name)).grid_rows())
        assert f"### `{name}`" in page and grid in page, name


@pytest.mark.parametrize(("side", "expected"), [(5, 24), (20, 24), (64, 24), (100, 15), (192, 8), (256, 6)])
def test_fit_cell_px_keeps_big_maps_near_1536_px(side, expected):
    from iqlsim.worlds.generate import empty_world
    from iqlsim.worlds.render import fit_cell_px

    assert fit_cell_px(empty_world(side, side)) == expected


def test_importing_a_scenario_file_points_at_its_map_and_scen(tmp_path, capsys):
    scen = tmp_path / "x.scen"
    scen.write_text("version 1\n0\tx.map\t4\t4\t0\t0\t1\t1\t1.4\n")
    out = tmp_path / "w.yaml"
    assert main(["world", "import", str(scen), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "MovingAI scenario file" in err and "--scen" in err
    assert not out.exists()
