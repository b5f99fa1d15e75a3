"""Robot presets: robot files (YAML) that set the robot's part of :class:`sim.config.SimConfig`.

A robot file is a flat YAML mapping. ``name`` and ``title`` say which robot it is, ``sources``
lists where its numbers come from (docs/robots.md), and every other key is a SimConfig field of
the robot, its drive limits or its wheel-speed loop (:data:`ROBOT_FIELDS`), with the option's
meaning and unit (``iqlsim simulate --help``). Keys left out keep SimConfig's defaults. The
bundled robots live in ``sim/robots/``; ``--robot NAME`` names one, ``--robot FILE.yaml`` reads
any file, and options given on the command line override the file.

A bad file gets one line: the file, the line and column of the key, what is wrong, and the fix.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import yaml

from iqlsim.sim.config import SimConfig, number_problem
from iqlsim.sim.errors import SimError
from iqlsim.worlds.inputs import InputError, compose_yaml, read_text

#: SimConfig fields a robot file may set: the body, the drive, its limits and its speed loop.
ROBOT_FIELDS = (
    "robot_mass_kg",
    "chassis_shape",
    "chassis_radius_m",
    "chassis_length_m",
    "chassis_width_m",
    "chassis_height_m",
    "chassis_com_back_m",
    "ground_clearance_m",
    "wheel_radius_m",
    "wheel_width_m",
    "wheel_mass_kg",
    "track_width_m",
    "caster_radius_m",
    "caster_back_m",
    "caster_mass_kg",
    "wheel_drive_inertia_kgm2",
    "motor_torque_limit_nm",
    "wheel_friction",
    "caster_friction",
    "wheel_speed_kp",
    "wheel_speed_ki",
    "heading_kp",
    "heading_kd",
    "distance_kp",
    "distance_kd",
    "max_speed_mps",
    "max_omega_radps",
    "max_accel_mps2",
    "max_angular_accel_radps2",
    "acceptance_radius_m",
    "goal_tolerance_m",
    "clearance_margin_m",
)
ABOUT_KEYS = ("name", "title", "sources", "notes")
"""The keys that say which robot a file describes and where its numbers come from."""
REQUIRED_KEYS = ("name", "title", "sources")
"""The keys every robot file gives (iqlsim.schemas declares each of ABOUT_KEYS for editors)."""
_MAX_BYTES = 64 * 1024  # a robot file is a few dozen lines
DEFAULT_ROBOT = "default"


class RobotError(SimError):
    """A robot file or name that cannot be used; the message is one line with file, place and fix."""


@dataclass(frozen=True)
class Robot:
    """A robot preset: which robot, where its numbers come from, and the fields it sets."""

    name: str
    title: str
    sources: tuple[str, ...]
    values: dict[str, typing.Any]
    path: str

    def config(self, base: SimConfig | None = None) -> SimConfig:
        """``base`` (SimConfig's defaults) with this robot's fields, and its name, set."""
        return dataclasses.replace(base or SimConfig(), robot=self.name, **self.values)


def robot_names() -> list[str]:
    """The bundled robots, by name."""
    folder = resources.files("iqlsim.sim").joinpath("robots")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def resolve_robot(spec: str) -> Robot:
    """The robot ``spec`` names: ``default`` (SimConfig's own defaults), a bundled robot, or a
    robot file."""
    if spec == DEFAULT_ROBOT:
        return Robot(DEFAULT_ROBOT, "SimConfig's defaults (a TurtleBot3 Burger-sized cylinder)", (), {}, "")
    if spec.endswith((".yaml", ".yml")) or "/" in spec or Path(spec).is_file():
        return load_robot(spec)
    if spec in robot_names():
        return load_robot(str(resources.files("iqlsim.sim").joinpath("robots", f"{spec}.yaml")))
    raise RobotError(
        f"--robot {spec}: no such robot file or bundled robot (give a robot .yaml file or one of: "
        f"{', '.join([DEFAULT_ROBOT, *robot_names()])})"
    )


def load_robot(path: str) -> Robot:
    """Read and check a robot file; raises :class:`RobotError`."""
    try:
        text = read_text(
            path,
            "robot",
            _MAX_BYTES,
            missing="check the path, or name a bundled robot",
            too_big="a robot file is a short YAML mapping",
        )
    except InputError as exc:
        raise RobotError(str(exc)) from None
    return parse_robot(text, path)


def parse_robot(text: str, path: str = "<text>") -> Robot:
    """Check a robot file's text (see the module docstring); raises :class:`RobotError`."""

    def fail(node: yaml.Node | None, message: str, fix: str) -> RobotError:
        where = path if node is None else f"{path}:{node.start_mark.line + 1}:{node.start_mark.column + 1}"
        return RobotError(f"{where}: {message} ({fix})")

    try:
        root = compose_yaml(text, path, "robot")
    except InputError as exc:
        raise RobotError(str(exc)) from None
    if not isinstance(root, yaml.MappingNode):
        raise fail(
            root, "a robot file must be a YAML mapping", "write keys such as 'name:' and 'robot_mass_kg:'"
        )
    hints = typing.get_type_hints(SimConfig)
    values: dict[str, typing.Any] = {}
    about: dict[str, typing.Any] = {}
    for key_node, value_node in root.value:
        if not isinstance(key_node, yaml.ScalarNode):
            raise fail(key_node, "a key must be a plain word", "write keys such as 'robot_mass_kg:'")
        key = key_node.value
        if key in about or key in values:
            raise fail(key_node, f"'{key}' is given twice", "keep one")
        if key in ABOUT_KEYS:
            about[key] = _about_value(key, value_node, fail)
        elif key in ROBOT_FIELDS:
            values[key] = _field_value(key, hints[key], value_node, fail)
        else:
            known = ", ".join((*ABOUT_KEYS, *ROBOT_FIELDS))
            raise fail(key_node, f"unknown key '{str(key)[:60]}'", f"a robot file may set: {known}")
    for key in REQUIRED_KEYS:
        if key not in about:
            raise fail(root, f"'{key}' is missing", f"add '{key}:' (docs/robots.md shows a robot file)")
    robot = Robot(about["name"], about["title"], tuple(about["sources"]), values, path)
    try:
        robot.config().validate()
    except SimError as exc:  # a combination of values: name the keys, not the options
        message = re.sub(r"--([a-z0-9-]+)", lambda m: m.group(1).replace("-", "_"), str(exc))
        raise RobotError(f"{path}: {message}") from None
    return robot


def _about_value(key, node, fail):
    if key == "sources":
        if not isinstance(node, yaml.SequenceNode) or not node.value:
            raise fail(
                node, "'sources' must be a list of where the numbers come from", "list URLs or documents"
            )
        items = []
        for item in node.value:
            if not isinstance(item, yaml.ScalarNode) or not item.value.strip():
                raise fail(item, "each source must be a line of text", "give a URL or a document's name")
            items.append(item.value[:500])
        return items
    if not isinstance(node, yaml.ScalarNode) or not node.value.strip():
        raise fail(node, f"'{key}' must be text", f"give the robot's {key}")
    if key == "name" and (len(node.value) > 64 or not all(c.isalnum() or c in "_-" for c in node.value)):
        raise fail(node, f"'{key}' must be a plain name (letters, digits, _ and -)", "for example jackal")
    return node.value[:500]


def _field_value(key, hint, node, fail):
    if not isinstance(node, yaml.ScalarNode):
        raise fail(node, f"'{key}' must be a single value", "write one number or word")
    if typing.get_origin(hint) is typing.Literal:
        choices = typing.get_args(hint)
        if node.value not in choices:
            raise fail(
                node, f"'{key}' must be one of {', '.join(choices)}, got {node.value[:40]!r}", "pick one"
            )
        return node.value
    if len(node.value) > 40:
        raise fail(node, f"'{key}' is not a number", "write a number such as 0.25")
    try:
        value = yaml.safe_load(node.value) if node.tag != "tag:yaml.org,2002:str" else node.value
        number = float(value)
    except (TypeError, ValueError, yaml.YAMLError, OverflowError):
        raise fail(
            node, f"'{key}' must be a number, got {node.value!r}", "write a number such as 0.25"
        ) from None
    if isinstance(value, bool):
        raise fail(node, f"'{key}' must be a number, got {node.value!r}", "write a number such as 0.25")
    problem = number_problem(key, number)  # the rule SimConfig.validate applies to the option
    if problem:
        raise fail(
            node,
            f"'{key}' {problem}, got {node.value!r}",
            f"see --{key.replace('_', '-')} in 'iqlsim simulate --help'",
        )
    return number  # (every numeric robot field is a float)
