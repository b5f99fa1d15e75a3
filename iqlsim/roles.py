"""Which learner the paper proposes, which are its baselines, and the order the reports list
them in: the roles read from the learner table (:attr:`planner.algorithms.Algorithm.role`), the
order from the paper's Table 1 (:data:`iqlsim.paper.TABLE_1_ORDER`). The ablation's variants
(role ``variant``) are neither: the claims never test them.
"""

from __future__ import annotations

from collections.abc import Sequence

from iqlsim.paper import TABLE_1_ORDER
from iqlsim.planner.algorithms import LEARNERS, algo_label, get_algorithm


def _paper_order(name: str) -> int:
    return TABLE_1_ORDER.index(name) if name in TABLE_1_ORDER else len(TABLE_1_ORDER)


#: The paper's learners (its baselines and its proposal) in its Table 1's order.
TABLE_ORDER: tuple[str, ...] = tuple(
    sorted((a for a in LEARNERS if get_algorithm(a).role != "variant"), key=_paper_order)
)
#: The learners the paper compares IQL with, in its Table 1's order.
BASELINES: tuple[str, ...] = tuple(a for a in TABLE_ORDER if get_algorithm(a).role == "baseline")
#: The baselines as a sentence names them: "CQL, NNQL or SARSA".
BASELINES_TEXT = ", ".join(algo_label(b) for b in BASELINES[:-1]) + " or " + algo_label(BASELINES[-1])


def ordered(algos: Sequence[str]) -> list[str]:
    """The paper's column order first, then the rest as given."""
    return [a for a in TABLE_ORDER if a in algos] + [a for a in algos if a not in TABLE_ORDER]
