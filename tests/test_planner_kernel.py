"""The compiled kernel's parts against the numpy specification, its random streams, its cache."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import TRAP

from iqlsim.planner import kernel, stream
from iqlsim.planner.algorithms import get_algorithm, initial_q_table
from iqlsim.planner.config import PlannerConfig
from iqlsim.planner.fastexp import temperature_scale
from iqlsim.planner.model import build_model
from iqlsim.planner.selection import (
    boltzmann_weights,
    greedy_random_ties,
    improved_random_exploration,
    sample_boltzmann,
    select_actions,
)
from iqlsim.planner.train import (
    DRAW_BLOCK_STEPS,
    RunSpec,
    discounted_return,
    greedy_full_path,
    train_batch,
)
from iqlsim.planner.updates import step_size

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("width", [4, 5, 6])
@pytest.mark.parametrize("blocks", [1, 2, 5])
def test_one_large_draw_is_the_stream_of_many_blocks(width, blocks):
    seed = 11 * width + blocks
    one_block_at_a_time = np.random.default_rng(seed)
    expected = np.vstack([one_block_at_a_time.random((DRAW_BLOCK_STEPS, width)) for _ in range(2 * blocks)])
    at_once = np.random.default_rng(seed)
    assert np.array_equal(at_once.random((2 * blocks * DRAW_BLOCK_STEPS, width)), expected)
    into_a_buffer = np.random.default_rng(seed)
    buffer = np.empty((blocks * DRAW_BLOCK_STEPS, width))
    first = into_a_buffer.random(out=buffer).copy()
    second = into_a_buffer.random(out=buffer).copy()
    assert np.array_equal(np.vstack([first, second]), expected)


def _rows(rng, n, ties):
    """Q rows with many exact ties (few distinct values), or continuous values."""
    if ties:
        return rng.integers(-2, 2, size=(n, 8)).astype(np.float64) * 0.5
    return rng.normal(0.0, 5.0, size=(n, 8))


@pytest.mark.parametrize("ties", [True, False])
def test_greedy_random_ties_is_the_numpy_one(ties):
    rng = np.random.default_rng(1)
    q = _rows(rng, 3000, ties)
    u = rng.random(q.shape[0])
    u[:10] = np.nextafter(1.0, 0.0)  # the largest uniform picks the last tied action
    u[10:20] = 0.0
    expected = greedy_random_ties(q, u)
    assert [
        kernel.nth_tied(kernel.tied_best(q, i, q[i].max()), u[i]) for i in range(q.shape[0])
    ] == expected.tolist()


def _stream_rows(seed, n, width):
    """The first ``n`` rows of a run's uniforms as numpy draws them, and the stream state before
    each row with the jump table, as the kernel reads them (planner.stream)."""
    hi, lo, increment = stream.stream_start(seed)
    table = stream.jumps(increment, width)
    states = []
    for _ in range(n):
        states.append((hi, lo))
        hi, lo = (np.uint64(half) for half in kernel.next_row(hi, lo, table))
    return np.random.default_rng(seed).random((n, width)), states, table


@pytest.mark.parametrize("ties", [True, False])
def test_greedy_random_ties_reads_its_number_from_the_stream(ties):
    rng = np.random.default_rng(11)
    q = _rows(rng, 2000, ties)
    draws, states, table = _stream_rows(12, q.shape[0], 4)
    expected = greedy_random_ties(q, draws[:, 1])
    got = [kernel.greedy_random_ties(q, i, q[i].max(), hi, lo, table) for i, (hi, lo) in enumerate(states)]
    assert got == expected.tolist()


@pytest.mark.parametrize("tau", [0.05, 0.7, 2.0, 1e3])
def test_boltzmann_sample_is_the_numpy_one(tau):
    rng = np.random.default_rng(2)
    q = np.vstack([_rows(rng, 1500, True), _rows(rng, 1500, False) * 20])
    q[:300, :3] = -1e9  # weights of exactly 0 first: with u = 0 they are passed over
    u = rng.random(q.shape[0])
    u[:200] = 0.0
    expected = sample_boltzmann(q, np.full(q.shape[0], tau), u)
    scratch = np.zeros(8)
    scale = temperature_scale(tau)
    got = [kernel.sample_boltzmann(q, i, q[i].max(), scale, u[i], scratch) for i in range(q.shape[0])]
    assert got == expected.tolist()


@pytest.mark.parametrize("tau", [0.05, 0.7, 2.0])
def test_boltzmann_weights_are_the_specifications_to_the_last_bit(tau):
    # Both take Eq. 4's exp with planner.fastexp (numpy's and libm's exp differ in the last bit).
    q = np.random.default_rng(7).normal(0.0, 10.0, size=(2000, 8))
    cumulative = np.cumsum(boltzmann_weights(q, np.full(q.shape[0], tau)), axis=1)
    scratch = np.zeros(8)
    for i in range(q.shape[0]):
        kernel.sample_boltzmann(q, i, q[i].max(), temperature_scale(tau), 0.5, scratch)
        assert np.array_equal(scratch, cumulative[i])


@pytest.mark.parametrize("tries", [1, 2, 3])
def test_alg2_exploration_is_the_numpy_one(tries):
    rng = np.random.default_rng(3)
    n = 2000
    legal = rng.random((n, 8)) < 0.3
    legal[:20] = False  # a cell without a move: numpy's argmax of nothing is action 0
    heuristic = rng.integers(0, 8, size=(n, 3))
    draws, states, table = _stream_rows(30 + tries, n, 3 + tries)
    expected = improved_random_exploration(heuristic, legal, draws[:, 3:], draws[:, 2])
    got = [
        kernel.improved_random_exploration(heuristic, legal, i, hi, lo, table, tries)
        for i, (hi, lo) in enumerate(states)
    ]
    assert got == expected.tolist()


@pytest.mark.parametrize("improved", [False, True])
def test_select_action_is_select_actions(improved):
    rng = np.random.default_rng(4 + improved)
    n, tries = 3000, 3
    q = np.vstack([_rows(rng, n // 2, True), _rows(rng, n - n // 2, False)])
    draws, states, table = _stream_rows(40 + improved, n, 3 + tries)
    epsilon = rng.choice([0.0, 0.3, 0.5, 1.0], size=n)
    tau = rng.choice([0.05, 1.0, 2.0], size=n)
    legal = rng.random((n, 8)) < 0.5
    heuristic = rng.integers(0, 8, size=(n, 3))
    expected = select_actions(
        q, draws, epsilon, tau, np.full(n, improved), heuristic, legal, np.full(n, tries)
    )
    scratch = np.zeros(8)
    # Every other row's maximum is handed in as known (the kernel's reuse of the Q-learning
    # target's maximum); for the others a different row's is known.
    known = [(i, q[i].max()) if i % 2 else ((i + 1) % n, q[(i + 1) % n].max()) for i in range(n)]
    got = [
        kernel.select_action(
            q,
            i,
            hi,
            lo,
            table,
            epsilon[i],
            temperature_scale(tau[i]),
            improved,
            heuristic,
            legal,
            i,
            tries,
            scratch,
            *known[i],
        )
        for i, (hi, lo) in enumerate(states)
    ]
    assert got == expected.tolist()


@pytest.mark.parametrize("state", ["cell", "cell_heading"])
def test_greedy_path_and_its_return_are_the_python_ones(state):
    model = build_model(TRAP, PlannerConfig(state=state))
    obs_of_full = model.obs_of_full(state)
    rng = np.random.default_rng(5)
    reward = model.reward_iql
    path = np.zeros(model.n_full, dtype=np.int64)
    visited = np.zeros(model.n_full, dtype=np.bool_)
    outcomes = set()
    prior = initial_q_table(model, get_algorithm("nnql"))  # its greedy path reaches the goal
    for trial in range(300):
        # The prior, more or less noisy: some greedy paths still reach the goal, some loop or collide.
        q = prior + rng.normal(0.0, 1.0, size=prior.shape) * rng.random() * 10
        if trial % 7 == 0:
            q = np.round(q / 10)  # ties go to the lowest action
        expected = greedy_full_path(model, q, obs_of_full)
        length = kernel.greedy_full_path(
            q, obs_of_full, model.next_full, model.is_goal_full, model.start_full, path, visited
        )
        assert not visited.any()
        if expected is None:
            assert length == -1
            outcomes.add("fails")
            continue
        outcomes.add("reaches")
        assert tuple(path[:length].tolist()) == expected
        assert kernel.discounted_return(reward, model.next_full, path, length, 0.9) == discounted_return(
            reward, model.next_full, expected, 0.9
        )
    assert outcomes == {"fails", "reaches"}


@pytest.mark.parametrize("decay", [0.0, 0.5, 0.6, 0.77, 1.0])
def test_step_size_is_the_plain_loops(decay):
    counts = np.arange(1, 20_001)
    assert [kernel.step_size(0.5, decay, int(n)) for n in counts] == [
        step_size(0.5, decay, int(n)) for n in counts
    ]


def test_the_kernel_is_compiled_for_one_argument_signature():
    # Every configuration passes the same array types, so one compilation (or cache entry) serves
    # all of them.
    kernel.warm_up()
    models = [
        build_model(TRAP, PlannerConfig(state="cell", max_episodes=3)),
        build_model(
            TRAP, PlannerConfig(state="cell_heading", heuristic_tries=1, exploring_starts=0.5, max_episodes=3)
        ),
        build_model(TRAP, PlannerConfig(stop_rule="return", alpha_decay=0.7, max_episodes=3)),
    ]
    train_batch([RunSpec(model, algo, 0) for model in models for algo in ("cql", "sarsa", "nnql", "iql")])
    assert len(kernel.train_run.signatures) == 1


_CACHE_PROBE = """
import json, time
start = time.perf_counter()
from iqlsim.planner import kernel
from iqlsim.planner.algorithms import get_algorithm, initial_q_table
kernel.warm_up()
stats = kernel.train_run.stats
print(json.dumps({"hits": sum(stats.cache_hits.values()), "misses": sum(stats.cache_misses.values()),
                  "seconds": time.perf_counter() - start}))
