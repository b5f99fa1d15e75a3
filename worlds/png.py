"""Plain pictures of maps (PNG, or any image opencv reads): dark pixels are obstacles.

The image's top row is north. Without ``resolution_m`` one pixel is one cell; with it, pixels
are resampled to ``cell_size_m`` cells as ROS maps are (a cell is occupied if any pixel in
it is). Start and goal are given as pixels, (column, row from the top), as image editors show
them.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from iqlsim.worlds.cspace import RobotSize
from iqlsim.worlds.inputs import InputError, read_image
from iqlsim.worlds.occupancy import build_world, check_size, crop_to_free, resample_any, robot_cell_size
from iqlsim.worlds.world import DEFAULT_CELL_SIZE_M, World, WorldError, safe_name

DARK_BELOW = 0.5
"""A pixel whose brightness (0 black .. 1 white) is below this is an obstacle."""


def read_png_obstacles(path: str | Path, dark_below: float = DARK_BELOW) -> np.ndarray:
    """Obstacle pixels bool [y, x] with y = 0 the bottom row; transparent pixels are obstacles."""
    try:
        pixels = read_image(path)
    except InputError as exc:
        raise WorldError.single(exc.path, exc.line, exc.col, exc.message, exc.fix) from None
    full = float(np.iinfo(pixels.dtype).max) if np.issubdtype(pixels.dtype, np.integer) else 1.0
    opaque = np.ones(pixels.shape[:2], dtype=bool)
    if pixels.ndim == 3:
        if pixels.shape[2] == 4:
            # Transparent means "nothing drawn here": unknown, so not somewhere to drive.
            opaque = pixels[..., 3] >= full / 2
            pixels = pixels[..., :3]
        brightness = pixels.astype(np.float64).mean(axis=2) / full
    else:
        brightness = pixels.astype(np.float64) / full
    return np.flipud((brightness < dark_below) | ~opaque)


def pixel_to_cell(x_px: int, y_px: int, resolution_m: float, cell_size_m: float) -> tuple[int, int]:
    """The cell (x, y up) holding the centre of pixel (x_px, y_px), both counted from the bottom-left."""
    return (
        math.floor((x_px + 0.5) * resolution_m / cell_size_m),
        math.floor((y_px + 0.5) * resolution_m / cell_size_m),
    )


def import_png(
    path: str | Path,
    resolution_m: float | None = None,
    cell_size_m: float | None = None,
    start: tuple[int, int] | None = None,
    goal: tuple[int, int] | None = None,
    name: str | None = None,
    crop: bool = False,
    robot: RobotSize | None = None,
    made_for_robot: bool = True,
) -> tuple[World, list[str]]:
    """A world from an image; without sizes one pixel is one cell of the default size.

    ``crop`` cuts the image to the box around its free pixels first (start and goal are still
    pixels of the whole image). With a ``robot`` the world is ``made_for_robot`` and no ``cell_size_m``, the cell size is the
    one :func:`worlds.occupancy.robot_cell_size` picks, and picked endpoints are cells it fits.
    """
    path = str(path)
    full = read_png_obstacles(path)
    occupied, (crop_x, crop_y) = crop_to_free(full) if crop else (full, (0, 0))
    resolution_given = resolution_m is not None
    if resolution_m is None:
        resolution_m = cell_size_m if cell_size_m is not None else DEFAULT_CELL_SIZE_M
    cell = resolution_m if cell_size_m is None else cell_size_m
    height_px, width_px = full.shape
    given, pixels = {}, {}
    for key, point in (("start", start), ("goal", goal)):
        if point is not None:
            if not (0 <= point[0] < width_px and 0 <= point[1] < height_px):
                raise WorldError.single(
                    path,
                    None,
                    None,
                    f"--{key} {point[0]},{point[1]} is off the {width_px}x{height_px} image",
                    "give (column, row from the top) of a pixel in the image",
                )
            given[key] = f"--{key} {point[0]},{point[1]} (pixel column, row)"
            # (column, row from the top) of the whole image to (x, y up) from the crop's corner.
            pixels[key] = (point[0] - crop_x, height_px - 1 - point[1] - crop_y)
    notes = []
    if robot is not None and made_for_robot and cell_size_m is None:
        cell, why = robot_cell_size(
            path,
            occupied,
            resolution_m,
            robot,
            lambda size: {key: pixel_to_cell(x, y, resolution_m, size) for key, (x, y) in pixels.items()},
        )
        notes.append(why)
    check_size(path, occupied, resolution_m, cell, cropped=crop, resolution_option=not resolution_given)
    obstacles = resample_any(occupied, resolution_m, cell)
    cells = {key: pixel_to_cell(x, y, resolution_m, cell) for key, (x, y) in pixels.items()}
    resampled = "" if cell == resolution_m else f", resampled to {cell:g} m cells"
    world, picked = build_world(
        path,
        obstacles,
        cells.get("start"),
        cells.get("goal"),
        given,
        robot=robot,
        robot_strict=made_for_robot,
        name=name or safe_name(Path(path).stem),
        description=f"image {Path(path).name}: {width_px}x{height_px} px at {resolution_m:g} m{resampled}",
        cell_size_m=float(cell),
        metadata={
            "source": path,
            "format": "png",
            "map_resolution_m": float(resolution_m),
            "origin": [crop_x * resolution_m, crop_y * resolution_m, 0.0],
            **({"imported_for": robot.name} if robot is not None and made_for_robot else {}),
        },
    )
    return world, notes + picked


def export_png(world: World, stem: str | None = None) -> dict[str, bytes]:
    """``{stem}.png``: one pixel a cell, obstacles black (0), free white (255), north on top."""
    pixels = np.where(np.flipud(world.obstacles), 0, 255).astype(np.uint8)
    ok, encoded = cv2.imencode(".png", pixels)
    if not ok:
        raise OSError("opencv could not encode the map as PNG")
    return {f"{stem or world.name}.png": encoded.tobytes()}
