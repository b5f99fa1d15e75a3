"""The input files' JSON Schemas (iqlsim/schemas.py): committed as generated, declaring every key
the loaders know, and giving the loader's verdict on every case below (the no-drift test)."""

import json
from importlib import resources
from pathlib import Path

import pytest

from iqlsim import schemas
from iqlsim.sim.robots import RobotError, parse_robot, robot_names
from iqlsim.worlds.inputs import load_yaml

ROOT = Path(__file__).resolve().parents[1]
ROBOT = "name: my_base\ntitle: Our lab's base\nsources:\n  - the vendor's datasheet, rev. C\n"


@pytest.mark.parametrize("path", list(schemas.SCHEMAS), ids=str)
def test_the_committed_schema_is_the_generated_one(path):
    assert (ROOT / path).read_text(encoding="utf-8") == schemas.schema_text(schemas.SCHEMAS[path]), (
        "run python -m iqlsim.schemas"
    )


def test_the_generator_writes_every_schema_and_check_finds_a_stale_one(tmp_path, capsys):
    assert schemas.main(["--check", "--root", str(ROOT)]) == 0
    assert schemas.main(["--check", "--root", str(tmp_path)]) == 1
    assert schemas.main(["--root", str(tmp_path)]) == 0
    assert schemas.main(["--check", "--root", str(tmp_path)]) == 0
    (tmp_path / schemas.ROBOT_SCHEMA_PATH).write_text("{}\n")
    assert schemas.main(["--check", "--root", str(tmp_path)]) == 1
    assert "robot.schema.json: out of date" in capsys.readouterr().err


def test_the_robot_schema_declares_every_key_the_loader_knows(monkeypatch):
    from iqlsim.sim import robots

    assert list(schemas.robot_schema()["properties"]) == [*robots.ABOUT_KEYS, *robots.ROBOT_FIELDS]
    monkeypatch.setattr(robots, "ABOUT_KEYS", (*robots.ABOUT_KEYS, "vendor"))
    with pytest.raises(ValueError, match="the loader knows keys the schema does not declare: vendor"):
        schemas.robot_schema()
    monkeypatch.undo()
    monkeypatch.setattr(robots, "ROBOT_FIELDS", (*robots.ROBOT_FIELDS, "lidar_range_m"))
    with pytest.raises(ValueError, match="does not declare: lidar_range_m"):
        schemas.robot_schema()


def test_a_robot_field_takes_its_range_default_and_help_from_simconfig():
    properties = schemas.robot_schema()["properties"]
    assert properties["robot_mass_kg"] | {"description": ""} == {
        "type": "number",
        "exclusiveMinimum": 0.0,
        "maximum": 1000.0,
        "description": "",
        "default": 1.0,
    }
    assert properties["robot_mass_kg"]["description"].startswith("total robot mass")
    assert properties["chassis_shape"]["enum"] == ["cylinder", "box"]
    assert properties["caster_friction"]["minimum"] == 0.0  # a closed end stays closed


