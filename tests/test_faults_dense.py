"""The fault suite, dense paths (issue 21, class 1): a legal ``simulate --path`` of up to
``sim.path_file.MAX_POSES`` poses runs in bounded memory and gets the verdict of the same route
at its waypoints. Each case failed before its fix.

The memory case runs in a child process bounded in address space, so that a regression (a
samples x poses array: 18.6 GiB for a million poses) fails the test instead of taking the machine.
"""

from __future__ import annotations

import inspect
import json
import resource
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from iqlsim.sim import metrics
from iqlsim.sim.config import SimConfig
from iqlsim.sim.path_file import MAX_POSES, path_ends_at_goal, read_path
from iqlsim.sim.runner import check_path_length, simulate
from iqlsim.worlds import resolve_world

#: The exact shortest route on two_walls (``iqlsim plan --algo shortest``): 15 cell centres, metres.
ROUTE_M = np.array(
    [
        [2.25, 4.75], [2.75, 5.25], [2.75, 5.75], [3.25, 6.25], [3.75, 6.75], [3.75, 7.25], [4.25, 7.25],
        [4.75, 7.25], [5.25, 7.25], [5.75, 7.25], [6.25, 7.25], [6.75, 6.75], [7.25, 6.25], [7.75, 5.75],
        [8.25, 5.25],
    ]
)  # fmt: skip
CHILD_MEMORY_BYTES = 2 << 30
WORKING_SET_LIMIT_MIB = 64


def resampled(route: np.ndarray, poses: int, endpoint: bool = True) -> np.ndarray:
    """``poses`` points evenly spaced along ``route``; without ``endpoint`` the last one falls a
    spacing short of the route's end, as a sampler that leaves out the end makes them."""
    lengths = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route, axis=0).T))])
    at = np.linspace(0.0, lengths[-1], poses, endpoint=endpoint)
    return np.column_stack([np.interp(at, lengths, route[:, 0]), np.interp(at, lengths, route[:, 1])])


def drive_like(route: np.ndarray, samples: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A trace's times and positions near ``route``, as a drive of it records them at 30 Hz."""
    rng = np.random.default_rng(seed)
    return np.arange(samples) / 30.0, resampled(route, samples) + rng.normal(scale=0.01, size=(samples, 2))


def whole_distance_to_polyline_m(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """The specification: every point against every segment in one samples x segments array
    (what ``distance_to_polyline_m`` computed before it was blocked), for inputs that fit."""
    if len(polyline) == 1:
        return np.hypot(*(points - polyline[0]).T)
    start, end = polyline[:-1], polyline[1:]
    seg = end - start
    seg_len2 = np.maximum(np.sum(seg * seg, axis=1), 1e-300)
    rel = points[:, None, :] - start[None, :, :]
    along = np.clip(np.sum(rel * seg[None], axis=2) / seg_len2[None], 0.0, 1.0)
    nearest = start[None] + along[..., None] * seg[None]
    return np.min(np.hypot(*(points[:, None, :] - nearest).transpose(2, 0, 1)), axis=1)


def test_the_path_metrics_of_a_million_poses_need_tens_of_mib_not_a_samples_x_poses_array():
    # A drive of 1,300 control steps (43 s, two_walls' route) against a path at the pose limit:
    # the working set of the metrics is measured with tracemalloc, in a child that may not map
    # more than 2 GiB (before: 1,300 x 1,000,000 pairs, 18.6 GiB asked for at once).
    code = textwrap.dedent(
        f"""
        import json, time, tracemalloc
        import numpy as np
        from iqlsim.sim import metrics
        ROUTE_M = np.array({ROUTE_M.tolist()!r})
        {textwrap.indent(inspect.getsource(resampled), " " * 8).strip()}
        {textwrap.indent(inspect.getsource(drive_like), " " * 8).strip()}
        polyline = resampled(ROUTE_M, {MAX_POSES})
        t, xy = drive_like(ROUTE_M, 1300)
        tracemalloc.start()
        began = time.process_time()
        try:
            rms, worst = metrics.cross_track_m(t, xy, polyline)
        except MemoryError:
            print(json.dumps({{"memory_error": True}}))
            raise SystemExit(0)
        seconds = time.process_time() - began
        peak = tracemalloc.get_traced_memory()[1]
        print(json.dumps({{"peak_mib": peak / 2**20, "cpu_s": seconds, "rms": rms, "worst": worst}}))
        """
    )

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (CHILD_MEMORY_BYTES, CHILD_MEMORY_BYTES))

    child = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, preexec_fn=limit
    )
    assert child.returncode == 0, child.stderr[-2000:]
    result = json.loads(child.stdout.strip().splitlines()[-1])
    assert not result.get("memory_error"), "a samples x poses array: MemoryError within 2 GiB"
    assert result["peak_mib"] < WORKING_SET_LIMIT_MIB, result
    assert 0.0 < result["rms"] < result["worst"] < 0.1, result  # near the route, as driven


