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
) -> np.ndarray:
    """Draw ``world`` as an RGB uint8 image of ``height * cell_px`` rows.

    ``path`` is a list of (x, y) cells drawn as a polyline through their centres with a dot
    on each; ``field`` is a scalar array [y, x] drawn as a heat map under the obstacles, with
    a colour bar added to the right of the grid, labelled ``field_label`` (what it is and its unit,
    a short line each); ``inflated`` [y, x] marks free cells that the
    robot's size closes (drawn light). Grid lines are skipped for cells smaller than
    ``MIN_GRID_PX`` pixels.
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
