"""Bootstrap p-values, Holm's step-down correction, family verdicts and ratios of means."""

import math

import numpy as np
import pytest

from iqlsim.stats import (
    BOOTSTRAP_RESAMPLES,
    Comparison,
    bootstrap_difference,
    bootstrap_p_value,
    bootstrap_ratio,
    holm,
    holm_adjusted,
    judge_family,
)


@pytest.mark.parametrize(
    "pvalues, rejected",
    [
        # sorted 0.01 <= 0.05/3 rejected; then 0.03 > 0.05/2 stops the procedure
        ([0.01, 0.04, 0.03], [True, False, False]),
        # 0.01 <= 0.0167, 0.02 <= 0.025, 0.04 <= 0.05: all rejected
        ([0.01, 0.02, 0.04], [True, True, True]),
        # step-down: 0.04 <= 0.05 alone, but 0.03 > 0.025 failed first
        ([0.04, 0.001, 0.03], [False, True, False]),
        ([0.2], [False]),
        ([0.05], [True]),
        ([], []),
    ],
)
def test_holm_rejects_by_step_down(pvalues, rejected):
    assert holm(pvalues, 0.05) == rejected


def test_holm_adjusted_p_values_by_hand():
    # sorted: 0.01 * 3 = 0.03; 0.03 * 2 = 0.06; 0.04 * 1 = 0.04 -> raised to the running 0.06
    assert holm_adjusted([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm_adjusted([0.5, 0.6]) == pytest.approx([1.0, 1.0])  # capped at 1


def test_holm_is_stricter_than_uncorrected_tests():
    pvalues = [0.02] * 4  # each significant alone, none after correction for four
    assert holm(pvalues, 0.05) == [False] * 4
    assert holm(pvalues, 0.1) == [True] * 4


def test_bootstrap_p_value_of_separated_and_identical_samples():
    low, high = [1.0, 1.1, 0.9, 1.05], [5.0, 5.1, 4.9, 5.2]
    assert bootstrap_p_value(low, high) == pytest.approx(2 / (BOOTSTRAP_RESAMPLES + 1))
    assert bootstrap_p_value([2.0, 2.0, 2.0], [2.0, 2.0]) == 1.0  # every resample ties at 0
    assert bootstrap_p_value(low, low[::-1]) > 0.5
    assert bootstrap_p_value(low, []) is None


def test_p_value_agrees_with_the_interval_in_a_borderline_case():
    a = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    b = [x + 2.0 for x in a]
    diff = bootstrap_difference(a, b)
    assert diff.p_value == bootstrap_p_value(a, b)
    assert (diff.p_value < 0.05) == (diff.high < 0.0)


def _normal(mean, sd, n, seed):
    import numpy as np

    return tuple(mean + sd * np.random.default_rng(seed).standard_normal(n))


def test_judge_family_uses_holm_the_sign_and_the_least_effect():
    comparisons = [
        Comparison(_normal(0.0, 1.0, 30, 1), _normal(2.0, 1.0, 30, 2), "lower", 0.5),  # held
        Comparison(_normal(2.0, 1.0, 30, 3), _normal(0.0, 1.0, 30, 4), "lower", 0.5),  # opposite
        Comparison(_normal(0.0, 0.01, 30, 5), _normal(0.1, 0.01, 30, 6), "lower", 0.5),  # real, too small
        None,  # untestable, not a member of the family
        Comparison(_normal(0.0, 1.0, 30, 7), _normal(0.0, 1.0, 30, 8), "higher", 0.5),  # not shown
    ]
    verdicts = judge_family(comparisons)
    assert [v.word for v in verdicts] == ["held", "opposite", "negligible", "untestable", "not shown"]
    assert verdicts[3].p_holm is None and verdicts[3].difference is None
    # Holm over the four bootstrapped claims: the smallest p times 4 at least
    assert verdicts[0].p_holm >= 4 * verdicts[0].difference.p_value - 1e-12
    with pytest.raises(ValueError):
        judge_family([Comparison((1.0, 2.0), (3.0, 4.0), "smaller", 0.1)])


def test_samples_without_spread_give_an_exact_difference_outside_the_family():
    verdicts = judge_family(
        [
            Comparison((1.0,) * 30, (1.2,) * 30, "lower", 0.1),
            Comparison((1.0,) * 30, (1.05,) * 30, "lower", 0.1),
            Comparison((1.0,) * 5, (1.0,) * 5, "lower", 0.1),
        ]
    )
    assert [v.word for v in verdicts] == ["held", "negligible", "negligible"]
    assert all(v.deterministic and v.p_holm is None for v in verdicts)
    assert verdicts[0].difference.mean == pytest.approx(-0.2)
    assert verdicts[0].difference.low == verdicts[0].difference.high == verdicts[0].difference.mean


def test_a_p_value_near_the_level_gets_more_resamples_and_a_stable_verdict():
    # a difference whose bootstrap p sits near 0.05: its verdict must not depend on the seed
    import numpy as np

    rng = np.random.default_rng(11)
    a = tuple(0.635 + rng.standard_normal(30))
    b = tuple(rng.standard_normal(30))
    words, resamples = set(), set()
    for seed in range(5):
        verdict = judge_family([Comparison(a, b, "higher", 0.0)], seed=seed)[0]
        words.add(verdict.word)
        resamples.add(verdict.resamples)
        assert verdict.mc_error is not None and verdict.mc_error < 0.01
    assert len(words) == 1
    assert max(resamples) > BOOTSTRAP_RESAMPLES  # it was near enough to need more


def test_the_bootstrap_seed_moves_intervals_not_far():
    a, b = _normal(1.0, 1.0, 30, 1), _normal(0.0, 1.0, 30, 2)
    first = bootstrap_difference(a, b, seed=1)
    second = bootstrap_difference(a, b, seed=2)
    assert first.mean == second.mean and first.low != second.low
    assert abs(first.low - second.low) < 0.05


def test_ratio_of_known_samples():
    ratio = bootstrap_ratio([80.0, 80.0, 80.0], [100.0, 100.0])
    assert ratio.value == pytest.approx(0.8)
    assert (ratio.low, ratio.high) == pytest.approx((0.8, 0.8))
    assert ratio.contains(0.8) and not ratio.contains(0.803)


@pytest.mark.parametrize("shift, inside", [(0.0, True), (-30.0, False), (+30.0, False)])
def test_ratio_interval_contains_the_paper_figure_only_near_it(shift, inside):
    iql = [70.0 + shift, 90.0 + shift] * 10  # mean 80 + shift
    cql = [95.0, 105.0] * 10  # mean 100
    ratio = bootstrap_ratio(iql, cql)
    assert ratio.value == pytest.approx((80.0 + shift) / 100.0)
    assert ratio.low < ratio.value < ratio.high
    assert ratio.contains(0.803) is inside


def test_ratio_with_a_zero_denominator():
    ratio = bootstrap_ratio([1.0, 2.0], [0.0, 0.0])
    assert ratio.value is None and ratio.contains(0.5) is None
    assert ratio.format().startswith("undefined")
    assert bootstrap_ratio([1.0], []) is None


def test_ratio_resamples_with_a_zero_denominator_are_unbounded():
    ratio = bootstrap_ratio([1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 0.0, 1.0])  # 32% of resamples have mean 0
    assert ratio.value == pytest.approx(4.0)
    assert math.isinf(ratio.high) and "∞" in ratio.format()
    assert ratio.contains(1000.0)


def test_column_percentiles_are_numpys_nanpercentile_bit_for_bit():
    import warnings

    from iqlsim.stats import column_percentiles

    rng = np.random.default_rng(1)
    for case in range(100):
        values = rng.normal(size=(rng.integers(1, 30), rng.integers(1, 200))) * 10.0 ** rng.integers(-3, 4)
        values[rng.random(values.shape) < rng.random() * 0.7] = np.nan  # runs that stopped early
        if case % 3 == 0:
            values = np.round(values)  # ties
        values[:, : case % 4] = np.nan  # columns with no value at all
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # numpy warns on the all-NaN columns
            expected = np.nanpercentile(values, [25, 50, 75], axis=0)
        assert np.array_equal(column_percentiles(values, (25, 50, 75)), expected, equal_nan=True)


def test_a_table_cell_never_prints_nan_or_float_noise():
    from iqlsim.stats import mean_sd_text

    assert mean_sd_text([], 2) == "n/a" and mean_sd_text([], 2, empty="–") == "–"
    assert mean_sd_text([0.6060, 0.6060 + 1e-16, 0.6060], 4) == "0.6060"  # no "± 1.17e-16"
    assert mean_sd_text([1.0, float("nan")], 2) == "not finite"
    assert mean_sd_text([1200.0, 1400.0], 1, lower_bound=True) == "≥ 1,300.0 ± 141.4"
    assert mean_sd_text([3.0], 2) == "3.00"
