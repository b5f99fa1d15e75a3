"""Whatever text a user feeds the loader, the only failure is a WorldError that prints."""

from __future__ import annotations

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from iqlsim.worlds.world import KNOWN_KEYS, World, WorldError, parse_world

FUZZ = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
KEYS = st.sampled_from([*KNOWN_KEYS, "<<", "size", ""]) | st.text(max_size=6)
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-300, 300),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(alphabet=".#SGx\n -:[]{}|>&*!%@`'\"\t", max_size=40),
    st.text(max_size=12),
)
VALUES = st.recursive(
    SCALARS,
    lambda children: st.lists(children, max_size=4) | st.dictionaries(KEYS, children, max_size=4),
    max_leaves=12,
)


def _parse_or_world_error(text: str) -> None:
    try:
        world = parse_world(text, "fuzz.yaml")
    except WorldError as exc:
        lines = exc.lines()
        assert lines and all(line.startswith("fuzz.yaml") for line in lines)
        assert str(exc) == lines[0]
    else:
        assert isinstance(world, World)
        # A world that loads writes itself back as a file that loads to the same cells.
        again = parse_world(world.to_yaml(), "again.yaml")
        assert (again.obstacles == world.obstacles).all()
        assert (again.start, again.goal) == (world.start, world.goal)


@FUZZ
@given(st.text(max_size=300))
def test_arbitrary_text_only_raises_world_error(text):
    _parse_or_world_error(text)


@FUZZ
@given(st.dictionaries(KEYS, VALUES, max_size=8), st.sampled_from([None, True, False]))
def test_arbitrary_yaml_structures_only_raise_world_error(document, flow):
    _parse_or_world_error(yaml.safe_dump(document, default_flow_style=flow, allow_unicode=True))


@FUZZ
@given(
    st.lists(st.text(alphabet=".#SG", max_size=9), max_size=9),
    st.none() | st.lists(st.integers(-2, 9), max_size=3),
    st.none() | st.lists(st.integers(-2, 9), max_size=3),
    st.sampled_from(["|", "|-", "|+", ">", ""]),
)
def test_world_shaped_files_only_raise_world_error(rows, start, goal, style):
    text = "name: fuzz\n"
    if start is not None:
        text += f"start: {start}\n"
    if goal is not None:
        text += f"goal: {goal}\n"
    text += f"grid: {style}\n" + "".join(f"  {row}\n" for row in rows)
    _parse_or_world_error(text)


@FUZZ
@given(st.binary(max_size=200))
def test_arbitrary_bytes_through_the_file_loader(tmp_path_factory, data):
    from iqlsim.worlds.world import load_world

    path = tmp_path_factory.mktemp("fuzz") / "fuzz.yaml"
    path.write_bytes(data)
    try:
        load_world(path)
    except WorldError as exc:
        assert exc.lines()[0].startswith(str(path))
