"""The one picture of a world that every command draws: cells, obstacles, start, goal, path, field.

Pixels are deterministic for a given input (opencv drawing only, no fonts beyond Hershey, no
randomness), so ``plan.png`` files can be compared byte for byte between runs. North
(``y = H - 1``) is at the top of the image, as in the world file's grid.
"""

from __future__ import annotations

import cv2
import numpy as np

from iqlsim.worlds.world import World

# Colours are RGB; opencv draws into the same array, it does not care about channel order.
FREE_RGB = (250, 250, 250)
OBSTACLE_RGB = (45, 45, 52)
INFLATED_RGB = (200, 200, 214)
"""Cells the robot's size closes (the configuration space, worlds/cspace.py): free, but not for it."""
GRID_RGB = (205, 205, 210)
START_RGB = (30, 160, 70)
GOAL_RGB = (215, 40, 40)
PATH_RGB = (30, 90, 220)
OUTLINE_RGB = (255, 255, 255)
TEXT_RGB = (20, 20, 20)
MOVING_RGB = (235, 130, 25)
"""A moving obstacle (worlds/dynamics.py), drawn where it is at t = 0, and its path."""
UNKNOWN_RGB = (150, 60, 175)
"""An obstacle the planner's map does not show: filled if there from t = 0, crossed if it appears later."""
MIN_GRID_PX = 10
"""Below this many pixels a cell, grid lines would hide the cells, so they are left out."""
MIN_MARKER_RADIUS_PX = 5
"""Start and goal markers stay this big on large maps, even if they cover neighbouring cells."""
FIELD_PERCENTILES = (1.0, 99.0)
"""The heat map's colour range: a potential field peaks sharply at the goal, and a scale set
by that one cell would paint the rest of a large map in a single colour."""


