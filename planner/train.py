"""The one training loop of all four learners, compiled; ``train_batch`` runs a list of runs.

A batch is any list of runs: different seeds, algorithms, worlds and configurations. Every run
has its own Q-table, its own episode counter and its own random streams, so a run's result does
not depend on what else is in its batch (nor on how many worker processes share it out). Each
run is trained by :func:`planner.kernel.train_run`, compiled with numba: the whole training,
the greedy-path evaluation and the stop rule included: the kernel reads the run's uniforms
from its PCG64 stream itself (:mod:`planner.stream`), and Python draws the episode starts in
blocks. The result is bit for bit
what :mod:`planner.train_loop` (the readable plain per-step loop, the specification) computes.

Per step and run (Eq. 1 and its SARSA twin):
  choose a_t from Q(s_t) (epsilon-greedy, or Alg. 3 for IQL);
  SARSA: now that a_t is known, update the previous transition towards r + gamma Q(s_t, a_t);
  move: s_{t+1}, r_{t+1} from the tables;
  Q-learning: update towards r + gamma max_a Q(s_{t+1}, a) (no bootstrap from the goal);
  SARSA: keep the transition until a_{t+1} is chosen (at the goal, update towards r at once).
An episode ends at the goal or after ``max_steps`` moves (a cut, not a terminal state; SARSA's
last transition of a cut episode has no next action and is not updated).

Convergence (``docs/planner.md``): after every episode the greedy path from the start is
traced; a run has converged when the stop rule (:class:`ConvergenceTracker`) has seen the same
goal-reaching greedy result after K consecutive episodes, and its ``episodes`` is the first of
those K. It then stops training.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache, partial
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from iqlsim.core.workers import WorkerLost, map_in_workers
from iqlsim.planner import kernel
from iqlsim.planner.algorithms import get_algorithm, initial_q_table
from iqlsim.planner.fastexp import temperature_scale
from iqlsim.planner.model import N_HEADINGS, NO_HEADING, GridModel
from iqlsim.planner.selection import n_uniforms, schedules
from iqlsim.planner.stream import jumps, stream_start

#: The plain loop draws each run's uniforms from its generator in blocks of this many steps
#: (one stream, however it is cut; the kernel reads it number by number, planner.stream).
DRAW_BLOCK_STEPS = 512
#: How many runs of a lost worker's share :class:`WorkerLost` names; the rest it counts.
LOST_RUNS_NAMED = 3


@dataclass(frozen=True)
class RunSpec:
    """One training run: a world model (with its configuration), an algorithm and a seed."""

    model: GridModel
    algo: str
    seed: int


@dataclass(frozen=True)
class TrainResult:
    """What a run learned: the greedy path it converged to, or why it did not."""

    algo: str
    seed: int
    converged: bool
    episodes: int  # the convergence episode, or the episodes trained if not converged
    episodes_trained: int
    total_steps: int
    path_cells: tuple[tuple[int, int], ...] | None  # the final greedy path, None if it fails
    steps_per_episode: tuple[int, ...] = field(repr=False)
    #: The discounted return of the greedy path after each episode, under the learner's own
    #: reward and gamma; None where it does not reach the goal (planner.oracle reads it).
    greedy_returns: tuple[float | None, ...] = field(repr=False, default=())


class EpisodeStarts:
    """Where each episode of a run begins: the start, or with probability ``exploring_starts`` a
    free non-goal cell drawn uniformly (no heading yet). The draws come from a generator of their
    own, seeded from the run's seed, so the per-step stream is the same with or without them."""

    def __init__(self, model: GridModel, seed: int):
        self.start = model.start_full
        self.probability = model.config.exploring_starts
        if self.probability > 0.0:
            free = np.flatnonzero(~model.world.obstacles.reshape(-1))
            self.cells = free[free != model.goal_cell]
            self.rng = np.random.default_rng([seed, 1])

    def next(self) -> int:
        if self.probability == 0.0 or self.rng.random() >= self.probability:
            return self.start
        return int(self.cells[self.rng.integers(self.cells.size)]) * N_HEADINGS + NO_HEADING

    def draw(self, n_episodes: int) -> np.ndarray:
        """The starts of the next ``n_episodes`` episodes, as :meth:`next` gives them one by one."""
        if self.probability == 0.0:
            return np.full(n_episodes, self.start, dtype=np.int64)
        return np.array([self.next() for _ in range(n_episodes)], dtype=np.int64)


