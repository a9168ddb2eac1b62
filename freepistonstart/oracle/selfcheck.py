"""The oracle's self-check: an independent, larger search for a faster start on validation episodes.

    python -m freepistonstart.oracle.selfcheck --episodes 10                 # randomised plants
    python -m freepistonstart.oracle.selfcheck --episodes 5 --scenario nominal --budget 100000 --json f.json
    python -m freepistonstart.oracle.selfcheck --env-seeds 2208802069 --no-oracle   # the search alone
    python -m freepistonstart.oracle.selfcheck --episodes 2 --offset 2 --json b.json   # episodes 2, 3
    python -m freepistonstart.oracle.selfcheck --merge a.json b.json       # one summary over both runs

Every score is T_opt / T_agent, so the reference start must be the fastest there is. This command
looks for faster ones with code of its own: it uses only the public environment API
(``gym.make`` and ``gym.make_vec`` with the natively batched env) and the info the environment
returns, and none of the oracle's search code (it calls :func:`solve_episode` only for the answer
it checks). Its search, per episode:

* plans: bang-bang current, full set point one way, then the other: a first sign and 2-6
  switching times (durations of the constant segments; the last segment lasts to the end). A
  switch inside a control period gets the time-weighted mean action of that period, so the
  switching times are continuous;
* cold start: random plans of both first signs and every switch count, a third of them with a
  short first push (2-10 ms, the "wrong" way as often as not);
* refinement: CMA-ES (the ``cma`` package) from the best, mutually distinct cold-start plans, one
  CMA instance per plan, all instances' candidates in one batch; a stalled instance restarts from
  the next cold-start plan or from a fresh random one;
* ranking: a start by its time (ties: the plan whose last turning point came earliest in the
  control period, read from the speed at the end); a plan with no start by how far its best pair
  of consecutive turning points is from the TDC window;
* its own seed stream (``--seed`` with the episode's seed) and, by default, 100 000 plan
  evaluations per episode, about five times what the oracle spends (each record has both
  counts and their ratio); every batch rolls all its plans through one
  ``gym.make_vec`` env whose sub-envs are all reset with the episode's seed, one compiled call per
  control period.

The best start is then replayed through a fresh ``gym.make(id)`` after ``reset(seed)``: only a
start the replay confirms (success, at the replay's ``info["sim_time_s"]``) is reported.

Validation episodes are :func:`lg_env.scenarios.episode_seeds` of base seed ``--base-seed``
(default 1000), disjoint from every test set (evaluate.py's base seeds 0, 1 and 2, 100 episodes
of every scenario; tests/test_selfcheck.py checks this). The output, per episode: the oracle's
time, the independent best, the margin (independent - oracle, ms; negative: the oracle is
beaten) and the plan; a summary of the margins; a one-line verdict. Exit status 0, or with
``--fail-if-beaten MS`` 1 when any episode is beaten by more than MS ms; 2 when a replay does not
confirm what the batched search saw (a broken check, never a verdict on the oracle).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

import lg_env  # noqa: F401  (registers the environments)
from lg_env import scenarios
from lg_env.tools import atomic_files

DEFAULT_BASE_SEED = 1000          # validation episodes; evaluate.py's test sets use 0, 1, 2
TEST_BASE_SEEDS = (0, 1, 2)
TEST_EPISODES = 100               # evaluate.py's default episodes per scenario
DEFAULT_BUDGET = 100_000          # plan evaluations per episode (the oracle spends about 20 000)
DEFAULT_BATCH = 1024
BATCH_RANGE = (16, 4096)
DEFAULT_HORIZON_MS = 250.0
SWITCHES = (2, 6)                 # switch counts sampled (inclusive)
COLD_FRACTION = 0.35              # share of the budget spent on random plans
POPSIZE = 16                      # candidates per CMA-ES instance and batch
SIGMA0_MS = 2.0                   # CMA-ES step of a refinement started from a cold-start plan
RESTART_SIGMA_MS = 5.0            # ... of one restarted from a fresh random plan
STALL_GENERATIONS = 12            # an instance with no better plan for this long restarts
HORIZON_SLACK_MS = 10.0           # once a start is known, plans are rolled out this far past it
MAX_SEGMENT_MS = 60.0
NO_TURN_MM = 5.0                  # miss charged for a head strike (no turning point is reported)
SKIP_SCENARIOS = {"bus_60v": "its 60 V bus cannot start the engine (no oracle start)"}
_BIG_MS = 1e9                     # the switching time of a switch a plan does not have
_SALT = 0x5E1FC4EC                # the self-check's seed stream (the oracle's search has its own)


# --- episodes -------------------------------------------------------------------------------------
def test_set_seeds() -> set[int]:
    """Every reset seed of evaluate.py's test episodes (base seeds 0, 1, 2; every scenario)."""
    return {s for base in TEST_BASE_SEEDS for name in scenarios.SCENARIOS
            for s in scenarios.episode_seeds(base, name, TEST_EPISODES)}