def fit_cell_px(world: World, max_side_px: int = 1536, largest: int = 24) -> int:
    """Pixels a cell so the image's longer side stays near ``max_side_px`` (2 to ``largest``).

    A 192-cell imported map at the default 24 px would be a 4608 px square; callers drawing
    arbitrary worlds pass ``cell_px=fit_cell_px(world)`` instead.
    """
    return max(2, min(largest, max_side_px // max(world.width, world.height)))


def cell_centre_px(world: World, x: int, y: int, cell_px: int) -> tuple[int, int]:
    """Pixel (column, row) of the centre of cell (x, y); image rows grow downwards (south)."""
    return (x * cell_px + cell_px // 2, (world.height - 1 - y) * cell_px + cell_px // 2)


def _field_colours(world: World, field: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Per-cell RGB of the field [y, x] on a viridis scale, with the range it spans.

    The scale spans the finite values on free cells only (obstacle cells are painted over and
    a potential field is often infinite or extreme there), clipped to ``FIELD_PERCENTILES``.
    """
    values = np.asarray(field, dtype=float)
    if values.shape != world.obstacles.shape:
        raise ValueError(f"field has shape {values.shape}, the world is {world.obstacles.shape} [y, x]")
    usable = np.isfinite(values) & ~world.obstacles
    if not usable.any():
        usable = np.isfinite(values)
    if usable.any():
        low, high = (float(v) for v in np.percentile(values[usable], FIELD_PERCENTILES))
    else:
        low, high = 0.0, 1.0
    span = high - low if high > low else 1.0
    scaled = np.clip((np.nan_to_num(values, nan=low, posinf=high, neginf=low) - low) / span, 0.0, 1.0)
    levels = np.round(scaled * 255).astype(np.uint8)
    bgr = cv2.applyColorMap(levels, cv2.COLORMAP_VIRIDIS)
    return bgr[..., ::-1], low, high


def _colour_bar(
    height_px: int, cell_px: int, low: float, high: float, label: tuple[str, ...] = ()
) -> np.ndarray:
    """A vertical viridis bar, high at the top, with the two end values written beside it and
    ``label`` (what the colour is, and its unit: a line each) half way down."""
    bar_px = max(8, min(cell_px, 24))
    text_px = 64
    panel = np.full((height_px, bar_px + text_px + 12, 3), FREE_RGB, dtype=np.uint8)
    ramp = np.linspace(255, 0, height_px).round().astype(np.uint8).reshape(-1, 1)
    colours = cv2.applyColorMap(ramp, cv2.COLORMAP_VIRIDIS)[..., ::-1]
    panel[:, 6 : 6 + bar_px] = colours.reshape(height_px, 1, 3)
    if height_px >= 40:
        font, scale = cv2.FONT_HERSHEY_SIMPLEX, 0.35
        x_text = 6 + bar_px + 4
        cv2.putText(panel, f"{high:.3g}", (x_text, 12), font, scale, TEXT_RGB, 1, cv2.LINE_AA)
        cv2.putText(panel, f"{low:.3g}", (x_text, height_px - 4), font, scale, TEXT_RGB, 1, cv2.LINE_AA)
        top = height_px // 2 - 7 * len(label)
        for k, line in enumerate(label):
            cv2.putText(panel, line[:12], (x_text, top + 14 * k), font, scale, TEXT_RGB, 1, cv2.LINE_AA)
    return panel


def render_world(
    world: World,
    cell_px: int = 24,
    path: list[tuple[int, int]] | None = None,
    field: np.ndarray | None = None,
    grid_lines: bool = True,
    inflated: np.ndarray | None = None,
    field_label: tuple[str, ...] = (),
    dynamics: bool = True,
) -> np.ndarray:
    """Draw ``world`` as an RGB uint8 image of ``height * cell_px`` rows.

    ``path`` is a list of (x, y) cells drawn as a polyline through their centres with a dot
    on each; ``field`` is a scalar array [y, x] drawn as a heat map under the obstacles, with
    a colour bar added to the right of the grid, labelled ``field_label`` (what it is and its unit,
    a short line each); ``inflated`` [y, x] marks free cells that the
    robot's size closes (drawn light). Grid lines are skipped for cells smaller than
    ``MIN_GRID_PX`` pixels. ``dynamics``: draw the world's moving obstacles (orange: each
    path, with an arrow the way it sets off, and the body where it is at t = 0) and the ones
    unknown to the planner (purple: filled if there from the start, crossed if they appear later).
    """
    if cell_px < 1:
        raise ValueError(f"cell_px must be at least 1, got {cell_px}")
    height, width = world.obstacles.shape
    # Image row r shows world row y = H - 1 - r: flip once here, then paint cells as blocks.
    cells = np.empty((height, width, 3), dtype=np.uint8)
    cells[:] = FREE_RGB
    low = high = 0.0
    if field is not None:
        field_rgb, low, high = _field_colours(world, field)
        cells[:] = field_rgb
    if inflated is not None:
        cells[inflated] = INFLATED_RGB
    cells[world.obstacles] = OBSTACLE_RGB
    image = np.ascontiguousarray(np.repeat(np.repeat(cells[::-1], cell_px, axis=0), cell_px, axis=1))

    if grid_lines and cell_px >= MIN_GRID_PX:
        image[::cell_px, :] = GRID_RGB
        image[:, ::cell_px] = GRID_RGB
        image[-1, :] = GRID_RGB
        image[:, -1] = GRID_RGB

    if dynamics and not world.dynamics.empty:
        _draw_dynamics(image, world, cell_px)

    if path:
        points = np.array([cell_centre_px(world, x, y, cell_px) for x, y in path], dtype=np.int32)
        thickness = max(1, cell_px // 8)
        if len(points) > 1:
            cv2.polylines(image, [points.reshape(-1, 1, 2)], False, PATH_RGB, thickness, cv2.LINE_AA)
        dot = max(1, cell_px // 7)
        for point in points:
            cv2.circle(image, (int(point[0]), int(point[1])), dot, PATH_RGB, -1, cv2.LINE_AA)

    radius = max(MIN_MARKER_RADIUS_PX, int(cell_px * 0.36))
    sx, sy = cell_centre_px(world, *world.start, cell_px)
    cv2.circle(image, (sx, sy), radius, START_RGB, -1, cv2.LINE_AA)
    gx, gy = cell_centre_px(world, *world.goal, cell_px)
    # The goal is a square, so start and goal differ in shape as well as colour.
    cv2.rectangle(image, (gx - radius, gy - radius), (gx + radius, gy + radius), GOAL_RGB, -1)
    cv2.circle(image, (sx, sy), radius, OUTLINE_RGB, 1, cv2.LINE_AA)
    cv2.rectangle(image, (gx - radius, gy - radius), (gx + radius, gy + radius), OUTLINE_RGB, 1)
    if cell_px >= 16:
        font, scale = cv2.FONT_HERSHEY_SIMPLEX, cell_px / 48
        for label, (cx, cy) in (("S", (sx, sy)), ("G", (gx, gy))):
            (text_w, text_h), _ = cv2.getTextSize(label, font, scale, 1)
            origin = (cx - text_w // 2, cy + text_h // 2)
            cv2.putText(image, label, origin, font, scale, OUTLINE_RGB, 1, cv2.LINE_AA)

    if field is not None:
        bar = _colour_bar(image.shape[0], cell_px, low, high, field_label)
        image = np.concatenate([image, bar], axis=1)
    return image


SUBPIXEL_BITS = 4
"""opencv draws at 1/16 px (its ``shift``): a body's outline falls where its metres put it."""


def _px(world: World, points_m: np.ndarray, cell_px: int) -> np.ndarray:
    """Metres from the grid's corner [N, 2] to opencv's fixed-point pixel positions [N, 1, 2]."""
    scale = cell_px / world.cell_size_m * (1 << SUBPIXEL_BITS)
    points_m = np.asarray(points_m, dtype=float).reshape(-1, 2)
    columns = points_m[:, 0] * scale
    rows = (world.height * world.cell_size_m - points_m[:, 1]) * scale
    return np.round(np.column_stack([columns, rows])).astype(np.int32).reshape(-1, 1, 2)


def _draw_dynamics(image: np.ndarray, world: World, cell_px: int) -> None:
    """Every moving obstacle's path first, then every body, so that no path hides a body."""
    thickness = max(1, cell_px // 12)
    bodies = world.dynamics.bodies
    for body in bodies:
        if body.kind != "moving":
            continue
        legs = body.legs()
        line = _px(world, np.array([legs[0][0]] + [b for _, b in legs]), cell_px)
        cv2.polylines(image, [line], False, MOVING_RGB, thickness, cv2.LINE_AA, SUBPIXEL_BITS)
        (ax, ay), (bx, by) = legs[0]
        reach = min(1.0, 1.5 * world.cell_size_m / float(np.hypot(bx - ax, by - ay)))
        tail, head = _px(
            world, np.array([[ax, ay], [ax + reach * (bx - ax), ay + reach * (by - ay)]]), cell_px
        )
        tip = 0.4
        cv2.arrowedLine(
            image, tuple(tail[0]), tuple(head[0]), MOVING_RGB, thickness + 1, cv2.LINE_AA, SUBPIXEL_BITS, tip
        )
    for body in bodies:
        outline = _px(world, body.footprint_at(0.0).polygon(), cell_px)
        if body.kind == "moving":
            cv2.fillPoly(image, [outline], MOVING_RGB, cv2.LINE_AA, SUBPIXEL_BITS)
            cv2.polylines(image, [outline], True, OUTLINE_RGB, 1, cv2.LINE_AA, SUBPIXEL_BITS)
            continue
        if body.present_at(0.0):
            cv2.fillPoly(image, [outline], UNKNOWN_RGB, cv2.LINE_AA, SUBPIXEL_BITS)
        else:  # appears later: its outline, crossed
            quarter = max(1, len(outline) // 4)
            corners = outline[::quarter][:4]
            for a, b in ((0, 2), (1, 3)):
                start, end = tuple(corners[a, 0]), tuple(corners[b, 0])
                cv2.line(image, start, end, UNKNOWN_RGB, thickness, cv2.LINE_AA, SUBPIXEL_BITS)
        cv2.polylines(image, [outline], True, UNKNOWN_RGB, thickness, cv2.LINE_AA, SUBPIXEL_BITS)
