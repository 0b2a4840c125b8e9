"""Confidence intervals for the evaluation tables, which the paper reports without any.

Counts of episodes with an outcome (collisions, successes) get the Wilson score interval, which
stays inside [0, n] and is sensible at 0 / n, where the normal approximation collapses to a
point. Means (task time, invasive actions per episode) get a seeded percentile bootstrap.
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np


def normal_quantile(confidence: float) -> float:
    """The two-sided standard-normal quantile z of `confidence` (1.96 at 95 %)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    return NormalDist().inv_cdf(0.5 + confidence / 2)


def wilson(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``successes / trials``."""
    if trials <= 0 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials, trials > 0; got {successes}/{trials}")
    z = normal_quantile(confidence)
    p, n = successes / trials, trials
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def wilson_count(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson interval as counts out of `trials` (the paper's tables give totals)."""
    low, high = wilson(successes, trials, confidence)
    return low * trials, high * trials


def bootstrap_mean(
    values: np.ndarray, confidence: float = 0.95, resamples: int = 10_000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Percentile bootstrap interval of the mean over axis 0 of `values` (``[n, ...]``)."""
    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    if n == 0:
        raise ValueError("a bootstrap interval needs at least one value")
    if n == 1:
        return values[0], values[0]
    picks = np.random.default_rng(seed).integers(0, n, size=(resamples, n))
    means = values[picks].mean(axis=1)
    tail = (1 - confidence) / 2 * 100
    return np.percentile(means, tail, axis=0), np.percentile(means, 100 - tail, axis=0)
