"""Every string from an input that reaches report.md goes through one escaping function
(core.text.markdown_text): hostile text in each such field (a recorded command, a world's
description, a robot's title, a sweep map's family) starts no heading, breaks no table and
carries no HTML into the report."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from iqlsim.cli import main
from iqlsim.core.text import markdown_text

PAPER_SLICE = Path(__file__).parent / "fixtures" / "results" / "paper_two_walls_burger.json"
HOSTILE = "<script>alert(1)</script> | x\n# injected heading\n| a | b |\n`tick` [link](http://e) *b*"


def _cells(row: str) -> int:
    """The cells of a Markdown table row: the | not escaped as \\|."""
    return len(re.findall(r"(?<!\\)\|", row))


def assert_safe(text: str) -> None:
    # Inside a code span nothing is markup (a recorded command stands in one): look outside them.
    prose = re.sub(r"(`+)(?!`).*?(?<!`)\1(?!`)", "", text)
    assert "<script" not in prose and "</script" not in prose
    assert not any(line.lstrip().startswith("# injected") for line in text.splitlines())
    assert "[link](http://e)" not in prose
    block: list[str] = []
    for line in [*text.splitlines(), ""]:  # every table's rows have its header's cells
        if line.startswith("|"):
            block.append(line)
            continue
        if block:
            assert {_cells(row) for row in block} == {_cells(block[0])}, block
        block = []


def test_the_escaping_function_keeps_names_and_defuses_markup():
    assert markdown_text("two_walls-2.b") == "two_walls-2.b"
    assert markdown_text(HOSTILE).count("\n") == 0
    assert markdown_text("# h").startswith("\\#") and markdown_text("a|b") == "a\\|b"
    assert markdown_text("<b>&") == "&lt;b&gt;&amp;"
    assert markdown_text("x" * 500, limit=20) == "x" * 17 + "..."
    assert (
        markdown_text("a `b` c", code=True) == "``a `b` c``" and markdown_text("p|q", code=True) == "`p\\|q`"
    )


def test_hostile_text_in_every_results_field_stays_text_in_the_report(tmp_path):
    document = json.loads(PAPER_SLICE.read_text())
    document["command"] = HOSTILE
    for world in document["worlds"]:
        world["description"] = HOSTILE
    for robot in document["robots"]:
        robot["title"] = HOSTILE
    results = tmp_path / "results.json"
    results.write_text(json.dumps(document))
    out = tmp_path / "out"
    assert main(["report", str(results), "--out", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert_safe(text)
    assert (
        text.count("&lt;script&gt;") >= 2 and "``<script>" in text
    )  # descriptions and the title escaped, the command a code span


@pytest.mark.parametrize("field", ["family", "description"])
def test_hostile_text_in_a_sweep_file_stays_text_in_its_report(tmp_path, field):
    (tmp_path / "tiny.yaml").write_text(
        "name: tiny\ngrid: |\n  ########\n  #S.....#\n  #..##..#\n  #.....G#\n  ########\n"
    )
    spec = tmp_path / "sweep.yaml"
    hostile = json.dumps(HOSTILE)  # a YAML string with its line breaks written as \n
    family = f"    family: {hostile}\n" if field == "family" else ""
    description = f"description: {hostile}\n" if field == "description" else ""
    spec.write_text(
        f"{description}maps:\n  - world: tiny.yaml\n{family}planners: [cql]\nprotocols: [paper]\nseeds: 1\n"
        "planner: {max_episodes: 20}\n"
    )
    out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 0
    text = (out / "report.md").read_text()
    assert_safe(text)
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text  # there, as text


def test_a_sweep_files_description_opens_its_report(tmp_path):
    (tmp_path / "tiny.yaml").write_text("name: tiny\ngrid: |\n  #####\n  #S.G#\n  #####\n")
    spec = tmp_path / "sweep.yaml"
    spec.write_text(
        "name: lab-maps\ndescription: CQL on the lab's maps, for the group meeting\n"
        "maps:\n  - world: tiny.yaml\nplanners: [cql]\nprotocols: [paper]\nseeds: 1\nplanner: {max_episodes: 5}\n"
    )
    out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet"]) == 0
    lines = (out / "report.md").read_text().splitlines()
    assert lines[:3] == ["# iqlsim sweep: lab-maps", "", "CQL on the lab's maps, for the group meeting"], (
        lines[:4]
    )


def test_a_dollar_in_a_robots_title_is_no_mathtext_in_the_plots():
    import numpy as np

    from iqlsim.sim.config import SimConfig
    from iqlsim.sim.render import torque_figure
    from iqlsim.sim.trace import TRACE_COLUMNS, Trace

    trace = Trace.recorder(3)
    for t in range(3):
        trace.append(tuple(np.zeros(len(TRACE_COLUMNS)) + t), False)
    figure = torque_figure(trace.trace(), SimConfig(), ["two_walls: CQL", "robot $x^2$ costs $5"])
    title = figure.axes[0].get_title(loc="left")
    assert "\\$x^2\\$" in title  # escaped: drawn as written, not as math
    figure.canvas.draw()  # and it draws
