"""RGBA maps in trinary mode read as nav2's map_io reads them: alpha averaged in with the colour.

nav2_map_server/src/map_io.cpp (loadMapFromFile, branch humble; ROS 1 map_server did the same):
"average in alpha with color channels in Trinary mode", opaque counting as white, then
``p = 1 - shade`` (``shade`` with ``negate: 1``), ``p > occupied_thresh`` occupied (100),
``p < free_thresh`` free (0), else unknown (-1). The planner has no unknown: only 0 is free.
"""

from __future__ import annotations

import cv2
import numpy as np

from iqlsim.worlds.ros import occupied_pixels, read_ros_map

# (R, G, B, A), negate, the value nav2 (humble) gives, the value with alpha dropped, for reference.
# Thresholds 0.65 and 0.196 (map_server's defaults).
TABLE = [
    ((255, 255, 255, 255), 0, 0, 0),  # opaque white: shade 1, p 0
    ((255, 255, 255, 0), 0, -1, 0),  # transparent white: shade 0.75, p 0.25 -> unknown
    ((255, 255, 255, 128), 0, 0, 0),  # half-transparent white: p 0.125 -> free
    ((200, 200, 200, 255), 0, 0, -1),  # light grey, opaque: p 0.162 (alpha dropped: 0.216, unknown)
    ((230, 230, 230, 100), 0, -1, 0),  # light grey, mostly transparent: p 0.225 -> unknown
    ((0, 0, 0, 255), 0, 100, 100),  # opaque black: p 0.75 -> occupied
    ((0, 0, 0, 255), 1, -1, 0),  # opaque black, negate: p = shade = 0.25 -> unknown
    ((0, 0, 0, 0), 0, 100, 100),  # transparent black: p 1
]


def _nav2_free(value: int) -> bool:
    return value == 0


def test_trinary_rgba_pixels_classify_as_nav2_map_io_does():
    for rgba, negate, nav2, _alpha_dropped in TABLE:
        pixel = np.array([[rgba[2::-1] + rgba[3:]]], dtype=np.uint8)  # opencv's BGRA order
        occupied = occupied_pixels(pixel, "trinary", bool(negate), 0.65, 0.196)
        assert bool(occupied[0, 0]) == (not _nav2_free(nav2)), (rgba, negate, nav2)


def test_the_table_tells_the_two_rules_apart():
    # The table is a test of the alpha rule only if dropping alpha would classify some rows
    # differently (free vs not free is all the planner sees).
    differ = [row for row in TABLE if _nav2_free(row[2]) != _nav2_free(row[3])]
    assert len(differ) >= 4


def test_scale_mode_still_reads_a_transparent_pixel_as_unknown():
    pixels = np.array([[[255, 255, 255, 255], [255, 255, 255, 254]]], dtype=np.uint8)
    assert occupied_pixels(pixels, "scale", False, 0.65, 0.196).tolist() == [[False, True]]


def test_an_rgba_png_map_reads_with_alpha_averaged(tmp_path):
    # The table's rows with negate 0, left to right, as a one-row RGBA PNG map.
    rows = [row for row in TABLE if row[1] == 0]
    image = np.array([[row[0][2::-1] + row[0][3:] for row in rows]], dtype=np.uint8)
    assert cv2.imwrite(str(tmp_path / "map.png"), image)
    (tmp_path / "map.yaml").write_text(
        "image: map.png\nresolution: 1.0\norigin: [0, 0, 0]\nmode: trinary\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n"
    )
    free = (~read_ros_map(tmp_path / "map.yaml").occupied[0]).tolist()
    assert free == [_nav2_free(row[2]) for row in rows]
