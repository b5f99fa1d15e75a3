"""A nav_path file is read by ROS tools as they are: ``ros2 topic pub`` and ``yaml.safe_load``.

``ros2 topic pub /plan nav_msgs/msg/Path "$(cat FILE)"`` hands the file's text (the shell drops
its trailing newlines) to ``yaml.safe_load`` and the mapping it gives to
``rosidl_runtime_py.set_message_fields`` (ros2cli 0.36.1, ros2topic/ros2topic/verb/pub.py,
``publisher``). That rule is copied below, over stand-ins for the rosidl-generated message
classes, whose setters check types as the generated ones do (a float64 field takes a float, a
uint32 an int in range, a sequence of messages a list of them, an unknown field raises
AttributeError).
"""

from __future__ import annotations

import array
import json
import math
import shutil
import subprocess

import pytest
import yaml

from iqlsim.cli import main
from iqlsim.sim.path_file import export_path, read_path
from iqlsim.worlds.world import resolve_world

PLAN = {"waypoints_m": [[0.25, 0.25], [0.75, 0.25], [0.75, 0.75], [1.25, 1.25]], "frame": {"frame_id": "map"}}


class _Message:
    """A rosidl-generated message class, reduced to what set_message_fields touches."""

    FIELDS: dict[str, object] = {}  # name -> float, int (uint32), str, a _Message class, or [class]

    def __init__(self, **kwargs):  # positional arguments raise TypeError, as the generated ones
        for name, kind in self.FIELDS.items():
            object.__setattr__(self, name, [] if isinstance(kind, list) else kind() if kind is not int else 0)
        for name, value in kwargs.items():
            setattr(self, name, value)

    def __setattr__(self, name, value):
        if name not in self.FIELDS:
            raise AttributeError(f"{type(self).__name__} has no field {name!r}")
        kind = self.FIELDS[name]
        if kind is float:
            assert isinstance(value, float) and not math.isnan(value), (name, value)
        elif kind is int:
            assert isinstance(value, int) and 0 <= value < 2**32, (name, value)
        elif kind is str:
            assert isinstance(value, str), (name, value)
        elif isinstance(kind, list):
            assert isinstance(value, list) and all(isinstance(v, kind[0]) for v in value), (name, value)
        else:
            assert isinstance(value, kind), (name, value)
        object.__setattr__(self, name, value)

    def __getattr__(self, name):
        raise AttributeError(f"{type(self).__name__} has no field {name!r}")


class Time(_Message):
    FIELDS = {"sec": int, "nanosec": int}


class Header(_Message):
    FIELDS = {"stamp": Time, "frame_id": str}


class Point(_Message):
    FIELDS = {"x": float, "y": float, "z": float}


class Quaternion(_Message):
    FIELDS = {"x": float, "y": float, "z": float, "w": float}


class Pose(_Message):
    FIELDS = {"position": Point, "orientation": Quaternion}


class PoseStamped(_Message):
    FIELDS = {"header": Header, "pose": Pose}


class NavPath(_Message):
    FIELDS = {"header": Header, "poses": [PoseStamped]}


def set_message_fields(msg, values):
    """rosidl_runtime_py/set_message.py (0.14.0), ``set_message_fields_internal`` without the
    'auto'/'now' stamp expansions (a nav_path's stamps are numbers)."""
    try:
        items = values.items()
    except AttributeError:
        raise TypeError(
            f"Value '{values}' is expected to be a dictionary but is a {type(values).__name__}"
        ) from None
    for field_name, field_value in items:
        field = getattr(msg, field_name)
        field_type = type(field)
        if field_type is array.array:
            value = field_type(field.typecode, field_value)
        elif type(field_value) is field_type:
            value = field_value
        else:
            try:
                value = field_type(field_value)
            except TypeError:
                value = field_type()
                set_message_fields(value, field_value)
        kind = msg.FIELDS[field_name]
        if isinstance(kind, list):  # an array of ROS messages
            for n in range(len(value)):
                submsg = kind[0]()
                set_message_fields(submsg, value[n])
                value[n] = submsg
        setattr(msg, field_name, value)


def ros2_topic_pub(values: str) -> NavPath:
    """What ``ros2 topic pub /plan nav_msgs/msg/Path VALUES`` publishes, or the error it gives."""
    values_dictionary = yaml.safe_load(values)
    if not isinstance(values_dictionary, dict):
        raise ValueError("The passed value needs to be a dictionary in YAML format")
    msg = NavPath()
    set_message_fields(msg, values_dictionary)
    return msg


def _shell_argument(path) -> str:
    """``"$(cat FILE)"`` as bash makes it (trailing newlines dropped)."""
    if shutil.which("bash") is None:
        return path.read_text().rstrip("\n")
    return subprocess.run(
        ["bash", "-c", 'printf %s "$(cat "$1")"', "_", str(path)], check=True, capture_output=True, text=True
    ).stdout


