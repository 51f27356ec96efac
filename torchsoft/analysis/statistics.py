"""The paper's statistics, as thin wrappers over SciPy (Cheney et al. 2018, methods).

- the mean over trials with a bootstrap confidence interval
  (:func:`scipy.stats.bootstrap`, BCa by default);
- the Wilcoxon rank-sum test between two samples: exact (:func:`scipy.stats.mannwhitneyu`,
  every permutation) when both hold at most :data:`EXACT_MAX` values, the normal
  approximation (:func:`scipy.stats.ranksums`) above;
- the least-squares trend of a scatter (:func:`scipy.stats.linregress`), also from
  groups of points that share x (:func:`grouped_linear_trend`: counts, means and sums
  of squared deviations are sufficient statistics for the line and its p-value).

They return NaN where the statistic is undefined (too few trials, constant x) instead
of raising, so that a table can say "n/a" for one cell and still be written.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True, slots=True)
class MeanCI:
    """A mean over trials and its confidence interval; arrays of the statistic's shape."""

    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    n: int


@dataclass(frozen=True, slots=True)
class Trend:
    """A linear trend y = slope * x + intercept, with the p-value of slope != 0."""

    slope: float
    intercept: float
    p: float
    r: float
    n: int


def mean_ci(
    values: np.ndarray,
    *,
    confidence: float = 0.95,
    n_resamples: int = 2000,
    method: str = "BCa",
    seed: int = 0,
    batch: int | None = None,
) -> MeanCI:
    """The mean over trials (axis 0) and its bootstrap confidence interval.

    Args:
        values: [T] or [T, G] per-trial values (e.g. best fitness per generation).
        confidence: the interval's confidence level.
        n_resamples: bootstrap resamples.
        method: ``"BCa"``, ``"percentile"`` or ``"basic"`` (see scipy.stats.bootstrap).
        seed: seeds the resampling, so a table is reproducible.
        batch: resamples per vectorised batch; bounds memory at about
            8 * batch * T * G bytes. Default: chosen for ~64 MB.

    A column whose trials all agree has a zero-width interval (BCa is undefined there);
    fewer than two trials give a NaN interval.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    x = np.asarray(values, dtype=np.float64)
    scalar = x.ndim == 1
    x2 = x.reshape(len(x), -1)  # [T, G]
    mean = x2.mean(axis=0)
    low = np.full_like(mean, np.nan)
    high = np.full_like(mean, np.nan)
    if len(x2) >= 2:
        finite = np.isfinite(x2).all(axis=0)
        constant = finite & (np.ptp(np.where(finite, x2, 0.0), axis=0) == 0)
        low[constant] = high[constant] = mean[constant]
        vary = finite & ~constant
        if vary.any():
            data = x2[:, vary]
            if batch is None:
                batch = max(1, int(8e6 // data.size))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", category=RuntimeWarning)
                res = stats.bootstrap(
                    (data,),
                    np.mean,
                    n_resamples=n_resamples,
                    batch=batch,
                    vectorized=True,
                    axis=0,
                    confidence_level=confidence,
                    method=method,
                    rng=np.random.default_rng(seed),
                )
            low[vary] = res.confidence_interval.low
            high[vary] = res.confidence_interval.high
    if scalar:
        mean, low, high = mean[0], low[0], high[0]
    return MeanCI(np.asarray(mean), np.asarray(low), np.asarray(high), len(x2))


EXACT_MAX = 8  # scipy's own bound for its exact Mann-Whitney distribution


def rank_sum_p(x: np.ndarray, y: np.ndarray) -> float:
    """The two-sided Wilcoxon rank-sum p-value of samples x and y; NaN if either holds
    fewer than two values (one trial is no sample to rank: 1 vs 1 would give p = 0.32
    whatever the values).

    With at most :data:`EXACT_MAX` values on each side the p-value is exact, over every
    assignment of the ranks (with ties, by permuting the values): 2 trials against 2
    cannot give less than 1/3, where the normal approximation says 0.12. Larger samples
    use the normal approximation, as the paper's 30 against 30 (at 10 against 10 it gave
    0.91 to 1.33 times the exact p, 5th to 95th percentile of 200 random pairs of
    samples). Non-finite values (diverged trials) are dropped first.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if len(x) < 2 or len(y) < 2:
        return float("nan")
    if max(len(x), len(y)) <= EXACT_MAX:
        both = np.concatenate([x, y])
        method = ("exact" if len(np.unique(both)) == len(both)
                  else stats.PermutationMethod(n_resamples=np.inf))
        return float(stats.mannwhitneyu(x, y, alternative="two-sided", method=method).pvalue)
    return float(stats.ranksums(x, y).pvalue)


def rank_sum_method(nx: int, ny: int) -> str:
    """How :func:`rank_sum_p` computes the p of samples of nx and ny finite values."""
    return "exact" if max(nx, ny) <= EXACT_MAX else "normal approximation"


def linear_trend(x: np.ndarray, y: np.ndarray) -> Trend:
    """The least-squares line of y on x; NaN fields with fewer than 3 points or constant x."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if len(x) < 3 or np.ptp(x) == 0:
        nan = float("nan")
        return Trend(nan, nan, nan, nan, len(x))
    res = stats.linregress(x, y)
    return Trend(float(res.slope), float(res.intercept), float(res.pvalue), float(res.rvalue),
                 len(x))


def grouped_linear_trend(
    x: np.ndarray, n: np.ndarray, mean: np.ndarray, m2: np.ndarray
) -> Trend:
    """:func:`linear_trend` of points given as groups that share an x, without the points.

    Args:
        x: [K] each group's x (e.g. a generation).
        n: [K] its number of points; groups with n = 0 are ignored.
        mean: [K] the mean y of its points.
        m2: [K] the sum of squared deviations of its points' y from that mean.

    The sums of squares follow from the groups (between-group plus within-group terms),
    and the p-value is linregress's two-sided t-test on n - 2 degrees of freedom, so the
    result equals ``linear_trend`` of the points to rounding.
    """
    keep = np.asarray(n) > 0
    x = np.asarray(x, dtype=np.float64)[keep]
    w = np.asarray(n, dtype=np.float64)[keep]
    mean = np.asarray(mean, dtype=np.float64)[keep]
    m2 = np.asarray(m2, dtype=np.float64)[keep]
    total = int(np.asarray(n)[keep].sum())
    if total < 3 or np.ptp(x) == 0:  # fewer than 3 points, or every x the same
        nan = float("nan")
        return Trend(nan, nan, nan, nan, total)
    x_mean = float((w * x).sum() / total)
    y_mean = float((w * mean).sum() / total)
    sxx = float((w * (x - x_mean) ** 2).sum())
    sxy = float((w * (x - x_mean) * (mean - y_mean)).sum())
    syy = float((m2 + w * (mean - y_mean) ** 2).sum())
    if syy == 0.0:  # as linregress: no spread in y
        r = math.nan if sxy == 0.0 else 0.0
    else:
        r = min(1.0, max(-1.0, sxy / math.sqrt(sxx * syy)))
    slope = sxy / sxx
    df = total - 2
    tiny = 1.0e-20  # linregress's guard against r = +-1
    t = r * math.sqrt(df / ((1.0 - r + tiny) * (1.0 + r + tiny)))
    p = float(2.0 * stats.t.sf(abs(t), df))
    return Trend(slope, y_mean - slope * x_mean, p, r, total)
