"""The training kernel against the floors it can be held to, in one run of this script.

    python benchmarks/bench_floor.py [--world two_walls] [--protocol anneal] [--repeats 3]

For each learner (CQL, SARSA, NNQL, IQL) and state model (cell, cell_heading), on the same
world and protocol, it prints environment steps per second of

  kernel   ``planner.train.train_run_with_q``: the project's run, everything included (the
           schedules, the stream's jump table, the greedy path and its return after every
           episode for the oracle, the stop rule's bookkeeping);
  floor    a minimal compiled loop of the same learner on the same tables that draws the same
           PCG64 stream with the same tie rule (the kernel's own ``uniform``, ``next_row`` and
           tie-breaking helpers): what the bit-for-bit contract allows at best. It learns
           exactly what the kernel learns (checked: the same Q-table) but traces no greedy
           path and keeps no tracker;
  cheap    the same loop with a cheap generator (xorshift64*) and first-index ties: what any
           compiled Q-learner could do, not bound by the contract;
  python   a naive plain Python loop of the learner (lists and ``random.random``), a few
           hundred episodes of it;

and the kernel's ratio to each (the issue's targets: >= 0.8x of the floor for CQL, SARSA and
NNQL, >= 0.6x for IQL). Best of ``--repeats`` for the compiled loops, which take turns so that
a busy moment of the shared machine costs each alike: compare the ratios, not the rates across
runs.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import time

import numpy as np
from numba import njit

from iqlsim.planner import kernel
from iqlsim.planner.config import ALGORITHMS
from iqlsim.planner.fastexp import temperature_scale
from iqlsim.planner.model import N_HEADINGS, build_model
from iqlsim.planner.protocols import protocol_config
from iqlsim.planner.selection import n_uniforms, schedules
from iqlsim.planner.stream import jumps, stream_start
from iqlsim.planner.train import RunSpec, kernel_tables, train_run_with_q
from iqlsim.worlds import resolve_world

N_ACTIONS = kernel.N_ACTIONS


@njit(cache=True, _nrt=False, error_model="numpy")
def floor_run(
    next_full, is_goal, reward, obs_of_full, legal, heuristic, start_full, improved, sarsa, alpha, alpha_decay,
    gamma, tries, max_steps, max_episodes, epsilon, scale, table, row_hi, row_lo, q, updates, cumulative,
):  # fmt: skip
    """The learner and nothing else, on the kernel's stream and tie rule; its total steps."""
    total = 0
    for episode in range(max_episodes):
        state = start_full
        pending = False
        pending_obs, pending_action, pending_reward = 0, 0, 0.0
        for _ in range(max_steps):
            obs = obs_of_full[state]
            action = kernel.select_action(
                q, obs, row_hi, row_lo, table, epsilon[episode], scale[episode], improved, heuristic, legal,
                state // N_HEADINGS, tries, cumulative, -1, 0.0,
            )  # fmt: skip
            row_hi, row_lo = kernel.next_row(row_hi, row_lo, table)
            if pending:
                target = pending_reward + gamma * q[obs, action]
                updates[pending_obs, pending_action] += 1
                rate = kernel.step_size(alpha, alpha_decay, updates[pending_obs, pending_action])
                q[pending_obs, pending_action] += rate * (target - q[pending_obs, pending_action])
                pending = False
            nxt = next_full[state, action]
            r = reward[state, action]
            done = is_goal[nxt]
            if sarsa and not done:
                pending = True
                pending_obs, pending_action, pending_reward = obs, action, r
            else:
                target = r + (0.0 if done else gamma * kernel.row_max(q, obs_of_full[nxt]))
                updates[obs, action] += 1
                rate = kernel.step_size(alpha, alpha_decay, updates[obs, action])
                q[obs, action] += rate * (target - q[obs, action])
            state = nxt
            total += 1
            if done:
                break
    return total


@njit(cache=True, _nrt=False, error_model="numpy")
def _xorshift(seed):
    seed ^= seed >> np.uint64(12)
    seed ^= seed << np.uint64(25)
    seed ^= seed >> np.uint64(27)
    return seed, float((seed * np.uint64(2685821657736338717)) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, _nrt=False, error_model="numpy")
def cheap_run(
    next_full, is_goal, reward, obs_of_full, start_full, improved, sarsa, alpha, gamma, max_steps, max_episodes,
    epsilon, tau, seed, q, weights,
):  # fmt: skip
    """A minimal compiled Q-learner with a cheap generator and first-index ties (Eq. 4 by
    ``math.exp`` for IQL's exploitation, uniform exploration); its total steps."""
    total = 0
    for episode in range(max_episodes):
        state = start_full
        for _ in range(max_steps):
            obs = obs_of_full[state]
            seed, u = _xorshift(seed)
            if u < epsilon[episode]:
                seed, u = _xorshift(seed)
                action = min(int(u * N_ACTIONS), N_ACTIONS - 1)
            elif improved:
                best = q[obs, 0]
                for a in range(1, N_ACTIONS):
                    best = max(best, q[obs, a])
                sum_w = 0.0
                for a in range(N_ACTIONS):
                    sum_w += math.exp((q[obs, a] - best) / tau[episode])
                    weights[a] = sum_w
                seed, u = _xorshift(seed)
                action = N_ACTIONS - 1
                for a in range(N_ACTIONS):
                    if u * sum_w < weights[a]:
                        action = a
                        break
            else:
                action = 0
                for a in range(1, N_ACTIONS):
                    if q[obs, a] > q[obs, action]:
                        action = a
            nxt = next_full[state, action]
            done = is_goal[nxt]
            following = obs_of_full[nxt]
            best = q[following, 0]
            for a in range(1, N_ACTIONS):
                best = max(best, q[following, a])
            target = reward[state, action] + (0.0 if done else gamma * best)
            q[obs, action] += alpha * (target - q[obs, action])
            state = nxt
            total += 1
            if done:
                break
    return total