def validation_seeds(scenario: str, n: int, base_seed: int = DEFAULT_BASE_SEED,
                     offset: int = 0) -> list[int]:
    """Reset seeds of validation episodes offset .. offset + n - 1 of a scenario."""
    return scenarios.episode_seeds(base_seed, scenario, offset + n)[offset:]


def scenario_env(name: str) -> tuple[str, dict[str, Any]]:
    """(env id, keyword overrides) the oracle solves a scenario's episodes with."""
    if name in SKIP_SCENARIOS:
        raise ValueError(f"--scenario {name}: not checked, {SKIP_SCENARIOS[name]}")
    sc = scenarios.get(name)
    return sc.env_id, dict(sc.oracle_env_kwargs)


# --- plans ----------------------------------------------------------------------------------------
def plan_actions(first_sign: np.ndarray, switches_ms: np.ndarray, n_steps: int,
                 period_ms: float) -> np.ndarray:
    """Actions (n_steps x K, float32) of K bang-bang plans.

    first_sign: (K,) of +-1; switches_ms: (K, m) sorted switching times from the start, a switch
    a plan does not have at a time past the horizon. Each action is the mean of the plan's
    +-1 signal over its control period, so a switch inside a period moves the action
    continuously.
    """
    s = np.asarray(first_sign, dtype=np.float64)
    tau = np.asarray(switches_ms, dtype=np.float64)
    k = s.shape[0]
    edges = np.concatenate([np.zeros((k, 1)), tau, np.full((k, 1), _BIG_MS)], axis=1)
    lo, hi = edges[:, :-1], edges[:, 1:]
    signs = s[:, None] * (-1.0) ** np.arange(lo.shape[1])[None, :]
    t = np.arange(n_steps + 1, dtype=np.float64)[:, None, None] * period_ms
    integral = (signs * np.clip(t - lo, 0.0, hi - lo)).sum(axis=2)      # int_0^t u, (T+1, K)
    return (np.diff(integral, axis=0) / period_ms).astype(np.float32)


def switches_of(durations: Sequence[np.ndarray], width: int) -> np.ndarray:
    """(K, width) switching times from per-plan segment durations (padded with 'never')."""
    out = np.full((len(durations), width), _BIG_MS)
    for i, d in enumerate(durations):
        out[i, :len(d)] = np.cumsum(np.maximum(d, 0.0))
    return out


def sample_durations(rng: np.random.Generator, n_switches: int) -> np.ndarray:
    """Random durations (ms) of a plan's first n_switches segments (the last one is open)."""
    d = rng.uniform(4.0, 40.0, n_switches)
    if rng.random() < 1.0 / 3.0:
        d[0] = rng.uniform(2.0, 10.0)          # a short first push
    else:
        d[0] = rng.uniform(2.0, 40.0)
    return d


# --- batched rollouts -----------------------------------------------------------------------------
@dataclass
class Outcome:
    """What a batch of plans did (arrays over the plans)."""

    success: np.ndarray        # bool
    end_step: np.ndarray       # index of the step that ended the episode (-1: not ended)
    time_ms: np.ndarray        # info["sim_time_s"] at the end (nan: not ended)
    miss_mm: np.ndarray        # distance of the best consecutive turning-point pair from the window
    cost: np.ndarray           # ranking (lower is better; every start below every non-start)


