"""Eq. 4's exponential (planner.fastexp): numpy's and the compiled version agree bit for bit,
and both are exp to within the documented error."""

import math

import numpy as np
import pytest
from numba import njit

from iqlsim.planner import fastexp, kernel


@njit
def _compiled(d, scale, out):
    for i in range(d.shape[0]):
        out[i] = kernel.weight(d[i], scale)


def _arguments(rng, tau):
    """d = Q - max Q <= 0 over the whole range, the edges included."""
    return np.concatenate(
        [
            -rng.random(200_000) * 40 * tau,
            -rng.random(50_000) * 800 * tau,
            -rng.random(10_000) * 1e-6 * tau,
            [0.0, -0.0, -1e-300, -5e-324, -708.0 * tau, -709.0 * tau, -1e300, -np.inf],
        ]
    )


@pytest.mark.parametrize("tau", [2.0, 1.0, 0.3, 0.05, 1e-3])
def test_the_compiled_weight_is_the_numpy_weight_bit_for_bit(tau):
    d = _arguments(np.random.default_rng(int(tau * 1000)), tau)
    scale = fastexp.temperature_scale(tau)
    compiled = np.empty_like(d)
    _compiled(d, scale, compiled)
    assert np.array_equal(fastexp.weights(d, scale), compiled)


#: Temperatures from 1e-12 to 1e12, log-uniform, and the usual ones.
TEMPERATURES = sorted([2.0, 1.0, 0.3, 0.05, *10.0 ** np.random.default_rng(8).uniform(-12, 12, 36)])


@pytest.mark.parametrize("tau", TEMPERATURES)
def test_the_weight_is_exp_within_the_documented_error(tau):
    d = _arguments(np.random.default_rng(7), tau)[:-8]
    weights = fastexp.weights(d, fastexp.temperature_scale(tau))
    x = d / tau
    exact = np.array([math.exp(v) for v in x])
    normal = exact >= 2.0**-1022
    error = np.abs(weights[normal] - exact[normal]) / exact[normal] / 2.0**-52
    assert np.all(error <= 1.5 * np.abs(x[normal]) + 4)
    assert np.all(error[np.abs(x[normal]) < 1] < 3)
    assert np.all(weights[~normal] <= 2.0**-1022)  # the tail is flushed to 0 or kept, never grows


def test_the_edges():
    scale = fastexp.temperature_scale(0.5)
    weights = fastexp.weights(np.array([0.0, -0.0, -5e-324, -1e300, -np.inf]), scale)
    assert weights[0] == weights[1] == weights[2] == 1.0
    assert weights[3] == weights[4] == 0.0
    assert np.all(np.diff(fastexp.weights(-np.linspace(0, 700, 100_001), 1.0)) <= 0)  # monotone


def test_temperatures_too_small_for_the_scale_are_refused():
    from iqlsim.planner.config import MIN_TEMPERATURE, ConfigError, PlannerConfig

    assert math.isfinite(fastexp.temperature_scale(MIN_TEMPERATURE))
    assert fastexp.weights(np.array([0.0]), fastexp.temperature_scale(MIN_TEMPERATURE))[0] == 1.0
    for name in ("temperature", "temperature_min"):
        with pytest.raises(ConfigError, match=name.replace("_", "-")):
            PlannerConfig(**{name: MIN_TEMPERATURE / 2}).validate()
