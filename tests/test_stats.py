"""Seed statistics: the mean and its bootstrap interval."""

from __future__ import annotations

import numpy as np
import pytest

from dacairl.lab.stats import difference, summarize


def test_the_interval_brackets_the_mean_and_narrows_with_more_seeds():
    rng = np.random.default_rng(1)
    few, many = rng.normal(-60, 20, 4), rng.normal(-60, 20, 64)
    s_few, s_many = summarize(few), summarize(many)
    assert s_few.low < s_few.mean < s_few.high and s_few.n == 4
    assert s_many.mean == pytest.approx(float(many.mean()))
    assert (s_many.high - s_many.low) < (s_few.high - s_few.low)
    # with many seeds the percentile bootstrap agrees with the normal approximation
    half = 1.96 * many.std() / np.sqrt(len(many))
    assert s_many.high - s_many.low == pytest.approx(2 * half, rel=0.15)


def test_the_same_values_give_the_same_interval():
    assert summarize([-94.5, -80.1, -110.0]) == summarize([-94.5, -80.1, -110.0])


def test_one_seed_has_no_interval_and_says_so():
    s = summarize([-46.1])
    assert (s.n, s.low, s.high) == (1, None, None) and s.contains(-77.2) is None and "1 seed" in str(s)


def test_contains_answers_whether_the_paper_number_is_inside():
    s = summarize([-61.0, -46.1, -76.0, -70.0])
    assert s.contains(s.mean) and not s.contains(s.high + 1.0) and str(s).endswith("] (4)")
    assert s.versus(s.mean).endswith("inside the interval") and "outside" in s.versus(s.high + 1.0)
    assert summarize([-46.1]).versus(-77.2) == "paper -77.2, no interval with 1 seed"


def test_a_cell_shows_the_mean_its_interval_and_the_seed_count():
    s = summarize([0.5, 1.0])
    assert summarize([-46.1]).format() == "-46.1 (1 seed)"
    assert summarize([2.0, 2.0, 2.0]).format() == "2.0 [2.0, 2.0] (3)"
    low, high = s.low, s.high
    assert s.format(2, "%") == f"0.75% [{low:.2f}%, {high:.2f}%] (2)"


def test_non_finite_values_are_left_out_and_none_left_is_an_error():
    assert summarize([1.0, float("nan"), 3.0]).n == 2
    with pytest.raises(ValueError, match="at least one"):
        summarize([float("nan")])


def test_difference_of_independent_seeds_brackets_it_and_says_whether_it_holds_zero():
    a, b = [-55.0, -60.0, -58.0, -61.0], [-90.0, -85.0, -88.0]
    d = difference(a, b)
    assert d.mean == pytest.approx(np.mean(a) - np.mean(b)) and not d.paired
    assert d.low < d.mean < d.high and d.separates() and "lies above 0" in str(d)
    tie = difference([-104.0, -100.0, -60.0, -59.0], [-87.8, -72.3, -82.3])
    assert tie.low < 0 < tie.high and tie.separates() is False and "holds 0" in str(tie)
    assert difference(b, a).format().startswith(f"{np.mean(b) - np.mean(a):+.1f}") and "below 0" in str(difference(b, a))
    # the interval of a difference is wider than either mean's: both samples vary
    assert tie.high - tie.low > summarize([-87.8, -72.3, -82.3]).high - summarize([-87.8, -72.3, -82.3]).low


def test_paired_difference_is_the_mean_per_seed_difference():
    a, b = [-80.0, -82.0, -70.0], [-90.0, -81.0, -104.7]
    d = difference(a, b, paired=True)
    assert d.paired and d.mean == pytest.approx(np.mean(np.subtract(a, b)))
    assert (d.low, d.high) == (summarize(np.subtract(a, b)).low, summarize(np.subtract(a, b)).high)
    # pairing removes what the seeds share: a common shift per seed leaves a tight interval
    shared = np.array([0.0, -40.0, 30.0])
    narrow = difference(-60 + shared + [1.0, 2.0, 3.0], -62 + shared, paired=True)
    assert narrow.separates() and not difference(-60 + shared + [1.0, 2.0, 3.0], -62 + shared).separates()
    with pytest.raises(ValueError, match="one of each per seed"):
        difference([1.0, 2.0], [1.0], paired=True)


def test_difference_with_one_seed_has_no_interval_and_bad_input_is_an_error():
    d = difference([-50.0], [-60.0, -61.0])
    assert (d.mean, d.low, d.high, d.separates()) == (pytest.approx(10.5), None, None, None)
    assert str(d) == "+10.5 (no interval with 1 seed)"
    assert str(difference([-50.0], [-60.0], paired=True)) == "+10.0 (no interval with 1 pair)"
    with pytest.raises(ValueError, match="finite"):
        difference([], [1.0])
    with pytest.raises(ValueError, match="finite"):
        difference([float("nan"), 1.0], [1.0, 2.0])
