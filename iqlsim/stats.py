"""Summary statistics for reports: mean and standard deviation, bootstrap intervals, bootstrap
significance levels, the Holm-Bonferroni step-down correction, and ratios of means."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 20_240_101  # fixed, so that a report is the same every time it is made
FAMILY_LEVEL = 0.05
"""Family-wise error level of the Holm-Bonferroni correction."""


def mean_sd(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof=1; 0 for a single value); NaN for none."""
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return float("nan"), float("nan")
    return float(data.mean()), float(data.std(ddof=1)) if data.size > 1 else 0.0


@dataclass(frozen=True)
class Difference:
    """mean(a) - mean(b) with a percentile-bootstrap confidence interval and the two-sided
    bootstrap achieved significance level of "the difference is 0" (:func:`bootstrap_p_value`)."""

    mean: float
    low: float
    high: float
    level: float
    p_value: float = float("nan")

    def excludes_zero_below(self) -> bool:
        return self.high < 0.0

    def excludes_zero_above(self) -> bool:
        return self.low > 0.0

    def format(self, digits: int = 2) -> str:
        return f"{self.mean:+.{digits}f} [{self.low:+.{digits}f}, {self.high:+.{digits}f}]"


def _resampled_means(x: np.ndarray, y: np.ndarray, resamples: int) -> tuple[np.ndarray, np.ndarray]:
    """Bootstrap means of x and y, resampled independently from one constant-seeded generator,
    so every statistic of the same two samples sees the same resamples."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    means_x = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    means_y = y[rng.integers(0, y.size, size=(resamples, y.size))].mean(axis=1)
    return means_x, means_y


def _achieved_significance(diffs: np.ndarray) -> float:
    """Two-sided bootstrap ASL of 0: 2 min(P*(d <= 0), P*(d >= 0)), each tail counted as
    (k + 1) / (B + 1) so that B resamples never claim a level below 1 / (B + 1)."""
    resamples = diffs.size
    at_or_below = (np.count_nonzero(diffs <= 0.0) + 1) / (resamples + 1)
    at_or_above = (np.count_nonzero(diffs >= 0.0) + 1) / (resamples + 1)
    return float(min(1.0, 2.0 * min(at_or_below, at_or_above)))


def bootstrap_difference(
    a: Sequence[float], b: Sequence[float], level: float = 0.95, resamples: int = BOOTSTRAP_RESAMPLES
) -> Difference | None:
    """Percentile bootstrap of mean(a) - mean(b), the two samples resampled independently.

    Returns None when either sample is empty. The generator is seeded with a constant so a
    report is reproducible byte for byte.
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.size == 0 or y.size == 0:
        return None
    means_x, means_y = _resampled_means(x, y, resamples)
    diffs = means_x - means_y
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(diffs, [tail, 1.0 - tail])
    return Difference(
        float(x.mean() - y.mean()), float(low), float(high), level, _achieved_significance(diffs)
    )


def bootstrap_p_value(
    a: Sequence[float], b: Sequence[float], resamples: int = BOOTSTRAP_RESAMPLES
) -> float | None:
    """Two-sided bootstrap achieved significance level of "mean(a) = mean(b)": twice the smaller
    fraction of resampled differences on one side of 0 (ties count on both sides), with the
    (k + 1) / (B + 1) correction; None when either sample is empty."""
    diff = bootstrap_difference(a, b, resamples=resamples)
    return None if diff is None else diff.p_value


