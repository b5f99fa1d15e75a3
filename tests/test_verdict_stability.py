"""No verdict of the committed reports depends on the bootstrap's own seed.

``tests/fixtures/results/verdicts_two_walls.json`` is a slice of ``docs/results/results.json``
(every run on two_walls: both protocols, both state models, every learner and reference, the
physics of all four robots; the per-episode curves and driven paths left out), made by
``python scripts/results_slice.py docs/results/results.json --world two_walls --out ...``. The
claim machinery is run on it with the report's bootstrap seed and with five others: every
grid and physical verdict must come out the same (the resampling near the threshold,
``iqlsim.stats.judge_family``, is what makes them so).
"""

import json
from pathlib import Path

import pytest

from iqlsim.claims import claim_blocks
from iqlsim.physics import _groups, for_robot, physics_claims, robots_of
from iqlsim.records import protocol_of
from iqlsim.stats import BOOTSTRAP_SEED

SLICE = Path(__file__).parent / "fixtures" / "results" / "verdicts_two_walls.json"
SEEDS = (1, 2, 3, 4, 5)
ALGOS = ["cql", "nnql", "sarsa", "iql"]


@pytest.fixture(scope="module")
def runs():
    return json.loads(SLICE.read_text())["runs"]


def grid_words(runs, seed):
    return {
        (key, claim, baseline): test.word
        for key, block in claim_blocks(runs, ALGOS, seed=seed).items()
        for (claim, baseline), test in block.tests.items()
    }


def physics_words(runs, seed):
    words = {}
    for robot in robots_of(runs):
        mine = for_robot(runs, robot["name"])
        for protocol in dict.fromkeys(protocol_of(r) for r in runs):
            groups = _groups([r for r in mine if protocol_of(r) == protocol])
            for place, by_algo in groups.items():
                for key, verdict in physics_claims(by_algo, seed=seed).items():
                    words[(robot["name"], protocol, place, key)] = verdict.word
    return words


def test_the_slice_covers_both_protocols_states_and_every_robot(runs):
    assert {protocol_of(r) for r in runs} == {"anneal", "paper"}
    assert {r["state"] for r in runs} == {"cell", "cell_heading"}
    assert len(robots_of(runs)) == 4


@pytest.mark.parametrize("seed", SEEDS)
def test_no_grid_verdict_changes_with_the_bootstrap_seed(runs, seed):
    reference = grid_words(runs, BOOTSTRAP_SEED)
    assert len(reference) == 8 * 3 * 4  # claims x baselines x blocks
    assert grid_words(runs, seed) == reference


@pytest.mark.parametrize("seed", SEEDS)
def test_no_physical_verdict_changes_with_the_bootstrap_seed(runs, seed):
    reference = physics_words(runs, BOOTSTRAP_SEED)
    assert len(reference) > 50
    assert physics_words(runs, seed) == reference
