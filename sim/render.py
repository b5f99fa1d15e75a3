"""Pictures of a run: off-screen TinyRenderer snapshots, the optional MP4, torque and clearance plots.

Rendering never touches the run's physics: it rebuilds the scene in a client of its own and
places the robot kinematically at poses from the trace, so a run with snapshots or video gives
the same trace as one without. Snapshots use pybullet's CPU TinyRenderer (no display, no GPU).
Paths, markers and the robot's heading are drawn over the renders with opencv at the pixels the
camera matrices project them to; a key below each snapshot says what the marks are (and, from
above, how long a metre is), and a caption above may say whose run it is and how it ended.

A world's moving and unknown bodies (worlds/dynamics.py) are placed in the pictures' scene at
the time a picture shows (:class:`Marks`): the run's end in the snapshots, each frame's time in
the video, with a moving body's trail behind it; a run's replans, later plans and LiDAR returns
are drawn where the caller gives them. A static world given none of these is drawn as it always
was, byte for byte.
"""

from __future__ import annotations

import math
import os
import pkgutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")  # headless: no display on this machine or in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from iqlsim.core.text import figure_text
from iqlsim.sim.bullet import pybullet  # noqa: E402
from iqlsim.sim.config import SimConfig  # noqa: E402
from iqlsim.sim.errors import SimError  # noqa: E402
from iqlsim.sim.quiet import silenced_c_output  # noqa: E402
from iqlsim.sim.robot import Robot  # noqa: E402
from iqlsim.sim.scene import build_scene, connect  # noqa: E402
from iqlsim.sim.trace import Trace  # noqa: E402
from iqlsim.worlds import World  # noqa: E402
from iqlsim.worlds.frames import MAP, world_frame  # noqa: E402
from iqlsim.worlds.render import (  # noqa: E402
    FREE_RGB,
    GOAL_RGB,
    OBSTACLE_RGB,
    OUTLINE_RGB,
    PATH_RGB,
    START_RGB,
    UNKNOWN_RGB,
)

DRIVEN_RGB = (240, 130, 20)
"""Orange against the plan's blue: the two paths stay apart where they part, also for readers
who do not tell red from green."""
GRID_RGB = (170, 170, 165)
ARROW_RGB = (255, 255, 255)
ARROW_EDGE_RGB = (15, 15, 15)
"""The heading arrow: white with a black edge, seen on the dark chassis and the light floor alike."""
KEY_RGB = (255, 255, 255)
INK_RGB = (20, 20, 20)
FONT = cv2.FONT_HERSHEY_SIMPLEX
PLANNED_PX, DRIVEN_PX = 4, 2
"""Line widths per 320 pixels of picture: the plan broad, the driven path narrower on top of it, so
both show where they coincide."""
GOAL_RING_FOOTPRINTS = 1.5
"""The goal is a ring this many footprint radii wide, so a robot standing on it leaves it in view."""
TOP_CAMERA_HEIGHT_M = 60.0
"""The top view looks from far up through a narrow lens: near-orthographic, so obstacle tops
and bases line up, without TinyRenderer's trouble with true orthographic matrices (blank)."""
MOVING_BODY_RGB = (0, 140, 120)
"""A moving body (and, faded, its trail): teal. ``world render``'s orange for it
(worlds/render.py ``MOVING_RGB``) is the driven path's colour here; an unknown body keeps its
purple (``UNKNOWN_RGB``)."""
TRAIL_RGB = (95, 180, 165)
REPLAN_RGB = (0, 175, 230)
"""Later plans (dashed, thinner than the first) and the diamonds where the robot replanned: a sky
blue apart from the first plan's."""
SCAN_RGB = (225, 0, 190)
"""A LiDAR scan's returns (dots) and, faint, the rays to them."""
SCAN_RAY_ALPHA = 0.3
TRAIL_STEP_S = 0.1
"""A moving body's trail is its pose sampled at the multiples of this, both ends added."""
VIDEO_TRAIL_S = 2.0
"""A video frame shows a moving body's last this many seconds of trail."""
DASHES_PER_SPAN = 64
"""A later plan's dash (and gap) is this fraction of the top view's span: some 10 px at 640 px."""


