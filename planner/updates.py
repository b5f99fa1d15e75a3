"""The two update targets the learners differ by (Eq. 1 and its on-policy twin), and the step.

They work on scalars and on arrays alike, so the batch trainer and the plain loop share them.
"""

from __future__ import annotations

import math

import numpy as np


def q_learning_target(reward, gamma, next_q_max, done):
    """Eq. 1: r + gamma * max_a' Q(s', a'), without the bootstrap when s' is the goal."""
    return reward + np.where(done, 0.0, gamma * next_q_max)


def sarsa_target(reward, gamma, next_q_taken):
    """SARSA: r + gamma * Q(s', a') with a' the action the policy actually takes next."""
    return reward + gamma * next_q_taken


def td_step(q_sa, target, alpha):
    """Q(s, a) moved a fraction ``alpha`` towards ``target`` (Eq. 1's (1 - alpha) Q + alpha target)."""
    return q_sa + alpha * (target - q_sa)


def step_size(alpha: float, decay: float, n_updates: int) -> float:
    """The step size of a pair's ``n_updates``-th update (1-based): ``alpha / n^decay``.

    decay 0 is Eq. 1's constant alpha; 0.5 < decay <= 1 satisfies the Robbins-Monro conditions.
    Scalar, with libm's ``math.pow`` (which the numba kernel also calls; numpy's vectorised
    power differs from it in the last bit on some machines).
    """
    return alpha / math.pow(n_updates, decay)
