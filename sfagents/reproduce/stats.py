"""Verdicts that can fail: each claim of the report is a statistic over seeds with a 95%
confidence interval, and the verdict is what the interval says.

Intervals are percentile bootstraps over seeds (`RESAMPLES` resamples from a fixed
generator, so a report is the same every time it is written from the same runs), the
interval rliable reports, computed here in a few lines of numpy. Two runs are
independent (different runs train different networks), so a difference resamples each
run's seeds on its own (a stratified bootstrap). With 10 seeds a percentile interval is
about 0.8 times as wide as Student's t interval of the same data; the report says so. A
claim is "yes" only when the whole interval is on the claim's side, "**no**" when the
whole interval is on the other, and "not shown" when it straddles the line.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

LEVEL = 0.95
RESAMPLES = 10_000


class Interval(NamedTuple):
    """A statistic's estimate over the seeds and its 95% interval [low, high]."""

    estimate: float
    low: float
    high: float

    def text(self, digits: int = 2, fmt: str = "+") -> str:
        f = lambda x: f"{x:{fmt},.{digits}f}"  # noqa: E731
        return f"{f(self.estimate)}, 95% CI [{f(self.low)}, {f(self.high)}]"


def _means(x, rng: np.random.Generator) -> np.ndarray:
    """The mean of `RESAMPLES` resamples of x's seeds (with replacement): [RESAMPLES]."""
    x = np.asarray(x, np.float64)
    return x[rng.integers(0, x.size, (RESAMPLES, x.size))].mean(axis=1)


def _interval(estimate: float, samples: np.ndarray) -> Interval:
    tail = 100 * (1 - LEVEL) / 2
    low, high = np.percentile(samples, [tail, 100 - tail])
    return Interval(float(estimate), float(low), float(high))


def mean(x) -> Interval:
    """The mean over seeds of x [S] and its interval."""
    rng = np.random.default_rng(0)
    return _interval(np.mean(x), _means(x, rng))


def difference(a, b, scale: float = 1.0) -> Interval:
    """mean(a) - scale * mean(b) for two independent runs' seeds a [S_a], b [S_b]."""
    rng = np.random.default_rng(0)
    estimate = np.mean(a) - scale * np.mean(b)
    return _interval(estimate, _means(a, rng) - scale * _means(b, rng))


def paired_difference(a, b) -> Interval:
    """mean(a - b) for two measurements of the same seeds a [S], b [S]."""
    return mean(np.asarray(a, np.float64) - np.asarray(b, np.float64))


def above(interval: Interval, line: float = 0.0) -> str:
    """Whether the statistic is above `line`: yes (the whole interval is), **no** (the whole
    interval is at or below it) or not shown; the statistic follows in parentheses."""
    if interval.low > line:
        word = "yes"
    elif interval.high <= line:
        word = "**no**"
    else:
        word = "not shown"
    return f"{word} ({interval.text()})"


def at_most(interval: Interval, bound: float, digits: int = 0) -> str:
    """Whether the statistic is at most `bound`: yes (the whole interval is), **no** (the
    whole interval is above it) or not shown."""
    if interval.high <= bound:
        word = "yes"
    elif interval.low > bound:
        word = "**no**"
    else:
        word = "not shown"
    return f"{word} ({interval.text(digits, fmt='')})"