class BatchEvaluator:
    """K plans of one episode through one batched env (all sub-envs reset with its seed)."""

    def __init__(self, env_id: str, env_kwargs: Mapping[str, Any], seed: int, batch: int,
                 horizon_ms: float) -> None:
        self.seed, self.batch, self.horizon_ms = int(seed), int(batch), float(horizon_ms)
        t0 = time.perf_counter()
        self.envs = gym.make_vec(env_id, num_envs=self.batch,
                                 vectorization_mode="vector_entry_point",
                                 autoreset_mode=AutoresetMode.NEXT_STEP, **dict(env_kwargs))
        single = gym.make(env_id, **dict(env_kwargs))
        self.period_ms = 1e3 * float(single.get_wrapper_attr("control_period_s"))
        self.window = tuple(float(w) for w in single.get_wrapper_attr("tdc_window_mm"))
        obs1, _ = single.reset(seed=self.seed)
        single.close()
        obs, _ = self.envs.reset(seed=[self.seed] * self.batch)
        # Every sub-env must start where gym.make's env starts after reset(seed).
        if not np.array_equal(obs, np.broadcast_to(obs1, obs.shape)):
            raise RuntimeError("selfcheck: the batched env's sub-envs do not start as "
                               f"gym.make({env_id!r}).reset(seed={seed}) does")
        self.envs.step(np.zeros((self.batch, 1)))   # compiles the batched step (setup, not search)
        self.setup_s = time.perf_counter() - t0
        self.evaluations = 0
        self.rollout_s = 0.0
        self.rollout_cpu_s = 0.0

    def close(self) -> None:
        self.envs.close()

    def evaluate(self, first_sign: np.ndarray, switches_ms: np.ndarray,
                 horizon_ms: float) -> Outcome:
        """Roll out up to `batch` plans for horizon_ms (padded to a full batch)."""
        t0, c0 = time.perf_counter(), time.process_time()
        k, n = len(first_sign), self.batch
        if not 0 < k <= n:
            raise ValueError(f"between 1 and {n} plans per batch, got {k}")
        pad = np.arange(n) % k
        steps = int(np.ceil(horizon_ms / self.period_ms - 1e-9))
        actions = plan_actions(np.asarray(first_sign)[pad], np.asarray(switches_ms)[pad], steps,
                               self.period_ms)
        lo, hi = self.window
        success = np.zeros(n, dtype=bool)
        end_step = np.full(n, -1)
        time_ms = np.full(n, np.nan)
        speed = np.zeros(n)
        alive = np.ones(n, dtype=bool)
        n_tp = np.zeros(n, dtype=np.int64)
        prev_d = np.full(n, lo)                  # before the first turning point: "at 0 mm"
        miss = np.full(n, 2.0 * lo)
        self.envs.reset(seed=[self.seed] * n)
        for step in range(steps):
            _, _, terminated, truncated, info = self.envs.step(actions[step, :, None])
            tp = info["turning_points"]
            turned = alive & (tp > n_tp)
            if turned.any():
                a = np.abs(info["last_turning_point_mm"][turned])
                d = np.maximum(np.maximum(lo - a, a - hi), 0.0)
                miss[turned] = np.minimum(miss[turned], prev_d[turned] + d)
                prev_d[turned] = d
                n_tp[turned] = tp[turned]
            ended = alive & (terminated | truncated)
            if ended.any():
                idx = np.flatnonzero(ended)
                success[idx] = info["is_success"][idx]
                end_step[idx] = step
                time_ms[idx] = 1e3 * info["sim_time_s"][idx]
                speed[idx] = np.abs(info["velocity_m_s"][idx])
                struck = idx[info["failure"][idx] == "head_strike"]
                miss[struck] = np.minimum(miss[struck], prev_d[struck] + NO_TURN_MM)
                alive[idx] = False
                if not alive.any():
                    break
        # A start ranks by its time; within one control period, the faster it moves at the end,
        # the earlier its last turning point (a tie-break worth less than one period).
        tie = 0.9 * self.period_ms * speed / (speed + 1.0)
        cost = np.where(success, time_ms - tie, self.horizon_ms + 10.0 * miss)
        self.evaluations += k
        self.rollout_s += time.perf_counter() - t0
        self.rollout_cpu_s += time.process_time() - c0
        return Outcome(success[:k], end_step[:k], time_ms[:k], miss[:k], cost[:k])


# --- the search -----------------------------------------------------------------------------------
@dataclass
class Candidate:
    sign: int
    durations: np.ndarray
    cost: float
    time_ms: float | None = None


@dataclass
class _Instance:
    es: Any
    sign: int
    n: int
    best: float = np.inf
    since_best: int = 0


