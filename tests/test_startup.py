"""Start-up: building the command line's parser (every ``--help``) loads no numerics, so that
a user's first look costs a fraction of a second. How long it takes is measured by
``benchmarks/bench_startup.py``; what it loads is held here."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from iqlsim.cli import COMMAND_MODULES

HEAVY = ("numpy", "numba", "matplotlib", "pybullet", "cv2", "scipy", "gymnasium", "dask", "torch")

_PROBE = """
import json, sys
from iqlsim.cli import main
try:
    main({argv!r})
except SystemExit:
    pass
print("\\nLOADED " + json.dumps(sorted(m for m in {heavy!r} if m in sys.modules)))
"""


def _loaded(argv: list[str]) -> list[str]:
    code = _PROBE.format(argv=argv, heavy=HEAVY)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    line = done.stdout.rsplit("\nLOADED ", 1)[1]
    assert "usage: iqlsim" in done.stdout  # the help was printed, not an error
    return json.loads(line)


def _commands() -> list[str]:
    import argparse

    from iqlsim.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sorted(sub.choices)


@pytest.mark.parametrize("argv", [["--help"], *([name, "--help"] for name in _commands())], ids=" ".join)
def test_help_loads_no_numerics(argv):
    assert _loaded(argv) == []


def test_every_command_module_is_covered():
    # a command added to COMMAND_MODULES is among the parser's commands, so its --help is checked
    assert len(_commands()) >= len(COMMAND_MODULES)


def test_the_parsers_copy_of_the_path_formats_is_the_path_files():
    from iqlsim.commands.path import FORMATS
    from iqlsim.sim import path_file

    assert FORMATS == path_file.FORMATS


def test_the_worlds_package_gives_its_names_on_first_use():
    code = (
        "import sys, iqlsim.worlds as w; before = 'numpy' in sys.modules; from iqlsim.worlds import World, "
        "reachable; print(before, 'numpy' in sys.modules, World.__module__, reachable.__module__, "
        "set(w.__all__) <= set(dir(w)))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.split() == ["False", "True", "iqlsim.worlds.world", "iqlsim.worlds.lattice", "True"]
    import iqlsim.worlds

    with pytest.raises(AttributeError, match="no attribute 'Wrold'"):
        iqlsim.worlds.Wrold  # noqa: B018 - the attribute access is the test


def test_precompile_fills_numbas_cache_so_that_the_first_plan_compiles_nothing(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    done = subprocess.run(
        [sys.executable, "-m", "iqlsim.planner.precompile"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "compiling the planner's kernels" in done.stderr
    probe = (
        "from iqlsim.planner import kernel, optimum, reference\n"
        "from iqlsim.planner.precompile import precompile\n"
        "precompile()\n"
        "print(sum(sum(f.stats.cache_misses.values()) for f in "
        "(kernel.train_run, optimum._jacobi, reference._dijkstra)))"
    )
    again = subprocess.run(
        [sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=300
    )
    assert again.returncode == 0, again.stderr
    assert again.stdout.split()[-1] == "0"  # every kernel loaded from the cache, none compiled


@pytest.mark.physics
def test_simulating_a_plan_loads_no_numba(tmp_path):
    # Nothing is trained: the trainer's compiled kernels (and numba's import) are not simulate's cost.
    from iqlsim.cli import main

    assert (
        main(["plan", "--world", "two_walls", "--algo", "shortest", "--quiet", "--out", str(tmp_path / "p")])
        == 0
    )
    code = (
        "import sys\nfrom iqlsim.cli import main\n"
        f"code = main(['simulate', '--world', 'two_walls', '--plan', {str(tmp_path / 'p' / 'plan.json')!r}, "
        f"'--out', {str(tmp_path / 's')!r}, '--quiet'])\n"
        "print(code, 'numba' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.stdout.split()[-2:] == ["0", "False"], done.stderr[-2000:]
