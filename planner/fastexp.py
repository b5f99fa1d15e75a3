"""Eq. 4's exponential, exactly specified, so that the plain loop and the kernel agree bit for bit.

IQL draws every greedy step from the Boltzmann weights ``exp((Q(s, a) - max_a Q(s, a)) / tau)``
(Eq. 4): eight exponentials per step. libm's ``exp`` is a function call the compiler can
neither inline nor vectorise (a third of IQL's training time went into it), and numpy's
vectorised ``np.exp`` differs from it in the last bit. So both sides compute the weights with
this module's algorithm, written twice in the same operations and order: once for numpy
arrays (:func:`weights`, here, used by :mod:`planner.selection`, the specification) and once
for one number in compiled code (:func:`planner.kernel.weight`, which the kernel inlines and
the compiler vectorises over the eight actions; its constants are defined there, for numba's
cache, and imported here). Every operation is an IEEE-754 double operation,
correctly rounded on both sides (numba compiles without fast-math, so nothing is fused or
reordered); ``tests/test_planner_fastexp.py`` holds the two equal bit for bit and bounds the
error.

The algorithm is the textbook one (Cody and Waite's range reduction, in base 2; Muller,
"Elementary Functions", ch. 11), with ``d = Q(s, a) - max Q(s, a) <= 0`` and
``scale = log2(e) / tau`` (one division per step, shared by the eight actions):

    z = d * scale                  exp(d / tau) = 2^z
    k = round(z)                   by adding and subtracting 1.5 * 2^52 (ties to even)
    f = z - k                      exact, |f| <= 1/2
    2^z = 2^k * P(f)               2^k from its exponent bits

with ``P`` the degree-13 Taylor polynomial of ``2^f = exp(f ln 2)`` (truncation error below
2^-57 for |f| <= 1/2), evaluated by Estrin's scheme (pairs, then powers f^2, f^4, f^8), which
is shallower than Horner's and vectorises. Weights below 2^-1022 (z < -1022) are 0: such an
action's probability is below what the 53-bit uniform that draws the action can resolve.

Accuracy, against ``math.exp(d / tau)``: within ``1.5 |d / tau| + 4`` units of 2^-52,
relative (the tests hold it on a quarter of a million arguments at each of 40 temperatures
from 1e-12 to 1e12; for |d / tau| < 1 the error is under 3 units). The part that grows with ``|d / tau|`` is the rounding of ``scale`` and
``z``: ``math.exp(d / tau)`` carries the same kind of error from the rounding of its own
argument (half an ulp of an argument of size |x| moves exp(x) by |x| / 2 units), so the
weights are as good as the formula's argument allows.
"""

from __future__ import annotations

import numpy as np

from iqlsim.planner.kernel import (  # the compiled twin's constants, defined once
    _EXPONENT_BIAS,
    _MANTISSA_BITS,
    _ROUND,
    _Z_FLOOR,
    C0,
    C1,
    C2,
    C3,
    C4,
    C5,
    C6,
    C7,
    C8,
    C9,
    C10,
    C11,
    C12,
    C13,
    SCALE_NUMERATOR,
    Z_MIN,
)


def temperature_scale(tau):
    """``scale`` of a temperature (a float or an array of them)."""
    return SCALE_NUMERATOR / tau


def weights(d: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """exp(d / tau) elementwise, for ``d <= 0`` and ``scale = temperature_scale(tau)``
    (broadcast against ``d``): the specification of :func:`planner.kernel.weight`."""
    z = np.maximum(d * scale, _Z_FLOOR)
    rounded = (z + _ROUND) - _ROUND
    f = z - rounded
    f2 = f * f
    f4 = f2 * f2
    f8 = f4 * f4
    low = ((C0 + C1 * f) + (C2 + C3 * f) * f2) + ((C4 + C5 * f) + (C6 + C7 * f) * f2) * f4
    high = ((C8 + C9 * f) + (C10 + C11 * f) * f2) + (C12 + C13 * f) * f4
    p = low + high * f8
    power = ((rounded.astype(np.int64) + _EXPONENT_BIAS) << _MANTISSA_BITS).view(np.float64)
    return np.where(z >= Z_MIN, p * power, 0.0)
