"""The study statistics: Holm, t-test power, rliable IQM intervals and performance profiles."""

import math

import numpy as np
import pytest
from scipy import stats as sps

from torchrl_robust.evaluation.stats import (
    aggregate_intervals,
    compare_across_seeds,
    detectable_difference,
    equivalence_margin,
    equivalence_test,
    holm_adjust,
    performance_profiles,
    permutation_min_runs,
    ratio_of_medians,
    runs_needed,
)


def _holm_by_hand(p):
    order = np.argsort(p)
    adjusted, running = np.empty(len(p)), 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def test_holm_is_the_step_down_in_the_given_order_and_skips_nan():
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 0.2, size=7)
    assert holm_adjust(p) == pytest.approx(list(_holm_by_hand(p)))
    with_nan = [p[0], math.nan, p[1], p[2]]
    out = holm_adjust(with_nan)
    assert math.isnan(out[1])
    assert [out[0], out[2], out[3]] == pytest.approx(list(_holm_by_hand(np.array([p[0], p[1], p[2]]))))
    assert all(math.isnan(v) for v in holm_adjust([math.nan, math.nan]))


def test_detectable_difference_has_the_requested_power():
    """At the returned difference, the two-sided t test's power (noncentral t, SciPy) is 0.8."""
    sd = 232.0
    for n, alpha in ((8, 0.05), (16, 0.05 / 6)):
        d = detectable_difference(sd, n, alpha=alpha) / sd
        df, nc = 2 * n - 2, d * math.sqrt(n / 2)
        crit = sps.t.ppf(1 - alpha / 2, df)
        power = sps.nct.sf(crit, df, nc) + sps.nct.cdf(-crit, df, nc)
        assert power == pytest.approx(0.8, abs=1e-3)
    assert detectable_difference(sd, 16) < detectable_difference(sd, 8)
    assert math.isnan(detectable_difference(sd, 1))
    # statsmodels' root finder can answer the negative root of the two-sided power: the difference is |d|
    assert detectable_difference(1185.0859521146167, 144, alpha=0.05 / 7) == pytest.approx(496.398, abs=1e-3)


def test_equivalence_margin_gives_statsmodels_tost_its_power():
    """At the margin it returns, statsmodels' TOST (ttost_ind) on equal means shows equivalence in at least
    about 80% of simulated studies (600 here: 0.75 allows their noise); at 0.7 of that margin, in about a
    third (the bound is not loose)."""
    from statsmodels.stats.weightstats import ttost_ind

    rng = np.random.default_rng(0)
    for n in (6, 12):
        margin = equivalence_margin(1.0, n)
        shown = {}
        for scale in (1.0, 0.7):
            hits = 0
            for _ in range(600):
                x, y = rng.normal(size=n), rng.normal(size=n)
                hits += ttost_ind(x, y, -scale * margin, scale * margin, usevar="pooled")[0] < 0.05
            shown[scale] = hits / 600
        assert shown[1.0] >= 0.75 and shown[0.7] < 0.5, (n, margin, shown)  # about 0.80 and 0.33
    assert equivalence_margin(1.0, 24) < equivalence_margin(1.0, 8)
    assert math.isnan(equivalence_margin(1.0, 1))


def test_equivalence_test_is_statsmodels_tost_and_its_interval_agrees_with_the_verdict():
    """equivalence_test's p is ttost_ind's; its verdict is "the 90% pooled-t interval lies inside ±margin"
    on every simulated study (the interval a report shows cannot disagree with the test); it refuses a bad
    margin and gives no verdict on one run a side."""
    from statsmodels.stats.weightstats import ttost_ind

    rng = np.random.default_rng(1)
    verdicts = set()
    for _ in range(200):
        n, m = rng.integers(2, 9, size=2)
        x, y = rng.normal(0, 300, size=n), rng.normal(rng.uniform(-200, 200), 300, size=m)
        out = equivalence_test(x, y, 300.0)
        assert out["p_tost"] == pytest.approx(ttost_ind(x, y, -300.0, 300.0, usevar="pooled")[0])
        assert out["p_tost"] == pytest.approx(max(out["p_lower"], out["p_upper"]))
        inside = -300.0 < out["ci90_low"] and out["ci90_high"] < 300.0
        assert out["equivalent"] == inside, out
        verdicts.add(out["equivalent"])
    assert verdicts == {True, False}  # both verdicts were reached: the check above could fail
    with pytest.raises(ValueError, match="positive number, got -1"):
        equivalence_test([1.0, 2.0], [1.0, 2.0], -1.0)
    single = equivalence_test([1.0], [1.0, 2.0], 1.0)
    assert single["equivalent"] is None and math.isnan(single["p_tost"])


