"""Statistics across run seeds: the mean with a 95% bootstrap confidence interval, and the difference of two
methods' means with its interval.

A table cell made from several seeds shows its seed count and the interval, and a verdict against the
paper says whether the paper's number lies inside it. A claim that one method beats another also shows the
difference of their means (``difference``): an interval that holds 0 says the seeds do not tell them apart.
The bootstrap is ``scipy.stats.bootstrap`` (percentile method, a fixed random stream), so the same values
give the same interval on every machine.
With one seed there is no interval; with two or three it is wide, and says so.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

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
    from scipy import stats  # loaded when first needed: it takes a second to import

    result = stats.bootstrap((x,), np.mean, confidence_level=CONFIDENCE, n_resamples=RESAMPLES,
                             method="percentile", rng=np.random.default_rng(seed))
    ci = result.confidence_interval
    return SeedSummary(int(x.size), mean, float(ci.low), float(ci.high))


@dataclass(frozen=True)
class Difference:
    """Mean of ``a`` minus mean of ``b`` over run seeds, and a bootstrap confidence interval of it."""

    mean: float
    """The difference of the means."""
    low: float | None
    """Lower end of the 95% interval (None: a side has 1 seed, or 1 pair)."""
    high: float | None
    """Upper end of the 95% interval."""
    paired: bool
    """Per-seed differences (the two arms of one seed's pipeline) rather than two independent samples."""

    def separates(self) -> bool | None:
        """Whether the interval lies wholly on one side of 0; None without an interval."""
        if self.low is None or self.high is None:
            return None
        return self.low > 0 or self.high < 0

    def format(self, digits: int = 1) -> str:
        """'+0.00607 [-10.4, 10.1], the interval holds 0'; '+5.0 (no interval with 1 seed)'."""
        # a difference that rounds to 0 keeps 3 significant digits: its sign may decide a verdict
        text = f"{self.mean:+.{digits}f}" if round(self.mean, digits) != 0 else f"{self.mean:+.3g}"
        if self.low is None or self.high is None:
            return text + f" (no interval with 1 {'pair' if self.paired else 'seed'})"
        side = "holds 0" if not self.separates() else ("lies above 0" if self.low > 0 else "lies below 0")
        return f"{text} [{self.low:+.{digits}f}, {self.high:+.{digits}f}], the interval {side}"

    def __str__(self) -> str:
        return self.format()


def difference(a: Sequence[float], b: Sequence[float], paired: bool = False, seed: int = 0) -> Difference:
    """``mean(a) - mean(b)`` with its 95% percentile-bootstrap interval.

    ``paired``: ``a[i]`` and ``b[i]`` belong together (one seed's two arms, trained on the same expert set), so
    the interval is of the mean per-seed difference; otherwise the two samples are resampled independently
    (``scipy.stats.bootstrap`` with two samples).
    """
    x, y = (np.asarray(v, dtype=np.float64) for v in (a, b))
    if x.size == 0 or y.size == 0 or not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("difference needs finite values on both sides")
    if paired:
        if x.shape != y.shape:
            raise ValueError(f"paired values need one of each per seed, got {x.size} and {y.size}")
        one = summarize(x - y, seed)
        return Difference(one.mean, one.low, one.high, True)
    mean = float(x.mean() - y.mean())
    if x.size < 2 or y.size < 2:
        return Difference(mean, None, None, False)
    if np.all(x == x[0]) and np.all(y == y[0]):
        return Difference(mean, mean, mean, False)
    from scipy import stats

    result = stats.bootstrap((x, y), lambda u, v, axis: u.mean(axis=axis) - v.mean(axis=axis),
                             confidence_level=CONFIDENCE, n_resamples=RESAMPLES, method="percentile",
                             rng=np.random.default_rng(seed))
    ci = result.confidence_interval
    return Difference(mean, float(ci.low), float(ci.high), False)
