"""How sure a leaderboard's numbers are: interval estimates over a configuration's runs.

A configuration's runs (one score per seed) are few and noisy, so every
leaderboard row carries, beside its mean:

- the interquartile mean (IQM: the mean of the middle half, as rliable's
  ``aggregate_iqm``, Agarwal et al. 2021), which one outlying seed moves less;
- a 95% interval for the mean, by ``METHOD`` (chosen by its measured coverage
  on a 20-seed pool, docs/STATISTICS.md);
- the probability of improvement of the leader over the row (P(X > Y) +
  P(X = Y) / 2 over pairs of runs, rliable's ``probability_of_improvement``);
- whether the row can be told apart from the leader: the 95% interval of the
  difference of their means (Welch's t, the two-sample form of ``METHOD``)
  excludes 0;
- the solved rate (runs at or above the threshold) with its Wilson interval.

rliable itself is not a dependency: its last release (1.2.0) needs arch < 8,
which does not import under pandas 3. Its statistics on one task are the ones
above, computed with scipy. Everything is deterministic: the bootstrap methods
(for the coverage study, ``interval``) draw from a fixed seed, so the same
results give the same bytes.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence
from types import ModuleType

import numpy as np

CONFIDENCE = 0.95
# How each row's interval for its mean is made; docs/STATISTICS.md measures the
# coverage of every method here at 5 seeds on pool_dqn.
METHOD = "t"
METHODS = ("t", "percentile", "bca")
METHOD_NAMES = {
    "t": "Student's t",
    "percentile": "percentile bootstrap",
    "bca": "BCa bootstrap",
}
# A statistic over the last axis of a batch of resamples, as scipy's bootstrap calls it.
STATISTICS: dict[str, Callable[..., np.ndarray]] = {
    "mean": lambda sample, axis=-1: np.mean(sample, axis=axis),
    "iqm": lambda sample, axis=-1: _stats().trim_mean(sample, 0.25, axis=axis),
}
# What a leaderboard's CI columns are, as the reports say it.
DESCRIPTION = f"a {CONFIDENCE:.0%} {METHOD_NAMES[METHOD]} interval of the mean over the runs"
# How often it holds the truth, measured (docs/STATISTICS.md, bench/trust.py): its
# coverage of the 20-seed mean against the whole pool (errs high) and against the
# held-out seeds (errs low), for 5-seed intervals on pool_dqn.
COVERAGE = ("at 5 seeds it held the true mean in 88% to 94% of draws from a pool of "
            "20-seed runs, docs/STATISTICS.md")  # fmt: skip
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


@functools.cache
def _stats() -> ModuleType:
    """scipy.stats, imported on first use: it takes about a second, and every
    worker process imports this module (through the leaderboard) without
    computing an interval."""
    from scipy import stats

    return stats


def finite(values: Sequence[float] | np.ndarray) -> np.ndarray:
    """The runs that finished with a score (NaN marks a missing or diverged run)."""
    array = np.asarray(values, dtype=float)
    return array[np.isfinite(array)]


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """The interquartile mean: the mean of the middle 50% (a quarter trimmed at each end)."""
    runs = finite(values)
    return float(_stats().trim_mean(runs, 0.25)) if runs.size else math.nan


def interval(
    values: Sequence[float] | np.ndarray,
    method: str = METHOD,
    confidence: float = CONFIDENCE,
    statistic: str = "mean",
) -> tuple[float, float]:
    """A ``confidence`` interval for the runs' ``statistic`` (``mean`` or ``iqm``).

    ``t`` is Student's t interval (of the mean only); ``percentile`` and ``bca``
    are scipy's bootstrap, seeded. Fewer than two runs give no interval (NaN);
    runs that all agree give the point itself."""
    runs = finite(values)
    if runs.size < 2:
        return math.nan, math.nan
    if np.all(runs == runs[0]):
        return float(runs[0]), float(runs[0])
    if method == "t":
        if statistic != "mean":
            raise ValueError("Student's t interval is for the mean only")
        mean, sem = float(runs.mean()), float(_stats().sem(runs))
        low, high = _stats().t.interval(confidence, runs.size - 1, loc=mean, scale=sem)
        return float(low), float(high)
    if method not in METHODS:
        raise ValueError(f"unknown interval method {method!r}; expected one of {METHODS}")
    with warnings.catch_warnings():  # BCa warns where its acceleration is undefined
        warnings.simplefilter("ignore")
        result = _stats().bootstrap(
            (runs,),
            STATISTICS[statistic],
            confidence_level=confidence,
            n_resamples=BOOTSTRAP_RESAMPLES,
            method="BCa" if method == "bca" else "percentile",
            rng=np.random.default_rng(BOOTSTRAP_SEED),
        )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def difference_interval(
    first: Sequence[float] | np.ndarray,
    second: Sequence[float] | np.ndarray,
    confidence: float = CONFIDENCE,
) -> tuple[float, float]:
    """A ``confidence`` interval for mean(first) - mean(second): Welch's t (unequal
    variances). NaN when either has fewer than two runs."""
    a, b = finite(first), finite(second)
    if a.size < 2 or b.size < 2:
        return math.nan, math.nan
    gap = float(a.mean() - b.mean())
    if a.var() == 0 and b.var() == 0:
        return gap, gap
    test = _stats().ttest_ind(a, b, equal_var=False)
    ci = test.confidence_interval(confidence_level=confidence)
    return float(ci.low), float(ci.high)


def separated(first, second, confidence: float = CONFIDENCE) -> bool | None:
    """Whether the two configurations' means can be told apart at ``confidence``:
    their difference's interval excludes 0. None when there are too few runs."""
    low, high = difference_interval(first, second, confidence)
    if math.isnan(low):
        return None
    return bool(low > 0 or high < 0)


