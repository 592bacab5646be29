"""Statistics helpers, all SciPy calls: Student-t intervals, bootstrap intervals, permutation tests.

The bottom layer of :mod:`torchrl_robust.evaluation` with :mod:`~.sweep`: plain numbers
in, plain numbers out, nothing else of the package imported.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats as sps

__all__ = ["compare_across_seeds", "mean_ci", "t_quantile_975"]


def t_quantile_975(df: int) -> float:
    """The 0.975 quantile of Student's t with ``df`` degrees of freedom (NaN below 1).

    Examples:
        >>> round(t_quantile_975(9), 4), round(t_quantile_975(40), 4)  # not 1.96 beyond 30
        (2.2622, 2.0211)
    """
    if df < 1:
        return math.nan
    return float(sps.t.ppf(0.975, df))


def mean_ci(values: Sequence[float]) -> dict[str, float]:
    """Mean, sample std and the 95% t-interval of the mean.

    Examples:
        >>> r = mean_ci([1.0, 2.0, 3.0])
        >>> r["mean"], round(r["std"], 3), round(r["ci_low"], 3), round(r["ci_high"], 3)
        (2.0, 1.0, -0.484, 4.484)
    """
    n = len(values)
    if n == 0:
        return {"mean": math.nan, "std": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": 0}
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    half = t_quantile_975(n - 1) * std / math.sqrt(n) if n > 1 else math.nan
    return {"mean": mean, "std": std, "ci_low": mean - half, "ci_high": mean + half, "n": n}


def _difference_of_means(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(x, axis=axis) - np.mean(y, axis=axis)


def _distance_of_means(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    # |difference|, with alternative="greater": the two-sided p is the share of splits at
    # least as far from zero as the observed one, for unequal group sizes too (SciPy's
    # "two-sided" doubles the smaller tail instead)
    return np.abs(_difference_of_means(x, y, axis))


def compare_across_seeds(
    first: Sequence[float],
    second: Sequence[float],
    *,
    num_resamples: int = 10_000,
    max_permutations: int = 100_000,
    seed: int = 0,
) -> dict[str, Any]:
    """Difference of mean scores across runs: a bootstrap 95% interval and a permutation test.

    The interval (``scipy.stats.bootstrap``, percentile method, each side's runs resampled
    independently) describes the spread; the verdict comes from the two-sided permutation
    p-value of the difference of means (``scipy.stats.permutation_test``; the share of splits
    of the pooled runs into the two group sizes whose difference is at least as far from 0),
    significant at p ≤ 0.05. It is exact (every split) when there are at most
    ``max_permutations`` splits, else a Monte-Carlo estimate (``exact`` is ``False``). Both
    draw from ``numpy.random.default_rng(seed)``, so the result is reproducible. With few runs
    no split can reach p ≤ 0.05: 3 vs 3 runs cannot go below p = 0.1, and the verdict then
    says so (``min_p``). One run on a side gives no interval or p-value (NaN) and no verdict (``None``).

    Examples:
        >>> out = compare_across_seeds([10.0, 11.0, 12.0, 13.0], [1.0, 2.0, 3.0, 4.0])
        >>> out["difference"], round(out["p_permutation"], 3), out["significant"], out["exact"]
        (9.0, 0.029, True, True)
        >>> out = compare_across_seeds([10.0, 11.0, 12.0], [1.0, 2.0, 3.0])
        >>> round(out["p_permutation"], 2), out["significant"]  # the best 3 vs 3 can do
        (0.1, False)
        >>> compare_across_seeds([1.0], [2.0, 3.0])["significant"] is None
        True
    """
    a, b = np.asarray(first, dtype=np.float64), np.asarray(second, dtype=np.float64)
    n, m = len(a), len(b)
    if n == 0 or m == 0:
        raise ValueError(f"compare_across_seeds needs runs on both sides, got {n} and {m}.")
    difference = float(a.mean() - b.mean())
    if min(n, m) < 2:  # one run has no spread to resample, and SciPy permutes two or more a side
        nan = math.nan
        return {"difference": difference, "ci_low": nan, "ci_high": nan, "p_permutation": nan, "min_p": nan,
                "n_first": n, "n_second": m, "significant": None, "exact": False}  # fmt: skip
    rng = np.random.default_rng(seed)
    interval = sps.bootstrap(
        (a, b), _difference_of_means, n_resamples=num_resamples, method="percentile", rng=rng
    ).confidence_interval
    test = sps.permutation_test(
        (a, b), _distance_of_means, alternative="greater", n_resamples=max_permutations, rng=rng
    )
    splits = math.comb(n + m, n)
    exact = splits <= max_permutations
    # the observed split always counts; with equal sizes its mirror image (groups swapped) too.
    # A Monte-Carlo p counts the observed split once more (SciPy's +1): its floor is 1/(draws + 1)
    min_p = (2 if n == m else 1) / splits if exact else 1 / (max_permutations + 1)
    return {
        "difference": difference,
        "ci_low": float(interval.low),
        "ci_high": float(interval.high),
        "p_permutation": float(test.pvalue),
        "min_p": min_p,
        "n_first": n,
        "n_second": m,
        "significant": bool(test.pvalue <= 0.05),
        "exact": exact,
    }