@dataclass(frozen=True)
class Camera:
    """A pybullet camera: its matrices (column-major, as pybullet gives them) and image size."""

    view: tuple
    projection: tuple
    width_px: int
    height_px: int
    near_m: float
    far_m: float

    def linear_depth_m(self, buffer_depth: np.ndarray) -> np.ndarray:
        """Distance along the view axis from a depth-buffer value (OpenGL convention)."""
        n, f = self.near_m, self.far_m
        return f * n / (f - (f - n) * np.asarray(buffer_depth, dtype=float))

    def project(self, points_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel (column, row) of each world point, and its depth-buffer value in [0, 1]."""
        points = np.asarray(points_xyz, dtype=float).reshape(-1, 3)
        view = np.asarray(self.view).reshape(4, 4).T
        projection = np.asarray(self.projection).reshape(4, 4).T
        clip = projection @ view @ np.column_stack([points, np.ones(len(points))]).T
        ndc = clip[:3] / clip[3]
        columns = (ndc[0] + 1) / 2 * self.width_px
        rows = (1 - ndc[1]) / 2 * self.height_px
        return np.column_stack([columns, rows]), (ndc[2] + 1) / 2

    def render(self, client, renderer: int = pybullet.ER_TINY_RENDERER) -> tuple[np.ndarray, np.ndarray]:
        """RGB uint8 image and depth buffer (on the CPU unless ``renderer`` is the EGL one)."""
        if renderer != pybullet.ER_TINY_RENDERER:
            with silenced_c_output():  # the EGL plugin reports its GL vendor on rendering
                return self._render(client, renderer)
        return self._render(client, renderer)

    def _render(self, client, renderer: int) -> tuple[np.ndarray, np.ndarray]:
        _, _, rgba, depth, _ = client.getCameraImage(
            self.width_px,
            self.height_px,
            viewMatrix=self.view,
            projectionMatrix=self.projection,
            renderer=renderer,
            # TinyRenderer's shadow map speckles the floor (shadow acne); plain shading reads better.
            shadow=0,
            lightDirection=[0.4, -0.6, 1.0],
            # The segmentation mask is never read: not drawing it saves a tenth of a render
            # (the picture and depth are the same, bit for bit).
            flags=pybullet.ER_NO_SEGMENTATION_MASK,
        )
        rgb = np.reshape(np.asarray(rgba, dtype=np.uint8), (self.height_px, self.width_px, 4))[..., :3]
        return np.ascontiguousarray(rgb), np.reshape(
            np.asarray(depth, dtype=np.float64), (self.height_px, self.width_px)
        )


def top_camera(client, world: World, width_px: int) -> Camera:
    """Straight down on the grid and its border walls, north up, filling the image."""
    c = world.cell_size_m
    span_x, span_y = (world.width + 2) * c, (world.height + 2) * c
    height_px = max(1, round(width_px * span_y / span_x))
    centre = [world.width * c / 2, world.height * c / 2]
    fov_deg = 2 * math.degrees(math.atan(span_y / 2 / TOP_CAMERA_HEIGHT_M))
    near, far = TOP_CAMERA_HEIGHT_M - 2.0, TOP_CAMERA_HEIGHT_M + 1.0
    return Camera(
        view=tuple(client.computeViewMatrix([*centre, TOP_CAMERA_HEIGHT_M], [*centre, 0.0], [0.0, 1.0, 0.0])),
        projection=tuple(client.computeProjectionMatrixFOV(fov_deg, span_x / span_y, near, far)),
        width_px=width_px,
        height_px=height_px,
        near_m=near,
        far_m=far,
    )


PERSPECTIVE_FOV_DEG = 55.0
FRAME_MARGIN = 0.06
"""The fitted perspective view keeps what it frames this fraction of the image inside each edge."""


def _perspective_at(client, config: SimConfig, target, yaw_deg: float, distance_m: float, size) -> Camera:
    width_px, height_px = size
    view = client.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=list(target),
        distance=distance_m,
        yaw=yaw_deg,
        pitch=config.camera_pitch_deg,
        roll=0.0,
        upAxisIndex=2,
    )
    # Near and far follow the distance, so a big world's far side is not clipped and the depth
    # buffer keeps its precision for a small one.
    near, far = max(0.05, 0.02 * distance_m), 3.0 * distance_m + 10.0
    projection = client.computeProjectionMatrixFOV(PERSPECTIVE_FOV_DEG, width_px / height_px, near, far)
    return Camera(tuple(view), tuple(projection), width_px, height_px, near, far)


def _frames(camera: Camera, points_xyz: np.ndarray) -> bool:
    """Whether every point is in front of the camera and inside the image's margin."""
    points = np.asarray(points_xyz, dtype=float).reshape(-1, 3)
    view = np.asarray(camera.view).reshape(4, 4).T
    in_front = (view @ np.column_stack([points, np.ones(len(points))]).T)[2] < -camera.near_m
    if not in_front.all():
        return False
    pixels, _ = camera.project(points)
    u, v = pixels[:, 0] / camera.width_px, pixels[:, 1] / camera.height_px
    low, high = FRAME_MARGIN, 1.0 - FRAME_MARGIN
    return bool(np.all((u >= low) & (u <= high) & (v >= low) & (v <= high)))


def perspective_camera(
    client,
    config: SimConfig,
    pose: tuple[float, float, float],
    width_px: int,
    framed_m: np.ndarray | None = None,
) -> Camera:
    """Looking down from behind one shoulder of the robot's heading at ``pose`` (the
    ``camera_*`` settings) at ``framed_m`` (floor points, metres: the plan and the driven path)
    and the robot, from as close as lets them all in (never closer than ``camera_distance_m``),
    aimed at their middle as the picture shows it: the run fills the picture, however long
    the path."""
    x, y, yaw = pose
    size = (width_px, round(width_px * 3 / 4))
    # pybullet's camera yaw 0 looks along +y; the robot's yaw 0 faces +x.
    yaw_deg = math.degrees(yaw) - 90.0 + config.camera_yaw_offset_deg
    floor = np.asarray([[x, y]] if framed_m is None else framed_m, dtype=float).reshape(-1, 2)
    floor = np.vstack([floor, [[x, y]]])
    top = config.ground_clearance_m + config.chassis_height_m
    reach = config.footprint_radius_m
    # The robot's footprint at its top and every framed point on the floor must be in view.
    robot = [[x + dx, y + dy, top] for dx, dy in ((reach, 0), (-reach, 0), (0, reach), (0, -reach))]
    points = np.vstack([np.column_stack([floor, np.zeros(len(floor))]), robot])
    low, high = points.min(axis=0), points.max(axis=0)
    centre = np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, 0.0])
    extent = float(np.linalg.norm(high - low)) + reach

    def camera(target, distance_m: float) -> Camera:
        return _perspective_at(client, config, target, yaw_deg, distance_m, size)

    def closest(target) -> float:
        """The least distance from which ``target`` frames every point (bisection to 1 cm)."""
        near = config.camera_distance_m
        if _frames(camera(target, near), points):
            return near
        far = max(2.0 * near, 2.0 * extent + near)
        while not _frames(camera(target, far), points) and far < 1e4:
            far *= 2.0
        while far - near > 0.01:
            middle = (near + far) / 2
            near, far = (near, middle) if _frames(camera(target, middle), points) else (middle, far)
        return far

    # Perspective makes the near side look bigger than the far side, so aimed at the middle of
    # the points the picture has room to spare at the far edge: aim again at the floor under
    # the middle of what the picture shows, and come closer (deterministic: no search).
    target = centre
    for _ in range(3):
        view = camera(target, closest(target))
        pixels, _ = view.project(points)
        middle = (pixels.min(axis=0) + pixels.max(axis=0)) / 2
        target = _floor_under(view, middle, target)
    return camera(target, closest(target))


def _floor_under(camera: Camera, pixel: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """The floor point (z = 0) that ``camera`` sees at ``pixel``, or ``fallback`` if none."""
    inverse = np.linalg.inv(
        np.asarray(camera.projection).reshape(4, 4).T @ np.asarray(camera.view).reshape(4, 4).T
    )
    ndc_x = 2 * pixel[0] / camera.width_px - 1
    ndc_y = 1 - 2 * pixel[1] / camera.height_px
    ends = inverse @ np.array([[ndc_x, ndc_y, -1.0, 1.0], [ndc_x, ndc_y, 1.0, 1.0]]).T
    near, far = (ends[:3] / ends[3]).T
    if abs(far[2] - near[2]) < 1e-12:
        return fallback
    t = near[2] / (near[2] - far[2])
    if not 0 < t < 1:
        return fallback
    point = near + t * (far - near)
    return np.array([point[0], point[1], 0.0])


def _polyline(
    image, pixels: np.ndarray, visible: np.ndarray, colour, thickness: int, drawn: np.ndarray | None = None
) -> None:
    """Draw the segments whose two ends are both visible (opencv, anti-aliased); with ``drawn``,
    segment k (pixels k to k + 1) only where ``drawn[k]`` (a dashed line's dashes)."""
    shift = 4  # sub-pixel precision for smooth lines
    fixed = np.round(pixels * (1 << shift)).astype(np.int64)
    for k in range(len(fixed) - 1):
        if visible[k] and visible[k + 1] and (drawn is None or drawn[k]):
            p, q = fixed[k], fixed[k + 1]
            cv2.line(
                image, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), colour, thickness, cv2.LINE_AA, shift
            )


def _visible(camera: Camera, depth: np.ndarray, pixels: np.ndarray, point_depth: np.ndarray) -> np.ndarray:
    inside = (
        (pixels[:, 0] >= 0)
        & (pixels[:, 0] < camera.width_px)
        & (pixels[:, 1] >= 0)
        & (pixels[:, 1] < camera.height_px)
    )
    visible = np.zeros(len(pixels), dtype=bool)
    cols = np.clip(pixels[:, 0].astype(int), 0, camera.width_px - 1)
    rows = np.clip(pixels[:, 1].astype(int), 0, camera.height_px - 1)
    # A path point lies on the floor; it is hidden where something nearer (an obstacle, the
    # robot) covers its pixel. Compared in metres, with 3 cm for the floor itself and depth
    # quantisation, plus half a percent of the distance for the floor's slope across a pixel
    # when the camera stands far back, so the floor never hides a line drawn on it but a box
    # or the robot does.
    point_m = camera.linear_depth_m(point_depth[inside])
    nearer = camera.linear_depth_m(depth[rows[inside], cols[inside]]) + 0.03 + 0.005 * point_m
    visible[inside] = point_m <= nearer
    return visible


def _on_floor(points, height_m: float = 0.003) -> np.ndarray:
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    return np.column_stack([points, np.full(len(points), height_m)])


