"""The simulated 2D LiDAR against geometry: exact ranges, LaserScan's beam order, never the robot
itself, seeded noise bit for bit, and every option bounded."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from helpers import grid_world

from iqlsim.sim.config import SimConfig
from iqlsim.sim.lidar import (
    MAX_BEAMS,
    ROBOT_SENSORS,
    SENSORS,
    Lidar,
    LidarError,
    Scan,
    lidar_for_robot,
    ray_mask,
    resolve_sensor,
    scan_height_m,
)
from iqlsim.sim.robots import robot_names
from iqlsim.sim.stepper import Stepper

EXACT = dataclasses.replace(SENSORS["lds01"], noise_sd_m=0.0)
#: 10 x 8 cells of 0.5 m: a wall in column 6 (x 3.0-3.5 m) from row 1 to row 6, a block at (2, 6).
ROOM = grid_world(
    "..........",
    "..#...#...",
    "......#...",
    "......#...",
    "S.....#..G",
    "......#...",
    "......#...",
    "..........",
    name="room",
)


def reference_ranges(footprints: np.ndarray, origin, directions: np.ndarray, reach: float) -> np.ndarray:
    """Where each ray (origin + t * direction, 0 <= t <= reach) first meets a rectangle, by the
    slab method in numpy; +inf where it meets none (the physics' answer, computed without it)."""
    ox, oy = origin
    best = np.full(len(directions), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for x0, y0, x1, y1 in footprints:
            tx0, tx1 = (x0 - ox) / directions[:, 0], (x1 - ox) / directions[:, 0]
            ty0, ty1 = (y0 - oy) / directions[:, 1], (y1 - oy) / directions[:, 1]
            near = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
            far = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
            enter = np.where((near <= far) & (far >= 0) & (near <= reach), np.maximum(near, 0.0), np.inf)
            best = np.minimum(best, np.nan_to_num(enter, nan=np.inf))
    return best


#: Near a box's corner pybullet's ray test answers to within a millimetre (its GJK ray cast rounds
#: the corner); elsewhere exactly. The tests hold both, measured: at most 1.0 mm within 5 cm.
CORNER_ZONE_M, CORNER_TOLERANCE_M = 0.05, 2e-3


def assert_ranges(scan, footprints: np.ndarray, expected: np.ndarray) -> None:
    """``scan``'s ranges are ``expected`` to 1e-9 m, or to 2 mm where the hit is near a corner."""
    points = (
        np.asarray(scan.origin_m)
        + np.where(np.isfinite(expected), expected, 0.0)[:, None] * scan.directions()
    )
    corners = np.concatenate(
        [footprints[:, [0, 1]], footprints[:, [0, 3]], footprints[:, [2, 1]], footprints[:, [2, 3]]]
    )
    to_corner = np.min(
        np.hypot(points[:, None, 0] - corners[None, :, 0], points[:, None, 1] - corners[None, :, 1]), axis=1
    )
    near = to_corner < CORNER_ZONE_M
    assert near.mean() < 0.2  # most beams are judged exactly
    np.testing.assert_allclose(scan.ranges_m[~near], expected[~near], rtol=0, atol=1e-9)
    np.testing.assert_allclose(scan.ranges_m[near], expected[near], rtol=0, atol=CORNER_TOLERANCE_M)


@pytest.fixture(scope="module")
def room():
    stepper = Stepper(ROOM, SimConfig())
    stepper.reset(1.25, 2.25, 0.0)
    yield stepper
    stepper.client.disconnect()


def place(stepper, x_m, y_m, yaw_rad):
    stepper.robot.place(x_m, y_m, yaw_rad)


@pytest.mark.physics
def test_a_wall_straight_ahead_reads_its_distance_exactly(room):
    place(room, 1.25, 2.25, 0.0)
    lidar = Lidar(room.client, EXACT, obstacle_height_m=0.3)
    scan = lidar.scan(1.25, 2.25, 0.0)
    ahead = EXACT.beams // 2  # angle_min is -pi: beam 180 points along the heading
    assert scan.ranges_m[ahead] == pytest.approx(3.0 - (1.25 - 0.032), abs=1e-12)
    # Every beam that meets the wall's west face: the perpendicular distance over cos(angle).
    angles = EXACT.angles_rad()
    face = np.abs(angles) < math.atan2(0.25, 1.782)  # within the face's rows 2-5 at y 2.25 +- 0.25
    assert face.sum() >= 10
    np.testing.assert_allclose(scan.ranges_m[face], 1.782 / np.cos(angles[face]), rtol=0, atol=1e-9)


@pytest.mark.physics
@pytest.mark.parametrize(
    "x_m, y_m, yaw_deg", [(1.25, 2.25, 0.0), (2.1, 1.3, 37.0), (4.4, 3.6, -120.0), (0.7, 3.7, 181.0)]
)
def test_every_beam_reads_the_nearest_surface_counter_clockwise_from_angle_min(room, x_m, y_m, yaw_deg):
    place(room, x_m, y_m, math.radians(yaw_deg))
    config = dataclasses.replace(EXACT, range_max_m=20.0, range_min_m=0.0)
    lidar = Lidar(room.client, config, obstacle_height_m=0.3)
    scan = lidar.scan(x_m, y_m, math.radians(yaw_deg))
    # LaserScan: beam i at angle_min + i * increment from the heading, counter-clockwise.
    world_angles = (
        math.radians(yaw_deg) + config.angle_min_rad + np.arange(config.beams) * (2 * math.pi / 360)
    )
    directions = np.column_stack([np.cos(world_angles), np.sin(world_angles)])
    np.testing.assert_allclose(scan.directions(), directions, atol=1e-12)
    expected = reference_ranges(room.scene.footprints_m, scan.origin_m, directions, 20.0)
    assert np.isfinite(expected).all()  # the border walls close the room
    assert_ranges(scan, room.scene.footprints_m, expected)
    # The hit points lie on those rays, at those ranges.
    np.testing.assert_allclose(
        scan.points_m(), np.asarray(scan.origin_m) + scan.ranges_m[:, None] * directions, atol=1e-12
    )


@pytest.mark.physics
def test_the_robots_own_body_is_never_hit_even_by_beams_that_cross_it(room):
    place(room, 1.25, 2.25, 0.0)
    # 0.3 m behind the axle, outside the 0.1 m chassis, and level with it (0.01-0.17 m up): the
    # forward beams cross the chassis.
    behind = dataclasses.replace(EXACT, mount_x_m=-0.3, mount_height_m=0.1, range_min_m=0.0, range_max_m=20.0)
    lidar = Lidar(room.client, behind, obstacle_height_m=0.3)
    fractions, bodies = lidar.cast(1.25, 2.25, 0.0)
    assert room.robot.body not in set(bodies.tolist())
    scan = lidar.scan(1.25, 2.25, 0.0)
    expected = reference_ranges(room.scene.footprints_m, scan.origin_m, scan.directions(), 20.0)
    assert_ranges(scan, room.scene.footprints_m, expected)
    # The control: the same rays without the mask do meet the chassis, so the test can fail.
    frm, to = lidar._from.copy(), lidar._to.copy()
    unmasked = room.client.rayTestBatch(frm.tolist(), to.tolist(), collisionFilterMask=-1)
    assert room.robot.body in {r[0] for r in unmasked}
    assert ray_mask() & 1  # rays still meet the group every obstacle accepts them in


@pytest.mark.physics
def test_too_close_reads_minus_inf_and_nothing_in_range_plus_inf(room):
    place(room, 1.25, 2.25, 0.0)
    near = dataclasses.replace(EXACT, range_min_m=1.9)  # the wall ahead is 1.782 m away
    scan = Lidar(room.client, near, obstacle_height_m=0.3).scan(1.25, 2.25, 0.0)
    assert scan.ranges_m[180] == -np.inf
    short = dataclasses.replace(EXACT, range_min_m=0.01, range_max_m=0.2)  # nothing within 0.2 m
    scan = Lidar(room.client, short, obstacle_height_m=0.3).scan(1.25, 2.25, 0.0)
    assert np.all(scan.ranges_m == np.inf)
    ends = scan.beam_ends_m()
    np.testing.assert_allclose(np.hypot(*(ends - np.asarray(scan.origin_m)).T), 0.2, atol=1e-12)


@pytest.mark.physics
def test_noise_is_seeded_bit_for_bit_clipped_to_the_range_and_of_the_sd_asked(room):
    place(room, 2.1, 1.3, 0.4)
    config = dataclasses.replace(SENSORS["lds01"], noise_sd_m=0.05, range_max_m=3.5)

    def scans(seed, count=20):
        lidar = Lidar(room.client, config, obstacle_height_m=0.3, rng=np.random.default_rng(seed))
        return np.array([lidar.scan(2.1, 1.3, 0.4).ranges_m for _ in range(count)])

    first, again, other = scans(7), scans(7), scans(8)
    assert first.tobytes() == again.tobytes()
    assert first.tobytes() != other.tobytes()
    exact = Lidar(room.client, dataclasses.replace(config, noise_sd_m=0.0), obstacle_height_m=0.3).scan(
        2.1, 1.3, 0.4
    )
    finite = np.isfinite(first)
    assert np.all((first[finite] >= config.range_min_m) & (first[finite] <= config.range_max_m))
    inside = np.isfinite(exact.ranges_m) & (exact.ranges_m > 0.5) & (exact.ranges_m < 3.0)  # not clipped
    errors = (first - exact.ranges_m)[:, inside].ravel()
    assert abs(errors.mean()) < 0.005 and 0.045 < errors.std() < 0.055


def test_a_noisy_lidar_without_a_generator_is_refused():
    with pytest.raises(LidarError, match="Generator"):
        Lidar(_FakeClient(), SENSORS["lds01"], obstacle_height_m=0.3)


class _FakeClient:
    _client = 0


@pytest.mark.parametrize(
    "change, field_name",
    [
        ({"beams": 0}, "beams"),
        ({"beams": MAX_BEAMS + 1}, "beams"),
        ({"beams": 360.0}, "beams"),
        ({"fov_deg": 0.0}, "fov_deg"),
        ({"fov_deg": 361.0}, "fov_deg"),
        ({"range_max_m": math.inf}, "range_max_m"),
        ({"range_min_m": -0.1}, "range_min_m"),
        ({"range_min_m": 3.5}, "range_min_m"),
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"noise_sd_m": -0.01}, "noise_sd_m"),
        ({"noise_sd_m": math.nan}, "noise_sd_m"),
        ({"mount_height_m": 0.0}, "mount_height_m"),
        ({"mount_x_m": 11.0}, "mount_x_m"),
    ],
)
def test_every_option_is_bounded_and_refused_in_one_line(change, field_name):
    with pytest.raises(LidarError) as refused:
        dataclasses.replace(SENSORS["lds01"], **change).validate()
    assert field_name in str(refused.value) and "\n" not in str(refused.value)


