"""The oracle: the fastest start of one episode over the environment's own action space.

Method (Pontryagin's principle for a bounded input entering linearly suggests bang-bang):
every stroke is full current along the motion up to a switching time, then full current against
it (which, after the turning point, is the push of the next stroke), see
:mod:`lg_env.optimal.rollout`. A plan with n strokes ends on turning point n; success needs
turning points n-1 and n in the TDC window. Its parameters are the switching times of the last
``OFFSET_STROKES`` strokes (offsets from the previous turning point) and, for longer starts, the
lead of a greedy pump over the strokes before them. CMA-ES searches them for several stroke
counts n, both first directions, started from the greedy pump and from the energy-shaping
starter's own switching times; the energy-shaping starter's action sequence is itself a
candidate, so the oracle is never slower than it on the same episode.

Those searches are local: on a weak plant the fastest start lies elsewhere in the same family
(a short push one way from rest, then a reversal and fewer full strokes). A global stage
(:mod:`lg_env.optimal.global_search`) therefore samples offset-only plans of 2-7 strokes in
both first directions, thousands per compiled call, and refines the best of them; every start
it finds is a candidate beside the local searches' ones. ``python -m freepistonstart.oracle.selfcheck``
compares the answer with an independent, larger search on validation episodes.

Cost of a plan (what the search ranks): on success, the estimated time of the final turning
point (continuous, unlike the 1-ms grid of the environment's time; ties on that grid are broken
towards the earlier turning point); otherwise 10 + the smallest window violation (mm) of two
consecutive turning points, so every success ranks before every failure. A success whose final
turning points lie within ``margin_mm`` of a window edge counts as a failure by its shortfall,
so that shipped solutions do not hang on the last bit of a float.

The answer is the best action sequence, replayed through ``env.step`` after ``env.reset(seed)``;
``replay_success`` and ``t_opt_s`` come from that replay. Infeasible episodes (no start within
the time limit) report the largest turning point and the peak pressure that the greedy pump
(best lead) or energy shaping reaches.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from lg_env.envs import task
from lg_env.optimal import global_search as G
from lg_env.optimal import rollout as R
from lg_env.optimal.episode import Episode
from lg_env.optimal.search import cma_minimise

OFFSET_STROKES = 4            # strokes whose switching time is searched individually
FAIL_BASE = 10.0              # cost offset of a failed plan (successes cost < the time limit)
GREEDY_LEADS_MS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
MAX_TP = 512                  # turning points recorded per rollout


@dataclass
class Trial:
    """What one rollout of a plan did."""

    outcome: int
    steps: int
    tp_mm: np.ndarray        # positions of the turning points, mm (signed)
    tp_time_s: np.ndarray    # their estimated times, s
    max_tp_mm: float
    peak_pressure_bar: float
    head_x_mm: float


@dataclass
class Plan:
    first_direction: float
    n_strokes: int
    n_feedback: int
    lead_s: float
    offsets_s: np.ndarray


class PlanRunner:
    """Rolls stroke plans out on one episode, with preallocated buffers."""

    def __init__(self, ep: Episode, margin_mm: float) -> None:
        self.ep = ep
        self.dt = ep.control_period_s
        self.lo, self.hi = ep.window_mm
        self.margin = margin_mm
        self.actions = np.zeros(ep.max_steps)
        self.tp = np.zeros((2, MAX_TP))
        self.stats = np.zeros(R.N_STATS)
        self.evaluations = 0

    def run(self, plan: Plan, max_steps: int | None = None) -> Trial:
        self.evaluations += 1
        steps_cap = self.ep.max_steps if max_steps is None else min(max_steps, self.ep.max_steps)
        outcome, steps, count = R.run_stroke_plan(
            self.ep.S0, self.ep.P, self.ep.T, self.ep.n_substeps, self.dt,
            plan.first_direction, plan.lead_s, plan.n_feedback,
            np.asarray(plan.offsets_s, dtype=np.float64), plan.n_strokes, steps_cap,
            self.actions, self.tp, self.stats)
        n = min(count, MAX_TP)
        return Trial(int(outcome), int(steps), self.tp[R.TP_POSITION_MM, :n].copy(),
                     self.tp[R.TP_TIME_S, :n].copy(), float(self.stats[R.ST_MAX_TP_MM]),
                     float(self.stats[R.ST_PEAK_P_BAR]), float(self.stats[R.ST_HEAD_X_MM]))

    def actions_of(self, trial: Trial) -> np.ndarray:
        """The actions of the last rollout (call right after run)."""
        return self.actions[:trial.steps].astype(np.float32)

    # --- cost -------------------------------------------------------------------------------
    def violation_mm(self, x_mm: float) -> float:
        a = abs(x_mm)
        return max(self.lo + self.margin - a, 0.0) + max(a - (self.hi - self.margin), 0.0)

    def cost(self, trial: Trial) -> float:
        return self.cost_of(trial.outcome, trial.tp_mm, trial.tp_time_s, trial.head_x_mm)

    def cost_of(self, outcome: int, tps: np.ndarray, tp_time_s: np.ndarray,
                head_x_mm: float) -> float:
        """The cost (module docstring) of a rollout's outcome and turning points."""
        if outcome == task.SUCCESS:
            shortfall = self.violation_mm(tps[-1]) + self.violation_mm(tps[-2])
            if shortfall == 0.0:
                return float(tp_time_s[-1])
            return FAIL_BASE + shortfall
        points = list(tps)
        if outcome == task.HEAD_STRIKE:
            points.append(head_x_mm)
        if len(points) < 2:
            reach = max((abs(p) for p in points), default=0.0)
            return FAIL_BASE + self.lo + (self.lo - reach)
        best = np.inf
        for a, b in zip(points[:-1], points[1:]):
            v = self.violation_mm(a) + self.violation_mm(b)
            if a * b >= 0.0:                                   # both on one side
                v += min(abs(a), abs(b)) + self.lo
            best = min(best, v)
        return FAIL_BASE + best