def _line_px(camera: Camera) -> int:
    """The thin line width of a picture: 1 pixel per 320 of width."""
    return max(1, camera.width_px // 320)


def _ring_m(world: World, config: SimConfig) -> float:
    return max(GOAL_RING_FOOTPRINTS * config.footprint_radius_m, 0.3 * world.cell_size_m)


def _ring(image, camera: Camera, depth, centre_m, radius_m: float, colour, thickness: int) -> None:
    """A circle on the floor, drawn where the floor under it is in view."""
    angles = np.linspace(0.0, 2 * np.pi, 49)
    points = np.column_stack(
        [centre_m[0] + radius_m * np.cos(angles), centre_m[1] + radius_m * np.sin(angles)]
    )
    pixels, point_depth = camera.project(_on_floor(points))
    _polyline(image, pixels, _visible(camera, depth, pixels, point_depth), colour, thickness)


def _heading_arrow(image, camera: Camera, config: SimConfig, pose) -> None:
    """An arrow from the robot's centre along its heading, drawn over everything (it says
    where the robot faces, which the dark chassis seen from above does not)."""
    x, y, yaw = (float(v) for v in pose)
    top = config.ground_clearance_m + config.chassis_height_m
    ahead = config.footprint_radius_m
    pixels, _ = camera.project([[x, y, top], [x + ahead * math.cos(yaw), y + ahead * math.sin(yaw), top]])
    centre, tip = pixels
    direction = tip - centre
    norm = float(np.hypot(*direction))
    if norm == 0 or not np.all(np.isfinite(pixels)):
        return
    thin = _line_px(camera)
    length = max(1.8 * norm, 14.0 * thin)  # beyond the chassis, and long enough to see
    end = centre + direction / norm * length
    p, q = (int(round(centre[0])), int(round(centre[1]))), (int(round(end[0])), int(round(end[1])))
    for colour, width in ((ARROW_EDGE_RGB, 3 * thin + 2), (ARROW_RGB, thin + 1)):
        cv2.arrowedLine(image, p, q, colour, width, cv2.LINE_AA, tipLength=0.4)


def _overlay(
    image,
    camera: Camera,
    depth: np.ndarray,
    world: World,
    config: SimConfig,
    planned_m: np.ndarray,
    driven_m: np.ndarray,
    pose,
    marks: Marks | None = None,
    from_above: bool = False,
) -> None:
    """The plan (thick blue), the driven path (thin orange), the start (a green disc), the goal
    (a red ring wider than the robot) and the robot's heading over a render; with ``marks``,
    the moving bodies' trails under the paths, the later plans (dashed) over the first, and the
    replans' diamonds; ``from_above`` (the top view), the bodies' outlines filled over the render
    too, and the scan's returns."""
    thin = _line_px(camera)

    def floor_path(points, colour, thickness: int) -> None:
        if len(points) < 2:
            return
        pixels, point_depth = camera.project(_on_floor(points))
        _polyline(image, pixels, _visible(camera, depth, pixels, point_depth), colour, thickness)

    if marks is not None:
        _trails(image, camera, depth, world, marks, thin)
    floor_path(planned_m, PATH_RGB, PLANNED_PX * thin)
    if marks is not None:
        dash_m = (max(world.width, world.height) + 2) * world.cell_size_m / DASHES_PER_SPAN
        for later in marks.replanned_paths:
            _dashed(image, camera, depth, later, REPLAN_RGB, DRIVEN_PX * thin, dash_m)
    floor_path(driven_m, DRIVEN_RGB, DRIVEN_PX * thin)
    if marks is not None and from_above:
        _bodies_from_above(image, camera, world, marks)
        _scan(image, camera, marks, pose, thin)
    pixels, point_depth = camera.project(_on_floor([world.cell_centre_m(*world.start)]))
    if _visible(camera, depth, pixels, point_depth)[0]:
        centre = (int(round(pixels[0, 0])), int(round(pixels[0, 1])))
        cv2.circle(image, centre, 4 * thin, START_RGB, -1, cv2.LINE_AA)
    if marks is not None and len(marks.replans):
        pixels, point_depth = camera.project(_on_floor(marks.replans))
        shown = np.ones(len(pixels), bool) if from_above else _visible(camera, depth, pixels, point_depth)
        for pixel in pixels[shown]:
            _diamond(image, pixel, 4 * thin + 1)
    _heading_arrow(image, camera, config, pose)
    # The goal last: a ring wider than the robot, over the robot and its arrow when it stands there.
    _ring(image, camera, depth, world.cell_centre_m(*world.goal), _ring_m(world, config), GOAL_RGB, 2 * thin)


@dataclass(frozen=True, eq=False)
class Marks:
    """What a picture of a run shows besides the plan, the driven path and the robot.

    ``time_s``: the time the world's moving and unknown bodies are shown at (None: a world
    without them, or a picture that does not say when it is); a moving body's trail runs from
    ``trail_from_s`` to then, drawn where the body was present. ``replans`` (K, 2) and each of
    ``replanned_paths`` (N, 2) are grid-frame metres; ``scan_hits`` (M, 2) too, a scan's returns
    (the top view only: they lie on surfaces at the sensor's height, which this module does not
    know)."""

    time_s: float | None = None
    trail_from_s: float = 0.0
    replans: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    replanned_paths: tuple[np.ndarray, ...] = ()
    scan_hits: np.ndarray | None = None

    @classmethod
    def of(
        cls,
        world: World,
        time_s: float,
        trail_from_s: float = 0.0,
        replans: Sequence[tuple[float, float]] = (),
        replanned_paths: Sequence[np.ndarray] = (),
        scan_hits: np.ndarray | None = None,
    ) -> Marks | None:
        """The marks of a picture of ``world`` at ``time_s``, or None when there are none (a
        static world given nothing else: its picture stays the one it always was)."""
        dynamic = not world.dynamics.empty
        replans = np.asarray(replans, dtype=float).reshape(-1, 2)
        paths = tuple(np.asarray(path, dtype=float).reshape(-1, 2) for path in replanned_paths)
        hits = None if scan_hits is None else np.asarray(scan_hits, dtype=float).reshape(-1, 2)
        if not (dynamic or len(replans) or paths or hits is not None):
            return None
        return cls(time_s if dynamic else None, trail_from_s, replans, paths, hits)

    def bodies(self, world: World) -> list:
        """The bodies present at ``time_s`` (none without a time)."""
        if self.time_s is None:
            return []
        return [body for body in world.dynamics.bodies if body.present_at(self.time_s)]


def _sample_times(start_s: float, end_s: float, step_s: float = TRAIL_STEP_S) -> np.ndarray:
    """``start_s``, the multiples of ``step_s`` strictly between, and ``end_s``: a video's trails
    are sampled at the same instants from frame to frame, so they do not shimmer."""
    inner = np.arange(math.floor(start_s / step_s) + 1, math.ceil(end_s / step_s)) * step_s
    inner = inner[(inner > start_s) & (inner < end_s)]
    return np.concatenate([[start_s], inner, [end_s]]) if end_s > start_s else np.array([end_s])


def _trails(image, camera: Camera, depth, world: World, marks: Marks, thin: int) -> None:
    """Each moving body's way from ``marks.trail_from_s`` to ``marks.time_s``: a thin faded
    line on the floor, drawn where the body was present and the floor is in view."""
    if marks.time_s is None or marks.time_s <= marks.trail_from_s:
        return
    times = _sample_times(marks.trail_from_s, marks.time_s)
    for body in world.dynamics.bodies:
        if body.kind != "moving":
            continue
        poses = [body.pose_at(float(t)) for t in times]
        present = np.array([body.present_at(float(t)) for t in times])
        pixels, point_depth = camera.project(_on_floor([(pose.x_m, pose.y_m) for pose in poses]))
        _polyline(image, pixels, present & _visible(camera, depth, pixels, point_depth), TRAIL_RGB, thin)


def _dashed(image, camera: Camera, depth, points_m, colour, thickness: int, dash_m: float) -> None:
    """A dashed line on the floor through ``points_m``: dashes and gaps ``dash_m`` long along it,
    drawn where the floor under both ends of a dash's piece is in view."""
    points = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if len(points) >= 2:
        points = points[np.r_[True, np.hypot(*np.diff(points, axis=0).T) > 0]]
    if len(points) < 2:
        return
    along = np.r_[0.0, np.cumsum(np.hypot(*np.diff(points, axis=0).T))]
    cuts = np.union1d(along, np.arange(0.0, along[-1], dash_m))
    samples = np.column_stack([np.interp(cuts, along, points[:, 0]), np.interp(cuts, along, points[:, 1])])
    on = np.floor((cuts[:-1] + cuts[1:]) / 2 / dash_m).astype(np.int64) % 2 == 0
    pixels, point_depth = camera.project(_on_floor(samples, 0.004))
    _polyline(image, pixels, _visible(camera, depth, pixels, point_depth), colour, thickness, on)


def _fixed_point(pixels: np.ndarray) -> np.ndarray:
    """Pixels as opencv's 1/16 px fixed point (``shift`` 4), shaped for its polygon calls."""
    return np.round(np.asarray(pixels, dtype=float) * 16).astype(np.int32).reshape(-1, 1, 2)


def _bodies_from_above(image, camera: Camera, world: World, marks: Marks) -> None:
    """Each body present at ``marks.time_s``, its top outline filled in its colour with a white
    edge (as ``world render`` draws it), over the render's shaded top: the shape reads clearly."""
    for body in marks.bodies(world):
        footprint = body.footprint_at(marks.time_s)
        outline = footprint.polygon()
        top = np.column_stack([outline, np.full(len(outline), body.shape.height_m)])
        pixels, _ = camera.project(top)
        if not np.all(np.isfinite(pixels)):
            continue
        fixed = _fixed_point(pixels)
        colour = MOVING_BODY_RGB if body.kind == "moving" else UNKNOWN_RGB
        cv2.fillPoly(image, [fixed], colour, cv2.LINE_AA, 4)
        cv2.polylines(image, [fixed], True, OUTLINE_RGB, 1, cv2.LINE_AA, 4)


def _scan(image, camera: Camera, marks: Marks, pose, thin: int) -> None:
    """The scan's returns as dots, and faint rays to them from the robot at ``pose``."""
    hits = marks.scan_hits
    if hits is None or not len(hits):
        return
    pixels, _ = camera.project(_on_floor(hits))
    origin, _ = camera.project(_on_floor([pose[:2]]))
    finite = np.all(np.isfinite(pixels), axis=1)
    rays = image.copy()
    start = _fixed_point(origin)[0, 0]
    for end in _fixed_point(pixels[finite]).reshape(-1, 2):
        cv2.line(
            rays, (int(start[0]), int(start[1])), (int(end[0]), int(end[1])), SCAN_RGB, 1, cv2.LINE_AA, 4
        )
    # Blended in integers where a ray was drawn: the same bytes on every machine.
    touched = np.any(rays != image, axis=2)
    weight = round(SCAN_RAY_ALPHA * 256)
    blended = (
        rays[touched].astype(np.int32) * weight + image[touched].astype(np.int32) * (256 - weight) + 128
    ) >> 8
    image[touched] = blended.astype(np.uint8)
    radius = thin + 1
    for centre in _fixed_point(pixels[finite]).reshape(-1, 2):
        cv2.circle(image, (int(centre[0]), int(centre[1])), radius << 4, SCAN_RGB, -1, cv2.LINE_AA, 4)


def _diamond(image, centre_px, radius_px: int, colour=REPLAN_RGB) -> None:
    """A diamond (a replan's mark) of ``radius_px`` from centre to corner, with a dark edge."""
    x, y = float(centre_px[0]), float(centre_px[1])
    corners = _fixed_point([[x, y - radius_px], [x + radius_px, y], [x, y + radius_px], [x - radius_px, y]])
    cv2.fillPoly(image, [corners], colour, cv2.LINE_AA, 4)
    cv2.polylines(image, [corners], True, INK_RGB, 1, cv2.LINE_AA, 4)


def _grid_lines(image, camera: Camera, world: World, depth: np.ndarray | None = None) -> None:
    """Cell boundaries on the floor, so the view reads as the planner's grid (and its cells as
    a scale). With ``depth``, cell by cell where the floor is in view (a perspective view)."""
    c = world.cell_size_m
    lines = [((i * c, 0.0), (i * c, world.height * c)) for i in range(world.width + 1)]
    lines += [((0.0, j * c), (world.width * c, j * c)) for j in range(world.height + 1)]
    for start, end in lines:
        cells = 1 if depth is None else max(world.width, world.height)
        points = np.column_stack(
            [np.linspace(start[0], end[0], cells + 1), np.linspace(start[1], end[1], cells + 1)]
        )
        pixels, point_depth = camera.project(_on_floor(points, 0.002))
        if depth is None:
            p, q = np.round(pixels).astype(int)
            cv2.line(image, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), GRID_RGB, 1, cv2.LINE_8)
        else:
            _polyline(image, pixels, _visible(camera, depth, pixels, point_depth), GRID_RGB, 1)


