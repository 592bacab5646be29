"""Statistics helpers, all library calls: t and bootstrap intervals, permutation tests, Holm, rliable.

SciPy gives the intervals and the permutation test, statsmodels Holm's step-down correction
and the t test's power, and rliable (Agarwal et al., NeurIPS 2021) the aggregates over runs ×
tasks: the interquartile mean with stratified-bootstrap intervals and performance profiles.
statsmodels and rliable come with the ``stats`` extra (``pip install -e ".[stats]"``) and are
imported where used; so is SciPy, whose import would add about a second to every ``run.py``
process (training and grid jobs import this module for :func:`mean_ci`).

The bottom layer of :mod:`torchrl_robust.evaluation` with :mod:`~.sweep`: plain numbers
in, plain numbers out, nothing else of the package imported.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "aggregate_intervals",
    "compare_across_seeds",
    "detectable_difference",
    "effect_size",
    "equivalence_margin",
    "equivalence_test",
    "holm_adjust",
    "mean_ci",
    "performance_profiles",
    "permutation_min_runs",
    "ratio_of_medians",
    "runs_needed",
    "t_quantile_975",
]

_STATS_EXTRA = 'pip install -c constraints.txt -e ".[stats]"'


def _require(module: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise ImportError(f"{module} is needed here: {_STATS_EXTRA} (the stats extra).") from err


def _sps():
    from scipy import stats  # here, not at the top: see the module docstring

    return stats


def t_quantile_975(df: int) -> float:
    """The 0.975 quantile of Student's t with ``df`` degrees of freedom (NaN below 1).

    Examples:
        >>> round(t_quantile_975(9), 4), round(t_quantile_975(40), 4)  # not 1.96 beyond 30
        (2.2622, 2.0211)
    """
    if df < 1:
        return math.nan
    return float(_sps().t.ppf(0.975, df))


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
    sps = _sps()
    interval = sps.bootstrap(
        (a, b), _difference_of_means, n_resamples=num_resamples, method="percentile", rng=rng
    ).confidence_interval
    test = sps.permutation_test(
        (a, b), _distance_of_means, alternative="greater", n_resamples=max_permutations, rng=rng
    )
    exact = math.comb(n + m, n) <= max_permutations
    # A Monte-Carlo p counts the observed split once more (SciPy's +1): its floor is 1/(draws + 1)
    min_p = _exact_min_p(n, m) if exact else 1 / (max_permutations + 1)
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


def holm_adjust(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values (statsmodels ``multipletests``), NaN entries left out and kept NaN.

    An adjusted p ≤ 0.05 rejects its hypothesis with the family-wise error of the whole
    family held at 5%; the family is the non-NaN entries given together.

    Examples:
        >>> [round(p, 3) for p in holm_adjust([0.01, 0.04, 0.03])]  # 3·0.01, then max(2·0.03, ...)
        [0.03, 0.06, 0.06]
        >>> holm_adjust([0.02, float("nan")])[1] != holm_adjust([0.02, float("nan")])[1]  # NaN stays NaN
        True
    """
    multitest = _require("statsmodels.stats.multitest")
    p = np.asarray(p_values, dtype=np.float64)
    out = np.full(p.shape, np.nan)
    ok = ~np.isnan(p)
    if ok.any():
        out[ok] = multitest.multipletests(p[ok], alpha=0.05, method="holm")[1]
    return [float(v) for v in out]


def detectable_difference(
    sd: float, n: int, n_second: int | None = None, *, alpha: float = 0.05, power: float = 0.8
) -> float:
    """The smallest difference of means a two-sided t test on n vs n_second runs detects with ``power``.

    ``sd`` is the runs' (pooled) standard deviation; statsmodels' ``TTestIndPower`` solves
    for the standardised effect size, so the answer is Student-t exact, not the normal
    approximation. ``n_second`` defaults to ``n``. NaN below 2 runs a side.

    Examples:
        >>> round(detectable_difference(232.0, 8)), round(detectable_difference(232.0, 8, alpha=0.05 / 6))
        (350, 462)
    """
    m = n if n_second is None else n_second
    if min(n, m) < 2 or not sd == sd:
        return math.nan
    power_ = _require("statsmodels.stats.power")
    d = power_.TTestIndPower().solve_power(effect_size=None, nobs1=n, alpha=alpha, power=power, ratio=m / n)
    # statsmodels answers a 1-element array, not a scalar, when its fallback root finder ran (large n); and
    # its root finder can land on the negative root of the two-sided power, -d: the difference is |d|·sd
    return abs(float(np.squeeze(d))) * float(sd)