@dataclass
class Candidate:
    """A start found: its actions and how the search rated them."""

    source: str
    actions: np.ndarray
    cost: float
    strokes: int


def greedy_plan(direction: float, lead_s: float) -> Plan:
    """Full current along the motion on every stroke, flipped lead_s before the turning point."""
    return Plan(direction, 10**6, 10**6, lead_s, np.zeros(0))


def best_greedy(runner: PlanRunner, direction: float) -> tuple[Trial, float]:
    """The greedy pump's rollout with the lead that reaches the largest turning point."""
    best: tuple[Trial, float] | None = None
    for lead_ms in GREEDY_LEADS_MS:
        trial = runner.run(greedy_plan(direction, lead_ms * 1e-3))
        if best is None or trial.max_tp_mm > best[0].max_tp_mm:
            best = (trial, lead_ms * 1e-3)
    return best


def switching_offsets(actions: np.ndarray, tp_time_s: np.ndarray, direction: float,
                      dt: float, n_strokes: int) -> np.ndarray:
    """Per stroke, the time after the previous turning point at which the actions first turn
    against the stroke's direction (the stroke plan's offsets of an action sequence)."""
    offsets = []
    d = direction
    starts = np.concatenate([[0.0], tp_time_s])
    for j in range(n_strokes):
        t_start = starts[j] if j < starts.size else starts[-1]
        t_end = tp_time_s[j] if j < tp_time_s.size else t_start + 0.03
        k0 = int(np.ceil(t_start / dt - 1e-9))
        k_end = int(np.ceil(t_end / dt)) + 1
        tau = t_end
        for k in range(k0, min(k_end, actions.size)):
            if actions[k] * d < 0.0:
                tau = k * dt + dt * 0.5 * (1.0 + actions[k] * d) if abs(actions[k]) < 1 else k * dt
                break
        offsets.append(max(tau - t_start, 0.0))
        d = -d
    return np.array(offsets)