def probability_of_improvement(first, second) -> float:
    """P(a run of ``first`` scores above a run of ``second``), ties counting half:
    the Mann-Whitney U statistic over the pairs (rliable's definition)."""
    a, b = finite(first), finite(second)
    if not a.size or not b.size:
        return math.nan
    u = _stats().mannwhitneyu(a, b, alternative="two-sided").statistic
    return float(u / (a.size * b.size))


def solved_rate(values, threshold: float | None,
                confidence: float = CONFIDENCE) -> tuple[float, float, float]:  # fmt: skip
    """The share of runs scoring at least ``threshold`` and its Wilson interval."""
    runs = finite(values)
    if threshold is None or not runs.size:
        return math.nan, math.nan, math.nan
    hits = int((runs >= threshold).sum())
    ci = _stats().binomtest(hits, runs.size).proportion_ci(confidence, method="wilson")
    return hits / runs.size, float(ci.low), float(ci.high)


CURVE_RESAMPLES = 1000


def curve_band(curves: np.ndarray, confidence: float = CONFIDENCE) -> tuple[np.ndarray, ...]:
    """The IQM over runs at each point of ``curves`` (runs x points) and its pointwise
    ``confidence`` percentile-bootstrap band (runs resampled whole, seeded), as
    rliable draws sample-efficiency curves. One run: its curve, no band (NaN)."""
    curves = np.asarray(curves, dtype=float)
    middle = _stats().trim_mean(curves, 0.25, axis=0)
    runs, points = curves.shape
    if runs < 2:
        nothing = np.full(points, math.nan)
        return middle, nothing, nothing
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    draws = np.empty((CURVE_RESAMPLES, points))
    chunk = max(1, 2_000_000 // max(1, runs * points))  # bounded memory per step
    for start in range(0, CURVE_RESAMPLES, chunk):
        picks = rng.integers(0, runs, size=(min(chunk, CURVE_RESAMPLES - start), runs))
        draws[start : start + len(picks)] = _stats().trim_mean(curves[picks], 0.25, axis=1)
    tail = (1 - confidence) / 2 * 100
    low, high = np.percentile(draws, [tail, 100 - tail], axis=0)
    return middle, low, high
