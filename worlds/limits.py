"""The sizes a world may have, declared once and importable without numpy (``iqlsim --help``
reads them to build its options; :mod:`worlds.world` checks files against them)."""

DEFAULT_CELL_SIZE_M = 0.5
MAX_SIDE_CELLS = 256
"""Largest grid side accepted: the tabular planners hold (cell x heading x action) tables."""
CELL_SIZE_RANGE_M = (0.001, 1000.0)
"""Smallest and largest cell a world may have: a millimetre to a kilometre."""