@pytest.mark.parametrize(
    ("polyline", "samples"),
    [
        (ROUTE_M, 1300),  # a plan's waypoints
        (resampled(ROUTE_M, 2000), 1300),  # a path from another planner
        (resampled(ROUTE_M, 10_000, endpoint=False), 200),  # dense: many blocks of segments
        (ROUTE_M[:1], 50),  # one point
    ],
    ids=["waypoints", "2000-poses", "10000-poses", "one-point"],
)
def test_the_bounded_cross_track_is_the_whole_computation_bit_for_bit(polyline, samples):
    t, xy = drive_like(ROUTE_M, samples)
    expected = whole_distance_to_polyline_m(xy, polyline)
    blocked = metrics.distance_to_polyline_m(xy, polyline)
    np.testing.assert_array_equal(blocked, expected)  # identical, not approximately
    dt = metrics.step_durations_s(t)
    rms = float(np.sqrt(np.sum(expected**2 * dt) / np.sum(dt)))
    assert metrics.cross_track_m(t, xy, polyline) == (rms, float(np.max(expected)))


@pytest.mark.parametrize("seed", range(6))
def test_the_bounded_distance_is_exact_on_tangled_and_repeated_polylines(seed):
    # Where boxes overlap and skip little: a random walk crossing itself, repeated points
    # (zero-length segments) and points far from every segment.
    rng = np.random.default_rng(seed)
    polyline = np.cumsum(rng.normal(scale=0.05, size=(1500, 2)), axis=0)
    polyline[rng.integers(0, len(polyline), 300)] = polyline[0]
    points = np.concatenate(
        [polyline[rng.integers(0, len(polyline), 300)], rng.normal(scale=3.0, size=(50, 2))]
    )
    points += rng.normal(scale=0.1, size=points.shape)
    np.testing.assert_array_equal(
        metrics.distance_to_polyline_m(points, polyline), whole_distance_to_polyline_m(points, polyline)
    )


def test_a_path_ending_anywhere_in_the_goal_cell_ends_at_the_goal():
    world = resolve_world("two_walls")
    goal = np.array(world.cell_centre_m(*world.goal))
    half = world.cell_size_m / 2
    for end in (goal, goal - 2e-4, goal + (half - 1e-9, -(half - 1e-9)), goal - (half, half)):
        assert path_ends_at_goal(world, np.array([ROUTE_M[0], end])), end
    for end in (goal + (half, 0.0), goal - (0.0, half + 1e-9), ROUTE_M[-2]):
        assert not path_ends_at_goal(world, np.array([ROUTE_M[0], end])), end


@pytest.mark.physics
@pytest.mark.parametrize("endpoint", [True, False], ids=["ends-on-the-centre", "ends-a-spacing-short"])
def test_a_dense_route_gets_the_verdict_of_its_waypoints(tmp_path, endpoint):
    # two_walls' route at its 15 waypoints and at 5,000 poses; a sampler that leaves out the
    # end stops 1.7 mm short of the goal's centre, which was 'plan_incomplete'.
    world = resolve_world("two_walls")
    verdicts = []
    for name, points in (("waypoints", ROUTE_M), ("dense", resampled(ROUTE_M, 5000, endpoint=endpoint))):
        path = tmp_path / f"{name}.csv"
        path.write_text("x,y\n" + "".join(f"{x!r},{y!r}\n" for x, y in points.tolist()))
        read = read_path(path, world)
        check_path_length(world, read.waypoints_m, str(path))
        result = simulate(world, read.waypoints_m, SimConfig()).result
        verdicts.append((name, len(read.waypoints_m), result.reached_goal, result.failure))
    assert [v[2:] for v in verdicts] == [(True, None), (True, None)], verdicts