def greedy_full_path(
    model: GridModel, q_table: np.ndarray, obs_of_full: np.ndarray
) -> tuple[int, ...] | None:
    """Full states of the greedy path from the start (ties to the lowest action), None if it does
    not reach the goal: it collides (the robot would stay put forever) or revisits a state."""
    greedy = q_table.argmax(axis=1)
    full = model.start_full
    states = [full]
    seen = {full}
    next_full = model.next_full
    while not model.is_goal_full[full]:
        full = int(next_full[full, greedy[obs_of_full[full]]])
        if full in seen:
            return None
        seen.add(full)
        states.append(full)
    return tuple(states)


class ConvergenceTracker:
    """Counts the consecutive episodes after which the greedy result stayed the same.

    ``rule`` is the config's ``stop_rule``: ``path`` compares the greedy path itself;
    ``path_values`` also needs every entry of the Q rows at the path's states (all actions, so an
    alternative still being learned counts) to stay within ``tolerance`` of the window's first;
    ``return`` compares the greedy path's discounted return, within ``tolerance`` of the window's
    first (equally good paths are one result); ``none`` (a fixed budget) counts as ``path`` does
    but never declares a run converged. A greedy path that fails to reach the goal never counts.
    """

    def __init__(self, window: int, rule: str = "path", tolerance: float = 0.0):
        self.window = window
        self.rule = rule
        self.tolerance = tolerance
        self.path: tuple[int, ...] | None = None
        self.since_episode = 0
        self.count = 0
        self._reference: np.ndarray | float | None = None
        self._counts: np.ndarray | None = None

    def update(
        self,
        episode: int,
        path: tuple[int, ...] | None,
        rows: np.ndarray | None = None,
        path_return: float | None = None,
        tested: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> bool:
        """Record the greedy path (and its Q rows or return, as the rule needs) after ``episode``;
        True once converged.

        ``tested`` (path_values): the update counts [len, 8] of the path's states and which of
        their moves are legal [len, 8]. A window completes only once every legal move at every
        path state but the goal was updated again inside it: a value nobody re-tested has not
        been shown to be settled (Alg. 2 never tries the moves away from the goal)."""
        if self.rule == "return":
            same = (
                path is not None
                and self._reference is not None
                and abs(path_return - self._reference) <= self.tolerance
            )
            reference = path_return
        else:
            same = path is not None and path == self.path
            if same and self.rule == "path_values":
                same = float(np.abs(rows - self._reference).max()) <= self.tolerance
            reference = None if rows is None else rows.copy()
        if same:
            self.count += 1
            self.path = path
        else:
            self.path, self.since_episode, self.count = path, episode, 1 if path is not None else 0
            self._reference = reference if path is not None else None
            self._counts = None if tested is None or path is None else tested[0].copy()
        if self.count < self.window or self.rule == "none":
            return False
        if tested is None:
            return True
        counts, legal = tested
        return bool(np.all((counts - self._counts)[:-1][legal[:-1]] >= 1))


def make_tracker(config) -> ConvergenceTracker:
    return ConvergenceTracker(config.convergence_window, config.stop_rule, config.value_tolerance)


def greedy_evaluation(
    model: GridModel,
    q_table: np.ndarray,
    obs_of_full: np.ndarray,
    reward: np.ndarray,
    config,
    updates: np.ndarray | None = None,
):
    """After an episode: the greedy path (cells, or None), its discounted return under
    ``reward`` (NaN if it fails), what the stop rule compares (Q rows, or the return itself for
    ``return``), and for path_values the path states' update counts and legal moves."""
    full_path = greedy_full_path(model, q_table, obs_of_full)
    if full_path is None:
        return None, float("nan"), None, None, None
    path = tuple(f // N_HEADINGS for f in full_path)
    greedy_return = discounted_return(reward, model.next_full, full_path, config.gamma)
    rows = value = tested = None
    if config.stop_rule == "return":
        value = greedy_return
    elif config.stop_rule == "path_values":
        states = np.asarray(full_path, dtype=np.int64)
        rows = q_table[obs_of_full[states]]  # the Q rows of the learner's states along the path
        if updates is not None:
            tested = (updates[obs_of_full[states]], model.legal[states // N_HEADINGS])
    return path, greedy_return, rows, value, tested


def returns_tuple(values) -> tuple[float | None, ...]:
    """Greedy returns as TrainResult keeps them: floats, None for a path that fails (NaN)."""
    return tuple(None if value != value else value for value in np.asarray(values, dtype=float).tolist())


def discounted_return(
    reward: np.ndarray, next_full: np.ndarray, states: tuple[int, ...], gamma: float
) -> float:
    """sum_t gamma^t r_t along a path of full states (each step one legal lattice move)."""
    total, discount = 0.0, 1.0
    for here, there in zip(states, states[1:]):
        action = int(np.flatnonzero(next_full[here] == there)[0])
        total += discount * float(reward[here, action])
        discount *= gamma
    return total


class TrainProgress(NamedTuple):
    """How far a run has got, as :func:`train_run_with_q` reports it while it trains."""

    episodes: int  # episodes finished
    max_episodes: int  # the run's episode limit
    total_steps: int  # moves made so far, over all episodes
    greedy_length_cells: float | None  # the greedy path after the last episode; None: it fails
    stable_episodes: int  # consecutive episodes the stop rule has judged the same, of ``window``
    window: int  # the convergence window K
    done: bool  # the run has finished (converged or at its limit): the last report


#: The shortest wall-clock time between two progress reports of a run (s). The clock is read
#: only when the kernel returns (every PAUSE_STEPS moves, or for exploring starts), never
#: per step.
PROGRESS_INTERVAL_S = 0.2


def _greedy_length_cells(model: GridModel, cells: np.ndarray) -> float:
    xs, ys = cells % model.world.width, cells // model.world.width
    return float(np.hypot(np.diff(xs), np.diff(ys)).sum())


def _progress_report(model, config, carry, tracked, q, obs_of_full, done: bool) -> TrainProgress:
    """What the kernel's state says about the run (read only: reporting changes nothing)."""
    run = carry[0]
    episode = int(run["episode"])
    finished = episode if done else episode - 1  # ``episode`` is the one under way until DONE
    length = None
    if config.stop_rule == "return":  # this rule tracks no path: trace the Q-table's greedy one
        full_path = greedy_full_path(model, q, obs_of_full) if finished > 0 else None
        if full_path is not None:
            length = _greedy_length_cells(model, np.asarray(full_path) // N_HEADINGS)
    elif int(run["tracked_length"]) >= 0:  # the cells of the greedy path after the last episode
        length = _greedy_length_cells(model, tracked[: int(run["tracked_length"])])
    return TrainProgress(
        episodes=finished,
        max_episodes=int(config.max_episodes),
        total_steps=int(run["total_steps"]),
        greedy_length_cells=length,
        stable_episodes=int(run["count"]),
        window=int(config.convergence_window),
        done=done,
    )


def _cells_xy(model: GridModel, path: Sequence[int] | None):
    if path is None:
        return None
    width = model.world.width  # (model.cell_xy, without a property lookup per cell)
    return tuple((c % width, c // width) for c in path)


#: The kernel returns to Python after this many moves (a few milliseconds), to let progress
#: be reported; a return costs a few microseconds.
PAUSE_STEPS = 1 << 16
#: Exploring starts are drawn for this many episodes at a time (a Python call each).
START_CHUNK_EPISODES = 64


class KernelTables(NamedTuple):
    """A model's arrays as the kernel takes them, for one reward and one state model."""

    next_full: np.ndarray
    is_goal: np.ndarray
    reward: np.ndarray
    obs_of_full: np.ndarray
    legal: np.ndarray
    heuristic: np.ndarray
    initial_q: np.ndarray


def _c(array: np.ndarray, dtype) -> np.ndarray:
    # One array type per argument (C order, writeable), so numba compiles the kernel once.
    return np.require(array, dtype=dtype, requirements="CW")


def kernel_tables(model: GridModel, algo: str) -> KernelTables:
    """The arrays the kernel trains ``algo`` on ``model`` with (shared by all its runs)."""
    algorithm = get_algorithm(algo)
    return KernelTables(
        next_full=_c(model.next_full, np.int64),
        is_goal=_c(model.is_goal_full, np.bool_),
        reward=_c(model.reward(algorithm.reward), np.float64),
        obs_of_full=_c(model.obs_of_full(model.config.state), np.int64),
        legal=_c(model.legal, np.bool_),
        heuristic=_c(model.heuristic_actions, np.int64),
        initial_q=_c(initial_q_table(model, algorithm), np.float64),
    )


#: The configuration fields the per-episode schedules depend on.
SCHEDULE_FIELDS = (
    "epsilon",
    "epsilon_schedule",
    "epsilon_min",
    "epsilon_decay",
    "temperature",
    "temperature_decay",
    "temperature_min",
    "temperature_schedule",
    "anneal_start",
    "anneal_end",
    "max_episodes",
)


def _schedules(config) -> tuple[np.ndarray, np.ndarray]:
    """epsilon, and Eq. 4's scale of tau (fastexp.temperature_scale), of every episode of a run
    (:func:`planner.selection.schedules`; the kernel reads them, never writes)."""
    return _schedules_of(tuple((name, getattr(config, name)) for name in SCHEDULE_FIELDS))


@lru_cache(maxsize=64)
def _schedules_of(fields: tuple) -> tuple[np.ndarray, np.ndarray]:
    epsilon, tau = schedules(SimpleNamespace(**dict(fields)))
    return epsilon, temperature_scale(tau)


def train_run_with_q(
    spec: RunSpec,
    tables: KernelTables | None = None,
    progress: Callable[[TrainProgress], None] | None = None,
    initial_q: np.ndarray | None = None,
) -> tuple[TrainResult, np.ndarray]:
    """Train one run in the kernel; its result and final Q-table [n_obs, 8], bit for bit those
    of :func:`planner.train_loop.train_one_with_q`. ``tables`` may be shared by the runs of one
    model and algorithm. ``progress`` is called with a :class:`TrainProgress` at most every
    :data:`PROGRESS_INTERVAL_S` while the run trains, and once when it is done; the result is
    the same with or without it. ``initial_q`` warm-starts the run from another Q-table of the
    same shape (a replan on a changed map, sim.replan) instead of the algorithm's own."""
    model, config = spec.model, spec.model.config
    algorithm = get_algorithm(spec.algo)
    if tables is None:
        tables = kernel_tables(model, spec.algo)
    epsilon, scale = _schedules(config)
    row_hi, row_lo, increment = stream_start(spec.seed)
    table = jumps(increment, n_uniforms(config.heuristic_tries))
    episode_starts = EpisodeStarts(model, spec.seed)
    n_starts = config.max_episodes if config.exploring_starts == 0.0 else START_CHUNK_EPISODES
    starts = episode_starts.draw(n_starts)

    if initial_q is not None and initial_q.shape != tables.initial_q.shape:
        raise ValueError(
            f"a warm start needs a Q-table of shape {tables.initial_q.shape}, got {initial_q.shape}"
        )
    q = (tables.initial_q if initial_q is None else _c(initial_q, np.float64)).copy()
    updates = np.zeros(q.shape, dtype=np.int64)
    carry = kernel.new_carry()
    stream_row = np.array([row_hi, row_lo])
    curve = np.zeros(config.max_episodes, dtype=np.int64)
    returns = np.empty(config.max_episodes)
    n_full = model.n_full
    # The kernel writes these before it reads them (no need to clear them; on a big map the
    # clearing costs more than short runs train): the greedy path, the tracked path, its rows.
    path = np.empty(n_full, dtype=np.int64)
    tracked = np.empty(n_full, dtype=np.int64)
    reference_rows = np.empty((n_full, q.shape[1]))
    reference_counts = np.empty((n_full, q.shape[1]), dtype=np.int64)
    visited = np.zeros(n_full, dtype=np.bool_)
    cumulative = np.zeros(q.shape[1])
    next_report = time.monotonic() + PROGRESS_INTERVAL_S
    while True:
        status = kernel.train_run(
            tables.next_full,
            tables.is_goal,
            tables.reward,
            tables.obs_of_full,
            tables.legal,
            tables.heuristic,
            int(model.start_full),
            algorithm.selection == "improved",
            algorithm.update == "sarsa",
            float(config.alpha),
            float(config.alpha_decay),
            float(config.gamma),
            int(config.heuristic_tries),
            int(config.max_steps),
            int(config.max_episodes),
            epsilon,
            scale,
            kernel.STOP_RULES.index(config.stop_rule),
            int(config.convergence_window),
            float(config.value_tolerance),
            table,
            stream_row,
            PAUSE_STEPS,
            starts,
            q,
            updates,
            carry,
            curve,
            returns,
            path,
            tracked,
            reference_rows,
            reference_counts,
            visited,
            cumulative,
        )
        if status == kernel.DONE:
            break
        if status == kernel.NEED_STARTS:
            starts = episode_starts.draw(START_CHUNK_EPISODES)
            carry["start_row"] = 0
        if progress is not None and time.monotonic() >= next_report:
            progress(_progress_report(model, config, carry, tracked, q, tables.obs_of_full, done=False))
            next_report = time.monotonic() + PROGRESS_INTERVAL_S

    if progress is not None:
        progress(_progress_report(model, config, carry, tracked, q, tables.obs_of_full, done=True))
    run = carry[0]
    episode, converged, length = int(run["episode"]), bool(run["converged"]), int(run["path_length"])
    cells = None if length < 0 else (path[:length] // N_HEADINGS).tolist()
    result = TrainResult(
        algo=spec.algo,
        seed=spec.seed,
        converged=converged,
        episodes=int(run["since_episode"]) if converged else episode,
        episodes_trained=episode,
        total_steps=int(run["total_steps"]),
        path_cells=_cells_xy(model, cells),
        steps_per_episode=tuple(curve[:episode].tolist()),
        greedy_returns=returns_tuple(returns[:episode]),
    )
    return result, q


def train_batch(
    specs: Sequence[RunSpec],
    on_run_done: Callable[[int, TrainResult], None] | None = None,
    jobs: int = 1,
    progress: Callable[[int, TrainProgress], None] | None = None,
) -> list[TrainResult]:
    """Train every run of ``specs`` to convergence (or its episode limit); results in the order
    of ``specs``. ``jobs`` > 1 shares the runs out to that many worker processes: the results
    are the same whatever ``jobs`` is, and ``on_run_done(index, result)`` is still called here,
    as each run's result arrives. ``progress(index, TrainProgress)`` reports on the run under
    way (:func:`train_run_with_q`), in this process only: worker processes report nothing
    before a run is done."""
    if jobs > 1 and len(specs) > 1:
        return _train_in_workers(specs, on_run_done, jobs)
    tables: dict[tuple[int, str], KernelTables] = {}
    results = []
    for index, spec in enumerate(specs):
        key = (id(spec.model), spec.algo)
        if key not in tables:
            tables[key] = kernel_tables(spec.model, spec.algo)
        report = None if progress is None else partial(progress, index)
        result = train_run_with_q(spec, tables[key], report)[0]
        results.append(result)
        if on_run_done is not None:
            on_run_done(index, result)
    return results


def _train_share(specs: list[RunSpec]) -> list[TrainResult]:
    return train_batch(specs)


def _train_in_workers(
    specs: Sequence[RunSpec], on_run_done: Callable[[int, TrainResult], None] | None, jobs: int
) -> list[TrainResult]:
    # Compile (or load from numba's cache) here first, so that forked workers inherit the
    # kernel and spawned ones find it cached instead of each compiling their own.
    kernel.warm_up()
    # A pool of iqlsim.core.workers: its workers end with the command (Ctrl-C, SIGTERM, kill -9), and
    # a share whose worker died (the OOM killer) is trained again, alone, in a pool of its own.
    n_shares = min(len(specs), 4 * jobs)  # several per worker, to even out slow and fast runs
    shares = [list(range(first, len(specs), n_shares)) for first in range(n_shares)]
    results: list[TrainResult | None] = [None] * len(specs)

    def share_done(number: int, trained: list[TrainResult]) -> None:
        for index, result in zip(shares[number], trained):
            results[index] = result
            if on_run_done is not None:
                on_run_done(index, result)

    share_specs = [[specs[i] for i in share] for share in shares]
    try:
        map_in_workers(_train_share, share_specs, jobs, on_result=share_done)  # no idle workers
    except WorkerLost as lost:
        # A share holds len(specs) / n_shares runs (hundreds with a large --runs): name a few.
        names = [f"{specs[i].algo} seed {specs[i].seed}" for i in shares[lost.index]]
        runs = ", ".join(names[:LOST_RUNS_NAMED])
        if len(names) > LOST_RUNS_NAMED:
            runs += f" and {len(names) - LOST_RUNS_NAMED} more runs"
        done = sum(result is not None for result in results)
        raise WorkerLost(lost.index, lost.deaths, done, len(specs), f"training {runs}") from None
    return results  # type: ignore[return-value]
