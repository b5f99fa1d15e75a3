"""The bag of a run with sensing and moving bodies (sim/bag.py, ``iqlsim bag``): /scan equal to
scans.npy and sim.json's LiDAR, the base_scan TF at the mount point, /replans where sim.json's
replans were, /moving_obstacles where the world's bodies are at each row's time, read back with
rosbags and with the mcap library's own ROS 2 decoder; the same run gives the same bytes; a
static run without sensing gains none of it; bad scans are one line and exit code 2."""

from __future__ import annotations

import csv
import json
import math
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from iqlsim.cli import main  # noqa: E402
from iqlsim.worlds import resolve_world  # noqa: E402

STORE = get_typestore(Stores.ROS2_JAZZY)
BASE_TOPICS = (
    "/map",
    "/global_costmap/costmap",
    "/plan",
    "/tf_static",
    "/tf",
    "/odom",
    "/joint_states",
    "/clearance",
    "/footprint",
)
DOOR_APPEARS_S = 8.0  # worlds/two_walls_door.yaml: the door at cell [11, 9.5], 0.5 x 1.0 x 2.0 m, from 8 s
DOOR_CENTRE_M = ((11 + 0.5) * 0.5, (9.5 + 0.5) * 0.5)
MARKER_ADD, MARKER_DELETE, MARKER_CUBE = 0, 2, 1  # visualization_msgs/Marker's constants

pytestmark = pytest.mark.physics


@pytest.fixture(scope="module")
def door_run(tmp_path_factory):
    """two_walls_door driven by the Burger with replanning (the door shuts at 8 s, it goes round),
    with --bag; then bagged by 'iqlsim bag' as a folder (for rosbags) and as one MCAP file."""
    folder = tmp_path_factory.mktemp("door")
    run = folder / "run"
    args = ["run", "--world", "two_walls_door", "--algo", "shortest", "--robot", "burger"]
    assert main([*args, "--out", str(run), "--replan", "replan", "--quiet", "--bag"]) == 0
    assert main(["bag", str(run), "--out", str(folder / "bag")]) == 0
    assert main(["bag", str(run), "--out", str(folder / "door.mcap")]) == 0
    return run, folder / "bag", folder / "door.mcap"


@pytest.fixture(scope="module")
def door_bag(door_run):
    """The door run's folder bag read back by rosbags, once: (messages, times, topics)."""
    return _read(door_run[1])


def _read(bag: Path) -> tuple[dict[str, list], dict[str, list[int]], list[str]]:
    """Every message by topic (rosbags' reader), their bag times, and the topics in connection order."""
    messages, times = {}, {}
    with Reader(bag) as reader:
        topics = [connection.topic for connection in reader.connections]
        for connection, timestamp, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(STORE.deserialize_cdr(raw, connection.msgtype))
            times.setdefault(connection.topic, []).append(timestamp)
    return messages, times, topics