def python_run(tables, config, epsilon, start: int, episodes: int, seed: int) -> int:
    """A naive plain Python epsilon-greedy Q-learner (lists, ``random.random``); its steps."""
    next_full = tables.next_full.tolist()
    is_goal = tables.is_goal.tolist()
    reward = tables.reward.tolist()
    obs_of_full = tables.obs_of_full.tolist()
    q = tables.initial_q.tolist()
    rng = random.Random(seed)
    total = 0
    for episode in range(episodes):
        state = start
        for _ in range(config.max_steps):
            row = q[obs_of_full[state]]
            if rng.random() < epsilon[episode]:
                action = rng.randrange(N_ACTIONS)
            else:
                action = max(range(N_ACTIONS), key=row.__getitem__)
            nxt = next_full[state][action]
            done = is_goal[nxt]
            target = reward[state][action] + (0.0 if done else config.gamma * max(q[obs_of_full[nxt]]))
            row[action] += config.alpha * (target - row[action])
            state = nxt
            total += 1
            if done:
                break
    return total


def _best(repeats: int, function) -> tuple[float, object]:
    best, value = math.inf, None
    for _ in range(repeats):
        started = time.perf_counter()
        value = function()
        best = min(best, time.perf_counter() - started)
    return best, value


def _rate(steps: float, seconds: float) -> str:
    return (
        f"{steps / seconds / 1e6:6.2f} M/s" if steps / seconds >= 1e5 else f"{steps / seconds / 1e3:6.1f} k/s"
    )


def measure(model, algo: str, repeats: int, python_episodes: int) -> str:
    """One learner's line: the kernel's rate and its ratio to each floor."""
    config = model.config
    spec = RunSpec(model, algo, 0)
    tables = kernel_tables(model, algo)
    result, _ = train_run_with_q(spec, tables)
    steps, episodes = result.total_steps, result.episodes_trained
    epsilon, tau = schedules(config)
    scale = temperature_scale(tau)
    improved, sarsa = algo == "iql", algo == "sarsa"

    def floor():
        row_hi, row_lo, increment = stream_start(0)
        table = jumps(increment, n_uniforms(config.heuristic_tries))
        q = tables.initial_q.copy()
        updates = np.zeros(q.shape, dtype=np.int64)
        total = floor_run(
            tables.next_full, tables.is_goal, tables.reward, tables.obs_of_full, tables.legal, tables.heuristic,
            model.start_full, improved, sarsa, config.alpha, config.alpha_decay, config.gamma,
            config.heuristic_tries, config.max_steps, episodes, epsilon, scale, table, row_hi, row_lo, q, updates,
            np.empty(N_ACTIONS),
        )  # fmt: skip
        return total, q

    def cheap():
        return cheap_run(
            tables.next_full, tables.is_goal, tables.reward, tables.obs_of_full, model.start_full, improved, sarsa,
            config.alpha, config.gamma, config.max_steps, episodes, epsilon, np.asarray(tau, dtype=float),
            np.uint64(0x9E3779B97F4A7C15), tables.initial_q.copy(), np.empty(N_ACTIONS),
        )  # fmt: skip

    # The three compiled loops take turns, so that a busy moment of the machine costs each alike.
    kernel_s = floor_s = cheap_s = math.inf
    for _ in range(repeats):
        seconds, (result, q_kernel) = _best(1, lambda: train_run_with_q(spec, tables))
        kernel_s = min(kernel_s, seconds)
        seconds, (floor_steps, q_floor) = _best(1, floor)
        floor_s = min(floor_s, seconds)
        seconds, cheap_steps = _best(1, cheap)
        cheap_s = min(cheap_s, seconds)
    start = int(model.start_full)
    python_s, python_steps = _best(1, lambda: python_run(tables, config, epsilon, start, python_episodes, 0))
    same = floor_steps == steps and np.array_equal(q_floor, q_kernel)
    rate = steps / kernel_s
    return (
        f"  {algo:5s} kernel {_rate(steps, kernel_s)} | floor {_rate(floor_steps, floor_s)} (same Q-table: {same}) "
        f"-> {rate / (floor_steps / floor_s):.2f}x | cheap {_rate(cheap_steps, cheap_s)} -> "
        f"{rate / (cheap_steps / cheap_s):.2f}x | python {_rate(python_steps, python_s)} -> "
        f"{rate / (python_steps / python_s):,.0f}x"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", default="two_walls")
    parser.add_argument("--protocol", default="anneal")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--python-episodes", type=int, default=200)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    print(f"machine: {os.cpu_count()} cores, load {load:.2f}; world {args.world}, protocol {args.protocol}")
    kernel.warm_up()
    for state in ("cell", "cell_heading"):
        model = build_model(resolve_world(args.world), protocol_config(args.protocol, state=state))
        config = model.config
        print(f"{state} states ({config.max_episodes:,} episodes, cut at {config.max_steps:,} moves):")
        for algo in ALGORITHMS:
            print(measure(model, algo, args.repeats, args.python_episodes), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