def test_the_presets_are_the_sensors_figures():
    for config in SENSORS.values():
        config.validate()
    lds01 = SENSORS["lds01"]
    assert (lds01.beams, lds01.range_min_m, lds01.range_max_m, lds01.rate_hz) == (360, 0.12, 3.5, 5.0)
    assert math.degrees(lds01.angle_increment_rad) == pytest.approx(1.0, abs=1e-12)
    assert (SENSORS["lds02"].range_min_m, SENSORS["lds02"].range_max_m) == (0.16, 8.0)
    lms = SENSORS["lms111"]
    assert math.degrees(lms.angle_increment_rad) == pytest.approx(0.5, abs=1e-12)
    assert math.degrees(lms.angle_max_rad) == pytest.approx(135.0, abs=1e-9)
    assert math.degrees(SENSORS["utm30lx"].angle_increment_rad) == pytest.approx(0.25, abs=1e-12)
    assert resolve_sensor("ust10lx").range_max_m == 10.0
    with pytest.raises(LidarError, match="lds01"):
        resolve_sensor("lds03")


def test_every_bundled_robot_has_its_sensor():
    assert set(robot_names()) | {"default"} == set(ROBOT_SENSORS)
    assert lidar_for_robot("jackal").model == "lms111"
    assert lidar_for_robot("someone_elses_base") == SENSORS["lds01"]


