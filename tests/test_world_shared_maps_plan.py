"""Issues 4 and 8: the maps from other tools import, validate *and plan*: the exact references
find a path on every one, and every learner plans on every one within the budget the map
gives it (docs/results/maps/report.md has the full measurements)."""

from __future__ import annotations

from pathlib import Path

import pytest

from iqlsim.cli import main
from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.plan import PlanRequest, plan_many
from iqlsim.planner.protocols import protocol_config
from iqlsim.worlds import load_world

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


#: Measured in docs/results/maps/report.md: where a learner does not converge and why. Maze:
#: uniform exploration from the start seldom reaches the path's far states, so the re-test
#: guard of the settled rule is not met within the budget (exploring starts fix it, below).
SETTLED_NEEDS_EXPLORING_STARTS = {"maze-32-32-2"}


@pytest.mark.parametrize("algo", ["cql", "nnql"])
def test_cql_and_nnql_converge_on_every_shared_map_under_the_settled_protocol(imported, algo):
    requests = [
        PlanRequest(
            world,
            algo,
            0,
            protocol_config(
                "settled", exploring_starts=1.0 if name in SETTLED_NEEDS_EXPLORING_STARTS else 0.0
            ),
        )
        for name, world in sorted(imported.items())
    ]
    for request, result in zip(requests, plan_many(requests, jobs=2)):
        name = request.world.name
        assert result.converged, name
        assert result.regret["optimal"], name  # converged to the exact optimum of its own problem
        assert result.config["max_steps"] == max(1000, 8 * result.budget["free_cells"])


def test_the_maze_defeats_uniform_exploration_from_the_start(imported):
    maze = imported["maze-32-32-2"]
    result = plan_many([PlanRequest(maze, "cql", 0, protocol_config("settled", max_episodes=2000))])[0]
    assert not result.converged
    cut = sum(steps == result.config["max_steps"] for steps in result.steps_per_episode)
    assert cut > 0.95 * len(result.steps_per_episode)  # the goal is seldom found at all


#: The test's own episode limit on depot (its map-derived 7,920 episodes of up to 152,000 moves
#: take IQL minutes; the full budget is measured in docs/results/maps/report.md).
TEST_EPISODES = {"depot": 300}


@pytest.mark.parametrize("algo", ["sarsa", "iql"])
def test_sarsa_and_iql_plan_every_shared_map_under_the_paper_protocol(imported, algo):
    """They do not settle under the settled protocol (docs/planner.md); under the paper's they
    stop when exploration dies. Every map plans within its budget; where the final greedy path
    does not reach the goal the run says so (not converged, no waypoints)."""
    requests = [
        PlanRequest(world, algo, 0, protocol_config("paper")) for _, world in sorted(imported.items())
    ]
    for request, result in zip(requests, plan_many(requests, jobs=2)):
        name = request.world.name
        assert result.episodes_trained <= result.config["max_episodes"], name
        if result.converged:
            assert result.waypoints[0] == request.world.start and result.waypoints[-1] == request.world.goal
        if name in SMALL:
            assert result.converged, name
