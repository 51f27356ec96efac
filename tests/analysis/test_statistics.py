"""The statistics wrappers give exactly what SciPy gives on small inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from torchsoft.analysis import grouped_linear_trend, linear_trend, mean_ci, rank_sum_p

from .helpers import reference_rank_sum_p


def test_mean_ci_equals_scipy_bootstrap_per_column():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(12, 4))  # [T, G]
    got = mean_ci(x, n_resamples=999, seed=7)
    for g in range(4):
        ref = stats.bootstrap((x[:, g],), np.mean, n_resamples=999, method="BCa",
                              rng=np.random.default_rng(7))
        assert got.mean[g] == pytest.approx(x[:, g].mean())
        # resampling all columns at once draws the same trial indices as one column
        assert got.low[g] == pytest.approx(ref.confidence_interval.low, rel=1e-12)
        assert got.high[g] == pytest.approx(ref.confidence_interval.high, rel=1e-12)


def test_mean_ci_of_a_vector_is_scalar_and_brackets_the_mean():
    x = np.arange(10.0)
    res = mean_ci(x, method="percentile", n_resamples=500)
    ref = stats.bootstrap((x,), np.mean, n_resamples=500, method="percentile",
                          rng=np.random.default_rng(0))
    assert res.mean.shape == ()
    assert res.low < 4.5 < res.high
    assert float(res.low) == pytest.approx(ref.confidence_interval.low)


def test_mean_ci_degenerate_cases():
    same = mean_ci(np.full(5, 3.0))
    assert (same.low, same.high) == (3.0, 3.0)
    one = mean_ci(np.array([2.0]))
    assert one.mean == 2.0 and math.isnan(one.low) and math.isnan(one.high)
    with pytest.raises(ValueError, match="confidence"):
        mean_ci(np.arange(3.0), confidence=1.5)


def test_rank_sum_equals_scipy():
    rng = np.random.default_rng(2)
    x, y = rng.normal(size=9), rng.normal(0.8, size=11)
    assert rank_sum_p(x, y) == pytest.approx(stats.ranksums(x, y).pvalue, rel=1e-12)
    assert rank_sum_p(np.append(x, -np.inf), y) == pytest.approx(stats.ranksums(x, y).pvalue)
    assert math.isnan(rank_sum_p(np.array([]), y))
    assert math.isnan(rank_sum_p(np.array([1.0]), np.array([2.0])))  # 1 vs 1: no test
    assert math.isnan(rank_sum_p(np.array([1.0, -np.inf]), y))  # one finite value


def test_small_samples_get_the_exact_rank_sum_p():
    """2 against 2, perfectly separated: 2 of the 6 rank assignments are as extreme, so
    p = 1/3 (the normal approximation says 0.12)."""
    assert rank_sum_p(np.array([1.0, 2.0]), np.array([3.0, 4.0])) == pytest.approx(1 / 3)
    assert stats.ranksums([1.0, 2.0], [3.0, 4.0]).pvalue < 0.13
    # 3 vs 3 separated: 2 / C(6, 3) = 0.1
    x, y = np.array([0.1, 0.5, 0.2]), np.array([0.9, 0.7, 0.8])
    assert rank_sum_p(x, y) == pytest.approx(0.1)
    rng = np.random.default_rng(5)
    for nx, ny in ((2, 5), (4, 4), (3, 7), (8, 6)):
        a, b = rng.normal(size=nx), rng.normal(0.5, size=ny)
        assert rank_sum_p(a, b) == pytest.approx(reference_rank_sum_p(a, b), rel=1e-9)
    # ties: exact over every permutation, not the normal approximation
    a, b = np.array([1.0, 1.0, 2.0, 4.0]), np.array([2.0, 3.0, 3.0, 4.0, 5.0])
    assert rank_sum_p(a, b) == pytest.approx(reference_rank_sum_p(a, b), rel=1e-9)
    assert rank_sum_p(a, b) != pytest.approx(stats.ranksums(a, b).pvalue, rel=1e-3)


def test_linear_trend_equals_scipy_and_is_nan_when_undefined():
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 10, 30)
    y = 2 * x + rng.normal(size=30)
    ref = stats.linregress(x, y)
    t = linear_trend(x, y)
    assert (t.slope, t.intercept, t.p, t.r) == pytest.approx(
        (ref.slope, ref.intercept, ref.pvalue, ref.rvalue), rel=1e-12)
    assert t.n == 30
    assert math.isnan(linear_trend(np.ones(5), np.arange(5.0)).slope)
    assert math.isnan(linear_trend(np.arange(2.0), np.arange(2.0)).p)


def test_a_p_value_that_underflows_reads_as_a_bound():
    from torchsoft.analysis.report import _p

    assert _p(0.0) == "p<1e-300"
    assert _p(0.013) == "p=0.013"
    assert _p(float("nan")) == "p n/a"


@pytest.mark.parametrize("slope", [0.05, 0.0])
def test_the_trend_of_groups_equals_linregress_of_their_points(slope):
    """Counts, means and squared deviations per x are enough for the line and its p."""
    rng = np.random.default_rng(3)
    x = rng.integers(0, 40, size=200)
    y = slope * x + rng.normal(size=200)
    gens = np.arange(45)  # some with no points: n = 0, NaN mean and m2
    n = np.array([(x == g).sum() for g in gens])
    mean = np.array([y[x == g].mean() if k else np.nan for g, k in zip(gens, n, strict=True)])
    m2 = np.array([((y[x == g] - y[x == g].mean()) ** 2).sum() if k else np.nan
                   for g, k in zip(gens, n, strict=True)])
    ref = stats.linregress(x, y)
    t = grouped_linear_trend(gens, n, mean, m2)
    assert (t.slope, t.intercept, t.p, t.r) == pytest.approx(
        (ref.slope, ref.intercept, ref.pvalue, ref.rvalue), rel=1e-9)
    assert t.n == 200
    # One x only (e.g. every age-0 point at generation 0), or fewer than 3 points: no trend.
    assert math.isnan(grouped_linear_trend([0, 0], [3, 4], [1.0, 2.0], [0.5, 0.5]).slope)
    assert math.isnan(grouped_linear_trend([0, 1], [1, 1], [1.0, 2.0], [0.0, 0.0]).p)


def test_verdict_names_the_leader_the_gap_and_how_sure():
    from torchsoft.analysis import verdict_lines

    def row(a_mean, b_mean, p, n):
        return {"test": "between", "generation": 100, "a": "none", "b": "morph",
                "a_generation": 100, "b_generation": 100, "a_mean": a_mean, "b_mean": b_mean,
                "p": p, "a_trials": n, "b_trials": n}

    (line,) = verdict_lines([row(20.0, 25.5, 0.003, 30)])
    assert line == ("generation 100: morph leads none by 5.50 (25.50 vs 20.00; 30 vs 30 "
                    "trials): rank-sum p = 0.003, normal approximation: significant at 0.05")
    (line,) = verdict_lines([row(3.0, 2.0, 1 / 3, 2)])
    assert line.startswith("generation 100: none leads morph by 1.00")
    assert "p = 0.33, exact: not significant at 0.05; too few trials to tell" in line
    (line,) = verdict_lines([row(3.0, 2.0, math.nan, 1)])
    assert "no rank-sum test" in line