def _validator(name: str):
    jsonschema = pytest.importorskip("jsonschema", reason="the schema tests need jsonschema (the test extra)")
    schema = json.loads((ROOT / "docs" / "schema" / name).read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _document(text: str, what: str):
    return load_yaml(text, f"x.{what}.yaml", what)[0]  # as the loaders read it (YAML 1.2 numbers)


@pytest.mark.parametrize("name", robot_names())
def test_the_robot_schema_accepts_every_bundled_robot(name):
    text = resources.files("iqlsim.sim").joinpath("robots", f"{name}.yaml").read_text()
    errors = list(_validator("robot.schema.json").iter_errors(_document(text, "robot")))
    assert errors == [], [e.message for e in errors]


ROBOT_CASES = [
    (ROBOT, True),
    (ROBOT + "notes: the torque is an estimate\n", True),
    (ROBOT + "robot_mass_kg: 6\n", True),
    (ROBOT + "wheel_drive_inertia_kgm2: 1e-3\n", True),
    (ROBOT + "chassis_shape: box\nchassis_length_m: 0.4\nchassis_width_m: 0.32\n", True),
    (ROBOT + "caster_friction: 0\n", True),
    (ROBOT + "max_speed_mps: 20\n", True),
    (ROBOT + "colour: red\n", False),
    (ROBOT + "floor_friction: 1.0\n", False),  # a SimConfig field, not the robot's
    (ROBOT + "robot: burger\n", False),
    (ROBOT + "robot_mass_kg: 0\n", False),
    (ROBOT + "robot_mass_kg: -1\n", False),
    (ROBOT + "robot_mass_kg: true\n", False),
    (ROBOT + "robot_mass_kg: .inf\n", False),
    (ROBOT + "robot_mass_kg: [1, 2]\n", False),
    (ROBOT + "wheel_friction: 0\n", False),
    (ROBOT + "max_speed_mps: 0.005\n", False),
    (ROBOT + "max_speed_mps: 20.5\n", False),
    (ROBOT + "chassis_shape: sphere\n", False),
    (ROBOT + "chassis_shape: box\n", False),
    (ROBOT + "chassis_shape: box\nchassis_length_m: 0.4\n", False),
    (ROBOT + "chassis_shape: box\nchassis_length_m: 0.4\nchassis_width_m: 0\n", False),
    ("name: my_base\ntitle: Our lab's base\n", False),
    ("title: Our lab's base\nsources: [a datasheet]\n", False),
    (ROBOT.replace("my_base", "my base"), False),
    (ROBOT.replace("my_base", "b" * 65), False),
    (ROBOT.replace("Our lab's base", "' '"), False),
    ("name: my_base\ntitle: Our lab's base\nsources: []\n", False),
]


@pytest.mark.parametrize(("text", "valid"), ROBOT_CASES, ids=[f"robot{i}" for i in range(len(ROBOT_CASES))])
def test_the_robot_schema_and_the_loader_give_the_same_verdict(text, valid):
    try:
        parse_robot(text, "r.yaml")
        loader = True
    except RobotError:
        loader = False
    errors = [e.message for e in _validator("robot.schema.json").iter_errors(_document(text, "robot"))]
    assert (loader, not errors) == (valid, valid), errors


# -- the sweep file --------------------------------------------------------------------------
SWEEP_AT = ROOT / "sweep.yaml"  # the paths below are relative to the repository's root
ARENA = "movingai: tests/fixtures/maps/movingai/arena.map"
SCEN = "scen: docs/results/arena/arena-50.scen"


def test_the_sweep_schema_declares_every_key_the_reader_knows(monkeypatch):
    from iqlsim.sweep import sweep_file

    schema = schemas.sweep_schema()
    assert list(schema["properties"]) == list(sweep_file.KEYS)
    assert list(schema["$defs"]["map"]["properties"]) == list(sweep_file.MAP_KEYS)
    assert "robot" not in schema["properties"]["sim"]["properties"]
    assert {"state", "protocol"}.isdisjoint(schema["properties"]["planner"]["properties"])
    monkeypatch.setattr(sweep_file, "KEYS", (*sweep_file.KEYS, "budget"))
    monkeypatch.setattr(sweep_file, "MAP_KEYS", (*sweep_file.MAP_KEYS, "frame"))
    with pytest.raises(ValueError, match="does not declare: budget, maps: frame"):
        schemas.sweep_schema()


def test_the_sweep_schema_accepts_the_committed_example():
    text = (ROOT / "docs" / "results" / "arena" / "sweep.yaml").read_text()
    errors = list(_validator("sweep.schema.json").iter_errors(_document(text, "sweep")))
    assert errors == [], [e.message for e in errors]


SWEEP_CASES = [
    ("maps: [two_walls]\n", True),
    (
        "maps: [two_walls]\nplanners: [cql, iql+eq3]\nstates: cell\nprotocols: [paper, anneal@30]\n"
        "seeds: {first: 5, count: 3}\nsimulate: true\nrobots: [burger]\ncell_size: fit\n",
        False,  # iql+eq3 is no variant
    ),
    (
        "maps: [two_walls]\nplanners: [cql, cql+eq3]\nstates: cell\nprotocols: [paper, anneal@30]\n"
        "seeds: {first: 5, count: 3}\nsimulate: true\nrobots: [burger]\ncell_size: fit\n",
        True,
    ),
    ("name: walls-2\ndescription: two walls\nmaps:\n  - world: two_walls\n    family: walls\n", True),
    (f"maps:\n  - {{{ARENA}, {SCEN}, problems: 0-4}}\n", True),
    (f"maps:\n  - {{{ARENA}, {SCEN}, problems: [0, 7]}}\n", True),
    ("maps: [two_walls]\nplanner: {gamma: 0.9, epsilon_schedule: harmonic}\nsim: {physics_hz: 480}\n", True),
    ("maps: [two_walls]\ncell_size: 0.5\n", True),
    ("", False),
    ("planners: [cql]\n", False),
    ("maps: []\n", False),
    ("maps: [two_walls]\nplanners: [dqn]\n", False),
    ("maps: [two_walls]\nplanners: [cql, cql]\n", False),
    ("maps: [two_walls]\nstates: [grid]\n", False),
    ("maps: [two_walls]\nprotocols: [fast]\n", False),
    ("maps: [two_walls]\nprotocols: [paper@0]\n", False),
    ("maps: [two_walls]\nseeds: 0\n", False),
    ("maps: [two_walls]\nseeds: 10001\n", False),
    ("maps: [two_walls]\nseeds: {first: 1}\n", False),
    ("maps: [two_walls]\nseeds: {count: 3, last: 9}\n", False),
    ("maps: [two_walls]\nsimulate: maybe\n", False),
    ("maps: [two_walls]\ncolour: red\n", False),
    ("maps: [two_walls]\nplanner: {state: cell}\n", False),
    ("maps: [two_walls]\nplanner: {warp: 1}\n", False),
    ("maps: [two_walls]\nplanner: {epsilon_schedule: linear}\n", False),
    ("maps: [two_walls]\nsim: {robot: burger}\n", False),
    ("maps: [two_walls]\nsim: {physics_hz: 10}\n", False),
    ("maps: [two_walls]\ncell_size: 0\n", False),
    ("maps: [two_walls]\nname: my sweep\n", False),
    ("maps:\n  - {world: two_walls, ros: m.yaml}\n", False),
    ("maps:\n  - {family: walls}\n", False),
    ("maps:\n  - {world: two_walls, scen: a.scen}\n", False),
    ("maps:\n  - {world: two_walls, cell_size: 0.5}\n", False),
    ("maps:\n  - {world: two_walls, size: 3}\n", False),
    (f"maps:\n  - {{{ARENA}, problems: 0-4}}\n", False),
    (f"maps:\n  - {{{ARENA}, {SCEN}, problems: [1, 1]}}\n", False),
]


@pytest.mark.parametrize(("text", "valid"), SWEEP_CASES, ids=[f"sweep{i}" for i in range(len(SWEEP_CASES))])
def test_the_sweep_schema_and_the_reader_give_the_same_verdict(text, valid):
    from iqlsim.sweep.sweep_file import SweepError, parse_spec

    try:
        parse_spec(text, str(SWEEP_AT))
        reader = True
    except SweepError:
        reader = False
    errors = [e.message for e in _validator("sweep.schema.json").iter_errors(_document(text, "sweep"))]
    assert (reader, not errors) == (valid, valid), errors
