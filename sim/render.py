"""Pictures of a run: off-screen TinyRenderer snapshots, the optional MP4, torque and clearance plots.

Rendering never touches the run's physics: it rebuilds the scene in a client of its own and
places the robot kinematically at poses from the trace, so a run with snapshots or video gives
the same trace as one without. Snapshots use pybullet's CPU TinyRenderer (no display, no GPU).
Paths are drawn over the renders with opencv at the pixels the camera matrices project them to.
"""

from __future__ import annotations

import math
import os
import pkgutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")  # headless: no display on this machine or in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pybullet  # noqa: E402

from iqlsim.sim.config import SimConfig  # noqa: E402
from iqlsim.sim.errors import SimError  # noqa: E402
from iqlsim.sim.quiet import silenced_c_output  # noqa: E402
from iqlsim.sim.robot import Robot  # noqa: E402
from iqlsim.sim.scene import build_scene, connect  # noqa: E402
from iqlsim.sim.trace import Trace  # noqa: E402
from iqlsim.worlds import World  # noqa: E402
from iqlsim.worlds.render import GOAL_RGB, PATH_RGB, START_RGB, cell_centre_px, render_world  # noqa: E402

DRIVEN_RGB = (220, 40, 40)
GRID_RGB = (170, 170, 165)
TOP_CAMERA_HEIGHT_M = 60.0
"""The top view looks from far up through a narrow lens: near-orthographic, so obstacle tops
and bases line up, without TinyRenderer's trouble with true orthographic matrices (blank)."""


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


def perspective_camera(client, config: SimConfig, pose: tuple[float, float, float], width_px: int) -> Camera:
    """Looking down at the robot from behind one shoulder (``camera_*`` settings)."""
    x, y, yaw = pose
    height_px = round(width_px * 3 / 4)
    view = client.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=[x, y, 0.05],
        distance=config.camera_distance_m,
        # pybullet's camera yaw 0 looks along +y; the robot's yaw 0 faces +x.
        yaw=math.degrees(yaw) - 90.0 + config.camera_yaw_offset_deg,
        pitch=config.camera_pitch_deg,
        roll=0.0,
        upAxisIndex=2,
    )
    near, far = 0.05, 40.0
    projection = client.computeProjectionMatrixFOV(55.0, width_px / height_px, near, far)
    return Camera(tuple(view), tuple(projection), width_px, height_px, near, far)


def _polyline(image, pixels: np.ndarray, visible: np.ndarray, colour, thickness: int) -> None:
    """Draw the segments whose two ends are both visible (opencv, anti-aliased)."""
    shift = 4  # sub-pixel precision for smooth lines
    fixed = np.round(pixels * (1 << shift)).astype(np.int64)
    for k in range(len(fixed) - 1):
        if visible[k] and visible[k + 1]:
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
    # quantisation, so the floor never hides a line drawn on it but a box or the robot does.
    nearer = camera.linear_depth_m(depth[rows[inside], cols[inside]]) + 0.03
    visible[inside] = camera.linear_depth_m(point_depth[inside]) <= nearer
    return visible


