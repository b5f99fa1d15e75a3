"""Installed layout: the repository's sim/, planner/ and worlds/ install as iqlsim.sim, iqlsim.planner
and iqlsim.worlds, so that nothing with a generic name is importable from site-packages.

Distributions: the sdist holds the package folders, README.md, LICENSE and the package index's
description (docs/pypi.md), and no tests (MANIFEST.in says why); the wheel built from that sdist holds
every file of the package folders under iqlsim/, and LICENSE and the metadata in its dist-info."""

import email.message
import email.parser
import fnmatch
import importlib.metadata
import re
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path
from typing import NamedTuple

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet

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


def pyproject() -> dict:
    tomllib = pytest.importorskip("tomllib")
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def package_folders() -> dict[str, str]:
    """Each package folder of the checkout (iqlsim, sim, planner, worlds) -> where it installs."""
    package_dir = pyproject()["tool"]["setuptools"]["package-dir"]
    return {"iqlsim": "iqlsim"} | {top: name.replace(".", "/") for name, top in package_dir.items()}


def files_under(folder: Path) -> set[str]:
    """Every file below folder but bytecode (and numba's cache) and hidden ones (an editor's swap file)."""
    relative = (p.relative_to(folder) for p in folder.rglob("*") if p.is_file())
    return {
        r.as_posix() for r in relative if not any(s == "__pycache__" or s.startswith(".") for s in r.parts)
    }


def link_targets(markdown: str) -> list[str]:
    """The targets of a Markdown text's inline links and images, autolinks, reference definitions and
    HTML links."""
    inline = re.findall(r"\]\(\s*<?([^)\s>]+)", markdown)
    autolinks = re.findall(r"<([a-zA-Z][a-zA-Z0-9+.-]*:[^<>\s]+)>", markdown)
    references = re.findall(r"^ {0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", markdown, flags=re.MULTILINE)
    html = re.findall(r"""(?:href|src)\s*=\s*["']([^"']+)""", markdown)
    return inline + autolinks + references + html


def relative_links(markdown: str) -> list[str]:
    # A package index renders the description away from the repository: only absolute links work there.
    return [t for t in link_targets(markdown) if not re.match(r"(https?|mailto):", t)]


@pytest.mark.parametrize(
    ("markdown", "relative"),
    [
        (
            "see [the docs](docs/planner.md) and ![growth](docs/results/growth.png)",
            ["docs/planner.md", "docs/results/growth.png"],
        ),
        ("[home](https://github.com/iqlsim/iqlsim) <https://example.org/x>", []),
        ('[ref]: ../shared/paper.txt\n<img src="fig.png">', ["../shared/paper.txt", "fig.png"]),
        ("[anchor](#quick-start)", ["#quick-start"]),
    ],
)
def test_relative_links_finds_every_link_a_package_index_page_would_break(markdown, relative):
    assert relative_links(markdown) == relative


def test_the_package_index_description_is_short_and_has_only_absolute_links():
    readme = pyproject()["project"]["readme"]
    text = (ROOT / readme).read_text(encoding="utf-8")
    assert readme != "README.md"  # README.md links docs/ and its figures relatively
    assert pyproject()["project"]["urls"]["Source"] in link_targets(text)
    assert relative_links(text) == []
    assert len(text.splitlines()) <= 60


def test_the_python_version_classifiers_are_the_versions_requires_python_allows():
    project = pyproject()["project"]
    allowed = SpecifierSet(project["requires-python"])
    classified = {c.rsplit(" :: ", 1)[1] for c in project["classifiers"] if re.fullmatch(r".*:: 3\.\d+", c)}
    assert classified == {f"3.{minor}" for minor in range(0, 30) if f"3.{minor}" in allowed}
    # A licence expression (PEP 639) and a licence classifier together are refused by setuptools >= 77.
    assert not any(c.startswith("License ::") for c in project["classifiers"])


class Built(NamedTuple):
    sdist: set[str]  # member names below the sdist's top folder
    wheel_name: str
    wheel: set[str]
    metadata: email.message.Message
    licence: str  # the wheel's copy of LICENSE
    source: Path  # the clean copy the sdist was built from


def _not_in_a_clean_clone(folder: str, names: list[str]) -> set[str]:
    # What .gitignore keeps out of a clone, and the committed reports (docs/results: 80 MB of figures,
    # outside the sdist like all of docs/ but pypi.md, which the sdist's exact listing checks).
    anywhere = (".git", ".venv*", "__pycache__", "*.egg-info", "build", "dist", ".*_cache", ".hypothesis")
    ignored = {n for n in names if any(fnmatch.fnmatch(n, p) for p in anywhere)}
    if Path(folder) == ROOT:
        ignored |= {"runs", "out"} & set(names)
    if Path(folder) == ROOT / "docs":
        ignored |= {"results"} & set(names)
    return ignored


