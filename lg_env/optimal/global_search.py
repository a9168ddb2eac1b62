"""The oracle's global stage: random stroke plans of every length, then refinement of the best.

A local search from the greedy pump or from a starter's own switching times finds the best plan
*near* them. On a weak plant (the randomised scenario's slowest quarter) the fastest start is
elsewhere in the same plan family: a short push one way from rest (a few ms), then a reversal,
then fewer full strokes than the greedy pump needs. So the oracle also samples the family
globally:

1. **Sampling.** For each first direction d in {+1, -1} and stroke count n in ``STROKE_COUNTS``,
   ``samples_per_group`` plans whose n switching offsets (ms after the previous turning point)
   are drawn uniformly: the first stroke's from ``FIRST_OFFSET_MS`` half of the time (a short
   push from rest: the counter-push) and from ``OFFSET_MS`` otherwise, every later stroke's from
   ``OFFSET_MS``. All of them are rolled out in one compiled call per group
   (:func:`lg_env.optimal.rollout.run_stroke_plans`) and ranked by the oracle's own cost.
2. **Refinement.** The ``refine_starts`` best plans of distinct (d, n) groups are refined by
   CMA-ES over all n offsets (``refine_evaluations`` rollouts each).

Every plan here is an offset-only stroke plan (:mod:`lg_env.optimal.rollout`), so every
candidate is a sequence of the environment's own actions, replayed bit for bit by ``env.step``.
The sampling is seeded from the oracle's seed: the same episode gives the same answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lg_env.optimal import rollout as R
from lg_env.optimal.search import cma_minimise

STROKE_COUNTS = (2, 3, 4, 5, 6, 7)
OFFSET_MS = (0.0, 30.0)          # a stroke of the start takes 10-25 ms on the scenarios' plants
FIRST_OFFSET_MS = (0.0, 10.0)    # a short first push: the counter-push from rest
MAX_OFFSET_MS = 200.0            # the refinement's box (as the local search's)
TP_RECORDED = 16


@dataclass(frozen=True)
class GlobalSettings:
    """How much the global stage samples and refines (defaults: about 4 s on one core)."""

    samples_per_group: int = 800
    refine_starts: int = 5
    refine_evaluations: int = 600
    sigma_ms: float = 1.5


@dataclass
class Sampled:
    """One group's sampled plans and their costs."""

    direction: float
    n_strokes: int
    offsets_ms: np.ndarray      # (samples, n)
    costs: np.ndarray           # (samples,)


def sample_offsets_ms(rng: np.random.Generator, samples: int, n: int) -> np.ndarray:
    """Switching offsets of ``samples`` plans of n strokes (module docstring, step 1)."""
    z = rng.uniform(OFFSET_MS[0], OFFSET_MS[1], size=(samples, n))
    short = rng.random(samples) < 0.5
    z[short, 0] = rng.uniform(FIRST_OFFSET_MS[0], FIRST_OFFSET_MS[1], size=int(short.sum()))
    return z


def roll_out_group(runner, direction: float, offsets_ms: np.ndarray) -> np.ndarray:
    """Costs (the oracle's PlanRunner.cost) of offset-only plans, rolled out in one call."""
    ep = runner.ep
    K, n = offsets_ms.shape
    outcome = np.zeros(K, np.int64)
    steps = np.zeros(K, np.int64)
    tp = np.zeros((K, 2, TP_RECORDED))
    count = np.zeros(K, np.int64)
    head = np.zeros(K)
    R.run_stroke_plans(ep.S0, ep.P, ep.T, ep.n_substeps, ep.control_period_s,
                       np.full(K, float(direction)), np.full(K, n, np.int64),
                       np.ascontiguousarray(offsets_ms * 1e-3), ep.max_steps, outcome, steps,
                       tp, count, head)
    runner.evaluations += K
    costs = np.empty(K)
    for i in range(K):
        c = min(int(count[i]), TP_RECORDED)
        costs[i] = runner.cost_of(int(outcome[i]), tp[i, R.TP_POSITION_MM, :c],
                                  tp[i, R.TP_TIME_S, :c], float(head[i]))
    return costs


def sample_groups(runner, settings: GlobalSettings, seed: int) -> list[Sampled]:
    """Step 1 for every (direction, stroke count)."""
    rng = np.random.default_rng([seed, 20_251])     # a stream of its own, fixed per oracle seed
    groups = []
    for d in (1.0, -1.0):
        for n in STROKE_COUNTS:
            z = sample_offsets_ms(rng, settings.samples_per_group, n)
            groups.append(Sampled(d, n, z, roll_out_group(runner, d, z)))
    return groups


def refinement_starts(groups: list[Sampled], k: int) -> list[tuple[float, int, np.ndarray]]:
    """The k best sampled plans, at most one per (direction, stroke count) group."""
    best = sorted(((float(g.costs.min()), g) for g in groups), key=lambda t: t[0])[:k]
    return [(g.direction, g.n_strokes, g.offsets_ms[int(np.argmin(g.costs))]) for _, g in best]


def refine(runner, direction: float, n: int, z0_ms: np.ndarray, settings: GlobalSettings,
           seed: int) -> np.ndarray:
    """Step 2: CMA-ES over the n offsets (ms) from z0; returns the best offsets found."""
    from lg_env.optimal.oracle import Plan

    def cost(z: np.ndarray) -> float:
        return runner.cost(runner.run(Plan(direction, n, 0, 0.0, np.asarray(z) * 1e-3)))

    res = cma_minimise(cost, z0_ms, settings.sigma_ms, np.zeros(n), np.full(n, MAX_OFFSET_MS),
                       max_evaluations=settings.refine_evaluations, seed=seed)
    return np.asarray(res.x, float)