MAP_AXIS_RGB = (130, 50, 160)
"""The map-frame metre lines and their labels on a top view of a ROS world."""


def _isoline(a: tuple[float, float], d: float, width_m: float, height_m: float) -> np.ndarray | None:
    """The segment of the line ``a . p = d`` inside the grid's rectangle (two grid points), or None."""
    points = []
    if abs(a[1]) > 1e-12:
        points += [(x, (d - a[0] * x) / a[1]) for x in (0.0, width_m)]
    if abs(a[0]) > 1e-12:
        points += [((d - a[1] * y) / a[0], y) for y in (0.0, height_m)]
    tol = 1e-9 * max(width_m, height_m, 1.0)
    inside = [(x, y) for x, y in points if -tol <= x <= width_m + tol and -tol <= y <= height_m + tol]
    if len(inside) < 2:
        return None
    inside.sort()
    first, last = np.array(inside[0]), np.array(inside[-1])
    if np.allclose(first, last) and len(inside) > 2:
        last = np.array(max(inside, key=lambda p: (p[1], p[0])))
    return None if np.allclose(first, last) else np.array([first, last])


def _map_axes(image: np.ndarray, camera: Camera, world: World) -> None:
    """Over a top view of a world imported from a ROS map, the map frame's metres: a thin line
    every 1, 2 or 5 x 10^k m of map x and of map y (turned with the map's origin yaw), each
    labelled where it meets the picture's bottom (x) or left (y) edge of the grid, so that a
    position can be read off the picture in the coordinates RViz shows. Other worlds get none:
    their frame is the grid, which the cells already measure."""
    frame = world_frame(world)
    if frame.frame_id != MAP:
        return
    c = world.cell_size_m
    width_m, height_m = world.width * c, world.height * c
    corners = frame.points_out([[0.0, 0.0], [width_m, 0.0], [0.0, height_m], [width_m, height_m]])
    low, high = corners.min(axis=0), corners.max(axis=0)
    step = nice_length_m(float(max(high - low)), 0.2)
    cos, sin = math.cos(frame.yaw_rad), math.sin(frame.yaw_rad)
    scale = _font_scale(camera.width_px)
    drawn: list[tuple[int, int, int, int]] = []  # label boxes, so that none covers another
    for axis, normal, offset in ((0, (cos, -sin), frame.x_m), (1, (sin, cos), frame.y_m)):
        for k in range(math.ceil(low[axis] / step - 1e-9), math.floor(high[axis] / step + 1e-9) + 1):
            value = round(k * step, 9)
            segment = _isoline(normal, value - offset, width_m, height_m)
            if segment is None:
                continue
            pixels, _ = camera.project(_on_floor(segment, 0.004))
            if not np.all(np.isfinite(pixels)):
                continue
            p, q = np.round(pixels).astype(int)
            cv2.line(image, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), MAP_AXIS_RGB, 1, cv2.LINE_AA)
            # x labels at the end nearer the bottom of the picture, y labels nearer its left.
            end = pixels[int(np.argmax(pixels[:, 1]))] if axis == 0 else pixels[int(np.argmin(pixels[:, 0]))]
            text = f"{'xy'[axis]} {value:g}"
            (text_w, text_h), base = cv2.getTextSize(text, FONT, scale, 1)
            if axis == 0:
                x0, y0 = int(end[0]) - text_w // 2, int(end[1]) - 4
            else:
                x0, y0 = int(end[0]) + 4, int(end[1]) + text_h // 2
            x0 = min(max(x0, 2), camera.width_px - text_w - 2)
            y0 = min(max(y0, text_h + 2), camera.height_px - base - 2)
            box = (x0 - 2, y0 - text_h - 2, x0 + text_w + 2, y0 + base)
            if any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3] for b in drawn):
                continue  # (a turned map: two labels meet at a corner; the line says enough)
            drawn.append(box)
            cv2.rectangle(image, box[:2], box[2:], KEY_RGB, -1)
            cv2.putText(image, text, (x0, y0), FONT, scale, MAP_AXIS_RGB, 1, cv2.LINE_AA)


