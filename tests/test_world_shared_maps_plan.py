"""Issue 4: the maps from other tools import, validate *and plan*: the exact references find a
path on every one, and the learners converge on the small ones (see the README for the large)."""

from __future__ import annotations

from pathlib import Path

import pytest

from iqlsim.cli import main
from planner.config import PlannerConfig
from planner.plan import PlanRequest, plan_many
from planner.protocols import protocol_config
from worlds import load_world

MAPS = Path(__file__).parent / "fixtures" / "maps"
CELL_SIZE = {"tb3_sandbox": 0.1, "map_circular": 0.1, "depot": 0.15}
SHARED = sorted((MAPS / "ros").glob("*.yaml")) + sorted((MAPS / "movingai").glob("*.map"))
SMALL = {"TenByTen", "testmap", "empty-16-16", "random-20-20-80"}


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    out = tmp_path_factory.mktemp("imported")
    worlds = {}
    for source in SHARED:
        extra = ["--cell-size", str(CELL_SIZE[source.stem])] if source.stem in CELL_SIZE else []
        target = out / f"{source.stem}.yaml"
        assert main(["world", "import", str(source), *extra, "--out", str(target)]) == 0
        assert main(["world", "validate", str(target)]) == 0
        worlds[source.stem] = load_world(target)
    return worlds


def test_the_references_plan_on_every_shared_map(imported):
    config = PlannerConfig()
    requests = [
        PlanRequest(w, algo, 0, config) for w in imported.values() for algo in ("shortest", "optimal")
    ]
    for request, result in zip(requests, plan_many(requests)):
        assert result.waypoints[0] == request.world.start, request.world.name
        assert result.waypoints[-1] == request.world.goal, request.world.name
        assert result.metrics["length_cells"] > 0


@pytest.mark.parametrize(
    ("algo", "protocol"),
    # SARSA and IQL never settle under the default protocol (docs/planner.md): the paper's.
    [("cql", "settled"), ("nnql", "settled"), ("sarsa", "paper"), ("iql", "paper")],
)
def test_every_learner_converges_on_the_small_shared_maps(imported, algo, protocol):
    config = protocol_config(protocol)
    requests = [PlanRequest(imported[name], algo, 0, config) for name in sorted(SMALL)]
    for request, result in zip(requests, plan_many(requests)):
        assert result.converged, request.world.name
        assert result.waypoints[-1] == request.world.goal
