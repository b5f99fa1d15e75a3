"""Bootstrap p-values, Holm's step-down correction, family verdicts and ratios of means."""

import math

import pytest

from iqlsim.stats import (
    BOOTSTRAP_RESAMPLES,
    Difference,
    bootstrap_difference,
    bootstrap_p_value,
    bootstrap_ratio,
    family_verdicts,
    holm,
    holm_adjusted,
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


def diff(mean, p):
    return Difference(mean, mean - 1.0, mean + 1.0, 0.95, p)


def test_family_verdicts_use_holm_and_the_sign():
    tests = [
        (diff(-2.0, 0.001), "lower"),  # rejected, claimed sign: held
        (diff(+2.0, 0.001), "lower"),  # rejected, other sign: opposite
        (diff(+2.0, 0.03), "higher"),  # third of four: 0.03 * 2 > 0.05, not shown
        (None, "higher"),  # untestable, not a member of the family
        (diff(+0.1, 0.6), "higher"),
    ]
    verdicts = family_verdicts(tests, 0.05)
    assert [v for v, _ in verdicts] == ["held", "opposite", "not shown", "untestable", "not shown"]
    assert [p for _, p in verdicts] == [
        pytest.approx(0.004),
        pytest.approx(0.004),
        pytest.approx(0.06),
        None,
        pytest.approx(0.6),
    ]
    # alone in its family the third claim holds
    assert family_verdicts([tests[2]])[0] == ("held", 0.03)
    with pytest.raises(ValueError):
        family_verdicts([(diff(1.0, 0.01), "smaller")])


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
