"""A driven run as a rosbag2 (sim/bag.py, ``iqlsim bag``, ``simulate --bag``): every topic read
back, with rosbags' own reader and independently with the mcap library's ROS 2 decoder, and
checked against trace.csv, plan.json and the world; the same run gives the same bytes; bad
input is one line and exit code 2 with nothing written."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rosbags")

from rosbags.interfaces import QosDurability  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from iqlsim.cli import main  # noqa: E402
from iqlsim.worlds import load_world  # noqa: E402
from iqlsim.worlds.cspace import inflate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SANDBOX = Path(__file__).parent / "fixtures" / "maps" / "ros" / "tb3_sandbox.yaml"
START, GOAL = "-1.875,-0.375", "0.0,0.5"  # metres in the sandbox's map frame: 12.7 s past a pillar
EXAMPLE = ROOT / "docs" / "examples" / "tb3_sandbox.mcap"
PER_ROW = ("/tf", "/odom", "/joint_states", "/clearance", "/footprint")
ONCE = ("/map", "/global_costmap/costmap", "/plan", "/tf_static")
STORE = get_typestore(Stores.ROS2_JAZZY)

pytestmark = pytest.mark.physics


@pytest.fixture(scope="module")
def tb3_run(tmp_path_factory):
    """The TurtleBot3 sandbox imported for the Burger, the shortest plan driven, with --bag."""
    folder = tmp_path_factory.mktemp("tb3")
    world = folder / "sandbox.yaml"
    args = ["world", "import", str(SANDBOX), "--robot", "burger", f"--start={START}", "--goal", GOAL]
    assert main([*args, "--out", str(world)]) == 0
    run = folder / "run"
    assert (
        main(["run", "--world", str(world), "--algo", "shortest", "--out", str(run), "--quiet", "--bag"]) == 0
    )
    return world, run


def _trace(run: Path) -> dict[str, np.ndarray]:
    return _trace_in(run, "map")


def _trace_in(run: Path, frame_id: str) -> dict[str, np.ndarray]:
    with open(run / "trace.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert {row["frame_id"] for row in rows} == {frame_id}
    return {key: np.array([float(row[key]) for row in rows]) for key in rows[0] if key != "frame_id"}


def _read(bag: Path) -> tuple[dict[str, list], dict[str, list[int]], dict]:
    """Every message of a bag folder by topic (rosbags' reader), their bag times, and the connections."""
    messages, times, connections = {}, {}, {}
    with Reader(bag) as reader:
        for connection in reader.connections:
            connections[connection.topic] = connection
        for connection, timestamp, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(STORE.deserialize_cdr(raw, connection.msgtype))
            times.setdefault(connection.topic, []).append(timestamp)
    return messages, times, connections


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _yaw(q) -> float:
    assert q.x == 0.0 and q.y == 0.0
    return 2 * math.atan2(q.z, q.w)


def _wrapped(angle: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(angle), np.cos(angle))


def test_every_topic_reads_back_as_trace_csv_plan_json_and_the_world_say(tb3_run):
    world_file, run = tb3_run
    trace = _trace(run)
    rows = len(trace["t"])
    stamps = np.rint(trace["t"] * 1e9).astype(np.int64)
    messages, times, connections = _read(run / "bag")

    # Counts: the latched topics once at t = 0, the others one message per trace row, at its time.
    assert {topic: len(found) for topic, found in messages.items()} == {
        **dict.fromkeys(ONCE, 1),
        **dict.fromkeys(PER_ROW, rows),
    }
    for topic in ONCE:
        assert times[topic] == [0]
    for topic in PER_ROW:
        assert times[topic] == stamps.tolist(), topic
    # QoS: what a late subscriber needs is transient local; the rest volatile.
    for topic, connection in connections.items():
        (qos,) = connection.ext.offered_qos_profiles
        latched = topic in ONCE
        assert qos.durability == (QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE), topic
        assert qos.depth == (1 if latched else 100 if topic == "/tf" else 10), topic

    # /map: the world as planned on, in the map frame at the map's own place; /global_costmap/costmap: + inflation.
    world = load_world(world_file)
    sim = json.loads((run / "sim.json").read_text())
    origin_x, origin_y, origin_yaw = sim["frame"]["grid_origin"]
    # The ROS map's own origin, moved by the importer's crop: where the world's corner pixel lies.
    map_x, map_y, _ = world.metadata["map_origin"]
    crop_x, crop_y = world.metadata["crop_px"][:2]
    resolution = world.metadata["map_resolution_m"]
    assert (origin_x, origin_y) == pytest.approx((map_x + crop_x * resolution, map_y + crop_y * resolution))
    assert [origin_x, origin_y, origin_yaw] == world.metadata["origin"]
    (grid,), (costmap,) = messages["/map"], messages["/global_costmap/costmap"]
    for message in (grid, costmap):
        info = message.info
        assert message.header.frame_id == "map" and _ns(message.header.stamp) == 0
        assert (info.width, info.height) == (world.width, world.height)
        assert info.resolution == pytest.approx(world.cell_size_m, abs=1e-7)  # float32
        assert (info.origin.position.x, info.origin.position.y) == (origin_x, origin_y)
        assert _yaw(info.origin.orientation) == origin_yaw
    cells = np.asarray(grid.data).reshape(world.height, world.width)  # row 0 the bottom row
    assert set(np.unique(cells)) == {0, 100}
    assert (cells == 100).tolist() == world.obstacles.tolist()
    closed = inflate(world.obstacles, world.cell_size_m, 0.105 + 0.1) & ~world.obstacles
    cost = np.asarray(costmap.data).reshape(world.height, world.width)
    assert (cost == 100).tolist() == world.obstacles.tolist()
    assert (cost == 99).tolist() == closed.tolist() and closed.sum() > 0
    assert set(np.unique(cost)) == {0, 99, 100}

    # /plan: plan.json's waypoints in the map frame, each facing the next.
    plan = json.loads((run / "plan.json").read_text())
    (path,) = messages["/plan"]
    assert path.header.frame_id == "map" and {p.header.frame_id for p in path.poses} == {"map"}
    got = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])
    assert got.shape == (len(plan["waypoints_m"]), 2)
    assert np.allclose(got, plan["waypoints_m"], atol=1e-9, rtol=0)
    first_yaw = math.atan2(got[1, 1] - got[0, 1], got[1, 0] - got[0, 0])
    assert _yaw(path.poses[0].pose.orientation) == pytest.approx(first_yaw, abs=1e-12)
    assert math.hypot(got[0, 0] - trace["x"][0], got[0, 1] - trace["y"][0]) < 1e-6  # it starts there

    # /tf: map -> odom (the identity: the physics' pose has no drift) -> base_footprint at the trace's
    # pose on the floor, as TurtleBot3's odometry sends it; base_footprint -> base_link static, up to
    # the sim's base_link (the axle's midpoint, a wheel radius above the floor), as the URDF's fixed joint.
    wheel_radius = sim["config"]["wheel_radius_m"]
    for k, message in enumerate(messages["/tf"]):
        to_odom, to_base = message.transforms
        assert (to_odom.header.frame_id, to_odom.child_frame_id) == ("map", "odom")
        assert (to_base.header.frame_id, to_base.child_frame_id) == ("odom", "base_footprint")
        assert _ns(to_odom.header.stamp) == _ns(to_base.header.stamp) == stamps[k]
        move = to_odom.transform
        assert (move.translation.x, move.translation.y, move.translation.z, move.rotation.w) == (0, 0, 0, 1)
        shift = to_base.transform.translation
        assert (shift.x, shift.y, shift.z) == (trace["x"][k], trace["y"][k], 0.0)
    yaws = np.array([_yaw(m.transforms[1].transform.rotation) for m in messages["/tf"]])
    assert np.abs(_wrapped(yaws - trace["yaw"])).max() < 1e-12
    ((static,),) = [m.transforms for m in messages["/tf_static"]]
    assert (static.header.frame_id, static.child_frame_id) == ("base_footprint", "base_link")
    up = static.transform
    assert (up.translation.x, up.translation.y, up.translation.z) == (0.0, 0.0, wheel_radius)
    assert (up.rotation.x, up.rotation.y, up.rotation.z, up.rotation.w) == (0.0, 0.0, 0.0, 1.0)
    # One parent a frame: map -> odom -> base_footprint -> base_link, a chain.
    parents = {
        t.child_frame_id: t.header.frame_id
        for m in messages["/tf"] + messages["/tf_static"]
        for t in m.transforms
    }
    assert parents == {"odom": "map", "base_footprint": "odom", "base_link": "base_footprint"}

    # /odom: the pose and the body-frame twist, row for row.
    odom = messages["/odom"]
    assert {(m.header.frame_id, m.child_frame_id) for m in odom} == {("odom", "base_footprint")}
    assert {m.pose.pose.position.z for m in odom} == {0.0}
    assert [_ns(m.header.stamp) for m in odom] == stamps.tolist()
    assert [m.pose.pose.position.x for m in odom] == trace["x"].tolist()
    assert [m.pose.pose.position.y for m in odom] == trace["y"].tolist()
    odom_yaws = np.array([_yaw(m.pose.pose.orientation) for m in odom])
    assert np.abs(_wrapped(odom_yaws - trace["yaw"])).max() < 1e-12
    assert [m.twist.twist.linear.x for m in odom] == trace["v"].tolist()
    assert [m.twist.twist.angular.z for m in odom] == trace["omega"].tolist()

    # /joint_states: wheel speeds and measured torques as they are; angles their integral.
    joints = messages["/joint_states"]
    assert {tuple(m.name) for m in joints} == {("wheel_left_joint", "wheel_right_joint")}
    velocity = np.array([m.velocity for m in joints])
    effort = np.array([m.effort for m in joints])
    position = np.array([m.position for m in joints])
    speeds = np.column_stack([trace["wheel_speed_left"], trace["wheel_speed_right"]])
    assert velocity.tolist() == speeds.tolist()
    assert effort.tolist() == np.column_stack([trace["torque_left"], trace["torque_right"]]).tolist()
    expected = np.vstack(
        [[0.0, 0.0], np.cumsum(np.diff(trace["t"])[:, None] * (speeds[1:] + speeds[:-1]) / 2, 0)]
    )
    assert np.allclose(position, expected, atol=1e-9, rtol=0)
    # (the wheels turned forward: on average ~ distance driven / wheel radius)
    driven = np.sum(np.hypot(np.diff(trace["x"]), np.diff(trace["y"])))
    assert position[-1].mean() == pytest.approx(driven / wheel_radius, rel=0.05)

    # /clearance: the plain number.
    assert [m.data for m in messages["/clearance"]] == trace["clearance"].tolist()

    # /footprint: the Burger's 0.105 m circle (16 points, as nav2 draws a radius) about the pose, in map.
    for k in (0, rows // 2, rows - 1):
        polygon = messages["/footprint"][k]
        assert polygon.header.frame_id == "map" and _ns(polygon.header.stamp) == stamps[k]
        points = np.array([[p.x, p.y] for p in polygon.polygon.points])
        assert len(points) == 16
        radii = np.hypot(points[:, 0] - trace["x"][k], points[:, 1] - trace["y"][k])
        assert np.allclose(radii, 0.105, atol=1e-6)  # Point32: float32
        ahead = math.atan2(points[0, 1] - trace["y"][k], points[0, 0] - trace["x"][k])
        assert abs(_wrapped(np.array(ahead - trace["yaw"][k]))) < 1e-5  # its first point straight ahead


def test_the_mcap_file_reads_back_with_the_mcap_librarys_own_ros2_decoder(tb3_run, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    _, run = tb3_run
    out = tmp_path / "tb3.mcap"
    assert main(["bag", str(run), "--out", str(out)]) == 0
    rows = len(_trace(run)["t"])
    with open(out, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        counts, frames = Counter(), {}
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            counts[channel.topic] += 1
            header = getattr(decoded, "header", None)
            if header is not None:
                frames.setdefault(channel.topic, set()).add(header.frame_id)
                assert header.stamp.sec * 10**9 + header.stamp.nanosec == message.log_time
        summary = reader.get_summary()
    assert counts == {**dict.fromkeys(ONCE, 1), **dict.fromkeys(PER_ROW, rows)}
    assert frames == {
        "/map": {"map"},
        "/global_costmap/costmap": {"map"},
        "/plan": {"map"},
        "/odom": {"odom"},
        "/joint_states": {""},
        "/footprint": {"map"},
    }
    qos = {channel.topic: channel.metadata["offered_qos_profiles"] for channel in summary.channels.values()}
    assert all("durability: transient_local" in qos[topic] for topic in ONCE)
    assert all("durability: volatile" in qos[topic] for topic in PER_ROW)
    # The rosbag2 metadata in the file: no wall clock, the run's own span.
    assert summary.statistics.message_start_time == 0
    assert summary.statistics.message_end_time == round(_trace(run)["t"][-1] * 1e9)


def test_the_same_run_gives_the_same_bytes_in_every_storage_and_simulate_bag_is_iqlsim_bag(tb3_run, tmp_path):
    _, run = tb3_run
    # simulate --bag wrote run/bag; iqlsim bag writes the same folder, byte for byte, anywhere.
    assert main(["bag", str(run), "--out", str(tmp_path / "again" / "bag")]) == 0
    for name in ("metadata.yaml", "bag.mcap"):
        assert (tmp_path / "again" / "bag" / name).read_bytes() == (run / "bag" / name).read_bytes()
    for storage, out in (("mcap", "x.mcap"), ("sqlite3", "db")):
        first, second = tmp_path / "1" / out, tmp_path / "2" / out
        for target in (first, second):
            assert main(["bag", str(run), "--out", str(target), "--format", storage]) == 0
        if storage == "mcap":
            assert first.read_bytes() == second.read_bytes()
        else:
            assert sorted(p.name for p in first.iterdir()) == ["db.db3", "metadata.yaml"]
            for name in ("db.db3", "metadata.yaml"):
                assert (first / name).read_bytes() == (second / name).read_bytes()
            messages, _, _ = _read(first)  # the sqlite3 bag holds the same messages
            assert len(messages["/odom"]) == len(_trace(run)["t"])
    # Same bytes under the same output name only: the metadata names the storage file.
    assert main(["bag", str(run), "--out", str(tmp_path / "3" / "bag.mcap")]) == 0
    assert (tmp_path / "3" / "bag.mcap").read_bytes() == (run / "bag" / "bag.mcap").read_bytes()
    assert main(["bag", str(run), "--out", str(tmp_path / "1" / "y.mcap")]) == 0
    other, same = (tmp_path / "1" / "y.mcap").read_bytes(), (tmp_path / "1" / "x.mcap").read_bytes()
    assert other != same and len(other) == len(same) and b"y.mcap" in other and b"y.mcap" not in same
    metadata = (run / "bag" / "metadata.yaml").read_text()
    assert "starting_time:\n    nanoseconds_since_epoch: 0" in metadata
    assert str(tmp_path) not in metadata and str(run) not in metadata
    # An old bag folder is replaced whole.
    again = tmp_path / "again" / "bag"
    assert main(["bag", str(run), "--out", str(again), "--format", "sqlite3"]) == 0
    assert sorted(p.name for p in again.iterdir()) == ["bag.db3", "metadata.yaml"]


def test_for_humble_the_qos_profiles_are_the_yaml_string_of_numbers_its_reader_parses(tb3_run, tmp_path):
    _, run = tb3_run
    out = tmp_path / "humble"
    assert main(["bag", str(run), "--out", str(out), "--distro", "humble"]) == 0
    metadata = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["version"] == 8
    for topic in metadata["topics_with_message_count"]:
        (profile,) = yaml.safe_load(topic["topic_metadata"]["offered_qos_profiles"])  # a string of YAML
        latched = topic["topic_metadata"]["name"] in ONCE
        # rmw's numbers: reliable 1, keep last 1, transient local 1 / volatile 2
        assert (profile["reliability"], profile["history"], profile["durability"]) == (
            1,
            1,
            1 if latched else 2,
        )
    messages, _, _ = _read(out)
    assert {topic: len(found) for topic, found in messages.items()} == {
        **dict.fromkeys(ONCE, 1),
        **dict.fromkeys(PER_ROW, len(_trace(run)["t"])),
    }


def test_the_parsers_copies_of_the_choices_are_the_bag_modules():
    from iqlsim.commands import bag as command
    from iqlsim.sim import bag

    assert command.FORMATS == bag.STORAGES and command.DISTROS == tuple(bag.DISTROS)


def test_the_committed_example_is_what_its_commands_make(tb3_run, tmp_path):
    # docs/ros.md gives the commands; the fixture ran them (its world file lives elsewhere,
    # which the bag does not record).
    _, run = tb3_run
    from importlib.metadata import version  # rosbags names itself in the MCAP header

    committed = EXAMPLE.read_bytes()
    again = "make it again with the commands in docs/ros.md, 'The example'"
    if f"rosbags-{version('rosbags')}".encode() not in committed[:64]:
        pytest.skip("the example was written by another rosbags version (its name is in the file's header)")
    out = tmp_path / EXAMPLE.name
    assert main(["bag", str(run), "--out", str(out)]) == 0
    assert out.read_bytes() == committed, f"{EXAMPLE} is not what its commands make now: {again}"
    assert len(committed) < 200 * 1024


def test_a_native_world_driven_from_a_path_file_bags_in_its_grid_frame_named_map(tmp_path):
    plan = tmp_path / "p"
    assert main(["plan", "--world", "two_walls", "--algo", "shortest", "--out", str(plan), "--quiet"]) == 0
    path = tmp_path / "path.csv"
    assert main(["path", "export", str(plan / "plan.json"), "--format", "csv", "--out", str(path)]) == 0
    run = tmp_path / "s"
    args = ["simulate", "--world", "two_walls", "--path", str(path), "--out", str(run), "--bag", "--quiet"]
    assert main(args) == 0
    assert main(["bag", str(run), "--out", str(tmp_path / "again" / "bag")]) == 0
    assert (tmp_path / "again" / "bag" / "bag.mcap").read_bytes() == (run / "bag" / "bag.mcap").read_bytes()
    messages, _, _ = _read(run / "bag")
    (grid,) = messages["/map"]
    origin = grid.info.origin.position
    assert (grid.header.frame_id, origin.x, origin.y) == ("map", 0.0, 0.0)  # the grid's corner
    with open(path, newline="") as handle:
        points = [[float(row["x"]), float(row["y"])] for row in csv.DictReader(handle)]
    (driven,) = messages["/plan"]
    assert [[p.pose.position.x, p.pose.position.y] for p in driven.poses] == points
    trace = _trace_in(run, "grid")
    assert [m.pose.pose.position.x for m in messages["/odom"]] == trace["x"].tolist()
    metadata = yaml.safe_load((run / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["custom_data"]["iqlsim.frame"] == "grid" and metadata["version"] == 9


def test_a_path_run_at_a_cell_size_of_its_own_bags_later_on_the_map_it_drove(tmp_path, capsys):
    # A path is metres, the map's cells are not: sim.json records the cell size the path was
    # driven at, and 'iqlsim bag' makes the bag 'simulate --bag' made, at that size.
    plan = tmp_path / "p"
    args = ["plan", "--world", "two_walls", "--algo", "shortest", "--robot", "jackal", "--cell-size", "0.6"]
    assert main([*args, "--out", str(plan), "--quiet"]) == 0
    path = tmp_path / "path.csv"
    assert main(["path", "export", str(plan / "plan.json"), "--format", "csv", "--out", str(path)]) == 0
    run = tmp_path / "twr"
    drive = [
        "simulate",
        "--world",
        "two_walls",
        "--path",
        str(path),
        "--cell-size",
        "0.6",
        "--robot",
        "jackal",
    ]
    assert main([*drive, "--out", str(run), "--bag", "--quiet"]) == 0
    sim = json.loads((run / "sim.json").read_text())
    assert sim["path"]["cell_size_m"] == 0.6
    made = {name: (run / "bag" / name).read_bytes() for name in ("metadata.yaml", "bag.mcap")}
    assert main(["bag", str(run), "--out", str(run / "bag")]) == 0
    assert {name: (run / "bag" / name).read_bytes() for name in made} == made
    (grid,) = _read(run / "bag")[0]["/map"]
    assert grid.info.resolution == pytest.approx(0.6) and (grid.info.width, grid.info.height) == (20, 20)
    capsys.readouterr()
    # Another --cell-size than the run's: refused, naming the run's.
    assert main(["bag", str(run), "--out", str(tmp_path / "x.mcap"), "--cell-size", "0.5"]) == 2
    err = _one_line(capsys)
    assert "0.6 m cells" in err and "--cell-size 0.5" in err and not (tmp_path / "x.mcap").exists()
    # A sim.json of before, which records no cell size: the message says which --cell-size to give.
    old = tmp_path / "old"
    old.mkdir()
    for name in ("trace.csv", "path.csv"):
        (old / name).write_bytes((run / name if name == "trace.csv" else path).read_bytes())
    del sim["path"]["cell_size_m"]
    (old / "sim.json").write_text(json.dumps(sim))
    assert main(["bag", str(old), "--out", str(tmp_path / "y.mcap")]) == 2
    err = _one_line(capsys)
    assert (
        "give --cell-size 0.6" in err and "records no cell size" in err and not (tmp_path / "y.mcap").exists()
    )
    assert main(["bag", str(old), "--out", str(tmp_path / "y.mcap"), "--cell-size", "0.6"]) == 0
    # Its points twice as far out (a run at 1.2 m cells): they leave the world at 0.5 m, and the
    # message says which --cell-size to give, not only that a point lies off the world.
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    doubled = [rows[0]] + [[repr(2 * float(r[0])), repr(2 * float(r[1])), *r[2:]] for r in rows[1:]]
    (old / "path.csv").write_text("".join(",".join(r) + "\n" for r in doubled))
    trace_rows = (run / "trace.csv").read_text().splitlines()
    first = trace_rows[1].split(",")
    first[1], first[2] = repr(2 * float(first[1])), repr(2 * float(first[2]))
    (old / "trace.csv").write_text("\n".join([trace_rows[0], ",".join(first), *trace_rows[2:]]) + "\n")
    sim["path"]["sha256"] = hashlib.sha256((old / "path.csv").read_bytes()).hexdigest()
    (old / "sim.json").write_text(json.dumps(sim))
    assert main(["bag", str(old), "--out", str(tmp_path / "z.mcap")]) == 2
    err = _one_line(capsys)
    assert "give --cell-size 1.2" in err and "lies off" not in err and not (tmp_path / "z.mcap").exists()
    assert (tmp_path / "y.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"

    # The bag folder 'simulate --bag' writes is whole: an old sqlite3 bag's storage does not stay.
    assert main(["bag", str(run), "--out", str(run / "bag"), "--format", "sqlite3"]) == 0
    assert sorted(p.name for p in (run / "bag").iterdir()) == ["bag.db3", "metadata.yaml"]
    capsys.readouterr()
    assert main([*drive, "--out", str(run), "--bag", "--quiet"]) == 0
    assert sorted(p.name for p in (run / "bag").iterdir()) == ["bag.mcap", "metadata.yaml"]
    assert {name: (run / "bag" / name).read_bytes() for name in made} == made
    assert "bag" not in capsys.readouterr().err
    # simulate without --bag leaves an old bag as it was, and says in one line that it is not this run's.
    assert main([*drive, "--out", str(run), "--quiet", "--time-limit-s", "5", "--allow-failure"]) == 0
    err = _one_line(capsys)
    assert f"{run / 'bag'} is an earlier run's bag, not this run's" in err
    assert {name: (run / "bag" / name).read_bytes() for name in made} == made


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_bad_input_is_one_line_exit_2_and_nothing_written(tb3_run, tmp_path, capsys):
    _, run = tb3_run
    out = tmp_path / "out.mcap"
    assert main(["bag", str(tmp_path), "--out", str(out)]) == 2
    assert "not a run folder" in _one_line(capsys) and not out.exists()
    assert main(["bag", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "no such folder" in _one_line(capsys) and not out.exists()
    assert main(["bag", str(run), "--out", str(out), "--format", "rosbag1"]) == 2
    assert "invalid choice: 'rosbag1'" in _one_line(capsys) and not out.exists()
    assert main(["bag", str(run), "--out", str(out), "--format", "sqlite3"]) == 2
    assert "a .mcap file holds MCAP storage" in _one_line(capsys) and not out.exists()
    assert main(["bag", str(run), "--out", str(tmp_path / "x.db3"), "--format", "sqlite3"]) == 2
    assert "give a folder name" in _one_line(capsys) and not (tmp_path / "x.db3").exists()
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    assert main(["bag", str(run), "--out", str(fifo)]) == 2
    assert "is a pipe" in _one_line(capsys) and fifo.is_fifo()
    crowded = tmp_path / "crowded"
    crowded.mkdir()
    (crowded / "notes.txt").write_text("mine")
    assert main(["bag", str(run), "--out", str(crowded)]) == 2
    assert "not a bag" in _one_line(capsys) and [p.name for p in crowded.iterdir()] == ["notes.txt"]
    # A metadata.yaml beside other files is no bag either: refused, nothing touched.
    (crowded / "metadata.yaml").write_bytes((run / "bag" / "metadata.yaml").read_bytes())
    (crowded / "sub").mkdir()
    (crowded / "sub" / "d.bin").write_bytes(b"data")
    held = sorted(str(p.relative_to(crowded)) for p in crowded.rglob("*"))
    assert main(["bag", str(run), "--out", str(crowded)]) == 2
    err = _one_line(capsys)
    assert "not a bag" in err and "notes.txt" in err and "sub" in err
    assert sorted(str(p.relative_to(crowded)) for p in crowded.rglob("*")) == held
    # A metadata.yaml that is not a rosbag2 one, beside an .mcap: not a bag.
    other = tmp_path / "other"
    other.mkdir()
    (other / "metadata.yaml").write_text("name: my project\n")
    (other / "x.mcap").write_bytes(b"mine")
    assert main(["bag", str(run), "--out", str(other)]) == 2
    assert "not a rosbag2" in _one_line(capsys) and (other / "x.mcap").read_bytes() == b"mine"
    # An --out that cannot be written: named as given, with the fix, not the temporary.
    for unwritable in ("/proc/x.mcap", "/proc/x_bag"):
        assert main(["bag", str(run), "--out", unwritable]) == 2
        err = _one_line(capsys)
        assert (
            f"cannot write {unwritable}: " in err and "choose another --out" in err and ".tmp" not in err
        ), err
    # A damaged trace: named with its line.
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("sim.json", "plan.json"):
        (broken / name).write_bytes((run / name).read_bytes())
    lines = (run / "trace.csv").read_text().splitlines()
    lines[5] = lines[5].replace(",", ",nan,", 1).rsplit(",", 1)[0]
    (broken / "trace.csv").write_text("\n".join(lines) + "\n")
    assert main(["bag", str(broken), "--out", str(out)]) == 2
    assert "trace.csv:6:" in _one_line(capsys) and not out.exists()
    lines = (run / "trace.csv").read_text().splitlines()
    lines[7], lines[8] = lines[8], lines[7]  # rows 7 and 8 (file lines 8 and 9) swapped
    (broken / "trace.csv").write_text("\n".join(lines) + "\n")
    assert main(["bag", str(broken), "--out", str(out)]) == 2
    err = _one_line(capsys)
    assert "trace.csv:9: the time" in err and "not after line 8's" in err and not out.exists()
    lines = (run / "trace.csv").read_text().splitlines()
    lines[1] = "0.5" + lines[1][lines[1].index(",") :]
    (broken / "trace.csv").write_text("\n".join(lines) + "\n")
    assert main(["bag", str(broken), "--out", str(out)]) == 2
    assert "trace.csv:2: the time" in _one_line(capsys) and not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left behind


def test_an_interrupted_bag_leaves_the_old_one_whole_and_no_temporary(tb3_run, tmp_path, monkeypatch):
    import iqlsim.sim.bag as bag

    _, run = tb3_run
    folder, single = tmp_path / "bag", tmp_path / "one.mcap"
    for out in (folder, single):
        assert main(["bag", str(run), "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in folder.iterdir()}, single.read_bytes()
    every = bag.messages

    def cut_short(run_, store):
        for k, item in enumerate(every(run_, store)):
            if k == 500:
                raise KeyboardInterrupt  # Ctrl-C (or SIGTERM, which the CLI turns into it) mid-write
            yield item

    monkeypatch.setattr(bag, "messages", cut_short)
    for out in (folder, single, tmp_path / "new.mcap"):
        assert main(["bag", str(run), "--out", str(out)]) == 130
    assert ({p.name: p.read_bytes() for p in folder.iterdir()}, single.read_bytes()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "one.mcap"]


def test_without_the_ros_extra_it_says_how_to_install_it(tb3_run, tmp_path, capsys, monkeypatch):
    _, run = tb3_run
    for name in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags now raises ImportError
    out = tmp_path / "out.mcap"
    assert main(["bag", str(run), "--out", str(out)]) == 2
    assert 'pip install "iqlsim[ros]"' in _one_line(capsys) and not out.exists()
    # simulate --bag says so before driving anything, and writes nothing.
    plan = run / "plan.json"
    sim_out = tmp_path / "sim"
    assert main(["simulate", "--plan", str(plan), "--out", str(sim_out), "--bag", "--quiet"]) == 2
    assert 'pip install "iqlsim[ros]"' in _one_line(capsys) and not sim_out.exists()


def test_help_loads_no_bag_library():
    code = (
        "import sys\nfrom iqlsim.cli import main\n"
        "for argv in (['--help'], ['bag', '--help'], ['simulate', '--help']):\n"
        "    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
        "print('LOADED', sorted(m for m in ('rosbags', 'mcap', 'numpy') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.rsplit("LOADED ", 1)[1].strip() == "[]", done.stderr


def test_the_foxglove_layout_shows_only_topics_the_bag_has():
    from iqlsim.sim.bag import TOPICS

    layout = json.loads((ROOT / "docs" / "examples" / "foxglove_layout.json").read_text())
    bag_topics = {topic for topic, _ in TOPICS}
    scene = layout["configById"]["3D!iqlsim"]
    assert set(scene["topics"]) <= bag_topics and {"/map", "/plan", "/odom", "/footprint"} <= set(
        scene["topics"]
    )
    assert scene["followTf"] == "map"
    plotted = {
        path["value"].split(".")[0]
        for key, panel in layout["configById"].items()
        if key.startswith("Plot!")
        for path in panel["paths"]
    }
    assert plotted <= bag_topics
