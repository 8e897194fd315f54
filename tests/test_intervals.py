"""The leaderboard's interval estimates, each checked against a calculation made here
by hand (not by the same scipy call the module makes)."""

import itertools
import math

import numpy as np
import pytest

from sweeper.results import intervals

# Student's t quantiles t(0.975; df), from a printed table.
T_975 = {2: 4.302653, 4: 2.776445, 9: 2.262157}


def test_iqm_of_five_runs_is_the_mean_of_the_middle_three():
    assert intervals.iqm([10, -50, 30, 20, 400]) == pytest.approx((10 + 20 + 30) / 3)


def test_iqm_of_eight_runs_is_the_mean_of_the_middle_four():
    assert intervals.iqm([1, 2, 3, 4, 5, 6, 7, 800]) == pytest.approx((3 + 4 + 5 + 6) / 4)


def test_iqm_leaves_out_runs_without_a_score():
    assert intervals.iqm([math.nan, 1, 2, 3]) == pytest.approx(2)
    assert math.isnan(intervals.iqm([math.nan]))


@pytest.mark.parametrize("runs", [[1.0, 4.0, 7.0], [200, 180, 240, 210, 190],
                                  list(range(10))])  # fmt: skip
def test_t_interval_is_mean_plus_minus_t_times_standard_error(runs):
    n = len(runs)
    mean = sum(runs) / n
    sd = math.sqrt(sum((x - mean) ** 2 for x in runs) / (n - 1))
    half = T_975[n - 1] * sd / math.sqrt(n)
    low, high = intervals.interval(runs)
    assert low == pytest.approx(mean - half, rel=1e-5)
    assert high == pytest.approx(mean + half, rel=1e-5)


def test_fewer_than_two_runs_have_no_interval_and_equal_runs_a_point():
    assert all(math.isnan(x) for x in intervals.interval([5.0]))
    assert all(math.isnan(x) for x in intervals.interval([5.0, math.nan]))
    assert intervals.interval([3.0, 3.0, 3.0]) == (3.0, 3.0)


@pytest.mark.parametrize("method", ["percentile", "bca"])
def test_bootstrap_intervals_hold_the_mean_are_repeatable_and_lie_inside_the_runs(method):
    runs = [180.0, 210.0, 230.0, 250.0, 120.0, 240.0]
    low, high = intervals.interval(runs, method=method)
    assert min(runs) <= low < np.mean(runs) < high <= max(runs)
    assert intervals.interval(runs, method=method) == (low, high)


def test_bootstrap_interval_of_the_iqm_holds_the_iqm():
    runs = [180.0, 210.0, 230.0, 250.0, 120.0, 240.0, 260.0, -40.0]
    low, high = intervals.interval(runs, method="percentile", statistic="iqm")
    assert low < intervals.iqm(runs) < high


def test_unknown_method_and_t_of_the_iqm_are_refused():
    with pytest.raises(ValueError, match="unknown interval method"):
        intervals.interval([1.0, 2.0], method="jackknife")
    with pytest.raises(ValueError, match="mean only"):
        intervals.interval([1.0, 2.0], statistic="iqm")


def test_probability_of_improvement_counts_pairs_with_ties_half():
    a, b = [1.0, 3.0, 5.0, 5.0], [2.0, 5.0, 0.0]
    wins = sum((x > y) + 0.5 * (x == y) for x, y in itertools.product(a, b))
    assert intervals.probability_of_improvement(a, b) == pytest.approx(wins / 12)
    assert intervals.probability_of_improvement([9, 8], [1, 2]) == 1.0
    assert intervals.probability_of_improvement([1, 2], [9, 8]) == 0.0
    assert math.isnan(intervals.probability_of_improvement([], [1.0]))


def test_difference_interval_is_welchs():
    a, b = [10.0, 12.0, 14.0], [1.0, 2.0, 3.0, 4.0, 5.0]
    va, vb = np.var(a, ddof=1) / 3, np.var(b, ddof=1) / 5
    df = (va + vb) ** 2 / (va**2 / 2 + vb**2 / 4)  # Welch-Satterthwaite: 2.47
    from scipy import stats  # only for the quantile at a fractional df

    half = stats.t.ppf(0.975, df) * math.sqrt(va + vb)
    gap = np.mean(a) - np.mean(b)
    low, high = intervals.difference_interval(a, b)
    assert (low, high) == (pytest.approx(gap - half), pytest.approx(gap + half))


def test_separated_only_when_the_difference_interval_excludes_zero():
    assert intervals.separated([10.0, 12.0, 14.0], [1.0, 2.0, 3.0]) is True
    assert intervals.separated([1.0, 2.0, 3.0], [10.0, 12.0, 14.0]) is True
    assert intervals.separated([1.0, 9.0, 5.0], [2.0, 8.0, 4.0]) is False
    assert intervals.separated([1.0], [2.0, 3.0]) is None


def test_solved_rate_has_wilsons_interval():
    rate, low, high = intervals.solved_rate([250, 210, 230, 199, 260], 200)
    assert rate == 0.8
    # Wilson's score interval for 4 of 5, z = 1.959964, worked by hand
    z, n, p = 1.959964, 5, 0.8
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert (low, high) == (pytest.approx(centre - half), pytest.approx(centre + half))
    assert (round(low, 3), round(high, 3)) == (0.376, 0.964)
    assert all(math.isnan(x) for x in intervals.solved_rate([250], None))


def test_curve_band_is_the_pointwise_iqm_inside_its_band_and_repeatable():
    rng = np.random.default_rng(3)
    curves = rng.normal(0, 1, size=(8, 50)) + np.linspace(0, 10, 50)
    middle, low, high = intervals.curve_band(curves)
    for point in (0, 25, 49):
        assert middle[point] == pytest.approx(intervals.iqm(curves[:, point]))
    assert np.all(low <= middle) and np.all(middle <= high)
    assert np.all(low >= curves.min(axis=0)) and np.all(high <= curves.max(axis=0))
    again = intervals.curve_band(curves)
    assert all(np.array_equal(x, y) for x, y in zip(again, (middle, low, high), strict=True))
    one, no_low, _ = intervals.curve_band(curves[:1])
    assert np.array_equal(one, curves[0]) and np.isnan(no_low).all()
