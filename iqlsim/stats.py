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


def mean_sd_text(values: Sequence[float], digits: int, lower_bound: bool = False, empty: str = "n/a") -> str:
    """``mean ± sd`` as every report table prints it: ``empty`` for no values and ``not finite``
    where one is NaN or infinite (never ``nan ± nan``), the mean alone for one value or no
    spread (a spread below 1e-9 of the mean is float noise, not ``± 1.17e-16``), ``≥`` before a
    lower bound; thousands separated."""
    data = [float(v) for v in values]
    if not data:
        return empty
    if not all(math.isfinite(v) for v in data):
        return "not finite"
    mean, sd = mean_sd(data)
    at_least = "≥ " if lower_bound else ""
    if len(data) == 1 or sd <= 1e-9 * max(1.0, abs(mean)):
        return f"{at_least}{mean:,.{digits}f}"
    return f"{at_least}{mean:,.{digits}f} ± {sd:,.{digits}f}"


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


#: Resamples are drawn this many at a time (bounded memory: 30 values x 40,000 x 8 bytes).
_RESAMPLE_CHUNK = 40_000


def column_percentiles(values: np.ndarray, q: Sequence[float]) -> np.ndarray:
    """``np.nanpercentile(values, q, axis=0)`` with the same numbers, bit for bit, in a few
    vectorised calls: numpy answers a 2-D array with NaNs one column at a time (10,000
    Python calls for a 10,000-episode learning curve). The columns are sorted with their
    NaNs last and each group of columns with the same count of values is handed to
    ``np.percentile`` whole. A column with no value gives NaN, as numpy's does (without its
    warning)."""
    values = np.asarray(values, dtype=float)
    ordered = np.sort(values, axis=0)  # NaNs sort last
    counts = np.sum(~np.isnan(values), axis=0)
    out = np.full((len(q), values.shape[1]), np.nan)
    for count in np.unique(counts[counts > 0]):
        columns = counts == count
        out[:, columns] = np.percentile(ordered[:count, columns], q, axis=0)
    return out


def _resampled_means(
    x: np.ndarray, y: np.ndarray, resamples: int, seed: int = BOOTSTRAP_SEED
) -> tuple[np.ndarray, np.ndarray]:
    """Bootstrap means of x and y, resampled independently from one constant-seeded generator,
    so every statistic of the same two samples sees the same resamples."""
    rng = np.random.default_rng(seed)
    means_x, means_y = np.empty(resamples), np.empty(resamples)
    for first in range(0, resamples, _RESAMPLE_CHUNK):
        n = min(_RESAMPLE_CHUNK, resamples - first)
        means_x[first : first + n] = x[rng.integers(0, x.size, size=(n, x.size))].mean(axis=1)
        means_y[first : first + n] = y[rng.integers(0, y.size, size=(n, y.size))].mean(axis=1)
    return means_x, means_y


def _achieved_significance(diffs: np.ndarray) -> float:
    """Two-sided bootstrap ASL of 0: 2 min(P*(d <= 0), P*(d >= 0)), each tail counted as
    (k + 1) / (B + 1) so that B resamples never claim a level below 1 / (B + 1)."""
    resamples = diffs.size
    at_or_below = (np.count_nonzero(diffs <= 0.0) + 1) / (resamples + 1)
    at_or_above = (np.count_nonzero(diffs >= 0.0) + 1) / (resamples + 1)
    return float(min(1.0, 2.0 * min(at_or_below, at_or_above)))


