"""The same training as :func:`planner.train.train_batch`, as a plain loop: one run, one step.

This is the specification of the training; :func:`planner.kernel.train_run` is its compiled
fast path, and the tests hold the two equal bit for bit. The benchmark times both on the same
work. Read this one to understand the learning; read the kernel to see how it is made fast.

To make bit-for-bit equality possible, the two transcendental functions of a step are ones
both sides compute alike: Eq. 4's exponential is :mod:`planner.fastexp`'s exactly specified
algorithm (numpy's and libm's ``exp`` differ in the last bit), and the step size
``alpha / n^decay`` of :func:`planner.updates.step_size` is taken with the scalar libm
``math.pow`` that compiled code also calls. Neither changes what the algorithm does.
"""

from __future__ import annotations

import numpy as np

from iqlsim.planner.algorithms import get_algorithm, initial_q_table
from iqlsim.planner.model import N_HEADINGS
from iqlsim.planner.selection import n_uniforms, schedules, select_actions
from iqlsim.planner.train import (
    DRAW_BLOCK_STEPS,
    EpisodeStarts,
    RunSpec,
    TrainResult,
    greedy_evaluation,
    make_tracker,
    returns_tuple,
)
from iqlsim.planner.updates import q_learning_target, sarsa_target, step_size, td_step


def train_one(spec: RunSpec) -> TrainResult:
    """Train one run, one step at a time (the same result as :func:`train_batch` gives it)."""
    return train_one_with_q(spec)[0]


def train_one_with_q(spec: RunSpec) -> tuple[TrainResult, np.ndarray]:
    """:func:`train_one`, also returning the final Q-table [n_obs, 8]."""
    model, config = spec.model, spec.model.config
    algorithm = get_algorithm(spec.algo)
    q = initial_q_table(model, algorithm)
    updates = np.zeros(q.shape, dtype=np.int64)
    reward = model.reward(algorithm.reward)
    obs_of_full = model.obs_of_full(config.state)
    rng = np.random.default_rng(spec.seed)
    width = n_uniforms(config.heuristic_tries)
    improved = np.array([algorithm.selection == "improved"])
    tries = np.array([config.heuristic_tries])
    tracker = make_tracker(config)
    starts = EpisodeStarts(model, spec.seed)
    curve: list[int] = []
    returns: list[float] = []
    total_steps = 0
    step = 0
    draws = np.empty((DRAW_BLOCK_STEPS, width))
    epsilon_by_episode, tau_by_episode = schedules(config)
    for episode in range(1, config.max_episodes + 1):
        epsilon = epsilon_by_episode[episode - 1 : episode]
        tau = tau_by_episode[episode - 1 : episode]
        state = starts.next()
        pending = None  # SARSA: (obs, action, reward) waiting for the next action
        steps = 0
        while True:
            if step % DRAW_BLOCK_STEPS == 0:
                draws = rng.random((DRAW_BLOCK_STEPS, width))
            u = draws[step % DRAW_BLOCK_STEPS][None, :]
            step += 1
            obs = obs_of_full[state]
            cell = state // N_HEADINGS
            action = int(
                select_actions(
                    q[obs][None, :],
                    u,
                    epsilon,
                    tau,
                    improved,
                    model.heuristic_actions[cell][None, :],
                    model.legal[cell][None, :],
                    tries,
                )[0]
            )
            if pending is not None:
                p_obs, p_action, p_reward = pending
                target = sarsa_target(p_reward, config.gamma, q[obs, action])
                updates[p_obs, p_action] += 1
                rate = step_size(config.alpha, config.alpha_decay, updates[p_obs, p_action])
                q[p_obs, p_action] = td_step(q[p_obs, p_action], target, rate)
                pending = None
            nxt = int(model.next_full[state, action])
            r = float(reward[state, action])
            done = bool(model.is_goal_full[nxt])
            if algorithm.update == "sarsa" and not done:
                pending = (obs, action, r)
            else:
                target = q_learning_target(r, config.gamma, q[obs_of_full[nxt]].max(), done)
                updates[obs, action] += 1
                rate = step_size(config.alpha, config.alpha_decay, updates[obs, action])
                q[obs, action] = td_step(q[obs, action], target, rate)
            state = nxt
            steps += 1
            total_steps += 1
            if done or steps >= config.max_steps:
                break
        curve.append(steps)
        path, greedy_return, rows, value, tested = greedy_evaluation(
            model, q, obs_of_full, reward, config, updates
        )
        returns.append(greedy_return)
        converged = tracker.update(episode, path, rows, value, tested)
        if converged or episode == config.max_episodes:
            result = TrainResult(
                algo=spec.algo,
                seed=spec.seed,
                converged=converged,
                episodes=tracker.since_episode if converged else episode,
                episodes_trained=episode,
                total_steps=total_steps,
                path_cells=None if path is None else tuple(model.cell_xy(c) for c in path),
                steps_per_episode=tuple(curve),
                greedy_returns=returns_tuple(returns),
            )
            return result, q
    raise AssertionError("unreachable: the loop returns at max_episodes")
