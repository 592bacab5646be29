"""Small statistics helpers: mean, std and Student-t 95% confidence intervals."""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["mean_ci", "t_quantile_975"]

# two-sided 95% Student-t quantiles, df = 1..30 (beyond: normal approximation)
_T975 = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
]  # fmt: skip


def t_quantile_975(df: int) -> float:
    """The 0.975 quantile of Student's t with ``df`` degrees of freedom."""
    if df < 1:
        return math.nan
    return _T975[df - 1] if df <= len(_T975) else 1.96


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