class Oracle:
    """Search for the fastest start of one episode (module docstring)."""

    def __init__(self, ep: Episode, *, margin_mm: float = 0.01, budget_evaluations: int = 12_000,
                 seed: int = 0, progress: Callable[[str], None] | None = None,
                 global_settings: G.GlobalSettings | None = G.GlobalSettings()) -> None:
        self.ep = ep
        self.global_settings = global_settings
        self.runner = PlanRunner(ep, margin_mm)
        self.budget = budget_evaluations
        self.seed = seed
        self.progress = progress or (lambda message: None)
        self.candidates: list[Candidate] = []

    # --- search pieces ------------------------------------------------------------------------
    def _evaluate(self, plan: Plan, horizon_steps: int) -> float:
        return self.runner.cost(self.runner.run(plan, horizon_steps))

    def _keep(self, source: str, plan: Plan, horizon_steps: int) -> Candidate:
        trial = self.runner.run(plan, horizon_steps)
        c = Candidate(source, self.runner.actions_of(trial), self.runner.cost(trial),
                      plan.n_strokes)
        self.candidates.append(c)
        return c

    def _search_strokes(self, n: int, direction: float, lead_s: float, x0_ms: np.ndarray,
                        label: str, horizon_steps: int, evaluations: int) -> Candidate:
        """CMA-ES over [lead (if any greedy strokes), offsets of the last strokes], in ms."""
        m = min(n, OFFSET_STROKES)
        n_fb = n - m
        with_lead = n_fb > 0

        def plan_of(z: np.ndarray) -> Plan:
            lead = z[0] * 1e-3 if with_lead else lead_s
            offsets = z[1:] if with_lead else z
            return Plan(direction, n, n_fb, lead, np.asarray(offsets) * 1e-3)

        z0 = np.concatenate([[lead_s * 1e3], x0_ms]) if with_lead else np.asarray(x0_ms, float)
        lower = np.concatenate([[0.0], np.zeros(m)]) if with_lead else np.zeros(m)
        upper = np.concatenate([[5.0], np.full(m, 200.0)]) if with_lead else np.full(m, 200.0)
        res = cma_minimise(lambda z: self._evaluate(plan_of(z), horizon_steps), z0, 2.0, lower,
                           upper, max_evaluations=evaluations, seed=self.seed + 7 * n)
        return self._keep(f"bang-bang n={n} d={direction:+.0f} from {label}", plan_of(res.x),
                          horizon_steps)

    # --- the whole search -------------------------------------------------------------------
    def solve(self, energy_shaping: tuple[np.ndarray, bool] | None = None,
              guesses: Sequence[tuple[str, np.ndarray]] = (),
              alternatives: Sequence[tuple[str, np.ndarray]] = ()) -> dict[str, Any]:
        """The fastest start found. ``guesses``: (label, actions) candidates taken as they are
        (replayed, never refined), e.g. a neighbouring design point's solution: the answer is
        never slower than one of them that starts this episode. ``alternatives``: (label, actions)
        of other energy-shaping sequences (another first-push rule), each a candidate and a
        start for CMA-ES as the energy-shaping sequence is."""
        t0 = time.perf_counter()
        ep, runner = self.ep, self.runner
        dt = ep.control_period_s
        lo = ep.window_mm[0]
        x0 = ep.x0_mm
        toward_far_head = -1.0 if x0 > 0.0 else 1.0
        greedy = {d: best_greedy(runner, d) for d in (toward_far_head, -toward_far_head)}
        reach = max(g[0].max_tp_mm for g in greedy.values())

        # The energy-shaping starter's sequence: a candidate as it is, and a start for CMA-ES.
        es_trial = None
        if energy_shaping is not None:
            es_actions, _ = energy_shaping
            es_trial = self._replay_trial(es_actions)
            c = Candidate("energy_shaping", es_actions.astype(np.float32),
                          runner.cost(es_trial), len(es_trial.tp_mm))
            self.candidates.append(c)

        for label, actions in guesses:
            actions = np.asarray(actions, dtype=np.float32)
            trial = self._replay_trial(actions)
            self.candidates.append(Candidate(label, actions[:trial.steps], runner.cost(trial),
                                             len(trial.tp_mm)))

        jobs = []     # (n, direction, lead, offsets ms, label)
        for d, (trial, lead) in greedy.items():
            first = next((j for j, x in enumerate(trial.tp_mm) if abs(x) >= lo), None)
            if first is None:
                continue
            for n in (first + 1, first + 2, first + 3, first + 4):
                m = min(n, OFFSET_STROKES)
                tps = trial.tp_time_s
                starts = np.concatenate([[0.0], tps])
                off = []
                for j in range(n - m, n):
                    if j < tps.size:
                        off.append(max((tps[j] - starts[j]) * 1e3 - lead * 1e3, 0.5))
                    else:
                        off.append(off[-1] if off else 20.0)
                jobs.append((n, d, lead, np.array(off), "greedy"))
        seeded = [] if es_trial is None else [("energy_shaping", energy_shaping[0], es_trial)]
        for label, actions in alternatives:
            actions = np.asarray(actions, dtype=np.float32)
            trial = self._replay_trial(actions)
            self.candidates.append(Candidate(label, actions, runner.cost(trial),
                                             len(trial.tp_mm)))
            seeded.append((label, actions, trial))
        for label, es_actions, trial in reversed(seeded):   # the first one first, as before
            if len(trial.tp_mm) < 2:
                continue
            d = -1.0 if es_actions[0] < 0 else 1.0
            n = len(trial.tp_mm)
            offsets = switching_offsets(es_actions, trial.tp_time_s, d, dt, n) * 1e3
            m = min(n, OFFSET_STROKES)
            lead = greedy.get(d, (None, 1.5e-3))[1]
            jobs.insert(0, (n, d, lead, offsets[n - m:], label))
        if reach < lo:
            jobs = []          # not even the greedy pump reaches the window: infeasible

        per_job = max(300, self.budget // max(len(jobs), 1))
        horizon = ep.max_steps
        for k, (n, d, lead, off, label) in enumerate(jobs):
            t1 = time.perf_counter()
            c = self._search_strokes(n, d, lead, off, label, horizon, per_job)
            self.progress(f"  [{k + 1}/{len(jobs)}] {c.source}: "
                          + (f"start at {c.cost * 1e3:.2f} ms" if c.cost < FAIL_BASE
                             else f"no start (miss {c.cost - FAIL_BASE:.2f} mm)")
                          + f"  ({time.perf_counter() - t1:.1f} s)")
        if jobs and self.global_settings is not None:
            self._search_globally(horizon)
        if not any(c.cost < FAIL_BASE for c in self.candidates):
            self._search_reach(greedy)
        return self._answer(greedy, es_trial, time.perf_counter() - t0)

    def _search_globally(self, horizon_steps: int) -> None:
        """The global stage (lg_env.optimal.global_search): sampled plans of every stroke
        count in both first directions, the best of them refined."""
        settings = self.global_settings
        t1 = time.perf_counter()
        groups = G.sample_groups(self.runner, settings, self.seed)
        starts = G.refinement_starts(groups, settings.refine_starts)
        for k, (d, n, z0) in enumerate(starts):
            z = G.refine(self.runner, d, n, z0, settings, self.seed + 1000 + 13 * k)
            self._keep(f"global n={n} d={d:+.0f}", Plan(d, n, 0, 0.0, z * 1e-3),
                       horizon_steps)
        best = min((c.cost for c in self.candidates), default=np.inf)
        self.progress(f"  global stage: {len(groups)} groups, {len(starts)} refined; best "
                      + (f"start at {best * 1e3:.2f} ms" if best < FAIL_BASE else "no start")
                      + f"  ({time.perf_counter() - t1:.1f} s)")

    def _search_reach(self, greedy) -> None:
        """No start: the largest turning point any plan reaches (rocking strokes first, then
        the greedy pump), searched over a short horizon and replayed over the full episode."""
        ep = self.ep
        horizon = min(ep.max_steps, int(round(0.4 / ep.control_period_s)))
        m = 3
        best = None
        for d, (trial, lead) in greedy.items():
            tps = trial.tp_time_s
            starts = np.concatenate([[0.0], tps])
            z0 = [lead * 1e3] + [max((tps[j] - starts[j]) * 1e3 - lead * 1e3, 0.5)
                                 if j < tps.size else 20.0 for j in range(m)]

            def plan_of(z, d=d):
                return Plan(d, 10**6, 0, z[0] * 1e-3, np.asarray(z[1:]) * 1e-3)

            def cost(z):
                t = self.runner.run(plan_of(z), horizon)
                return -t.max_tp_mm
            res = cma_minimise(cost, z0, 2.0, [0.0] + [0.0] * m, [5.0] + [200.0] * m,
                               max_evaluations=max(300, self.budget // 8), seed=self.seed + 99)
            full = self.runner.run(plan_of(res.x))
            if best is None or full.max_tp_mm > best.max_tp_mm:
                best = full
            self.progress(f"  largest turning point, first push {d:+.0f}: "
                          f"{full.max_tp_mm:.2f} mm, peak {full.peak_pressure_bar:.2f} bar")
        self.reach_trial = best

    def _replay_trial(self, actions: np.ndarray) -> Trial:
        """A fixed action sequence as a Trial (turning points from a plan of offsets that
        reproduces it is not needed: replay step by step and read the turning points)."""
        ep = self.ep
        env = ep.env
        env.reset(seed=ep.seed)
        tps, times = [], []
        count, v_prev, peak_p, head = 0, 0.0, 0.0, 0.0
        outcome, steps = task.RUNNING, 0
        for k, a in enumerate(actions):
            _, _, term, trunc, info = env.step(np.array([a], dtype=np.float32))
            steps = k + 1
            peak_p = max(peak_p, info["peak_pressure_bar"])
            v = info["velocity_m_s"]
            if info["turning_points"] > count:
                count = info["turning_points"]
                denom = abs(v_prev) + abs(v)
                t0 = k * ep.control_period_s
                times.append(t0 + (ep.control_period_s * abs(v_prev) / denom if denom else
                                   ep.control_period_s))
                tps.append(info["last_turning_point_mm"])
            v_prev = v
            if term or trunc:
                outcome = (task.SUCCESS if info["is_success"] else
                           {"over_compression": task.OVER_COMPRESSION,
                            "head_strike": task.HEAD_STRIKE,
                            "overcurrent_trip": task.OVERCURRENT_TRIP}.get(
                                info["failure"], task.TRUNCATED))
                if outcome == task.HEAD_STRIKE:
                    head = info["position_mm"]
                break
        return Trial(outcome, steps, np.array(tps), np.array(times),
                     max((abs(x) for x in tps), default=0.0), peak_p, head)

    def _answer(self, greedy, es_trial, search_wall_s: float) -> dict[str, Any]:
        starts = [c for c in self.candidates if c.cost < FAIL_BASE]
        # Rank by the environment's own success time (steps), then by the search's cost.
        best = min(starts, key=lambda c: (c.actions.size, c.cost), default=None)
        reach_trials = [g[0] for g in greedy.values()] + ([es_trial] if es_trial else [])
        if getattr(self, "reach_trial", None) is not None:
            reach_trials.append(self.reach_trial)
        result: dict[str, Any] = {
            "strategy": best.source if best else None,
            "evaluations": self.runner.evaluations,
            "search_wall_s": search_wall_s,
        }
        if best is None:
            far = max(reach_trials, key=lambda t: t.max_tp_mm)
            result.update(actions=None,
                          max_turning_point_mm=max(t.max_tp_mm for t in reach_trials),
                          peak_pressure_bar=far.peak_pressure_bar)
            return result
        result.update(actions=best.actions)
        return result