def equivalence_margin(sd: float, n: int, *, alpha: float = 0.05, power: float = 0.8) -> float:
    """The smallest margin ±Δ a TOST on n vs n runs shows with ``power`` when the means agree.

    The two one-sided t tests (TOST, as statsmodels' ``ttost_ind``) each at level ``alpha``;
    equivalence is shown when both reject. With the true difference 0 the two rejections fail on
    opposite tails, so the TOST's power is at least ``2·p₁ - 1``, ``p₁`` one one-sided test's
    power at effect Δ / sd (statsmodels' ``TTestIndPower``, Student-t exact): Δ is the margin at
    which that bound reaches ``power``, so a study sized by it has at least that power. State the
    margin before the runs: a margin chosen after them is no test. NaN below 2 runs a side.

    Examples:
        >>> round(equivalence_margin(356.0, 8)), round(equivalence_margin(356.0, 24))
        (548, 305)
    """
    if n < 2 or not sd == sd:
        return math.nan
    one_sided = (1 + power) / 2
    ttest = _require("statsmodels.stats.power").TTestIndPower()
    d = ttest.solve_power(effect_size=None, nobs1=n, alpha=alpha, power=one_sided, alternative="larger")
    return abs(float(np.squeeze(d))) * float(sd)


def equivalence_test(
    first: Sequence[float], second: Sequence[float], margin: float, *, alpha: float = 0.05
) -> dict[str, Any]:
    """TOST: is the difference of mean scores inside ``±margin``? statsmodels' ``ttost_ind``, pooled variance.

    Two one-sided t tests, ``H0: difference ≤ -margin`` and ``H0: difference ≥ +margin``, each
    at level ``alpha``; equivalence is shown when both reject (``p_tost``, the larger of their
    p-values, ≤ ``alpha``). The interval that agrees with the verdict is the ``1 - 2·alpha``
    (90%) pooled-t interval of the difference: equivalence is shown exactly when it lies
    inside ``±margin``. Not shown is not a difference either: a study too small for the margin
    (:func:`equivalence_margin`) shows neither. State the margin before the runs. One run on a
    side gives no test (NaN, ``equivalent`` ``None``).

    Examples:
        >>> out = equivalence_test([2000.0, 2100.0, 1900.0, 2050.0], [2020.0, 1980.0, 2060.0, 1990.0], 300.0)
        >>> out["difference"], out["equivalent"], round(out["p_tost"], 4)
        (0.0, True, 0.0003)
        >>> equivalence_test([2000.0, 2100.0, 1900.0], [2020.0, 1980.0, 2060.0], 50.0)["equivalent"]
        False
    """
    if not margin > 0:
        raise ValueError(f"the equivalence margin must be a positive number, got {margin!r}.")
    a, b = np.asarray(first, dtype=np.float64), np.asarray(second, dtype=np.float64)
    n, m = len(a), len(b)
    if n == 0 or m == 0:
        raise ValueError(f"equivalence_test needs runs on both sides, got {n} and {m}.")
    difference = float(a.mean() - b.mean())
    out: dict[str, Any] = {"difference": difference, "margin": float(margin), "n_first": n, "n_second": m}
    if min(n, m) < 2:
        nan = math.nan
        return {**out, "p_tost": nan, "p_lower": nan, "p_upper": nan, "ci90_low": nan, "ci90_high": nan,
                "equivalent": None}  # fmt: skip
    weightstats = _require("statsmodels.stats.weightstats")
    p, lower, upper = weightstats.ttost_ind(a, b, -margin, margin, usevar="pooled")
    df = n + m - 2
    se = _pooled_sd(a, b) * math.sqrt(1 / n + 1 / m)
    half = float(_sps().t.ppf(1 - alpha, df)) * float(se)
    return {
        **out,
        "p_tost": float(p),
        "p_lower": float(lower[1]),
        "p_upper": float(upper[1]),
        "ci90_low": difference - half,
        "ci90_high": difference + half,
        "equivalent": bool(p <= alpha),
    }


