"""Normalised scores against the oracle, and their confidence intervals (scipy.stats).

Per episode, s = T_opt / T_agent for a start and 0 for a failed episode (the oracle's own
episodes score 1); undefined (None) where the oracle found no start. Summarised over the
episodes of one scenario as the interquartile mean (scipy.stats.trim_mean, 25 % cut at each
end) with a 95 % bootstrap interval (scipy.stats.bootstrap, percentile method; the episodes of
one scenario are one stratum, so the stratified bootstrap is the plain one), and the success
rate with its exact binomial 95 % interval (scipy.stats.binomtest, Clopper-Pearson).
"""

from __future__ import annotations

import warnings
from typing import Sequence

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 2000
# Simulated times are sums of float steps, so two runs that start at the same control step can
# differ by a few ulps (0.06699999999999987 s against 0.06699999999999988 s): a score within this
# of 1 is a tie with the oracle, not a win (evaluate.py's oracle_beaten).
TIE_TOLERANCE = 1e-12


def episode_score(t_opt_s: float | None, success: bool, t_agent_s: float) -> float | None:
    """T_opt / T_agent for a start, 0 for a failure, None without an oracle start."""
    if t_opt_s is None:
        return None
    if not success:
        return 0.0
    if not t_agent_s > 0.0:
        raise ValueError(f"t_agent_s must be > 0 for a start, got {t_agent_s}")
    return t_opt_s / t_agent_s


def iqm(scores: Sequence[float]) -> float:
    return float(stats.trim_mean(np.asarray(scores, dtype=float), 0.25))


def iqm_ci95(scores: Sequence[float], seed: int = 0) -> tuple[float, list[float]]:
    """(IQM, [low, high]) of the scores; a constant sample has the point as its interval."""
    return _bootstrap_ci95(scores, lambda a, axis=-1: stats.trim_mean(a, 0.25, axis=axis), seed)


def mean_ci95(scores: Sequence[float], seed: int = 0) -> tuple[float, list[float]]:
    """(mean, [low, high]) of the scores: unlike the IQM it counts every failed episode."""
    return _bootstrap_ci95(scores, np.mean, seed)


def _bootstrap_ci95(scores: Sequence[float], statistic, seed: int) -> tuple[float, list[float]]:
    x = np.asarray(scores, dtype=float)
    if x.size == 0:
        raise ValueError("no scores to summarise")
    point = float(statistic(x))
    if np.all(x == x[0]):
        return point, [point, point]
    low, high = _percentile_interval((x,), statistic, seed, point)
    # A percentile interval of the IQM lies within the sample's range; scipy's rounding can put
    # it an ulp outside (a score interval reaching 1.0000000000000002 above the oracle's 1).
    return point, [max(low, float(x.min())), min(high, float(x.max()))]


def _percentile_interval(samples: tuple[np.ndarray, ...], statistic, seed: int, point: float,
                         paired: bool = False) -> tuple[float, float]:
    """scipy's percentile bootstrap interval of statistic(*samples); the point where scipy
    gives no finite interval (a degenerate resample distribution)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=stats.DegenerateDataWarning)
        res = stats.bootstrap(samples, statistic, paired=paired, confidence_level=CONFIDENCE,
                              n_resamples=BOOTSTRAP_RESAMPLES, method="percentile",
                              random_state=np.random.default_rng(seed))
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (np.isfinite(low) and np.isfinite(high)):
        return point, point
    return low, high


def paired_difference_ci95(scores_a: Sequence[float], scores_b: Sequence[float],
                           statistic: str = "iqm", seed: int = 0) -> tuple[float, list[float]]:
    """(stat(a) - stat(b), [low, high]) for two starters' scores on the same episodes, the
    statistic "iqm" or "mean"; the bootstrap resamples episodes, keeping each one's pair
    together (scipy.stats.bootstrap, paired=True), so the plant-to-plant spread that both
    starters share does not widen the interval as it widens each one's own."""
    a, b = np.asarray(scores_a, dtype=float), np.asarray(scores_b, dtype=float)
    if a.shape != b.shape or a.ndim != 1 or a.size == 0:
        raise ValueError(f"paired scores need two equal, non-empty 1-D samples, got shapes "
                         f"{a.shape} and {b.shape}")
    if statistic not in ("iqm", "mean"):
        raise ValueError(f"statistic must be 'iqm' or 'mean', got {statistic!r}")

    def stat(x, axis=-1):
        return stats.trim_mean(x, 0.25, axis=axis) if statistic == "iqm" else np.mean(x, axis)

    def difference(x, y, axis=-1):
        return stat(x, axis) - stat(y, axis)

    point = float(difference(a, b))
    if np.all(a == a[0]) and np.all(b == b[0]):
        return point, [point, point]
    return point, list(_percentile_interval((a, b), difference, seed, point, paired=True))


def success_ci95(successes: int, episodes: int) -> list[float]:
    """Exact (Clopper-Pearson) 95 % interval of the success rate."""
    if not 0 <= successes <= episodes or episodes < 1:
        raise ValueError(f"need 0 <= successes <= episodes >= 1, got {successes}/{episodes}")
    ci = stats.binomtest(successes, episodes).proportion_ci(CONFIDENCE, method="exact")
    return [float(ci.low), float(ci.high)]
