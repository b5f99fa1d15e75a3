"""Installed layout: the repository's sim/, planner/ and worlds/ install as iqlsim.sim, iqlsim.planner
and iqlsim.worlds, so that nothing with a generic name is importable from site-packages."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def test_generic_names_are_not_installed_and_the_namespaced_ones_are(tmp_path):
    # From a folder outside the checkout, only what the installation provides is importable.
    probe = (
        "import importlib.util as u, iqlsim.sim.robots, iqlsim.planner.train, iqlsim.worlds.world as w\n"
        "print([u.find_spec(n) is None for n in ('sim', 'planner', 'worlds')])\n"
        "print(sorted(w.bundled_world_names())[:1], iqlsim.sim.robots.resolve_robot('burger').name)\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["[True, True, True]", "['clutter'] burger"]


def test_every_package_in_the_build_is_under_the_iqlsim_namespace():
    tomllib = pytest.importorskip("tomllib")
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert all(p == "iqlsim" or p.startswith("iqlsim.") for p in setuptools["packages"])
    # Every package folder in the checkout is in the build (a new subpackage must be listed).
    mapping = {v: k for k, v in setuptools["package-dir"].items()} | {"iqlsim": "iqlsim"}
    found = set()
    for top, name in mapping.items():
        for init in (ROOT / top).rglob("__init__.py"):
            parts = init.parent.relative_to(ROOT / top).parts
            found.add(".".join((name, *parts)))
    assert found == set(setuptools["packages"])