def _trace(run: Path) -> dict[str, np.ndarray]:
    with open(run / "trace.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    return {key: np.array([float(row[key]) for row in rows]) for key in rows[0] if key != "frame_id"}


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _stamps(t_s: np.ndarray) -> list[int]:
    return np.rint(np.asarray(t_s) * 1e9).astype(np.int64).tolist()


def _yaw(q) -> float:
    assert q.x == 0.0 and q.y == 0.0
    return 2 * math.atan2(q.z, q.w)


def test_scan_is_scans_npy_in_base_scan_with_sim_jsons_lidar(door_run, door_bag):
    run = door_run[0]
    table = np.load(run / "scans.npy")
    lidar = json.loads((run / "sim.json").read_text())["sensing"]["lidar"]
    messages, times, topics = door_bag
    # The nine topics of every bag first, in their order, then what sensing and the door add.
    assert topics == [*BASE_TOPICS, "/scan", "/replans", "/moving_obstacles", "/clearance_moving"]

    scans = messages["/scan"]
    assert len(scans) == len(table) == 214  # 42.6 s at 5 Hz, from t = 0
    assert times["/scan"] == [_ns(m.header.stamp) for m in scans] == _stamps(table[:, 0])
    assert {m.header.frame_id for m in scans} == {"base_scan"}
    ranges = np.array([m.ranges for m in scans])
    assert ranges.dtype == np.float32 and np.array_equal(ranges, table[:, 1:].astype(np.float32))
    assert np.isposinf(ranges).sum() > 1000  # REP 117's "no return" kept as +inf, not dropped or clipped
    # A full turn: 360 steps of 1 degree, the last one step short of the first.
    increment = math.radians(lidar["fov_deg"]) / lidar["beams"]
    f32 = np.float32
    for m in scans:
        assert (m.angle_min, m.angle_increment) == (f32(-math.pi), f32(increment))
        assert m.angle_max == f32(-math.pi + (lidar["beams"] - 1) * increment)
        assert (m.range_min, m.range_max) == (f32(lidar["range_min_m"]), f32(lidar["range_max_m"]))
        assert (m.scan_time, m.time_increment) == (f32(1 / lidar["rate_hz"]), 0.0)
        assert len(m.intensities) == 0
    # Each scan was taken at a control step, so a /tf of the same stamp places it.
    assert set(times["/scan"]) <= set(times["/tf"])


def test_the_base_scan_tf_puts_the_lidar_at_its_mount_point_and_the_scans_on_the_walls(door_run, door_bag):
    run = door_run[0]
    sim = json.loads((run / "sim.json").read_text())
    lidar, wheel_radius = sim["sensing"]["lidar"], sim["config"]["wheel_radius_m"]
    messages, _, _ = door_bag
    ((to_base, to_scan),) = [m.transforms for m in messages["/tf_static"]]
    assert (to_base.header.frame_id, to_base.child_frame_id) == ("base_footprint", "base_link")
    assert (to_scan.header.frame_id, to_scan.child_frame_id) == ("base_link", "base_scan")
    up, mount = to_base.transform.translation, to_scan.transform.translation
    assert (mount.x, mount.y) == (lidar["mount_x_m"], lidar["mount_y_m"]) == (-0.032, 0.0)
    # base_link is a wheel radius up: base_scan is mount_height_m above the floor (the Burger's 0.182 m).
    assert up.z == wheel_radius
    assert mount.z == pytest.approx(lidar["mount_height_m"] - wheel_radius, abs=1e-15)
    assert up.z + mount.z == pytest.approx(0.182, abs=1e-12)
    assert _yaw(to_scan.transform.rotation) == 0.0
    parents = {t.child_frame_id: t.header.frame_id for m in messages["/tf"] for t in m.transforms}
    assert parents == {"odom": "map", "base_footprint": "odom"}

    # Every return, put in map through the bag's own TF (the pose at its stamp, the mount) and
    # angles (counter-clockwise from angle_min), lies on a wall, the border or the shut door: 5 cm
    # further along its beam is inside one. Read clockwise, most would not be.
    world = resolve_world("two_walls_door")
    (door,) = world.dynamics.bodies
    assert door.yaw_rad == 0.0  # an upright box: its outline's bounds are the box
    door_x, door_y = door.footprint_at(DOOR_APPEARS_S).polygon().T
    cell = world.cell_size_m
    walls = np.pad(world.obstacles, 1, constant_values=True)  # the scene walls the border in
    pose = {_ns(m.transforms[1].header.stamp): m.transforms[1].transform for m in messages["/tf"]}
    on_wall = {1: 0, -1: 0}
    returns = 0
    for scan in messages["/scan"]:
        t = _ns(scan.header.stamp)
        at = pose[t]
        x, y, yaw = at.translation.x, at.translation.y, _yaw(at.rotation)
        sx = x + math.cos(yaw) * mount.x - math.sin(yaw) * mount.y
        sy = y + math.sin(yaw) * mount.x + math.cos(yaw) * mount.y
        ranges = np.asarray(scan.ranges, dtype=float)
        hit = np.isfinite(ranges)
        returns += int(hit.sum())
        beams = scan.angle_min + np.arange(len(ranges)) * scan.angle_increment
        for sense in on_wall:
            angles = yaw + sense * beams[hit]
            px = sx + (ranges[hit] + 0.05) * np.cos(angles)
            py = sy + (ranges[hit] + 0.05) * np.sin(angles)
            rows = np.clip(np.floor(py / cell).astype(int) + 1, 0, walls.shape[0] - 1)
            cols = np.clip(np.floor(px / cell).astype(int) + 1, 0, walls.shape[1] - 1)
            inside = walls[rows, cols]
            if door.present_at(t / 1e9):
                inside |= (
                    (door_x.min() <= px) & (px <= door_x.max()) & (door_y.min() <= py) & (py <= door_y.max())
                )
            on_wall[sense] += int(inside.sum())
    assert returns > 40_000
    assert on_wall[1] / returns > 0.97 and on_wall[-1] / returns < 0.5, (on_wall, returns)


def test_moving_obstacles_show_the_door_absent_before_8_s_and_shut_after(door_run, door_bag):
    run = door_run[0]
    trace = _trace(run)
    messages, times, _ = door_bag
    arrays = messages["/moving_obstacles"]
    assert times["/moving_obstacles"] == _stamps(trace["t"])  # one MarkerArray a trace row, at its time
    before = after = 0
    for t_s, array in zip(trace["t"], arrays):
        (door,) = array.markers
        assert (door.ns, door.id, door.header.frame_id) == ("door", 0, "map")
        assert _ns(door.header.stamp) == round(t_s * 1e9)
        if t_s < DOOR_APPEARS_S:
            assert door.action == MARKER_DELETE
            before += 1
            continue
        after += 1
        assert (door.action, door.type) == (MARKER_ADD, MARKER_CUBE)
        position = door.pose.position
        assert (position.x, position.y, position.z) == (
            *DOOR_CENTRE_M,
            1.0,
        )  # standing on the floor, 2 m tall
        assert _yaw(door.pose.orientation) == 0.0
        assert (door.scale.x, door.scale.y, door.scale.z) == (0.5, 1.0, 2.0)
        assert door.color.a > 0 and (door.lifetime.sec, door.lifetime.nanosec) == (0, 0)
    assert before == 240 and after == len(trace["t"]) - 240  # 8 s at 30 Hz
    # The trace's clearance to the bodies, as it is (inf while the door is open).
    clearance = [m.data for m in messages["/clearance_moving"]]
    assert clearance == trace["clearance_moving"].tolist()
    assert math.isinf(clearance[0]) and math.isfinite(clearance[-1])


def test_replans_are_marked_where_and_when_sim_json_records_them(door_run, door_bag):
    run = door_run[0]
    replans = json.loads((run / "sim.json").read_text())["sensing"]["replans"]
    assert [r["outcome"] for r in replans] == ["replanned"]  # the door seen, the way round taken
    messages, times, _ = door_bag
    assert times["/replans"] == _stamps([r["t_s"] for r in replans])
    for k, array in enumerate(messages["/replans"]):
        assert len(array.markers) == 2 * (k + 1)  # every replan so far: a sphere and its label
        sphere, label = array.markers[2 * k : 2 * k + 2]
        record = replans[k]
        assert (sphere.pose.position.x, sphere.pose.position.y) == (record["x_m"], record["y_m"])
        assert (label.pose.position.x, label.pose.position.y) == (record["x_m"], record["y_m"])
        assert record["outcome"] in label.text and f"{record['t_s']:.1f} s" in label.text
        assert {m.header.frame_id for m in array.markers} == {"map"}
    # /plan stays the first plan: sim.json keeps no replanned waypoints to bag.
    plan = json.loads((run / "plan.json").read_text())
    assert len(messages["/plan"]) == 1 and len(messages["/plan"][0].poses) == len(plan["waypoints_m"])


def test_the_mcap_file_decodes_with_the_mcap_librarys_ros2_decoder(door_run):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    run, _, mcap_file = door_run
    table = np.load(run / "scans.npy")
    rows = len(_trace(run)["t"])
    counts, ranges = Counter(), []
    with open(mcap_file, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            counts[channel.topic] += 1
            stamped = [decoded] if hasattr(decoded, "header") else getattr(decoded, "markers", [])
            for item in stamped:
                assert item.header.stamp.sec * 10**9 + item.header.stamp.nanosec == message.log_time
            if channel.topic == "/scan":
                assert schema.name == "sensor_msgs/msg/LaserScan" and decoded.header.frame_id == "base_scan"
                ranges.append(np.asarray(decoded.ranges, dtype=np.float32))
            if channel.topic == "/moving_obstacles":
                assert schema.name == "visualization_msgs/msg/MarkerArray"
    per_row = (
        "/tf",
        "/odom",
        "/joint_states",
        "/clearance",
        "/footprint",
        "/moving_obstacles",
        "/clearance_moving",
    )
    assert counts == {
        **dict.fromkeys(("/map", "/global_costmap/costmap", "/plan", "/tf_static"), 1),
        **dict.fromkeys(per_row, rows),
        "/scan": len(table),
        "/replans": 1,
    }
    assert np.array_equal(np.array(ranges), table[:, 1:].astype(np.float32))


def test_the_same_run_gives_the_same_bytes(door_run, tmp_path):
    run, _, mcap_file = door_run
    again = tmp_path / mcap_file.name  # the same name: the metadata inside names the file
    assert main(["bag", str(run), "--out", str(again)]) == 0
    assert again.read_bytes() == mcap_file.read_bytes()


def test_run_bag_is_iqlsim_bag_for_a_run_with_sensing(door_run):
    run, bag, _ = door_run
    assert (run / "bag" / "bag.mcap").read_bytes() == (bag / "bag.mcap").read_bytes()


def test_a_static_run_without_sensing_gains_no_topic(tmp_path):
    run = tmp_path / "run"
    args = ["run", "--world", "two_walls", "--algo", "shortest", "--robot", "burger", "--quiet"]
    assert main([*args, "--out", str(run), "--time-limit-s", "3", "--allow-failure"]) == 0
    assert "clearance_moving" not in (run / "trace.csv").read_text().splitlines()[0]
    assert main(["bag", str(run), "--out", str(tmp_path / "bag")]) == 0
    messages, _, topics = _read(tmp_path / "bag")
    assert topics == list(BASE_TOPICS)  # the connections the bag had before scans and bodies
    ((only,),) = [m.transforms for m in messages["/tf_static"]]
    assert (only.header.frame_id, only.child_frame_id) == ("base_footprint", "base_link")
    metadata = (tmp_path / "bag" / "metadata.yaml").read_text()
    assert "iqlsim.replan" not in metadata and "iqlsim.lidar" not in metadata


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def _save(path: Path, array: np.ndarray) -> None:
    with open(path, "wb") as handle:
        np.save(handle, array, allow_pickle=False)


def _nan_time(table):
    table[3, 0] = np.nan
    return table


def _swapped(table):
    table[[5, 6]] = table[[6, 5]]
    return table


def _nan_range(table):
    table[2, 10] = np.nan
    return table


def _far_range(table):
    table[2, 10] = 9.0  # beyond the LDS-01's 3.5 m
    return table


BAD_SCANS = {
    "missing": (None, "scans.npy: no such file, but sim.json records a run with sensing"),
    "float32": (lambda t: t.astype(np.float32), "a float32 array, not float64"),
    "a beam short": (lambda t: t[:, :-1], "shape (214, 360), not (scans, 361)"),
    "a row short": (lambda t: t[:-1], "213 scans, but sim.json records 214"),
    "one row": (lambda t: t[0], "shape (361,)"),
    "a NaN time": (_nan_time, "row 3 (from 0): its time nan is not a time"),
    "rows swapped": (_swapped, "row 6 (from 0): its time"),
    "a NaN range": (_nan_range, "row 2 (from 0), beam 9: nan is no range"),
    "a range too far": (_far_range, "row 2 (from 0), beam 9: 9.0 is no range of the lds01"),
    "not npy": (b"time,ranges\n0,1\n", "not a NumPy .npy array"),
    "empty": (b"", "not a NumPy .npy array"),
    "a folder": ("folder", "is a folder, not a scans.npy file"),
}


@pytest.mark.parametrize("case", BAD_SCANS)
def test_bad_scans_are_one_line_exit_2_and_nothing_written(door_run, tmp_path, capsys, case):
    run, _, _ = door_run
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("sim.json", "plan.json", "trace.csv"):
        shutil.copy(run / name, broken / name)
    change, expected = BAD_SCANS[case]
    scans = broken / "scans.npy"
    if isinstance(change, bytes):
        scans.write_bytes(change)
    elif change == "folder":
        scans.mkdir()
    elif change is not None:
        _save(scans, change(np.load(run / "scans.npy")))
    out = tmp_path / "out.mcap"
    capsys.readouterr()
    assert main(["bag", str(broken), "--out", str(out)]) == 2
    err = _one_line(capsys)
    assert str(scans) in err and expected in err, err
    assert "run it again" in err or "put it back" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken"]  # no bag, no temporary


BAD_SENSING = {
    "not an object": (lambda s: "lds01", "sensing is not an object"),
    "an unknown lidar key": (
        lambda s: {**s, "lidar": {**s["lidar"], "spin": 1}},
        "sensing.lidar is not a LiDAR",
    ),
    "beams out of range": (
        lambda s: {**s, "lidar": {**s["lidar"], "beams": 0}},
        "sensing.lidar: lidar beams",
    ),
    "a replan without its time": (
        lambda s: {**s, "replans": [{"x_m": 1.0, "y_m": 1.0, "outcome": "replanned"}]},
        "sensing.replans[0] is not a replan",
    ),
}


@pytest.mark.parametrize("case", BAD_SENSING)
def test_a_bad_sensing_object_in_sim_json_is_one_line_exit_2(door_run, tmp_path, capsys, case):
    run, _, _ = door_run
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("plan.json", "trace.csv", "scans.npy"):
        shutil.copy(run / name, broken / name)
    change, expected = BAD_SENSING[case]
    sim = json.loads((run / "sim.json").read_text())
    sim["sensing"] = change(sim["sensing"])
    (broken / "sim.json").write_text(json.dumps(sim))
    out = tmp_path / "out.mcap"
    capsys.readouterr()
    assert main(["bag", str(broken), "--out", str(out)]) == 2
    err = _one_line(capsys)
    assert str(broken / "sim.json") in err and expected in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken"]