def test_the_default_nav_path_loads_with_yaml_safe_load():
    message = yaml.safe_load(export_path(PLAN, "nav_path"))
    assert message["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "map"}
    assert [p["pose"]["position"]["x"] for p in message["poses"]] == [0.25, 0.75, 0.75, 1.25]


def test_ros2_topic_pub_reads_the_default_nav_path_as_it_is(tmp_path):
    path = tmp_path / "plan_path.yaml"
    path.write_text(export_path(PLAN, "nav_path"))
    msg = ros2_topic_pub(_shell_argument(path))
    assert msg.header.frame_id == "map" and msg.header.stamp.sec == 0
    assert [(p.pose.position.x, p.pose.position.y) for p in msg.poses] == [
        tuple(p) for p in PLAN["waypoints_m"]
    ]
    assert {p.header.frame_id for p in msg.poses} == {"map"}
    yaws = [2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w) for p in msg.poses]
    assert yaws == pytest.approx([0.0, math.pi / 2, math.pi / 4, math.pi / 4])


def test_the_echo_form_is_what_ros2_topic_echo_prints_and_pub_refuses(tmp_path):
    default, echo = export_path(PLAN, "nav_path"), export_path(PLAN, "echo")
    assert echo == default + "---\n"  # message_to_yaml(msg), then echo's end='---\n'
    assert "&" not in echo and "*" not in echo  # the repeated header written out, no YAML anchors
    path = tmp_path / "echo.yaml"
    path.write_text(echo)
    with pytest.raises(yaml.composer.ComposerError, match="expected a single document"):
        ros2_topic_pub(_shell_argument(path))


def test_the_rule_refuses_what_ros_would():
    # The stand-ins are strict where rosidl's are: the rule is a test only if it can fail.
    with pytest.raises(AttributeError, match="no field 'posse'"):
        ros2_topic_pub("header: {frame_id: map}\nposse: []\n")
    with pytest.raises(ValueError, match="could not convert"):
        ros2_topic_pub("poses:\n- pose: {position: {x: east}}\n")
    with pytest.raises(AssertionError):
        ros2_topic_pub("header: {stamp: {sec: -1}}\n")
    with pytest.raises(ValueError, match="dictionary"):
        ros2_topic_pub("- 1\n- 2\n")


@pytest.mark.parametrize("fmt", ["nav_path", "echo"])
def test_simulate_path_reads_both_yaml_forms(tmp_path, fmt):
    plan = {"waypoints_m": [[1.25, 4.75], [2.25, 4.75]], "frame": {"frame_id": "grid"}}
    path = tmp_path / f"{fmt}.yaml"
    path.write_text(export_path(plan, fmt))
    driven = read_path(path, resolve_world("two_walls"))
    assert driven.fmt == fmt and driven.frame_id == "grid"
    assert driven.waypoints_m.tolist() == plan["waypoints_m"]


def test_an_echo_cut_at_128_poses_says_to_echo_again_with_full_length(tmp_path, capsys):
    pose = "- header: {frame_id: grid}\n  pose: {position: {x: 1.25, y: 4.75}}\n"
    path = tmp_path / "cut.yaml"
    path.write_text("header:\n  frame_id: grid\nposes:\n" + pose * 128 + "- '...'\n---\n")
    out = tmp_path / "out"
    assert main(["simulate", "--world", "two_walls", "--path", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cut the path at 128 poses" in err and "--full-length" in err, err
    assert not out.exists()


def test_path_export_writes_each_format(tmp_path, capsys):
    plan_json = tmp_path / "plan.json"
    plan_json.write_text(json.dumps(PLAN))
    for fmt in ("nav_path", "echo"):
        out = tmp_path / f"{fmt}.yaml"
        assert main(["path", "export", str(plan_json), "--format", fmt, "--out", str(out)]) == 0
        assert out.read_text() == export_path(PLAN, fmt)
    assert "(echo)" in capsys.readouterr().out


def test_the_echo_form_is_rosidl_message_to_yaml_then_echos_separator():
    """rosidl_runtime_py.convert.message_to_yaml (0.14.0): yaml.dump of the message's fields as
    OrderedDicts in field order, allow_unicode, width=sys.maxsize, block style; ros2 topic echo
    then prints end='---\\n' (ros2topic/verb/echo.py)."""
    import sys
    from collections import OrderedDict

    class Dumper(yaml.Dumper):  # message_to_yaml registers this representer on yaml.Dumper itself
        pass

    Dumper.add_representer(
        OrderedDict,
        lambda dumper, data: yaml.nodes.MappingNode(
            "tag:yaml.org,2002:map",
            [(dumper.represent_data(k), dumper.represent_data(v)) for k, v in data.items()],
        ),
    )

    def header():
        return OrderedDict(stamp=OrderedDict(sec=0, nanosec=0), frame_id="map")

    yaws = [0.0, math.pi / 2, math.pi / 4, math.pi / 4]
    poses = [
        OrderedDict(
            header=header(),
            pose=OrderedDict(
                position=OrderedDict(x=x, y=y, z=0.0),
                orientation=OrderedDict(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
            ),
        )
        for (x, y), yaw in zip(PLAN["waypoints_m"], yaws)
    ]
    message = OrderedDict(header=header(), poses=poses)
    printed = yaml.dump(
        message, Dumper=Dumper, allow_unicode=True, width=sys.maxsize, default_flow_style=False
    )
    assert export_path(PLAN, "echo") == printed + "---\n"