def _font_scale(width_px: int) -> float:
    """Hershey text at about 11 px high on a 640 px picture, never below legibility."""
    return min(0.9, max(0.38, 0.42 * width_px / 640))


def nice_length_m(span_m: float, fraction: float = 0.25) -> float:
    """The longest 1, 2 or 5 x 10^k metres no longer than ``fraction`` of ``span_m``: a scale
    bar's length."""
    most = max(span_m * fraction, 1e-9)
    power = 10.0 ** math.floor(math.log10(most))
    return max(step * power for step in (1.0, 2.0, 5.0) if step * power <= most * (1 + 1e-9))


def _metres(value_m: float) -> str:
    return f"{value_m:g} m" if value_m >= 1 or value_m == 0 else f"{value_m * 100:g} cm"


def _key_band(
    width_px: int, world: World, config: SimConfig, px_per_m: float | None, marks: Marks | None = None
) -> np.ndarray:
    """The snapshot's key, on white below it: each mark as it is drawn with what it means, then
    the grid's cell size and, from above (``px_per_m``), a scale bar in metres. ``marks`` adds
    the moving and unknown bodies (only those shown), the replans, later plans and scan returns
    (only when given)."""
    scale = _font_scale(width_px)
    thin = max(1, width_px // 320)
    text_h = cv2.getTextSize("Mg", FONT, scale, 1)[0][1]
    row_h = int(text_h * 2.2) + 4
    swatch = max(18, int(2.4 * text_h * 1.2))
    entries: list[tuple[int, object, str]] = []  # (glyph width, draw(band, x, y_mid), text)

    def line(colour, thickness):
        return lambda band, x, y: cv2.line(band, (x, y), (x + swatch, y), colour, thickness, cv2.LINE_AA)

    def disc(band, x, y):
        cv2.circle(band, (x + swatch // 2, y), 4 * thin, START_RGB, -1, cv2.LINE_AA)

    def ring(band, x, y):
        cv2.circle(band, (x + swatch // 2, y), max(5, text_h // 2 + 1), GOAL_RGB, 2 * thin, cv2.LINE_AA)

    radius = max(5, text_h)
    robot_w = 2 * radius + swatch // 2

    def robot(band, x, y):
        cv2.circle(band, (x + radius, y), radius, (40, 42, 48), -1, cv2.LINE_AA)
        for colour, width in ((ARROW_EDGE_RGB, 3 * thin + 2), (ARROW_RGB, thin + 1)):
            cv2.arrowedLine(
                band, (x + radius, y), (x + robot_w, y), colour, width, cv2.LINE_AA, tipLength=0.3
            )

    entries += [
        (swatch, line(PATH_RGB, PLANNED_PX * thin), "planned path"),
        (swatch, line(DRIVEN_RGB, DRIVEN_PX * thin), "driven path"),
        (swatch, disc, "start"),
        (swatch, ring, "goal"),
        (robot_w, robot, "robot where it stopped, arrow: heading"),
    ]
    if marks is not None:
        entries += _marks_key(marks, world, swatch, thin, text_h, px_per_m is not None)
    notes = [f"grid: {_metres(world.cell_size_m)} cells"]
    if px_per_m and world_frame(world).frame_id == MAP:
        notes.append("purple lines: map frame x, y in m")
    if px_per_m:
        bar_m = nice_length_m((world.width + 2) * world.cell_size_m)
        bar_px = max(1, int(round(bar_m * px_per_m)))

        def bar(band, x, y, bar_px=bar_px):
            cv2.rectangle(band, (x, y - 2), (x + bar_px, y + 2), INK_RGB, -1)
            for end in (x, x + bar_px):
                cv2.line(band, (end, y - 5), (end, y + 5), INK_RGB, 1, cv2.LINE_8)

        entries.append((bar_px, bar, _metres(bar_m)))
    else:
        notes.append("perspective: no single scale")
    items = [(w, draw, text) for w, draw, text in entries] + [(0, None, note) for note in notes]
    gap, pad = int(1.2 * text_h) + 6, 8
    rows: list[list[tuple[int, object, str, int]]] = [[]]
    x = pad
    for glyph_w, draw, text in items:
        item_w = glyph_w + (10 if glyph_w else 0) + cv2.getTextSize(text, FONT, scale, 1)[0][0]
        if rows[-1] and x + item_w > width_px - pad:
            rows.append([])
            x = pad
        rows[-1].append((glyph_w, draw, text, x))
        x += item_w + gap
    band = np.full((row_h * len(rows) + 6, width_px, 3), KEY_RGB, dtype=np.uint8)
    for r, row in enumerate(rows):
        y = 3 + r * row_h + row_h // 2
        for glyph_w, draw, text, x in row:
            if draw is not None:
                draw(band, x, y)
            text_x = x + glyph_w + (10 if glyph_w else 0)
            cv2.putText(band, text, (text_x, y + text_h // 2), FONT, scale, INK_RGB, 1, cv2.LINE_AA)
    return band


def _marks_key(
    marks: Marks, world: World, swatch: int, thin: int, text_h: int, from_above: bool
) -> list[tuple[int, object, str]]:
    """The key's entries for ``marks`` (:func:`_key_band`'s glyph width, drawing, text)."""
    entries: list[tuple[int, object, str]] = []
    kinds = {body.kind for body in marks.bodies(world)}
    radius = max(5, text_h // 2 + 2)
    if "moving" in kinds:

        def moving(band, x, y):
            cv2.line(band, (x, y), (x + swatch, y), TRAIL_RGB, thin, cv2.LINE_AA)
            cv2.circle(band, (x + swatch, y), radius, MOVING_BODY_RGB, -1, cv2.LINE_AA)

        entries.append((swatch + radius, moving, "moving body at the end, line: its way there"))
    if "unknown" in kinds:

        def unknown(band, x, y):
            cv2.rectangle(band, (x, y - radius), (x + 2 * radius, y + radius), UNKNOWN_RGB, -1)

        entries.append((2 * radius, unknown, "obstacle not in the planner's map"))
    if marks.replanned_paths:

        def dashed(band, x, y):
            dash = max(3, swatch // 5)
            for start in range(x, x + swatch, 2 * dash):
                end = min(start + dash, x + swatch)
                cv2.line(band, (start, y), (end, y), REPLAN_RGB, DRIVEN_PX * thin, cv2.LINE_AA)

        many = len(marks.replanned_paths) > 1
        entries.append((swatch, dashed, "later plans" if many else "later plan"))
    if len(marks.replans):
        entries.append((2 * radius, lambda band, x, y: _diamond(band, (x + radius, y), radius), "replan"))
    if from_above and marks.scan_hits is not None and len(marks.scan_hits):

        def dots(band, x, y):
            for k in range(3):
                cv2.circle(band, (x + radius + k * 2 * radius, y), thin + 1, SCAN_RGB, -1, cv2.LINE_AA)

        entries.append((6 * radius, dots, "last LiDAR scan's returns"))
    return entries


def wrap_text(text: str, width_px: int, scale: float) -> list[str]:
    """``text`` broken at spaces into lines no wider than ``width_px`` in Hershey at ``scale``."""
    lines, current = [], ""
    for word in text.split():
        trial = f"{current} {word}".strip()
        if current and cv2.getTextSize(trial, FONT, scale, 1)[0][0] > width_px:
            lines.append(current)
            current = word
        else:
            current = trial
    return [*lines, current] if current else lines


def with_caption(image: np.ndarray, caption: list[str] | tuple[str, ...]) -> np.ndarray:
    """``image`` under a white band with ``caption``, a line (wrapped to fit) per item."""
    if not caption:
        return image
    width_px = image.shape[1]
    scale = _font_scale(width_px)
    text_h = cv2.getTextSize("Mg", FONT, scale, 1)[0][1]
    line_h = int(text_h * 1.9) + 2
    lines = [part for item in caption for part in wrap_text(item, width_px - 16, scale)]
    band = np.full((line_h * len(lines) + 8, width_px, 3), KEY_RGB, dtype=np.uint8)
    for k, text in enumerate(lines):
        cv2.putText(band, text, (8, 4 + k * line_h + text_h + 3), FONT, scale, INK_RGB, 1, cv2.LINE_AA)
    return np.concatenate([band, image], axis=0)


def outcome_text(result: dict) -> str:
    """How a run ended, from its ``sim.json`` metrics: reached in N s, or why not, with the
    collisions counted."""
    collisions = int(result.get("collisions") or 0)
    counted = f"{collisions} collision{'' if collisions == 1 else 's'}"
    if "collisions_moving" in result:  # a world with moving bodies: those apart (not drawn)
        moving = int(result.get("collisions_moving") or 0)
        counted += f" with obstacles, {moving} with moving bodies"
    time_s = result.get("time_s")
    if result.get("reached_goal"):
        return f"reached the goal in {time_s:.1f} s, {counted}"
    failure = str(result.get("failure") or "stopped").replace("_", " ")
    after = "" if time_s is None else f" after {time_s:.1f} s"
    return f"did not reach the goal ({failure}{after}), {counted}"


GPU_DEVICES = ("/dev/nvidia0", "/dev/dri/renderD128")


def choose_renderer(client, requested: str) -> int:
    """The pybullet renderer for ``requested``: TinyRenderer, or the EGL plugin (hardware OpenGL).

    ``auto`` loads EGL only where a GPU device node exists, and falls back to TinyRenderer if
    the plugin does not load; ``egl`` insists, and a failure is a :class:`SimError`.
    """
    if requested == "tiny" or (requested == "auto" and not any(os.path.exists(d) for d in GPU_DEVICES)):
        return pybullet.ER_TINY_RENDERER
    plugin = pkgutil.get_loader("eglRenderer")
    with silenced_c_output():
        loaded = -1 if plugin is None else client.loadPlugin(plugin.get_filename(), "_eglRendererPlugin")
    if loaded >= 0:
        return pybullet.ER_BULLET_HARDWARE_OPENGL
    if requested == "egl":
        raise SimError(
            "--renderer egl: pybullet's EGL plugin did not load (no GPU or EGL here): use --renderer tiny"
        )
    return pybullet.ER_TINY_RENDERER


class SnapshotStudio:
    """A scene rebuilt for pictures, with the robot placed where a trace says it was and the
    world's moving and unknown bodies (coloured as the key says) where they were then."""

    def __init__(self, world: World, config: SimConfig):
        self.world = world
        self.config = config
        self.client = connect()
        self.renderer = choose_renderer(self.client, config.renderer)
        # The scene's bodies are sim.scene.MovingBodies', as the run's physics has them (a
        # collision shape each, which the renderers draw white): coloured here for the pictures.
        self.moving = build_scene(self.client, world, config).moving
        if self.moving is not None:
            for spec, body in zip(self.moving.specs, self.moving.bodies, strict=True):
                rgb = MOVING_BODY_RGB if spec.kind == "moving" else UNKNOWN_RGB
                self.client.changeVisualShape(body, -1, rgbaColor=[*(c / 255 for c in rgb), 1.0])
        start = world.cell_centre_m(*world.start)
        self.robot = Robot(self.client, config, start[0], start[1], 0.0)

    def _place(self, pose, marks: Marks | None) -> None:
        self.robot.place(*pose)
        if self.moving is not None:  # where the scene put them (t = 0) without a time
            self.moving.place(0.0 if marks is None or marks.time_s is None else marks.time_s)

    def top(
        self,
        planned_m,
        driven_m,
        pose,
        width_px: int | None = None,
        key: bool = False,
        marks: Marks | None = None,
    ) -> np.ndarray:
        """Straight down (:func:`top_camera`), with the marks of :func:`_overlay` (and
        ``marks``'); with ``key``, the key and a scale bar in metres below."""
        self._place(pose, marks)
        camera = top_camera(self.client, self.world, width_px or self.config.snapshot_px)
        image, depth = camera.render(self.client, self.renderer)
        _grid_lines(image, camera, self.world)
        _map_axes(image, camera, self.world)
        _overlay(image, camera, depth, self.world, self.config, planned_m, driven_m, pose, marks, True)
        if not key:
            return image
        ends, _ = camera.project([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
        px_per_m = float(ends[1, 0] - ends[0, 0])
        return np.concatenate([image, _key_band(camera.width_px, self.world, self.config, px_per_m, marks)])

    def perspective(
        self,
        planned_m,
        driven_m,
        pose,
        width_px: int | None = None,
        key: bool = False,
        marks: Marks | None = None,
    ) -> np.ndarray:
        """From behind the robot, framing the plan, the driven path and any later plans
        (:func:`perspective_camera`), with ``marks`` but the scan; with ``key``, the key below."""
        self._place(pose, marks)
        goal, ring = self.world.cell_centre_m(*self.world.goal), _ring_m(self.world, self.config)
        points = [[goal[0] + dx, goal[1] + dy] for dx, dy in ((ring, 0), (-ring, 0), (0, ring), (0, -ring))]
        points.append(self.world.cell_centre_m(*self.world.start))
        later = () if marks is None else marks.replanned_paths
        framed = np.vstack(
            [np.asarray(p, dtype=float).reshape(-1, 2) for p in (planned_m, driven_m, points, *later)]
        )
        camera = perspective_camera(
            self.client, self.config, pose, width_px or self.config.snapshot_px, framed
        )
        image, depth = camera.render(self.client, self.renderer)
        _grid_lines(image, camera, self.world, depth)
        _overlay(image, camera, depth, self.world, self.config, planned_m, driven_m, pose, marks)
        if not key:
            return image
        return np.concatenate([image, _key_band(camera.width_px, self.world, self.config, None, marks)])

    def close(self) -> None:
        with silenced_c_output():  # the EGL plugin reports its OpenGL context going away
            self.client.disconnect()


def final_pose(trace: Trace) -> tuple[float, float, float]:
    return float(trace.x[-1]), float(trace.y[-1]), float(trace.yaw[-1])


def top_down_snapshot(world: World, config: SimConfig, planned_m, driven_m, pose) -> np.ndarray:
    """Top-down RGB image: scene, robot at ``pose``, planned path (blue), driven path (orange)."""
    studio = SnapshotStudio(world, config)
    try:
        return studio.top(planned_m, driven_m, pose)
    finally:
        studio.close()


def snapshots(
    world: World,
    config: SimConfig,
    planned_m: np.ndarray,
    trace: Trace,
    caption: Sequence[str] = (),
    *,
    replans: Sequence[tuple[float, float]] = (),
    replanned_paths: Sequence[np.ndarray] = (),
    scan_hits: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """``{"top": ..., "perspective": ...}`` RGB images of the robot where the run ended, each
    with its key below and ``caption`` (lines: whose run, how it ended) above.

    The world's moving and unknown bodies are shown where they were at the run's end (the
    trace's last time), each moving one with its trail over the whole run. ``replans``: where
    the robot replanned ((x, y) metres, grid frame; diamonds); ``replanned_paths``: each later
    plan's waypoints ((N, 2) metres; dashed); ``scan_hits``: the last LiDAR scan's returns
    ((M, 2) metres; dots, with faint rays from the robot, on the top view only). The defaults
    draw none of them: a static world's snapshots are the ones they always were."""
    marks = Marks.of(world, float(trace.t[-1]), 0.0, replans, replanned_paths, scan_hits)
    studio = SnapshotStudio(world, config)
    try:
        pose = final_pose(trace)
        top = studio.top(planned_m, trace.xy, pose, key=True, marks=marks)
        perspective = studio.perspective(planned_m, trace.xy, pose, key=True, marks=marks)
        return {"top": with_caption(top, caption), "perspective": with_caption(perspective, caption)}
    finally:
        studio.close()


def _first_passes(trace: Trace, points_m: np.ndarray) -> np.ndarray:
    """For each point in turn, the trace row where the robot came nearest to it, at or after the
    previous point's row (the first such row among equals): when a replan ``(x, y)``, or a
    later plan starting there, is shown in the video. A replan is made where the robot stands,
    so its row is the row of its time (the first, if the robot stood still there)."""
    rows = np.zeros(len(points_m), dtype=np.int64)
    after = 0
    for k, (x, y) in enumerate(np.asarray(points_m, dtype=float).reshape(-1, 2)):
        distance = np.hypot(trace.x[after:] - x, trace.y[after:] - y)
        after = rows[k] = after + int(np.argmin(distance))
    return rows


def encode_video(
    world: World,
    config: SimConfig,
    planned_m: np.ndarray,
    trace: Trace,
    on_frames: Callable[[int, int], None] | None = None,
    *,
    replans: Sequence[tuple[float, float]] = (),
    replanned_paths: Sequence[np.ndarray] = (),
    scan_hits_at: Callable[[float], np.ndarray | None] | None = None,
) -> bytes:
    """An MP4 of the run seen from above, ``video_fps`` frames per simulated second, as bytes;
    ``on_frames(done, total)`` is told after each frame (for progress).

    A frame shows the trace's row at or just after its time, and the world's moving and unknown
    bodies at that row's time, a moving one with its last ``VIDEO_TRAIL_S`` of trail. The
    ``replans`` and ``replanned_paths`` (as :func:`snapshots` takes them) are shown from the row
    where the robot was nearest each (:func:`_first_passes`: a replan's position, a later plan's
    first waypoint); ``scan_hits_at(t)`` gives the returns of the latest scan at or before the
    row's time ``t`` (None: none). The defaults draw none of them, as :func:`snapshots`.

    H.264 (yuv420p, the form browsers and GitHub play) through the ffmpeg binary that the
    imageio-ffmpeg wheel ships, single-threaded and bit-exact so the same run gives the same
    bytes. ffmpeg writes to a named file in a private temporary folder and the bytes are read
    back, so the caller writes the output file (atomically, and never over a device or a pipe)
    like every other output."""
    import imageio_ffmpeg

    frame_times = np.arange(0.0, float(trace.t[-1]) + 1e-9, 1.0 / config.video_fps)
    rows = np.minimum(np.searchsorted(trace.t, frame_times), len(trace) - 1)
    replans = np.asarray(replans, dtype=float).reshape(-1, 2)
    replanned_paths = [np.asarray(path, dtype=float).reshape(-1, 2) for path in replanned_paths]
    replan_rows = _first_passes(trace, replans)
    starts = iter(_first_passes(trace, np.array([path[0] for path in replanned_paths if len(path)])))
    path_from = [next(starts) if len(path) else len(trace) for path in replanned_paths]

    def marks_at(row: int) -> Marks | None:
        t = float(trace.t[row])
        return Marks.of(
            world,
            t,
            max(0.0, t - VIDEO_TRAIL_S),
            replans[replan_rows <= row],
            [path for path, first in zip(replanned_paths, path_from, strict=True) if first <= row],
            None if scan_hits_at is None else scan_hits_at(t),
        )

    studio = SnapshotStudio(world, config)
    writer = None
    try:
        with tempfile.TemporaryDirectory(prefix="iqlsim-video-") as folder:
            tmp = str(Path(folder) / "video.mp4")
            for done, row in enumerate(rows, start=1):
                frame = studio.top(
                    planned_m,
                    trace.xy[: row + 1],
                    (trace.x[row], trace.y[row], trace.yaw[row]),
                    config.video_px,
                    marks=marks_at(row),
                )
                # yuv420p needs even sides: pad the last row or column with its neighbour
                height, width = frame.shape[0] + frame.shape[0] % 2, frame.shape[1] + frame.shape[1] % 2
                frame = np.pad(
                    frame, ((0, height - frame.shape[0]), (0, width - frame.shape[1]), (0, 0)), mode="edge"
                )
                if writer is None:
                    writer = imageio_ffmpeg.write_frames(
                        tmp,
                        (width, height),
                        fps=float(config.video_fps),
                        codec="libx264",
                        pix_fmt_in="rgb24",
                        pix_fmt_out="yuv420p",
                        macro_block_size=1,
                        ffmpeg_log_level="error",
                        output_params=["-threads", "1", "-fflags", "+bitexact", "-flags:v", "+bitexact"],
                    )
                    writer.send(None)  # start ffmpeg
                writer.send(np.ascontiguousarray(frame, dtype=np.uint8))
                if on_frames is not None:
                    on_frames(done, len(rows))
            if writer is not None:
                writer.close()
                writer = None
            return Path(tmp).read_bytes()
    except (OSError, RuntimeError) as exc:
        raise OSError(f"ffmpeg cannot write the H.264 video: {exc}") from None
    finally:
        if writer is not None:
            writer.close()
        studio.close()


def _run_title(axis, title: str, caption: Sequence[str]) -> None:
    """The plot's title, then the run it shows (world, planner and seed, robot: the snapshot's
    caption lines), so that a plot read on its own says whose run it is."""
    axis.set_title("\n".join([title, *(figure_text(line) for line in caption)]), fontsize=9, loc="left")


def torque_figure(trace: Trace, config: SimConfig, caption: Sequence[str] = ()):
    """Wheel torques over time (matplotlib figure), with the motor limit (±) always drawn: how
    far below it the run stays is part of what the plot shows. ``caption``: the run's lines."""
    figure, axis = plt.subplots(figsize=(7.0, 3.2 + 0.16 * len(caption)))
    axis.step(trace.t, trace.torque_left, where="pre", label="left wheel", linewidth=1.0)
    axis.step(trace.t, trace.torque_right, where="pre", label="right wheel", linewidth=1.0)
    limit = config.motor_torque_limit_nm
    for sign in (1, -1):
        axis.axhline(
            sign * limit,
            color="grey",
            linestyle="--",
            linewidth=0.8,
            label=f"motor limit ±{limit:g} N m" if sign > 0 else None,
        )
    axis.set_ylim(-1.15 * limit, 1.15 * limit)
    axis.set_xlabel("time (s)")
    axis.set_ylabel("applied wheel torque (N m)")
    _run_title(axis, "Wheel torque, as applied by the physics", caption)
    axis.grid(alpha=0.3)
    axis.legend(loc="upper right", fontsize=8)
    figure.tight_layout()
    return figure


def clearance_figure(trace: Trace, config: SimConfig, caption: Sequence[str] = ()):
    """Clearance over time (matplotlib figure), with the near-obstacle margin and zero.
    ``caption``: the run's lines."""
    figure, axis = plt.subplots(figsize=(7.0, 3.2 + 0.16 * len(caption)))
    axis.plot(trace.t, trace.clearance, color="tab:green", linewidth=1.2, label="clearance")
    axis.axhline(
        config.near_obstacle_margin_m,
        color="tab:orange",
        linestyle="--",
        linewidth=0.9,
        label="near-obstacle margin",
    )
    axis.axhline(0.0, color="tab:red", linewidth=0.9, label="contact")
    axis.set_xlabel("time (s)")
    axis.set_ylabel("clearance (m)")
    _run_title(axis, "Distance from the robot to the nearest obstacle or wall", caption)
    axis.set_ylim(bottom=min(-0.02, float(np.min(trace.clearance)) - 0.02))
    axis.grid(alpha=0.3)
    axis.legend(loc="upper right", fontsize=8)
    figure.tight_layout()
    return figure


def driven_paths_figure(
    world: World, paths: dict[str, list[np.ndarray]], title: str, notes: dict[str, str] | None = None
):
    """Small multiples of driven paths (matplotlib figure): one panel per label (a planner),
    each with that label's runs drawn over the world in metres, translucent so that where
    many runs drove the same way the line is dark; start and goal marked; ``title`` above.

    ``paths`` maps a label to a list of (N, 2) driven paths in metres from the grid's corner;
    ``notes`` adds a few words to a label's panel title (how many of its runs converged).
    """
    from matplotlib.lines import Line2D

    labels = list(paths) or ["no driven path"]
    columns = 2 if len(labels) == 4 else min(len(labels), 3)  # four planners: two by two, no gaps
    rows = math.ceil(len(labels) / columns)
    c = world.cell_size_m
    span_x, span_y = world.width * c, world.height * c
    panel_in = 3.3
    figure, axes = plt.subplots(
        rows,
        columns,
        figsize=(panel_in * columns + 0.6, panel_in * span_y / span_x * rows + 1.3),
        squeeze=False,
        sharex=True,
        sharey=True,
        layout="constrained",
    )
    # The world beneath: free cells light, then the cell boundaries, then the obstacles dark
    # over them (row 0 of the arrays is y = 0: origin lower).
    free = np.broadcast_to(np.array(FREE_RGB) / 255.0, (*world.obstacles.shape, 3))
    obstacles = np.zeros((*world.obstacles.shape, 4))
    obstacles[world.obstacles] = [*(np.array(OBSTACLE_RGB) / 255.0), 1.0]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    start, goal = world.cell_centre_m(*world.start), world.cell_centre_m(*world.goal)
    for k, ax in enumerate(axes.flat):
        if k >= len(labels):
            ax.set_visible(False)
            continue
        label, runs = labels[k], paths.get(labels[k], [])
        for layer, z in ((free, 0), (obstacles, 1.5)):
            ax.imshow(layer, origin="lower", extent=(0, span_x, 0, span_y), interpolation="nearest", zorder=z)
        if max(world.width, world.height) <= 64:  # cell boundaries, where they are not a blur
            ax.set_xticks(np.arange(world.width + 1) * c, minor=True)
            ax.set_yticks(np.arange(world.height + 1) * c, minor=True)
            ax.grid(which="minor", color="#c8c8cc", linewidth=0.3)
            ax.set_axisbelow(True)  # the grid (z 0.5) between the floor (0) and the obstacles (1.5)
            ax.tick_params(which="minor", length=0)
        alpha = min(0.9, max(0.12, 2.5 / max(1, len(runs))))
        for run in runs:
            run = np.asarray(run, dtype=float).reshape(-1, 2)
            ax.plot(
                run[:, 0], run[:, 1], color=colours[k % len(colours)], linewidth=1.1, alpha=alpha, zorder=2
            )
        ax.plot(*start, "o", color=np.array(START_RGB) / 255, markersize=6, zorder=3)
        ax.plot(*goal, "o", mfc="none", mec=np.array(GOAL_RGB) / 255, mew=1.8, markersize=9, zorder=3)
        note = (notes or {}).get(label)
        counted = f"{label}: {len(runs)} run{'' if len(runs) == 1 else 's'}" + (f", {note}" if note else "")
        ax.set_title(counted, fontsize=10)
        ax.set_xlim(0, span_x)
        ax.set_ylim(0, span_y)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=8)
        if k % columns == 0:
            ax.set_ylabel("y (m)")
        if k >= len(labels) - columns:
            ax.set_xlabel("x (m)")
            ax.xaxis.set_tick_params(labelbottom=True)
    handles = [
        Line2D(
            [], [], color="grey", linewidth=1.1, label="driven path, one line per run (darker: more runs)"
        ),
        Line2D([], [], marker="o", linestyle="", color=np.array(START_RGB) / 255, label="start"),
        Line2D(
            [], [], marker="o", linestyle="", mfc="none", mec=np.array(GOAL_RGB) / 255, mew=1.8, label="goal"
        ),
        Line2D([], [], marker="s", linestyle="", color=np.array(OBSTACLE_RGB) / 255, label="obstacle"),
    ]
    figure.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=8, frameon=False)
    figure.suptitle(figure_text(title), fontsize=11)
    return figure