def _build(hook: str, source: Path, out: Path) -> Path:
    """One PEP 517 hook of the project's backend in a fresh process, without isolation (what `python -m
    build --no-isolation` calls): nothing is downloaded, and the backend is this environment's."""
    backend = pyproject()["build-system"]["build-backend"]
    call = f"import importlib, sys; importlib.import_module({backend!r}).{hook}(sys.argv[1])"
    done = subprocess.run([sys.executable, "-c", call, str(out)], cwd=source, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-4000:]
    (made,) = out.glob("*.tar.gz" if hook == "build_sdist" else "*.whl")
    return made


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Built:
    """The sdist built from a clean copy of the checkout, and the wheel built from the unpacked sdist."""
    for requirement in map(Requirement, pyproject()["build-system"]["requires"]):
        try:
            have = importlib.metadata.version(requirement.name)
        except importlib.metadata.PackageNotFoundError:
            have = None
        if have is None or not requirement.specifier.contains(have, prereleases=True):
            pytest.skip(f"building without isolation needs {requirement} in this environment (has {have})")
    work = tmp_path_factory.mktemp("packaging")
    # A copy, so that the build writes nothing into the checkout (setuptools rewrites iqlsim.egg-info and
    # makes a transient release folder beside pyproject.toml), which other test runs may be reading.
    source = work / "clone"
    shutil.copytree(ROOT, source, ignore=_not_in_a_clean_clone)
    (work / "dist").mkdir()
    sdist_path = _build("build_sdist", source, work / "dist")
    top = sdist_path.name.removesuffix(".tar.gz")
    with tarfile.open(sdist_path) as tar:
        members = [m.name for m in tar.getmembers() if m.isfile()]
        tar.extractall(work / "unpacked", **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))
    assert all(name.startswith(f"{top}/") for name in members)
    wheel_path = _build("build_wheel", work / "unpacked" / top, work / "dist")
    with zipfile.ZipFile(wheel_path) as wheel:
        names = set(wheel.namelist())
        dist_info = f"{top}.dist-info"
        metadata = email.parser.Parser().parsestr(wheel.read(f"{dist_info}/METADATA").decode())
        licence = (
            wheel.read(f"{dist_info}/licenses/LICENSE").decode()
            if f"{dist_info}/licenses/LICENSE" in names
            else ""
        )
    return Built(
        {n.removeprefix(f"{top}/") for n in members}, wheel_path.name, names, metadata, licence, source
    )


def test_the_sdist_holds_the_package_folders_readme_licence_and_description_and_no_tests(built):
    folders = package_folders()
    packaged = {n for n in built.sdist if n.split("/", 1)[0] in folders}
    assert packaged == {f"{top}/{f}" for top in folders for f in files_under(built.source / top)}
    rest = {n for n in built.sdist - packaged if not n.startswith("iqlsim.egg-info/")}
    assert rest == {
        "LICENSE",
        "MANIFEST.in",
        "PKG-INFO",
        "README.md",
        "docs/pypi.md",
        "pyproject.toml",
        "setup.cfg",
    }
    assert not any(n.startswith("tests/") for n in built.sdist)  # MANIFEST.in: the tests run from a checkout


def test_the_wheel_holds_every_file_of_the_package_folders_under_iqlsim_and_nothing_else(built):
    project = pyproject()["project"]
    dist_name = f"{project['name']}-{project['version']}"
    assert built.wheel_name == f"{dist_name}-py3-none-any.whl"
    expected = {
        f"{installed}/{f}"
        for top, installed in package_folders().items()
        for f in files_under(built.source / top)
    }
    assert {n for n in built.wheel if not n.startswith(f"{dist_name}.dist-info/")} == expected
    # The data the tool loads at run time: the bundled worlds, the robot presets and the robot's URDF.
    bundled_worlds = {f"iqlsim/worlds/{p.name}" for p in (built.source / "worlds").glob("*.yaml")}
    assert len(bundled_worlds) >= 5 and bundled_worlds <= built.wheel
    assert {"iqlsim/sim/assets/diffdrive.urdf", "iqlsim/sim/robots/burger.yaml"} <= built.wheel
    assert {
        "iqlsim/sim/__init__.py",
        "iqlsim/planner/__init__.py",
        "iqlsim/worlds/__init__.py",
    } <= built.wheel


def test_the_wheel_carries_the_licence_and_the_package_index_metadata(built):
    project = pyproject()["project"]
    assert built.licence == (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert (
        built.licence.startswith("MIT License")
        and "Copyright (c) 2026 the iqlsim developers" in built.licence
    )
    meta = built.metadata
    assert meta["License-Expression"] == "MIT" and meta.get_all("License-File") == ["LICENSE"]
    assert meta["Author"] == "the iqlsim developers"
    assert SpecifierSet(meta["Requires-Python"]) == SpecifierSet(project["requires-python"])
    assert meta.get_all("Classifier") == project["classifiers"]
    urls = dict(u.split(", ", 1) for u in meta.get_all("Project-URL"))
    assert set(urls) == {"Homepage", "Source", "Issues", "Documentation"}
    assert all(u.startswith("https://") for u in urls.values())
    assert meta["Description-Content-Type"] == "text/markdown"
    description = meta.get_payload()
    assert description.strip() == (ROOT / project["readme"]).read_text(encoding="utf-8").strip()
    assert relative_links(description) == []