@dataclass
class SearchResult:
    best: Candidate | None
    evaluations: int
    rollout_s: float
    rollout_cpu_s: float
    setup_s: float
    cold_starts: int              # random plans that started the engine
    restarts: int
    history: list[tuple[int, float]] = field(default_factory=list)   # (evaluations, new best ms)


def _distinct(pool: list[Candidate], limit: int, min_dist_ms: float = 2.0) -> list[Candidate]:
    """The best candidates of a pool, no two of one sign and switch count whose switching times
    all lie within min_dist_ms of each other."""
    chosen: list[Candidate] = []
    taken: dict[tuple[int, int], list[np.ndarray]] = {}
    for c in sorted(pool, key=lambda c: c.cost):
        tau = np.cumsum(c.durations)
        group = taken.setdefault((c.sign, len(tau)), [])
        if group and np.min(np.max(np.abs(np.asarray(group) - tau), axis=1)) < min_dist_ms:
            continue
        group.append(tau)
        chosen.append(c)
        if len(chosen) == limit:
            break
    return chosen


def search_episode(env_id: str, env_kwargs: Mapping[str, Any], seed: int, *,
                   budget: int = DEFAULT_BUDGET, batch: int = DEFAULT_BATCH, search_seed: int = 1,
                   horizon_ms: float = DEFAULT_HORIZON_MS,
                   say: Callable[[str], None] = lambda m: None) -> SearchResult:
    """The fastest bang-bang start this search finds for one episode (module docstring)."""
    import cma

    rng = np.random.default_rng(np.random.SeedSequence([_SALT, int(search_seed), int(seed)]))
    ev = BatchEvaluator(env_id, env_kwargs, seed, batch, horizon_ms)
    width = SWITCHES[1]
    best: Candidate | None = None
    history: list[tuple[int, float]] = []

    def horizon() -> float:
        return horizon_ms if best is None else min(horizon_ms, best.time_ms + HORIZON_SLACK_MS)

    def record(signs, durations, out: Outcome) -> list[Candidate]:
        nonlocal best
        cands = [Candidate(int(s), np.asarray(d, dtype=float), float(c),
                           float(t) if ok else None)
                 for s, d, c, t, ok in zip(signs, durations, out.cost, out.time_ms, out.success)]
        for c in cands:
            if c.time_ms is not None and (best is None or c.cost < best.cost):
                if best is None or c.time_ms < best.time_ms - 1e-9:
                    history.append((ev.evaluations, c.time_ms))
                best = c
        return cands

    # Cold start: random plans.
    n_cold = max(1, int(round(COLD_FRACTION * budget / batch)))
    pool: list[Candidate] = []
    cold_starts = 0
    for _ in range(n_cold):
        if ev.evaluations >= budget:
            break
        k = min(batch, budget - ev.evaluations)
        signs = rng.choice([-1, 1], size=k)
        durations = [sample_durations(rng, int(rng.integers(SWITCHES[0], SWITCHES[1] + 1)))
                     for _ in range(k)]
        out = ev.evaluate(signs, switches_of(durations, width), horizon())
        pool += record(signs, durations, out)
        cold_starts += int(out.success.sum())
    say(f"  cold start: {ev.evaluations} plans, {cold_starts} starts, best "
        f"{'none' if best is None else '%.0f ms' % best.time_ms}")

    # Refinement: one CMA-ES instance per distinct good plan, all in each batch.
    n_inst = max(1, batch // POPSIZE)
    queue = _distinct(pool, 4 * n_inst)
    restarts = 0

    def new_instance() -> _Instance:
        nonlocal restarts
        if queue:
            c = queue.pop(0)
            sign, x0, sigma = c.sign, np.clip(c.durations, 0.5, MAX_SEGMENT_MS - 0.5), SIGMA0_MS
        else:
            n = int(rng.integers(SWITCHES[0], SWITCHES[1] + 1))
            sign, x0, sigma = int(rng.choice([-1, 1])), sample_durations(rng, n), RESTART_SIGMA_MS
        restarts += 1
        es = cma.CMAEvolutionStrategy(list(x0), sigma, {
            "popsize": POPSIZE, "bounds": [0.0, MAX_SEGMENT_MS], "verbose": -9,
            "seed": int(rng.integers(1, 2**31 - 1)), "tolfun": 1e-3, "tolx": 1e-3})
        return _Instance(es, sign, len(x0))

    instances = [new_instance() for _ in range(n_inst)]
    restarts = 0
    while ev.evaluations + POPSIZE <= budget:
        room = min(batch, budget - ev.evaluations) // POPSIZE
        active = instances[:room]
        asked = [np.asarray(inst.es.ask()) for inst in active]
        signs = np.concatenate([np.full(POPSIZE, inst.sign) for inst in active])
        durations = [x for xs in asked for x in xs]
        out = ev.evaluate(signs, switches_of(durations, width), horizon())
        record(signs, durations, out)
        for j, inst in enumerate(active):
            costs = out.cost[j * POPSIZE:(j + 1) * POPSIZE]
            inst.es.tell(list(asked[j]), costs.tolist())
            if costs.min() < inst.best - 1e-9:
                inst.best, inst.since_best = float(costs.min()), 0
            else:
                inst.since_best += 1
            if inst.es.stop() or inst.since_best >= STALL_GENERATIONS:
                instances[j] = new_instance()
    ev.close()
    say(f"  refined: {ev.evaluations} plans, best "
        f"{'none' if best is None else '%.0f ms' % best.time_ms}, {restarts} restarts")
    return SearchResult(best, ev.evaluations, ev.rollout_s, ev.rollout_cpu_s, ev.setup_s,
                        cold_starts, restarts, history)


# --- replay ---------------------------------------------------------------------------------------
def replay(env_id: str, env_kwargs: Mapping[str, Any], seed: int,
           actions: Sequence[float]) -> dict[str, Any]:
    """Actions through a fresh gym.make(id) after reset(seed): what the environment says."""
    env = gym.make(env_id, **dict(env_kwargs))
    env.reset(seed=int(seed))
    info: dict[str, Any] = {}
    turning: list[float] = []
    n_tp = 0
    for a in actions:
        _, _, terminated, truncated, info = env.step(np.array([a], dtype=np.float32))
        if info["turning_points"] > n_tp:
            n_tp = info["turning_points"]
            turning.append(round(float(info["last_turning_point_mm"]), 4))
        if terminated or truncated:
            break
    env.close()
    ended = bool(info) and (terminated or truncated)
    return {"success": bool(info.get("is_success", False)) and ended,
            "time_ms": 1e3 * float(info.get("sim_time_s", 0.0)), "failure": info.get("failure"),
            "turning_points_mm": turning}


def plan_record(c: Candidate, period_ms: float, steps: int) -> dict[str, Any]:
    """A plan as reported: first sign, its switches before the end, and its actions."""
    tau = np.cumsum(np.maximum(c.durations, 0.0))
    end_ms = steps * period_ms
    kept = [round(float(t), 4) for t in tau if t < end_ms]
    actions = plan_actions(np.array([c.sign]), tau[None, :], steps, period_ms)[:, 0]
    return {"first_sign": c.sign, "switches_ms": kept, "n_switches": len(kept),
            "actions": [float(a) for a in actions]}


# --- one episode ----------------------------------------------------------------------------------
def check_episode(env_id: str, env_kwargs: Mapping[str, Any], seed: int, *,
                  budget: int = DEFAULT_BUDGET, batch: int = DEFAULT_BATCH, search_seed: int = 1,
                  horizon_ms: float = DEFAULT_HORIZON_MS, oracle: bool = True,
                  oracle_budget: int | None = None,
                  say: Callable[[str], None] = lambda m: None) -> dict[str, Any]:
    """The oracle's answer and the independent search's for one episode, with the margin."""
    rec: dict[str, Any] = {"env_id": env_id, "env_kwargs": dict(env_kwargs), "seed": int(seed),
                           "test_episode": int(seed) in test_set_seeds()}
    if oracle:
        from freepistonstart.oracle import solve_episode    # the answer checked, nothing else
        t0 = time.perf_counter()
        kwargs = {} if oracle_budget is None else {"budget": int(oracle_budget)}
        r = solve_episode(env_id, int(seed), dict(env_kwargs) or None, **kwargs)
        t_opt = r.get("t_opt_s")
        rec["oracle"] = {"t_ms": None if t_opt is None else round(1e3 * t_opt, 6),
                         "evaluations": r.get("evaluations"), "strategy": r.get("strategy"),
                         "wall_s": round(time.perf_counter() - t0, 2)}
        say(f"  oracle: {'no start' if t_opt is None else '%.0f ms' % (1e3 * t_opt)} "
            f"({r.get('evaluations')} evaluations, {rec['oracle']['wall_s']:.1f} s)")
    t0 = time.perf_counter()
    res = search_episode(env_id, env_kwargs, seed, budget=budget, batch=batch,
                         search_seed=search_seed, horizon_ms=horizon_ms, say=say)
    wall = time.perf_counter() - t0
    ind: dict[str, Any] = {"t_ms": None, "evaluations": res.evaluations,
                           "evaluations_per_s": round(
                               res.evaluations / max(res.rollout_s, 1e-9), 1),
                           "evaluations_per_cpu_s": round(
                               res.evaluations / max(res.rollout_cpu_s, 1e-9), 1),
                           "wall_s": round(wall, 2), "setup_s": round(res.setup_s, 2),
                           "random_plans_that_start": res.cold_starts,
                           "cma_restarts": res.restarts,
                           # each faster start: (evaluations when found, its time in ms)
                           "best_by_evaluations": [[e, round(t, 6)] for e, t in res.history],
                           "plan": None, "replay": None}
    rec["replay_mismatch"] = False
    if res.best is not None:
        single = gym.make(env_id, **dict(env_kwargs))
        period_ms = 1e3 * float(single.get_wrapper_attr("control_period_s"))
        single.close()
        steps = int(round(res.best.time_ms / period_ms))
        plan = plan_record(res.best, period_ms, steps)
        check = replay(env_id, env_kwargs, seed, plan["actions"])
        ind["plan"], ind["replay"] = plan, check
        if check["success"] and abs(check["time_ms"] - res.best.time_ms) < 1e-6:
            ind["t_ms"] = round(check["time_ms"], 6)
        else:
            rec["replay_mismatch"] = True
            say(f"  REPLAY MISMATCH: batched search saw a start at {res.best.time_ms:.3f} ms, "
                f"the replay {check}")
    rec["independent"] = ind
    o = rec.get("oracle", {}).get("t_ms") if oracle else None
    t = ind["t_ms"]
    rec["margin_ms"] = None if (o is None or t is None) else round(t - o, 6)
    oe = rec.get("oracle", {}).get("evaluations")
    rec["evaluations_ratio"] = round(res.evaluations / oe, 2) if oe else None
    rec["oracle_without_start_beaten"] = bool(oracle and o is None and t is not None)
    return rec


# --- summary and command line ---------------------------------------------------------------------
def summarise(records: list[dict[str, Any]], threshold_ms: float = 1.0) -> dict[str, Any]:
    margins = [r["margin_ms"] for r in records if r.get("margin_ms") is not None]
    beaten = [r["seed"] for r in records
              if (r.get("margin_ms") is not None and r["margin_ms"] < -threshold_ms)
              or r.get("oracle_without_start_beaten")]
    out: dict[str, Any] = {"episodes": len(records), "with_margin": len(margins),
                           "beaten_by_more_than_ms": threshold_ms, "beaten": len(beaten),
                           "beaten_seeds": beaten,
                           "independent_without_start": sum(r["independent"]["t_ms"] is None
                                                            for r in records),
                           "replay_mismatches": sum(bool(r["replay_mismatch"]) for r in records)}
    if margins:
        q = np.percentile(margins, [0, 25, 50, 75, 100])
        out["margin_ms"] = dict(zip(("min", "q1", "median", "q3", "max"),
                                    (round(float(v), 3) for v in q)))
    ev = sum(r["independent"]["evaluations"] for r in records)
    roll = sum(r["independent"]["evaluations"] / r["independent"]["evaluations_per_s"]
               for r in records if r["independent"]["evaluations_per_s"])
    cpu = sum(r["independent"]["evaluations"] / r["independent"]["evaluations_per_cpu_s"]
              for r in records if r["independent"]["evaluations_per_cpu_s"])
    out["evaluations"] = ev
    out["evaluations_per_s"] = round(ev / roll, 1) if roll else None
    out["evaluations_per_cpu_s"] = round(ev / cpu, 1) if cpu else None
    return out


def verdict(summary: dict[str, Any], oracle: bool) -> str:
    n = summary["episodes"]
    if not oracle:
        return f"selfcheck: search only (no oracle answer) on {n} episodes"
    m = summary.get("margin_ms")
    spread = (f"margins {m['min']:+.0f} .. {m['max']:+.0f} ms, median {m['median']:+.0f}"
              if m else "no margins")
    if summary["beaten"]:
        return (f"selfcheck: ORACLE BEATEN by more than {summary['beaten_by_more_than_ms']:g} ms "
                f"on {summary['beaten']} of {n} episodes ({spread})")
    return (f"selfcheck: oracle not beaten by more than {summary['beaten_by_more_than_ms']:g} ms "
            f"on any of {n} episodes ({spread})")


def _file_hash() -> str:
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()


def _positive_int(name: str, lo: int = 1, hi: int | None = None):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            allowed = f">= {lo}" if hi is None else f"{lo} to {hi}"
            raise argparse.ArgumentTypeError(f"{name} must be {allowed}, got {v}")
        return v
    return parse


def _nonneg_float(name: str, lo: float = 0.0):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not np.isfinite(v) or v < lo:
            raise argparse.ArgumentTypeError(f"{name} must be a finite number >= {lo:g}, got {v}")
        return v
    return parse


def parser() -> argparse.ArgumentParser:
    names = [n for n in scenarios.SCENARIOS if n not in SKIP_SCENARIOS]
    p = argparse.ArgumentParser(prog="python -m freepistonstart.oracle.selfcheck",
                                description="Independent search for starts faster than the "
                                "oracle's, on validation episodes (module docstring).")
    p.add_argument("--episodes", type=_positive_int("--episodes"), default=10,
                   help="validation episodes (default 10)")
    p.add_argument("--offset", type=_positive_int("--offset", 0), default=0,
                   help="index of the first validation episode (default 0)")
    p.add_argument("--scenario", choices=names, default="randomized",
                   help="scenario (default randomized)")
    p.add_argument("--base-seed", type=int, default=DEFAULT_BASE_SEED,
                   help=f"base seed of the validation episodes (default {DEFAULT_BASE_SEED}; "
                   f"{', '.join(map(str, TEST_BASE_SEEDS))} are evaluate.py's test sets)")
    p.add_argument("--env-seeds", type=int, nargs="+", metavar="SEED",
                   help="explicit reset seeds instead of validation episodes (a test episode "
                   "is flagged in the output)")
    p.add_argument("--budget", type=_positive_int("--budget", POPSIZE), default=DEFAULT_BUDGET,
                   help=f"plan evaluations per episode (default {DEFAULT_BUDGET})")
    p.add_argument("--batch", type=_positive_int("--batch", *BATCH_RANGE), default=DEFAULT_BATCH,
                   help=f"plans per batched rollout, {BATCH_RANGE[0]}-{BATCH_RANGE[1]} "
                   f"(default {DEFAULT_BATCH})")
    p.add_argument("--seed", type=int, default=1, help="the search's seed (default 1)")
    p.add_argument("--horizon-ms", type=_nonneg_float("--horizon-ms", 10.0),
                   default=DEFAULT_HORIZON_MS,
                   help=f"longest rollout of a plan, ms (default {DEFAULT_HORIZON_MS:g})")
    p.add_argument("--oracle-budget", type=_positive_int("--oracle-budget"),
                   help="the oracle's budget (default: solve_episode's own)")
    p.add_argument("--no-oracle", action="store_true",
                   help="run the independent search only (no margins)")
    p.add_argument("--threshold-ms", type=_nonneg_float("--threshold-ms"), default=1.0,
                   help="an episode counts as beaten by more than this (default 1 ms)")
    p.add_argument("--fail-if-beaten", type=_nonneg_float("--fail-if-beaten"), metavar="MS",
                   help="exit 1 if any episode is beaten by more than MS ms")
    p.add_argument("--merge", nargs="+", metavar="FILE",
                   help="summarise the episodes of earlier --json files (runs split by "
                   "--offset) instead of searching")
    p.add_argument("--json", metavar="FILE", help="write the records and the summary here")
    p.add_argument("--quiet", action="store_true", help="the verdict line only")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.merge:
        return merge(args, sys.argv[1:] if argv is None else list(argv))
    say = (lambda m: None) if args.quiet else (lambda m: print(m, flush=True))
    env_id, env_kwargs = scenario_env(args.scenario)
    seeds = (list(args.env_seeds) if args.env_seeds
             else validation_seeds(args.scenario, args.episodes, args.base_seed, args.offset))
    wall0 = time.perf_counter()
    records = []
    for i, seed in enumerate(seeds):
        say(f"[{i + 1}/{len(seeds)}] {env_id} seed {seed}")
        rec = check_episode(env_id, env_kwargs, seed, budget=args.budget, batch=args.batch,
                            search_seed=args.seed, horizon_ms=args.horizon_ms,
                            oracle=not args.no_oracle, oracle_budget=args.oracle_budget, say=say)
        rec["scenario"] = args.scenario
        records.append(rec)
        ind = rec["independent"]
        plan = ind["plan"]
        say(f"  independent: {'no start' if ind['t_ms'] is None else '%.0f ms' % ind['t_ms']}"
            + ("" if plan is None else f" (first sign {plan['first_sign']:+d}, switches "
               f"{[round(t, 2) for t in plan['switches_ms']]} ms)")
            + ("" if not ind["best_by_evaluations"] else
               f", reached after {ind['best_by_evaluations'][-1][0]}")
            + f"; {ind['evaluations']} evaluations in {ind['wall_s']:.1f} s, "
            f"{ind['evaluations_per_s']:.0f}/s ({ind['evaluations_per_cpu_s']:.0f} per CPU second)"
            + ("" if rec["margin_ms"] is None else f"; margin {rec['margin_ms']:+.0f} ms"))
    summary = summarise(records, args.threshold_ms)
    summary["wall_s"] = round(time.perf_counter() - wall0, 1)
    if not args.quiet:
        print(json.dumps(summary))
    line = verdict(summary, not args.no_oracle)
    print(line)
    if args.json:
        from lg_env.optimal.provenance import code_hash, versions
        from lg_env.tools.run_record import git_commit
        out = {"command": "python -m freepistonstart.oracle.selfcheck " + shlex.join(sys.argv[1:]
                                                                             if argv is None
                                                                             else list(argv)),
               "scenario": args.scenario, "env_id": env_id, "env_kwargs": env_kwargs,
               "base_seed": None if args.env_seeds else args.base_seed,
               "search_seed": args.seed,
               "settings": {"budget": args.budget, "batch": args.batch,
                            "horizon_ms": args.horizon_ms, "oracle_budget": args.oracle_budget,
                            "switches": list(SWITCHES), "popsize": POPSIZE,
                            "cold_fraction": COLD_FRACTION},
               "versions": versions(),
               "code": {"selfcheck_sha256": _file_hash(), "oracle_code_hash": code_hash(),
                        "git_commit": git_commit()},
               "verdict": line, "summary": summary, "episodes": records}
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        atomic_files.write_text(args.json, json.dumps(out, indent=1) + "\n")
    return _status(args, summary, records)


def _status(args: argparse.Namespace, summary: dict[str, Any], records: list[dict]) -> int:
    if summary["replay_mismatches"]:
        print(f"selfcheck: error: {summary['replay_mismatches']} replay(s) did not confirm the "
              "batched search (the check is broken, not the oracle)", file=sys.stderr)
        return 2
    if args.fail_if_beaten is not None:
        worst = [r["margin_ms"] for r in records if r.get("margin_ms") is not None]
        if any(m < -args.fail_if_beaten for m in worst) or any(
                r.get("oracle_without_start_beaten") for r in records):
            return 1
    return 0


def merge(args: argparse.Namespace, argv: list[str]) -> int:
    """--merge: one summary and verdict over the episodes of several --json files."""
    records, sources = [], []
    for name in args.merge:
        try:
            rec = json.loads(Path(name).read_text())
            records += rec["episodes"]
            sources.append({"file": name, "command": rec["command"], "code": rec["code"]})
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"selfcheck: error: --merge {name}: not a selfcheck --json file ({e})",
                  file=sys.stderr)
            return 2
    oracle = all("oracle" in r for r in records)
    summary = summarise(records, args.threshold_ms)
    summary["wall_s"] = None
    if not args.quiet:
        print(json.dumps(summary))
    line = verdict(summary, oracle)
    print(line)
    if args.json:
        out = {"command": "python -m freepistonstart.oracle.selfcheck " + shlex.join(argv),
               "merged": sources, "verdict": line, "summary": summary, "episodes": records}
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        atomic_files.write_text(args.json, json.dumps(out, indent=1) + "\n")
    return _status(args, summary, records)


if __name__ == "__main__":
    sys.exit(main())