def _overlay(
    image, camera: Camera, depth: np.ndarray, world: World, planned_m: np.ndarray, driven_m: np.ndarray
):
    scale = max(1, camera.width_px // 320)

    def on_floor(points):
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.column_stack([points, np.full(len(points), 0.003)])

    for points, colour, thickness in ((planned_m, PATH_RGB, 2 * scale), (driven_m, DRIVEN_RGB, scale)):
        if len(points) < 2:
            continue
        pixels, point_depth = camera.project(on_floor(points))
        _polyline(image, pixels, _visible(camera, depth, pixels, point_depth), colour, thickness)
    for cell, colour in ((world.start, START_RGB), (world.goal, GOAL_RGB)):
        pixels, point_depth = camera.project(on_floor([world.cell_centre_m(*cell)]))
        if _visible(camera, depth, pixels, point_depth)[0]:
            centre = (int(round(pixels[0, 0])), int(round(pixels[0, 1])))
            cv2.circle(image, centre, 4 * scale, colour, -1, cv2.LINE_AA)


def _grid_lines(image, camera: Camera, world: World) -> None:
    """Cell boundaries on the floor, so the top view reads as the planner's grid."""
    c = world.cell_size_m
    lines = [((i * c, 0.0), (i * c, world.height * c)) for i in range(world.width + 1)]
    lines += [((0.0, j * c), (world.width * c, j * c)) for j in range(world.height + 1)]
    for start, end in lines:
        pts = np.column_stack(
            [np.linspace(start[0], end[0], 2), np.linspace(start[1], end[1], 2), [0.002, 0.002]]
        )
        pixels, _ = camera.project(pts)
        p, q = np.round(pixels).astype(int)
        cv2.line(image, (int(p[0]), int(p[1])), (int(q[0]), int(q[1])), GRID_RGB, 1, cv2.LINE_8)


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
    """A scene rebuilt for pictures, with the robot placed where a trace says it was."""

    def __init__(self, world: World, config: SimConfig):
        self.world = world
        self.config = config
        self.client = connect()
        self.renderer = choose_renderer(self.client, config.renderer)
        build_scene(self.client, world, config)
        start = world.cell_centre_m(*world.start)
        self.robot = Robot(self.client, config, start[0], start[1], 0.0)

    def top(self, planned_m, driven_m, pose, width_px: int | None = None) -> np.ndarray:
        self.robot.place(*pose)
        camera = top_camera(self.client, self.world, width_px or self.config.snapshot_px)
        image, depth = camera.render(self.client, self.renderer)
        _grid_lines(image, camera, self.world)
        _overlay(image, camera, depth, self.world, planned_m, driven_m)
        return image

    def perspective(self, planned_m, driven_m, pose, width_px: int | None = None) -> np.ndarray:
        self.robot.place(*pose)
        camera = perspective_camera(self.client, self.config, pose, width_px or self.config.snapshot_px)
        image, depth = camera.render(self.client, self.renderer)
        _overlay(image, camera, depth, self.world, planned_m, driven_m)
        return image

    def close(self) -> None:
        with silenced_c_output():  # the EGL plugin reports its OpenGL context going away
            self.client.disconnect()


def final_pose(trace: Trace) -> tuple[float, float, float]:
    return float(trace.x[-1]), float(trace.y[-1]), float(trace.yaw[-1])


def top_down_snapshot(world: World, config: SimConfig, planned_m, driven_m, pose) -> np.ndarray:
    """Top-down RGB image: scene, robot at ``pose``, planned path (blue), driven path (red)."""
    studio = SnapshotStudio(world, config)
    try:
        return studio.top(planned_m, driven_m, pose)
    finally:
        studio.close()


def snapshots(world: World, config: SimConfig, planned_m: np.ndarray, trace: Trace) -> dict[str, np.ndarray]:
    """``{"top": ..., "perspective": ...}`` RGB images of the robot where the run ended."""
    studio = SnapshotStudio(world, config)
    try:
        pose = final_pose(trace)
        return {
            "top": studio.top(planned_m, trace.xy, pose),
            "perspective": studio.perspective(planned_m, trace.xy, pose),
        }
    finally:
        studio.close()


def encode_video(world: World, config: SimConfig, planned_m: np.ndarray, trace: Trace) -> bytes:
    """An MP4 of the run seen from above, ``video_fps`` frames per simulated second, as bytes.

    H.264 (yuv420p, the form browsers and GitHub play) through the ffmpeg binary that the
    imageio-ffmpeg wheel ships, single-threaded and bit-exact so the same run gives the same
    bytes. ffmpeg writes to a named file in a private temporary folder and the bytes are read
    back, so the caller writes the output file (atomically, and never over a device or a pipe)
    like every other output."""
    import imageio_ffmpeg

    frame_times = np.arange(0.0, float(trace.t[-1]) + 1e-9, 1.0 / config.video_fps)
    rows = np.minimum(np.searchsorted(trace.t, frame_times), len(trace) - 1)
    studio = SnapshotStudio(world, config)
    writer = None
    try:
        with tempfile.TemporaryDirectory(prefix="iqlsim-video-") as folder:
            tmp = str(Path(folder) / "video.mp4")
            for row in rows:
                frame = studio.top(
                    planned_m,
                    trace.xy[: row + 1],
                    (trace.x[row], trace.y[row], trace.yaw[row]),
                    config.video_px,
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


def torque_figure(trace: Trace, config: SimConfig):
    """Wheel torques over time (matplotlib figure), with the motor limit when it is in view."""
    figure, axis = plt.subplots(figsize=(7.0, 3.2))
    axis.step(trace.t, trace.torque_left, where="pre", label="left wheel", linewidth=1.0)
    axis.step(trace.t, trace.torque_right, where="pre", label="right wheel", linewidth=1.0)
    peak = float(np.max(np.abs(np.concatenate([trace.torque_left, trace.torque_right]))))
    if peak > 0.5 * config.motor_torque_limit_nm:
        for sign in (1, -1):
            axis.axhline(sign * config.motor_torque_limit_nm, color="grey", linestyle="--", linewidth=0.8)
    axis.set_xlabel("time (s)")
    axis.set_ylabel("applied wheel torque (N m)")
    axis.set_title("Wheel torque, as applied by the physics")
    axis.grid(alpha=0.3)
    axis.legend(loc="upper right", fontsize=8)
    figure.tight_layout()
    return figure


def clearance_figure(trace: Trace, config: SimConfig):
    """Clearance over time (matplotlib figure), with the near-obstacle margin and zero."""
    figure, axis = plt.subplots(figsize=(7.0, 3.2))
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
    axis.set_title("Distance from the robot to the nearest obstacle or wall")
    axis.set_ylim(bottom=min(-0.02, float(np.min(trace.clearance)) - 0.02))
    axis.grid(alpha=0.3)
    axis.legend(loc="upper right", fontsize=8)
    figure.tight_layout()
    return figure


def driven_paths_image(world: World, paths: dict[str, list[np.ndarray]], cell_px: int = 28) -> np.ndarray:
    """The world's grid with every driven path drawn on it, one colour per label, with a legend.

    ``paths`` maps a label (a planner) to a list of (N, 2) driven paths in metres.
    """
    image = render_world(world, cell_px=cell_px)
    colours = [tuple(int(255 * v) for v in plt.get_cmap("tab10")(k)[:3]) for k in range(10)]
    height_px = world.height * cell_px

    def to_pixels(points):
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.column_stack(
            [
                points[:, 0] / world.cell_size_m * cell_px,
                height_px - points[:, 1] / world.cell_size_m * cell_px,
            ]
        )

    legend = np.full((28 * max(1, len(paths)) + 8, image.shape[1], 3), 255, dtype=np.uint8)
    for k, (label, runs) in enumerate(paths.items()):
        colour = colours[k % len(colours)]
        for run in runs:
            pixels = to_pixels(run)
            _polyline(image, pixels, np.ones(len(pixels), dtype=bool), colour, 1)
        y = 22 + 28 * k
        cv2.line(legend, (10, y - 5), (40, y - 5), colour, 3, cv2.LINE_AA)
        cv2.putText(
            legend,
            f"{label} ({len(runs)} run{'' if len(runs) == 1 else 's'})",
            (50, y),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (20, 20, 20),
            1,
            cv2.LINE_AA,
        )
    # Start and goal on top of the paths, so they stay visible.
    for cell, colour in ((world.start, START_RGB), (world.goal, GOAL_RGB)):
        cv2.circle(image, cell_centre_px(world, *cell, cell_px), cell_px // 4, colour, -1, cv2.LINE_AA)
    return np.concatenate([image, legend], axis=0)
