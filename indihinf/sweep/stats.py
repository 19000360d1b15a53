"""Statistics of a sweep: a failure rate is reported with its exact (Clopper-Pearson) binomial interval, so that
zero failures in 10,000 flights reads as "below 3.7e-4 at 95 %", not as "never"."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

PERCENTILES = (50, 95, 99)


@dataclass(frozen=True)
class FailureRate:
    """``failures`` of ``flights``, the rate and its two-sided Clopper-Pearson interval at ``confidence``."""

    failures: int
    flights: int
    confidence: float
    lower: float
    upper: float

    @property
    def rate(self) -> float:
        return self.failures / self.flights if self.flights else 0.0

    def to_dict(self) -> dict:
        return {"failures": self.failures, "flights": self.flights, "rate": self.rate, "confidence": self.confidence,
                "lower": self.lower, "upper": self.upper}


def clopper_pearson(failures: int, flights: int, confidence: float = 0.95) -> FailureRate:
    """The exact binomial interval of a failure rate.

    Parameters
    ----------
    failures, flights : int
        Counts (0 <= failures <= flights).
    confidence : float
        Two-sided level (0.95: 2.5 % in each tail).

    Returns
    -------
    FailureRate

    Examples
    --------
    >>> round(clopper_pearson(0, 10).upper, 4)   # the "rule of three" is its approximation, 3/n
    0.3085
    """
    alpha = 1.0 - confidence
    lower = 0.0 if failures == 0 else float(stats.beta.ppf(alpha / 2, failures, flights - failures + 1))
    upper = 1.0 if failures == flights else float(stats.beta.ppf(1 - alpha / 2, failures + 1, flights - failures))
    return FailureRate(failures, flights, confidence, lower, upper)


def percentiles(values: np.ndarray) -> dict:
    """p50, p95, p99 and max of the finite values (None when there are none)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return {**{f"p{q}": None for q in PERCENTILES}, "max": None}
    return {**{f"p{q}": float(np.percentile(finite, q)) for q in PERCENTILES}, "max": float(finite.max())}
