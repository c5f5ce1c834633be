"""Statistics across run seeds: the mean with a 95% bootstrap confidence interval.

A table cell made from several seeds shows its seed count and the interval, and a verdict against the
paper says whether the paper's number lies inside it. The bootstrap is ``scipy.stats.bootstrap``
(percentile method, a fixed random stream), so the same values give the same interval on every machine.
With one seed there is no interval; with two or three it is wide, and says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

#: Resamples of the bootstrap: enough that the interval's ends are stable to the printed digit.
RESAMPLES = 10_000
CONFIDENCE = 0.95


@dataclass(frozen=True)
class SeedSummary:
    """Mean of a metric over run seeds, and a bootstrap confidence interval of that mean."""

    n: int
    """Number of seeds."""
    mean: float
    """Mean over the seeds."""
    low: float | None
    """Lower end of the 95% interval (None with fewer than 2 seeds)."""
    high: float | None
    """Upper end of the 95% interval (None with fewer than 2 seeds)."""

    def contains(self, value: float) -> bool | None:
        """Whether ``value`` (e.g. the paper's number) lies inside the interval; None without one."""
        if self.low is None or self.high is None:
            return None
        return self.low <= value <= self.high

    def format(self, digits: int = 1, unit: str = "") -> str:
        """A table cell: ``-94.5 [-105.8, -83.5] (4)``, the seed count in brackets; ``-46.1 (1 seed)``."""
        def number(x: float) -> str:
            return f"{x:.{digits}f}{unit}"

        if self.low is None or self.high is None:
            return f"{number(self.mean)} (1 seed)"
        return f"{number(self.mean)} [{number(self.low)}, {number(self.high)}] ({self.n})"

    def __str__(self) -> str:
        return self.format()

    def versus(self, value: float, digits: int = 1, unit: str = "") -> str:
        """Where ``value`` (the paper's number) lies: 'paper -56.6 outside the interval', or, with one seed,
        'paper -77.2, no interval with 1 seed'."""
        inside = self.contains(value)
        number = f"paper {value:.{digits}f}{unit}"
        if inside is None:
            return f"{number}, no interval with 1 seed"
        return f"{number} {'inside' if inside else 'outside'} the interval"


def summarize(values: Sequence[float], seed: int = 0) -> SeedSummary:
    """The mean of ``values`` (one per run seed) with its 95% percentile-bootstrap interval."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if x.size == 0:
        raise ValueError("summarize needs at least one finite value")
    mean = float(x.mean())
    if x.size < 2:
        return SeedSummary(1, mean, None, None)
    if np.all(x == x[0]):  # every resample has the same mean
        return SeedSummary(int(x.size), mean, mean, mean)
    result = stats.bootstrap((x,), np.mean, confidence_level=CONFIDENCE, n_resamples=RESAMPLES,
                             method="percentile", rng=np.random.default_rng(seed))
    ci = result.confidence_interval
    return SeedSummary(int(x.size), mean, float(ci.low), float(ci.high))