"""


def test_a_second_process_loads_the_kernel_from_the_cache(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": str(ROOT)}

    def probe():
        out = subprocess.run(
            [sys.executable, "-c", _CACHE_PROBE],
            env=env,
            cwd=tmp_path,
            capture_output=True,
            text=True,
            check=True,
        )
        return json.loads(out.stdout.strip().splitlines()[-1])

    first, second = probe(), probe()
    assert (first["hits"], first["misses"]) == (0, 1)  # compiled, and written to the cache
    assert (second["hits"], second["misses"]) == (1, 0)  # loaded: no compilation
    assert any((tmp_path / "numba").rglob("*.nbi"))
    assert second["seconds"] < first["seconds"]


def test_everything_compiled_into_the_kernel_is_defined_in_its_module():
    # numba's cache checks only the stamp of kernel.py: a compiled helper or a constant taken
    # from another module could change there and leave a stale kernel in the cache.
    source = (ROOT / "planner" / "kernel.py").read_text()
    imports = [line.split()[1] for line in source.splitlines() if line.startswith(("import ", "from "))]
    assert set(imports) <= {"__future__", "math", "numpy", "llvmlite", "numba", "numba.extending"}, imports
    for name, value in vars(kernel).items():
        function = getattr(value, "py_func", None) or getattr(value, "_defn", None)
        if function is not None:
            assert function.__module__ == "iqlsim.planner.kernel", name
