"""Seed statistics: the mean and its bootstrap interval."""

from __future__ import annotations

import numpy as np
import pytest

from dacairl.lab.stats import summarize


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