def holm_adjusted(pvalues: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values, in the input order: the k-th smallest of m becomes
    max over j <= k of min(1, (m - j + 1) p_(j))."""
    m = len(pvalues)
    order = sorted(range(m), key=lambda i: (pvalues[i], i))
    adjusted = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * float(pvalues[i])))
        adjusted[i] = running
    return adjusted


def holm(pvalues: Sequence[float], level: float = FAMILY_LEVEL) -> list[bool]:
    """Holm's step-down test of a family: which hypotheses are rejected at family-wise ``level``.

    Sorted ascending, p_(k) is rejected while p_(j) <= level / (m - j + 1) for every j <= k; the
    first failure stops the procedure. Returned in the input order.
    """
    return [p <= level for p in holm_adjusted(pvalues)]


MIN_SAMPLES = 2
"""A claim is tested only with at least this many runs on each side (one run has no spread)."""

VERDICTS = {
    "held": "**held**",
    "not shown": "**not shown** (the 95% interval includes 0: these runs cannot tell the two apart)",
    "opposite": "**did not hold: the opposite held** (the interval excludes 0 on the other side)",
    "untestable": f"**could not be tested** (fewer than {MIN_SAMPLES} runs on a side)",
}


def claim_verdict(a: Sequence[float], b: Sequence[float], direction: str) -> tuple[str, Difference | None]:
    """Test the claim "mean(a) is ``direction`` ('lower' or 'higher') than mean(b)".

    Returns a key of :data:`VERDICTS` and the bootstrap difference: "held" only when the 95%
    interval of mean(a) - mean(b) excludes zero in the claimed direction.
    """
    _check_direction(direction)
    if min(len(a), len(b)) < MIN_SAMPLES:
        return "untestable", None
    diff = bootstrap_difference(a, b)
    assert diff is not None
    below, above = diff.excludes_zero_below(), diff.excludes_zero_above()
    held, opposite = (below, above) if direction == "lower" else (above, below)
    return ("held" if held else "opposite" if opposite else "not shown"), diff


def _check_direction(direction: str) -> None:
    if direction not in ("lower", "higher"):
        raise ValueError(f"direction must be 'lower' or 'higher', got {direction!r}")


def family_verdicts(
    tests: Sequence[tuple[Difference | None, str]], level: float = FAMILY_LEVEL
) -> list[tuple[str, float | None]]:
    """Holm-adjusted verdicts of a family of directional claims.

    ``tests`` holds (difference, direction) per claim, the difference None for an untestable
    claim (which is no member of the family). A claim whose Holm-adjusted p-value is at most
    ``level`` is "held" if the observed difference has the claimed sign, else "opposite"; the
    rest are "not shown". Returns (verdict, adjusted p-value or None) in the input order.
    """
    for _, direction in tests:
        _check_direction(direction)
    members = [i for i, (diff, _) in enumerate(tests) if diff is not None]
    adjusted = holm_adjusted([tests[i][0].p_value for i in members])  # type: ignore[union-attr]
    out: list[tuple[str, float | None]] = [("untestable", None)] * len(tests)
    for i, p_holm in zip(members, adjusted):
        diff, direction = tests[i]
        assert diff is not None
        if p_holm > level or diff.mean == 0.0:
            out[i] = ("not shown", p_holm)
        else:
            lower = diff.mean < 0.0
            out[i] = ("held" if lower == (direction == "lower") else "opposite", p_holm)
    return out


@dataclass(frozen=True)
class Ratio:
    """mean(a) / mean(b) with a percentile-bootstrap interval; ``value`` None (undefined) when
    mean(b) is 0. A resample whose mean(b) is 0 counts as an unbounded ratio (``high`` may be inf)."""

    value: float | None
    low: float | None
    high: float | None
    level: float

    def contains(self, figure: float) -> bool | None:
        """Whether ``figure`` lies in the interval (None when the ratio is undefined)."""
        if self.value is None or self.low is None or self.high is None:
            return None
        return self.low <= figure <= self.high

    def format(self, digits: int = 3) -> str:
        if self.value is None or self.low is None or self.high is None:
            return "undefined (the denominator's mean is 0)"

        def number(x: float) -> str:
            return "∞" if math.isinf(x) else f"{x:.{digits}f}"

        return f"{self.value:.{digits}f} [{number(self.low)}, {number(self.high)}]"


def bootstrap_ratio(
    a: Sequence[float], b: Sequence[float], level: float = 0.95, resamples: int = BOOTSTRAP_RESAMPLES
) -> Ratio | None:
    """Percentile bootstrap of mean(a) / mean(b), the two samples resampled independently (the
    same resamples as :func:`bootstrap_difference`). None when either sample is empty."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.size == 0 or y.size == 0:
        return None
    if y.mean() == 0.0:
        return Ratio(None, None, None, level)
    means_x, means_y = _resampled_means(x, y, resamples)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(means_y == 0.0, np.inf, means_x / np.where(means_y == 0.0, 1.0, means_y))
    tail = (1.0 - level) / 2.0
    # inverted_cdf picks order statistics, so an unbounded resample gives inf, never inf - inf
    low, high = np.quantile(ratios, [tail, 1.0 - tail], method="inverted_cdf")
    return Ratio(float(x.mean() / y.mean()), float(low), float(high), level)
