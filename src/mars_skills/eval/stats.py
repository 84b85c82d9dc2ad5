"""Confidence intervals for the evaluation's figures: the Wilson score interval for a rate
(S_R, a chain position's success) and a seeded percentile bootstrap for a mean (T_S over
seeds, average chain length over chains)."""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Sequence

import numpy as np

Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile: a two-sided 95 % interval


def wilson(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval (lo, hi) of a binomial rate `successes / n`; (0, 1) for
    n = 0. Unlike the normal approximation it stays inside [0, 1] and is not empty at 0 or n
    successes, which matters at the paper's 5–10 trials. ValueError for impossible counts."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"wilson: {successes} successes of {n} trials is not a count")
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def bootstrap_ci(
    values: Sequence[float],
    stat: Callable[..., float] = np.mean,
    n_resamples: int = 2000,
    seed: int = 0,
    confidence: float = 0.95,
) -> tuple[float, float]:
    """A percentile bootstrap interval (lo, hi) of `stat(values)` (`scipy.stats.bootstrap`,
    resampled with `numpy.random.default_rng(seed)`: the same values and seed give the same
    interval). Fewer than two values have no spread to resample: (v, v), or (nan, nan) for
    none. Percentile rather than BCa, which is undefined for constant samples (a row that
    succeeds at every seed)."""
    from scipy.stats import bootstrap

    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return (math.nan, math.nan)
    if data.size == 1 or np.all(data == data[0]):
        v = float(stat(data))
        return (v, v)
    # scipy ≥ 1.15 takes `rng`; 1.11–1.14 (which pyproject allows) only `random_state`
    key = "rng" if "rng" in inspect.signature(bootstrap).parameters else "random_state"
    result = bootstrap(
        (data,),
        stat,
        n_resamples=n_resamples,
        confidence_level=confidence,
        method="percentile",
        **{key: np.random.default_rng(seed)},
    )
    ci = result.confidence_interval
    return (float(ci.low), float(ci.high))