def test_ratio_of_medians_interval_covers_its_ratio_and_narrows_with_runs():
    rng = np.random.default_rng(2)
    few = ratio_of_medians(rng.normal(30, 2, 4), rng.normal(20, 2, 4))
    many = ratio_of_medians(rng.normal(30, 2, 32), rng.normal(20, 2, 32))
    for out in (few, many):
        assert out["ci_low"] < out["ratio"] < out["ci_high"]
    assert many["ci_high"] - many["ci_low"] < few["ci_high"] - few["ci_low"]
    assert 1.4 < many["ci_low"] and many["ci_high"] < 1.6  # the true ratio is 1.5
    assert math.isnan(ratio_of_medians([1.0], [2.0, 3.0])["ci_low"])
    with pytest.raises(ValueError, match="values on both sides"):
        ratio_of_medians([], [1.0])


def test_runs_needed_is_the_fewest_runs_whose_detectable_difference_reaches_it():
    """runs_needed inverts detectable_difference: n runs a side detect the difference, n - 1 do not."""
    for sd, difference, alpha in (
        (356.0, 200.0, 0.05),
        (356.0, 200.0, 0.05 / 7),
        (82.0, 100.0, 0.05),
        (610.0, 45.0, 0.05),
        (1185.0859521146167, 478.83484633301686, 0.05 / 7),  # at n = 144 statsmodels' root was negative
        (547.7508509027962, 2967.9625649952177, 0.05 / 7),  # the t test's power is NaN at n = 5 (effect 5.4)
    ):
        n = runs_needed(sd, difference, alpha=alpha)
        assert detectable_difference(sd, n, alpha=alpha) <= difference
        assert n == 2 or detectable_difference(sd, n - 1, alpha=alpha) > difference
    assert runs_needed(10.0, 1000.0) == 2  # a huge effect still needs two runs a side for a t test
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="sd must be"):
            runs_needed(bad, 100.0)
        with pytest.raises(ValueError, match="difference must be"):
            runs_needed(100.0, bad)


@pytest.mark.parametrize("alpha", [0.05, 0.05 / 7])
def test_permutation_min_runs_is_where_the_permutation_test_first_can_pass(alpha):
    """Fully separated groups give the smallest p there is: it passes at n a side, not at n - 1."""
    n = permutation_min_runs(alpha)
    for runs, passes in ((n, True), (n - 1, False)):
        out = compare_across_seeds([100.0 + i for i in range(runs)], [float(i) for i in range(runs)])
        assert out["exact"] and (out["p_permutation"] <= alpha) is passes
    with pytest.raises(ValueError, match=r"got 1\.5"):
        permutation_min_runs(1.5)


def test_iqm_intervals_are_rliables_reproducible_and_refuse_nan():
    rng = np.random.default_rng(1)
    scores = {"a": rng.normal(100, 30, size=(8, 12)), "b": rng.normal(60, 30, size=(8, 12))}
    out = aggregate_intervals(scores, reps=500, seed=3)
    for name, m in scores.items():
        row = out[name]
        assert row["iqm"] == pytest.approx(sps.trim_mean(m.ravel(), 0.25))  # 96 scores: exact quartiles
        assert row["mean"] == pytest.approx(m.mean())
        assert row["median"] == pytest.approx(np.median(m.mean(0)))  # rliable's: of the task means
        for key in ("iqm", "mean", "median"):
            assert row[f"{key}_ci_low"] < row[key] < row[f"{key}_ci_high"]
        assert (row["runs"], row["tasks"]) == (8, 12)
    assert out["a"]["iqm_ci_low"] > out["b"]["iqm_ci_high"]  # 40 apart with 96 scores: separated
    np.random.seed(123)  # noqa: NPY002 - rliable draws from the global RNG: it must not matter
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    assert aggregate_intervals(scores, reps=500, seed=3) == out
    assert (np.random.get_state()[1] == before).all()  # noqa: NPY002 - and the caller's state is kept
    assert aggregate_intervals(scores, reps=500, seed=4)["a"]["iqm_ci_low"] != out["a"]["iqm_ci_low"]
    bad = scores["a"].copy()
    bad[0, 0] = math.nan
    with pytest.raises(ValueError, match=r"scores\['bad'\]"):
        aggregate_intervals({"bad": bad}, reps=10)


def test_performance_profile_is_the_share_above_each_threshold():
    rng = np.random.default_rng(2)
    m = rng.normal(0, 1, size=(6, 10))
    taus = np.linspace(-2, 2, 9)
    (profile,) = performance_profiles({"a": m}, taus, reps=300).values()
    assert profile["fraction"] == pytest.approx([float(np.mean(m > t)) for t in taus])
    assert all(x >= y for x, y in zip(profile["fraction"], profile["fraction"][1:]))  # never rises
    assert all(lo <= f <= hi for lo, f, hi in zip(profile["ci_low"], profile["fraction"], profile["ci_high"]))