def test_a_sensor_above_the_boxes_scans_below_their_tops():
    assert scan_height_m(SENSORS["lds01"], 0.3) == 0.182
    assert scan_height_m(lidar_for_robot("husky"), 0.3) == 0.15
    assert scan_height_m(lidar_for_robot("husky"), 1.0) == 0.45


@pytest.mark.parametrize("rate_hz, every", [(5.0, 6), (10.0, 3), (30.0, 1), (50.0, 1)])
def test_a_scan_is_due_once_a_period_at_the_control_rate(rate_hz, every):
    lidar = Lidar.__new__(Lidar)
    lidar.config = dataclasses.replace(SENSORS["lds01"], rate_hz=rate_hz)
    lidar._next_scan = 0
    due = [k for k in range(90) if lidar.due(k * 8 / 240)]  # 30 Hz control steps
    assert due == list(range(0, 90, every))


def test_the_laser_scan_fields_are_laserscans():
    config = SENSORS["lms111"]
    scan = Scan(
        0.5,
        (1.0, 2.0),
        0.3,
        config.angle_min_rad,
        config.angle_increment_rad,
        0.5,
        20.0,
        np.full(541, np.inf),
    )
    fields = scan.laser_scan_fields(config.period_s)
    assert fields["angle_max"] == pytest.approx(config.angle_max_rad)
    assert fields["ranges"].dtype == np.float32 and len(fields["ranges"]) == 541
    assert fields["scan_time"] == 0.02 and fields["time_increment"] == 0.0


def test_docs_simulation_lists_every_lidarconfig_range_with_its_reason():
    from pathlib import Path

    from iqlsim.core.bounds import field_bound
    from iqlsim.sim.lidar import LidarConfig

    text = (Path(__file__).resolve().parents[1] / "docs" / "simulation.md").read_text(encoding="utf-8")
    section = text[text.index("## LiDAR") :]
    for item in dataclasses.fields(LidarConfig):
        bound = field_bound(item)
        if bound is not None:
            assert f"`LidarConfig.{item.name}" in section or f"`{item.name}`" in section, item.name
            assert bound.why in section, item.name


def test_the_configuration_and_presets_load_without_pybullet():
    import subprocess
    import sys

    code = "import sys, iqlsim.sim.lidar as m; m.lidar_for_robot('jackal').validate(); print('pybullet' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