def bootstrap_difference(
    a: Sequence[float],
    b: Sequence[float],
    level: float = 0.95,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> Difference | None:
    """Percentile bootstrap of mean(a) - mean(b), the two samples resampled independently.

    Returns None when either sample is empty. The generator is seeded with a constant so a
    report is reproducible byte for byte.
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.size == 0 or y.size == 0:
        return None
    means_x, means_y = _resampled_means(x, y, resamples, seed)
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

#: The most resamples a p-value near the family's threshold is given (module docstring of
#: :func:`judge_family`), and how many Monte Carlo standard errors must separate it from the
#: threshold before its verdict is taken.
MAX_RESAMPLES = 640_000
MC_MARGIN_SE = 4.0

#: The verdict words (:class:`Verdict`'s ``word``): what each means is in ``CLAIMS_METHOD``.
VERDICTS = ("held", "negligible", "not shown", "opposite", "untestable")


@dataclass(frozen=True)
class Comparison:
    """One claim's data: "mean(a) is ``direction`` ('lower' or 'higher') than mean(b)", and the
    smallest difference of means, in the metric's units, that matters."""

    a: tuple[float, ...]
    b: tuple[float, ...]
    direction: str
    smallest_effect: float


@dataclass(frozen=True)
class Verdict:
    """A claim after its family's test (:func:`judge_family`)."""

    word: str  # one of VERDICTS
    difference: Difference | None  # None when untestable
    p_holm: float | None  # None when untestable or deterministic
    mc_error: float | None  # Monte Carlo standard error of p_holm (the bootstrap's own noise)
    resamples: int  # bootstrap resamples behind p (0: deterministic or untestable)
    deterministic: bool  # both sides without spread: the difference is exact, not estimated
    smallest_effect: float
    borderline: bool = False  # p_holm within the Monte Carlo margin of the level at MAX_RESAMPLES


def _no_spread(values: np.ndarray) -> bool:
    """Every value the same, up to float noise (the same path's figures summed in another order)."""
    return float(np.ptp(values)) <= 1e-9 * max(1.0, float(np.abs(values).max()))


def _check_direction(direction: str) -> None:
    if direction not in ("lower", "higher"):
        raise ValueError(f"direction must be 'lower' or 'higher', got {direction!r}")


def _p_error(p: float, resamples: int) -> float:
    """The Monte Carlo standard error of a two-sided ASL p = 2 t from B resamples (t's binomial
    error, doubled), never below that of one resample in B."""
    tail = min(0.5, max(p / 2.0, 1.0 / resamples))
    return 2.0 * math.sqrt(tail * (1.0 - tail) / resamples)


def _word(diff: float, direction: str, smallest_effect: float) -> str:
    if abs(diff) < smallest_effect:
        return "negligible"
    return "held" if (diff < 0.0) == (direction == "lower") else "opposite"


def judge_family(
    comparisons: Sequence[Comparison | None],
    level: float = FAMILY_LEVEL,
    seed: int = BOOTSTRAP_SEED,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> list[Verdict]:
    """Judge a family of directional claims with Holm's correction and a least effect that matters.

    Per claim (None, or fewer than :data:`MIN_SAMPLES` values on a side: *untestable*):

    * both sides without spread (every run the same path, so every figure the same): the
      difference is exact. *negligible* if smaller than its least effect, else *held* or
      *opposite* by its sign; no p-value, and no member of the Holm family.
    * otherwise the percentile bootstrap of mean(a) - mean(b) (:func:`bootstrap_difference`)
      and its two-sided ASL p, Holm-adjusted over the family's bootstrapped claims. Adjusted p
      above ``level``: *not shown*. At most ``level``: *negligible* if the estimate is smaller
      than the least effect, else *held* or *opposite*.

    The bootstrap's p has its own Monte Carlo error. A p whose Holm-adjusted value could fall on
    either side of ``level`` within :data:`MC_MARGIN_SE` standard errors is computed again with
    four times the resamples, up to :data:`MAX_RESAMPLES`; one still that close is *not shown*
    and flagged ``borderline``. So the seed of the bootstrap (``seed``) is very unlikely to move a
    verdict: only a p within a few of these errors of the margin's edge could.
    """
    verdicts: list[Verdict | None] = [None] * len(comparisons)
    members: list[int] = []
    for i, comparison in enumerate(comparisons):
        if comparison is None or min(len(comparison.a), len(comparison.b)) < MIN_SAMPLES:
            smallest = 0.0 if comparison is None else comparison.smallest_effect
            verdicts[i] = Verdict("untestable", None, None, None, 0, False, smallest)
            continue
        _check_direction(comparison.direction)
        a, b = np.asarray(comparison.a, dtype=float), np.asarray(comparison.b, dtype=float)
        if _no_spread(a) and _no_spread(b):
            mean = float(a[0] - b[0])
            exact = Difference(mean, mean, mean, 0.95)
            none = abs(mean) <= 1e-9 * max(1.0, abs(float(a[0])), abs(float(b[0])))
            word = "negligible" if none else _word(mean, comparison.direction, comparison.smallest_effect)
            verdicts[i] = Verdict(word, exact, None, None, 0, True, comparison.smallest_effect)
            continue
        members.append(i)
    counts = {i: resamples for i in members}
    diffs = {i: _bootstrap(comparisons[i], counts[i], seed) for i in members}
    while True:
        p = [diffs[i].p_value for i in members]
        errors = [_p_error(diffs[i].p_value, counts[i]) for i in members]
        adjusted = holm_adjusted(p)
        low = holm_adjusted([max(0.0, x - MC_MARGIN_SE * e) for x, e in zip(p, errors)])
        high = holm_adjusted([min(1.0, x + MC_MARGIN_SE * e) for x, e in zip(p, errors)])
        unsure = [i for i, lo, hi in zip(members, low, high) if lo <= level < hi]
        again = [i for i in unsure if counts[i] < MAX_RESAMPLES]
        if not again:
            break
        for i in again:
            counts[i] = min(MAX_RESAMPLES, 4 * counts[i])
            diffs[i] = _bootstrap(comparisons[i], counts[i], seed)
    for i, p_holm, error in zip(members, adjusted, _holm_errors(p, errors)):
        comparison, diff = comparisons[i], diffs[i]
        borderline = i in unsure
        if borderline or p_holm > level or diff.mean == 0.0:
            word = "not shown"
        else:
            word = _word(diff.mean, comparison.direction, comparison.smallest_effect)
        verdicts[i] = Verdict(
            word,
            diff,
            p_holm,
            error,
            counts[i],
            False,
            comparison.smallest_effect,
            borderline,
        )
    return verdicts  # type: ignore[return-value]


def _holm_errors(pvalues: Sequence[float], errors: Sequence[float]) -> list[float]:
    """The Monte Carlo error of each Holm-adjusted p: that of the claim whose scaled p sets it
    (Holm's running maximum), scaled as it is, in the input order."""
    m = len(pvalues)
    order = sorted(range(m), key=lambda i: (pvalues[i], i))
    out = [0.0] * m
    best, best_error = -1.0, 0.0
    for rank, i in enumerate(order):
        scaled = min(1.0, (m - rank) * float(pvalues[i]))
        if scaled > best:
            best, best_error = scaled, min(1.0, (m - rank) * errors[i])
        out[i] = best_error
    return out


def _bootstrap(comparison: Comparison, resamples: int, seed: int) -> Difference:
    diff = bootstrap_difference(comparison.a, comparison.b, resamples=resamples, seed=seed)
    assert diff is not None
    return diff


def judge(comparison: Comparison, seed: int = BOOTSTRAP_SEED) -> Verdict:
    """One claim as a family of its own (no multiplicity correction)."""
    return judge_family([comparison], seed=seed)[0]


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
    a: Sequence[float],
    b: Sequence[float],
    level: float = 0.95,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> Ratio | None:
    """Percentile bootstrap of mean(a) / mean(b), the two samples resampled independently (the
    same resamples as :func:`bootstrap_difference`). None when either sample is empty."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.size == 0 or y.size == 0:
        return None
    if y.mean() == 0.0:
        return Ratio(None, None, None, level)
    means_x, means_y = _resampled_means(x, y, resamples, seed)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(means_y == 0.0, np.inf, means_x / np.where(means_y == 0.0, 1.0, means_y))
    tail = (1.0 - level) / 2.0
    # inverted_cdf picks order statistics, so an unbounded resample gives inf, never inf - inf
    low, high = np.quantile(ratios, [tail, 1.0 - tail], method="inverted_cdf")
    return Ratio(float(x.mean() / y.mean()), float(low), float(high), level)
