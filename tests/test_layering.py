"""The layers (docs/architecture.md): each folder imports only from the folders below it, at any
depth of the code, function-level imports included; and no two modules import each other at
module level, directly or round a longer circle.

    iqlsim/   the command line, reports, sweeps, the env registry: may import everything
    planner/  sim/   (blind to each other)
    worlds/
    core/     the foundation: imports nothing else of iqlsim
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"core": "iqlsim.core", "worlds": "iqlsim.worlds", "planner": "iqlsim.planner", "sim": "iqlsim.sim"}
MAY_IMPORT = {
    "iqlsim.core": {"iqlsim.core"},
    "iqlsim.worlds": {"iqlsim.core", "iqlsim.worlds"},
    "iqlsim.planner": {"iqlsim.core", "iqlsim.worlds", "iqlsim.planner"},
    "iqlsim.sim": {"iqlsim.core", "iqlsim.worlds", "iqlsim.sim"},
}


def _modules() -> dict[str, Path]:
    """Every module of the package by its dotted name (the folders as pyproject.toml maps them)."""
    found = {}
    for path in sorted((ROOT / "iqlsim").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    for folder, package in FOLDERS.items():
        for path in sorted((ROOT / folder).glob("*.py")):
            found[package if path.stem == "__init__" else f"{package}.{path.stem}"] = path
    return found


MODULES = _modules()


def _resolve(node: ast.ImportFrom, module: str, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, node.module] if node.module else base)


def _imports(module: str, top_level_only: bool) -> set[str]:
    """The iqlsim modules ``module`` imports (a ``from X import name`` counts as X.name where
    that is a module); ``top_level_only``: run when it is imported (not in a function or under
    ``if TYPE_CHECKING``)."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(), str(path))
    nodes: list[ast.AST] = []
    if top_level_only:
        nodes = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
        for n in tree.body:  # try/except and plain if blocks run at import; TYPE_CHECKING does not
            if isinstance(n, ast.Try):
                nodes += [m for m in n.body if isinstance(m, (ast.Import, ast.ImportFrom))]
    else:
        nodes = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    names: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        else:
            base = _resolve(node, module, path.stem == "__init__")
            names.add(base)
            names |= {f"{base}.{alias.name}" for alias in node.names if f"{base}.{alias.name}" in MODULES}
    return {name for name in names if name == "iqlsim" or name.startswith("iqlsim.")}


def _package(module: str) -> str:
    return next((p for p in MAY_IMPORT if module == p or module.startswith(p + ".")), "iqlsim")


@pytest.mark.parametrize("module", [m for m in MODULES if _package(m) != "iqlsim"])
def test_a_lower_module_imports_only_from_its_own_floor_and_below(module):
    allowed = MAY_IMPORT[_package(module)]
    wrong = sorted(name for name in _imports(module, top_level_only=False) if _package(name) not in allowed)
    assert not wrong, f"{module} imports {wrong}: {sorted(allowed)} only (docs/architecture.md)"


def test_no_modules_import_each_other_at_module_level():
    graph = {module: _imports(module, top_level_only=True) & set(MODULES) for module in MODULES}
    for module, targets in graph.items():  # importing a.b imports the package a first
        graph[module] = {t for t in targets if t != module and not module.startswith(t + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(module: str) -> None:
        state[module] = 1
        stack.append(module)
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                circle = stack[stack.index(target) :] + [target]
                raise AssertionError("a circle of module-level imports: " + " -> ".join(circle))
            if target not in state:
                visit(target)
        stack.pop()
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module)


def test_the_layers_checked_are_the_packages_pyproject_installs():
    import tomllib

    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert {v: k for k, v in setuptools["package-dir"].items()} == FOLDERS
    assert set(MAY_IMPORT) | {"iqlsim", "iqlsim.commands", "iqlsim.sweep"} == set(setuptools["packages"])