def ratio_of_medians(
    first: Sequence[float], second: Sequence[float], *, num_resamples: int = 10_000, seed: int = 0
) -> dict[str, Any]:
    """``median(first) / median(second)`` with a percentile-bootstrap 95% interval (each side resampled).

    For a cost claim from the runs' own timings (EAR's s / 1k steps over AR(1:1)'s): the
    median keeps one slow session from moving the ratio, and the interval says how far the
    runs' spread lets it move. Runs of different machines mix machine speed into it; pair each
    EAR job with an AR job on the same machine where the plan allows. The values are resampled as
    independent: the seeds of one seed-stacked job share its timing, so give one value per job
    there. One run on a side gives the ratio and no interval (NaN).

    Examples:
        >>> out = ratio_of_medians([30.0, 31.0, 29.0, 30.5], [20.0, 21.0, 19.0, 20.5])
        >>> round(out["ratio"], 3), out["ci_low"] > 1.3, out["ci_high"] < 1.7
        (1.494, True, True)
    """
    a, b = np.asarray(first, dtype=np.float64), np.asarray(second, dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        raise ValueError(f"ratio_of_medians needs values on both sides, got {len(a)} and {len(b)}.")
    ratio = float(np.median(a) / np.median(b))
    out = {"ratio": ratio, "n_first": len(a), "n_second": len(b)}
    if min(len(a), len(b)) < 2:
        return {**out, "ci_low": math.nan, "ci_high": math.nan}
    interval = _sps().bootstrap(
        (a, b), lambda x, y, axis=-1: np.median(x, axis=axis) / np.median(y, axis=axis),
        n_resamples=num_resamples, method="percentile", rng=np.random.default_rng(seed),
    ).confidence_interval  # fmt: skip
    return {**out, "ci_low": float(interval.low), "ci_high": float(interval.high)}


def permutation_min_runs(alpha: float = 0.05) -> int:
    """The fewest runs a side at which :func:`compare_across_seeds` can reach p ≤ ``alpha`` at all.

    Its exact two-sided permutation test of n vs n runs cannot go below 2 / C(2n, n) (the
    observed split and its mirror image), whatever the difference: a study sized by a t test
    alone (:func:`runs_needed`) can be too small for the verdict it will be judged by.

    Examples:
        >>> permutation_min_runs(0.05), permutation_min_runs(0.05 / 7)  # 4 vs 4: 0.029; 6 vs 6: 0.0022
        (4, 6)
    """
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be a significance level in (0, 1), got {alpha}")
    n = 2
    while _exact_min_p(n, n) > alpha:
        n += 1
    return n


def _exact_min_p(n: int, m: int) -> float:
    # the exact two-sided test's smallest p: the observed split always counts, and with equal sizes its
    # mirror image (groups swapped) too
    return (2 if n == m else 1) / math.comb(n + m, n)


def runs_needed(sd: float, difference: float, *, alpha: float = 0.05, power: float = 0.8) -> int:
    """The runs per side a two-sided t test needs to detect ``difference`` with ``power``.

    The inverse of :func:`detectable_difference` at equal run counts: it sizes a bigger study
    from a smaller one's spread.

    ``sd`` is the runs' (pooled) standard deviation, e.g. a comparison's ``pooled_sd`` in the
    report's ``results.json``; pass ``alpha`` divided by the number of planned pairs for Holm's
    strictest step. The answer is rounded up to whole runs (at least 2).

    Examples:
        >>> runs_needed(232.0, 350.0), runs_needed(232.0, 100.0), runs_needed(232.0, 100.0, alpha=0.05 / 7)
        (8, 86, 137)
    """
    if not (sd > 0 and math.isfinite(sd)):
        raise ValueError(f"sd must be a positive finite standard deviation, got {sd}")
    if not (difference > 0 and math.isfinite(difference)):
        raise ValueError(f"difference must be a positive finite return difference, got {difference}")

    # The fewest n whose detectable difference reaches it (it falls as n grows); statsmodels' own solve
    # for nobs1 returns NaN for effects too large for its root finder. The bisection over n asks the t
    # test's power at effect size difference / sd instead of detectable_difference's root solve (one
    # evaluation instead of ~40: the report calls this hundreds of times). The two criteria are the same
    # up to the root finder's tolerance, and the power is NaN where the effect is so large that it is ~1;
    # so the answer is then settled on detectable_difference itself, a step or two around the estimate.
    ttest = _require("statsmodels.stats.power").TTestIndPower()
    effect = difference / sd

    def powerful(n: int) -> bool:
        p = float(ttest.power(effect_size=effect, nobs1=n, alpha=alpha, ratio=1.0))
        return n >= 2 and (p != p or p >= power)

    def detects(n: int) -> bool:
        return n >= 2 and detectable_difference(sd, n, alpha=alpha, power=power) <= difference

    low, high = 1, 2  # neither criterion holds at low (a t test needs two runs a side)
    while not powerful(high):
        low, high = high, high * 2
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (low, mid) if powerful(mid) else (mid, high)
    while not detects(high):
        high += 1
    while detects(high - 1):
        high -= 1
    return high


def _pooled_sd(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    n, m = x.shape[axis], y.shape[axis]
    return np.sqrt(
        ((n - 1) * np.var(x, axis=axis, ddof=1) + (m - 1) * np.var(y, axis=axis, ddof=1)) / (n + m - 2)
    )


def _hedges_g(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    n, m = x.shape[axis], y.shape[axis]
    pooled = _pooled_sd(x, y, axis)
    correction = 1 - 3 / (4 * (n + m) - 9)  # Hedges' small-sample bias correction of Cohen's d
    with np.errstate(divide="ignore", invalid="ignore"):
        return correction * (np.mean(x, axis=axis) - np.mean(y, axis=axis)) / pooled


def effect_size(
    first: Sequence[float], second: Sequence[float], *, num_resamples: int = 10_000, seed: int = 0
) -> dict[str, float]:
    """Hedges' g (standardised difference of means) with a percentile-bootstrap 95% CI, and the pooled SD.

    ``g`` is the difference of means over the pooled standard deviation, times Hedges'
    small-sample correction; the interval is ``scipy.stats.bootstrap`` resampling each
    side's runs independently. NaN with fewer than 2 runs a side; the interval is NaN with
    fewer than 3 (resamples of 2 runs often have no spread, so g is infinite) or where the
    spread is 0.

    Examples:
        >>> out = effect_size([3.0, 4.0, 5.0, 6.0], [1.0, 2.0, 3.0, 4.0], num_resamples=500)
        >>> round(out["g"], 3), round(out["pooled_sd"], 3)  # (2 / 1.291) x (1 - 3 / 23)
        (1.347, 1.291)
    """
    a, b = np.asarray(first, dtype=np.float64), np.asarray(second, dtype=np.float64)
    nan = math.nan
    if min(len(a), len(b)) < 2:
        return {"g": nan, "g_ci_low": nan, "g_ci_high": nan, "pooled_sd": nan}
    n, m = len(a), len(b)
    pooled = float(_pooled_sd(a, b))
    g = float(_hedges_g(a, b))
    if pooled == 0:
        return {"g": nan, "g_ci_low": nan, "g_ci_high": nan, "pooled_sd": 0.0}
    if min(n, m) < 3:
        return {"g": g, "g_ci_low": nan, "g_ci_high": nan, "pooled_sd": pooled}
    with warnings.catch_warnings():
        # a resample without spread on a side gives g = ±inf (a warning each): an infinite end is NaN
        warnings.filterwarnings("ignore", category=RuntimeWarning)
        interval = (
            _sps()
            .bootstrap(
                (a, b),
                _hedges_g,
                n_resamples=num_resamples,
                method="percentile",
                rng=np.random.default_rng(seed),
            )
            .confidence_interval
        )
    low, high = (float(v) if math.isfinite(v) else nan for v in (interval.low, interval.high))
    return {"g": g, "g_ci_low": low, "g_ci_high": high, "pooled_sd": pooled}


def _score_matrices(scores: dict[str, Sequence[Sequence[float]]]) -> dict[str, np.ndarray]:
    out = {}
    for name, rows in scores.items():
        m = np.asarray(rows, dtype=np.float64)
        if m.ndim != 2 or m.shape[0] < 1 or m.shape[1] < 1:
            raise ValueError(f"scores[{name!r}] must be a runs × tasks matrix of numbers, got {m.shape}.")
        if np.isnan(m).any():  # which entry: the caller maps it back to its run and task
            run, task = (int(i) for i in np.argwhere(np.isnan(m))[0])
            raise ValueError(
                f"scores[{name!r}][{run}][{task}] (run {run}, task {task} of a {m.shape[0]} × {m.shape[1]} "
                "matrix) is NaN: give every run a number on every task, or leave the run out."
            )
        out[name] = m
    return out


def _rliable_intervals(matrices: dict[str, np.ndarray], func, reps: int, seed: int):
    library = _require("rliable.library")
    # rliable 1.2's StratifiedBootstrap draws its resamples from numpy's *global* RNG
    # (np.random.choice in update_indices), whatever random_state it is given: seed that RNG for
    # the call, and put the caller's state back after it
    saved = np.random.get_state()  # noqa: NPY002 - the global RNG rliable draws from
    np.random.seed(seed)  # noqa: NPY002
    try:
        with warnings.catch_warnings():
            # rliable hands arch its RandomState as random_state=, which arch 7 deprecates
            warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
            return library.get_interval_estimates(
                matrices, func, reps=reps, random_state=np.random.RandomState(seed)
            )
    finally:
        np.random.set_state(saved)  # noqa: NPY002


def aggregate_intervals(
    scores: dict[str, Sequence[Sequence[float]]], *, reps: int = 5_000, seed: int = 0
) -> dict[str, dict[str, float]]:
    """Interquartile mean, mean and median over runs × tasks (grid cells), stratified-bootstrap 95% CIs.

    Per algorithm: the interquartile mean (``iqm``, the mean of the middle 50% of all run ×
    task scores: robust to a few outlier runs, less noisy than the median), the ``mean`` and
    the ``median`` (rliable's: of the per-task means over runs), each with its percentile
    interval from rliable's stratified bootstrap (runs resampled within each task),
    reproducible through ``seed``.

    Examples:
        >>> out = aggregate_intervals({"a": [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]]}, reps=200)
        >>> out["a"]["iqm"], out["a"]["mean"], out["a"]["runs"], out["a"]["tasks"]
        (4.5, 4.5, 4, 2)
        >>> out["a"]["iqm_ci_low"] <= 4.5 <= out["a"]["iqm_ci_high"]
        True
    """
    metrics = _require("rliable.metrics")
    matrices = _score_matrices(scores)

    def aggregates(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x), metrics.aggregate_median(x)])

    points, intervals = _rliable_intervals(matrices, aggregates, reps, seed)
    out = {}
    for name, m in matrices.items():
        row: dict[str, float] = {"runs": m.shape[0], "tasks": m.shape[1]}
        for i, key in enumerate(("iqm", "mean", "median")):
            row[key] = float(points[name][i])
            row[f"{key}_ci_low"], row[f"{key}_ci_high"] = (float(v) for v in intervals[name][:, i])
        out[name] = row
    return out


def performance_profiles(
    scores: dict[str, Sequence[Sequence[float]]], taus: Sequence[float], *, reps: int = 2_000, seed: int = 0
) -> dict[str, dict[str, list[float]]]:
    """Performance profiles: the share of run × task scores above each ``tau``, with 95% bands (rliable).

    A curve that lies above another over all ``taus`` is better everywhere; the bands are the
    stratified bootstrap's percentile intervals (reproducible through ``seed``).

    Examples:
        >>> out = performance_profiles({"a": [[0.0, 10.0], [20.0, 30.0]]}, [5.0, 25.0], reps=100)
        >>> out["a"]["fraction"]
        [0.75, 0.25]
    """
    library = _require("rliable.library")
    matrices = _score_matrices(scores)
    tau = np.asarray(taus, dtype=np.float64)

    def profile(x: np.ndarray) -> np.ndarray:
        return library.score_distributions(x, tau)

    points, intervals = _rliable_intervals(matrices, profile, reps, seed)
    return {
        name: {
            "tau": [float(t) for t in tau],
            "fraction": [float(v) for v in points[name]],
            "ci_low": [float(v) for v in intervals[name][0]],
            "ci_high": [float(v) for v in intervals[name][1]],
        }
        for name in matrices
    }
