"""The sizes a world may have, declared once and importable without numpy (``iqlsim --help``
reads them to build its options; :mod:`worlds.world` checks files against them)."""

import math

from iqlsim.core.bounds import Bound

DEFAULT_CELL_SIZE_M = 0.5
MAX_SIDE_CELLS = 256
"""Largest grid side accepted: the tabular planners hold (cell x heading x action) tables."""
CELL_SIZE_RANGE_M = (0.001, 1000.0)
"""Smallest and largest cell a world may have: a millimetre to a kilometre."""

# The moving and unknown obstacles' numbers (worlds/dynamics.py: the world file's reader, its
# JSON Schema and ``world new --walkers`` all check against these).
OBSTACLE_SPEED = Bound(
    0.0, 5.0, "a running person; faster bodies no ground robot here can avoid", low_open=True
)
OBSTACLE_SIZE = Bound(0.01, 50.0, "a centimetre to a hall's width")
OBSTACLE_HEIGHT = Bound(0.01, 10.0, "a centimetre to a high shelf")
OBSTACLE_TIME = Bound(0.0, 3600.0, "an hour of sim time; no run here is longer")
OBSTACLE_YAW = Bound(-math.pi, math.pi, "radians, a full turn")
WALKER_COUNT = Bound(1, 100, "walkers in one group; each is a body the simulator steps", whole=True)
WALKER_STEPS = Bound(1, 500, "cell-to-cell moves of a walker's walk", whole=True)
WALKER_SEED = Bound(0, 2**63 - 1, "numpy's seed range used everywhere here", whole=True)
MAX_PATH_POINTS = 1000
"""Points a path may have (a path of a whole 256-cell side, cell by cell, has 256)."""
MAX_ENTRIES = 100
"""Entries a ``moving:``, ``walkers:`` or ``unknown:`` list may have."""
MAX_BODIES = 200
"""Obstacles a world may have in all, walkers expanded: each is a body the simulator steps."""
