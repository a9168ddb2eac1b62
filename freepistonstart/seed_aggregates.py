"""Aggregates across training seeds: the interquartile mean with a stratified bootstrap interval.

The statistic of Agarwal et al., "Deep RL at the edge of the statistical precipice" (NeurIPS
2021; the ``rliable`` library): per algorithm a matrix of run-level scores, one row per training
seed and one column per task (here: test scenario); the IQM is the mean of the middle 50 % of all
its entries (scipy.stats.trim_mean, 25 % cut at each end), and its 95 % interval is the
percentile interval of the IQM over bootstrap resamples that draw the runs with replacement
within each task separately (the tasks are strata: every resample has every task, each with as
many runs as it had). With one task this is the plain bootstrap over seeds.

The run-level numbers are each run's success rate and mean score over its evaluation episodes
(lg_env.optimal.scores: T_opt / T_agent for a start, 0 for a failed episode).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy import stats

from lg_env.optimal.scores import iqm as trimmed_iqm

CONFIDENCE = 0.95
BOOTSTRAP_RESAMPLES = 2000


def iqm(values: np.ndarray | Sequence[float]) -> float:
    """Interquartile mean of all entries (25 % trimmed from each end)."""
    x = np.asarray(values, dtype=float).ravel()
    if x.size == 0:
        raise ValueError("no values to aggregate")
    return trimmed_iqm(x)


def stratified_bootstrap_ci95(scores: np.ndarray | Sequence[Sequence[float]], seed: int = 0,
                              resamples: int = BOOTSTRAP_RESAMPLES) -> tuple[float, list[float]]:
    """(IQM, [low, high]) of a runs x tasks matrix, the interval from resampling the runs of
    each task (column) with replacement, independently per task."""
    x = np.asarray(scores, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.size == 0:
        raise ValueError(f"scores must be a non-empty runs x tasks matrix, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("scores must be finite")
    if resamples < 1:
        raise ValueError(f"resamples must be >= 1, got {resamples}")
    point = iqm(x)
    if np.all(x == x.flat[0]):
        return point, [point, point]
    runs, tasks = x.shape
    rng = np.random.default_rng(seed)
    rows = rng.integers(0, runs, size=(resamples, runs, tasks))     # per task its own draw
    resampled = x[rows, np.arange(tasks)[None, None, :]]            # resamples x runs x tasks
    values = stats.trim_mean(resampled.reshape(resamples, -1), 0.25, axis=1)
    alpha = (1.0 - CONFIDENCE) / 2.0
    low, high = np.quantile(values, [alpha, 1.0 - alpha])
    return point, [float(low), float(high)]
