"""The paper's own Table 1 (average of 30 runs), to print beside our figures.

Experiment 1 is the two-collateral-walls world, experiment 2 the mixed-obstacles world. The
paper's maps are not published, so ours are redrawn from its text: the figures are comparable
in kind, not cell for cell.
"""

from __future__ import annotations

#: world name -> algo -> metric -> value, as printed in the paper's Table 1.
PAPER_TABLE_1: dict[str, dict[str, dict[str, float]]] = {
    "two_walls": {
        "cql": {"episodes": 175.8, "turns_90": 1.6, "turns_45": 7.0, "length_cells": 16.2},
        "nnql": {"episodes": 155.0, "turns_90": 1.5, "turns_45": 6.1, "length_cells": 16.0},
        "sarsa": {"episodes": 165.4, "turns_90": 2.0, "turns_45": 6.4, "length_cells": 16.0},
        "iql": {"episodes": 141.1, "turns_90": 0.8, "turns_45": 8.0, "length_cells": 19.0},
    },
    "mixed_obstacles": {
        "cql": {"episodes": 264.1, "turns_90": 1.4, "turns_45": 6.6, "length_cells": 20.0},
        "nnql": {"episodes": 263.7, "turns_90": 1.4, "turns_45": 6.8, "length_cells": 20.0},
        "sarsa": {"episodes": 265.3, "turns_90": 1.1, "turns_45": 7.2, "length_cells": 20.0},
        "iql": {"episodes": 124.4, "turns_90": 0.4, "turns_45": 8.8, "length_cells": 21.9},
    },
}

#: The order in which the paper's Table 1 lists its planners (its baselines, then IQL): the
#: column order of every table here.
TABLE_1_ORDER: tuple[str, ...] = tuple(PAPER_TABLE_1["two_walls"])
