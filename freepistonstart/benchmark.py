"""Evaluate any policy on the benchmark's scenarios, scored as the leaderboard is.

    from freepistonstart.benchmark import evaluate, compare

    result = evaluate(policy, scenarios=None, episodes=100, seed=0, workers=1, address=None,
                      name=None, observation=None, against=None, verbose=False)
    result.rows                 # evaluate.py's rows: the privileged optimal row, then yours
    result.row("nominal")       # your row of one scenario (a dict, as in evaluate.py --json)
    result.record()             # evaluate.py --json's record (lg_env.tools.leaderboard --add)
    print(result.table())       # the markdown table evaluate.py prints
    for d in compare(result, "energy_shaping"):   # paired against a shipped starter
        print(d.scenario, d.iqm_difference, d.iqm_ci95, d.sooner, d.same, d.later)

``policy``: a callable ``(obs, info) -> action``; an object with ``reset()`` and
``act(obs, info)`` (a starter, agents/base.py); a stable-baselines3 or sb3-contrib model of any
algorithm (``predict``, deterministic, recurrent state kept within an episode); a
``torch.nn.Module`` (observation tensor -> action tensor); a ``"module:attribute"`` string naming
one of these (imported by name, which runs that module's code); or a shipped starter's name
(``"energy_shaping"``; ``python evaluate.py --list-agents``). freepistonstart.policy_adapters
says how each is run.

``scenarios``: names from lg_env.scenarios (default: every one). A policy runs only on the
scenarios whose observation it takes, decided by its observation space's shape: a policy on the
full observation (6 values) is not run on the ``rig`` scenarios (3 values), nor the reverse; the
scenarios left out are in ``result.skipped``. ``observation`` overrides what is read from the
policy: ``"full"``, ``"rig"``, ``"encoder"``, or ``"any"`` to run it on every scenario (a policy
that reads what it needs of any observation). ``episodes`` and ``seed``: episode k of scenario
s resets with the seed lg_env.scenarios.episode_seeds gives, the same for every policy, so rows
are paired with every other row of the same seed and episodes; scores (T_opt / T_agent per
episode, 0 for a failure) are against the oracle's start of each episode, shipped for the
default seed 0 and 100 episodes (lg_env/optimal/data/evaluate_default.json) and solved afresh
(a few s each) for other episodes. With the defaults your row stands beside the shipped
leaderboard's (docs/results/evaluate.json), row for row comparable.

``workers`` > 1 (or ``address``, a Ray cluster's HOST:PORT) runs the episodes on Ray workers
(the ``parallel`` extra), with the same rows. A worker imports everything by module name: the
policy is sent as freepistonstart.policy_adapters.PolicyPayload describes (a reference is
imported again; a function or a class must be importable by its module's name on every worker,
not defined in ``__main__``).

``against``: a shipped starter's name, evaluated in the same run on the same episodes, its rows
in the result, for :func:`compare`. ``verbose``: evaluate.py's progress lines and notes on
stderr.

Bad input (a policy of no accepted kind, an unknown scenario, episodes out of range) is one
clear error: TypeError for the policy's kind, ValueError for the rest.

This module is the layer evaluate.py (freepistonstart.evaluate) is a command over: the episode
loop, the rows, the oracle's row, the Ray workers' functions, and the record.
"""

from __future__ import annotations

import hashlib
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable, Iterable, Sequence

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the FreePistonStart environments)
from lg_env import scenarios as scenario_registry
from lg_env.optimal.replay_starter import ReplayStarter
from lg_env.optimal.scores import (TIE_TOLERANCE, episode_score, iqm_ci95,
                                   paired_difference_ci95, success_ci95)
from lg_env.tools.run_record import package_versions
from freepistonstart.agents.catalogue import (ALL_NAMES, HAND_DESIGNED, LEARNED, DriveSettings,
                                              make_model_starter, make_starter)
from freepistonstart.agents.episode import play_episode
from freepistonstart.oracle.references import References, remember_solved
from freepistonstart.workers import STARTER_WARM_UPS
from freepistonstart.policy_adapters import (ANY_OBSERVATION, PolicyPayload, as_starter,
                                             load_reference, payload_of)

# name -> (Gymnasium id, what it tests), from lg_env/scenarios.py (which also fixes the seeds).
SCENARIOS: dict[str, tuple[str, str]] = {
    name: (sc.env_id, sc.description) for name, sc in scenario_registry.SCENARIOS.items()}
DEFAULT_EPISODES = 100
MAX_EPISODES = 100_000
FAILURES = ("over_compression", "head_strike", "overcurrent_trip", "timeout")
REFERENCE = "optimal"
WORKER_MODULE = "freepistonstart.benchmark"   # each Ray worker imports this module by name


def episode_seeds(base_seed: int, scenario: str, n: int) -> list[int]:
    """Seed of episode k of a scenario: independent of the agent and of the other scenarios
    (the scenario's own seed index, lg_env.scenarios.episode_seeds)."""
    return scenario_registry.episode_seeds(base_seed, scenario, n)


# --- one episode ---------------------------------------------------------------------------------
@dataclass
class Episode:
    seed: int
    outcome: str                 # "success" or a failure reason
    time_s: float                # simulated time at the end
    strokes: int                 # turning points so far
    bus_energy_j: float
    peak_current_a: float
    rms_current_a: float
    peak_pressure_bar: float
    max_turning_point_mm: float  # largest |turning point|: how close a failed start came
    peak_speed_m_s: float        # largest |v| at the control steps (sets the back-EMF)


def run_episode(env: gym.Env, agent, seed: int, trace: list | None = None) -> Episode:
    peaks = {"i": 0.0, "p": 0.0, "tp": 0.0, "v": 0.0}

    def watch(info: dict[str, Any]) -> None:
        peaks["i"] = max(peaks["i"], info["peak_current_a"])
        peaks["tp"] = max(peaks["tp"], abs(info["last_turning_point_mm"]))
        peaks["v"] = max(peaks["v"], abs(info["velocity_m_s"]))
        peaks["p"] = max(peaks["p"], info["peak_pressure_bar"])
        if trace is not None:
            trace.append((info["sim_time_s"], info["position_mm"], info["current_a"],
                          *info["pressure_bar"]))

    info = play_episode(env, agent, seed, watch)
    peak_i, peak_p, max_tp, peak_v = peaks["i"], peaks["p"], peaks["tp"], peaks["v"]
    t, rms = info["sim_time_s"], info["rms_current_a"]
    outcome = "success" if info["is_success"] else (info["failure"] or "timeout")
    return Episode(seed, outcome, t, info["turning_points"], info["bus_energy_j"], peak_i, rms,
                   peak_p, max_tp, peak_v)


def summarise(agent: str, scenario: str, episodes: list[Episode],
              t_opt: dict[int, float | None] | None = None, privileged: bool = False,
              seed: int = 0) -> dict:
    """The row of one agent and scenario; with ``t_opt`` (seed -> the oracle's time to start,
    None where it found none) also the normalised scores (lg_env.optimal.scores)."""
    ok = [e for e in episodes if e.outcome == "success"]
    times = np.array([e.time_s for e in ok])
    scores = ([episode_score(t_opt.get(e.seed), e.outcome == "success", e.time_s)
               for e in episodes] if t_opt is not None else [None] * len(episodes))
    defined = [x for x in scores if x is not None]
    score_iqm, score_ci = iqm_ci95(defined, seed) if defined else (None, None)
    # an agent faster than the oracle, or starting where it found no start: a search bug
    beaten = sum(1 for e, x in zip(episodes, scores) if e.outcome == "success" and
                 (x is None and t_opt is not None or x is not None and x > 1.0 + TIE_TOLERANCE))

    def median(values):
        return float(np.median(values)) if len(values) else None

    return {
        "agent": agent, "scenario": scenario, "env_id": SCENARIOS[scenario][0],
        "episodes": len(episodes), "successes": len(ok), "success_rate": len(ok) / len(episodes),
        "time_to_start_s_median": median(times),
        "time_to_start_s_iqr": ([float(np.percentile(times, 25)), float(np.percentile(times, 75))]
                                if len(ok) else None),
        "strokes_to_start_median": median([e.strokes for e in ok]),
        "bus_energy_j_median": median([e.bus_energy_j for e in ok]),
        "peak_current_a": max(e.peak_current_a for e in episodes),
        "rms_current_a_median": median([e.rms_current_a for e in episodes]),
        "peak_pressure_bar": max(e.peak_pressure_bar for e in episodes),
        "max_turning_point_mm_median": median([e.max_turning_point_mm for e in episodes]),
        "peak_speed_m_s": max(e.peak_speed_m_s for e in episodes),
        "failures": {f: sum(e.outcome == f for e in episodes) for f in FAILURES},
        "success_ci95": success_ci95(len(ok), len(episodes)),
        "score_iqm": score_iqm, "score_ci95": score_ci,
        "scored_episodes": len(defined), "oracle_beaten": beaten if t_opt is not None else None,
        "privileged": privileged,
        "per_episode": [asdict(e) | {"score": x} for e, x in zip(episodes, scores)],
    }


def optimal_row(env: gym.Env, scenario: str, seeds: list[int], refs: dict[int, dict],
                t_opt: dict[int, float | None], base_seed: int) -> dict:
    """The privileged ``optimal`` row: each episode's oracle actions replayed in the env; an
    episode without an oracle start reports the oracle's largest turning point and peak
    pressure (lg_env.optimal)."""
    starter = ReplayStarter()
    episodes = []
    limit = env.unwrapped.time_limit_s
    for seed in seeds:
        ref = refs[seed]
        if ref["actions"] is None:
            episodes.append(Episode(seed, "timeout", limit, 0, 0.0, 0.0, 0.0,
                                    ref["peak_pressure_bar"], ref["max_turning_point_mm"], 0.0))
            continue
        starter.load(ref["actions"])
        episodes.append(run_episode(env, starter, seed))
    return summarise(REFERENCE, scenario, episodes, t_opt, privileged=True, seed=base_seed)


# --- the table -----------------------------------------------------------------------------------
def fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def markdown_table(rows: list[dict]) -> str:
    head = ("| agent | scenario | success [95 % CI] | score IQM [95 % CI] | t start median [IQR] (s) "
            "| strokes | E bus (J) | peak I (A) | RMS I (A) | peak p (bar) | failures |")
    lines = [head, "|" + "---|" * head.count(" | ") + "---|"]
    for r in rows:
        iqr = r["time_to_start_s_iqr"]
        t = ("-" if iqr is None else
             f"{r['time_to_start_s_median']:.3f} [{iqr[0]:.3f}, {iqr[1]:.3f}]")
        fails = ", ".join(f"{k} {v}" for k, v in r["failures"].items() if v) or "-"
        lo, hi = r["success_ci95"]
        score = ("-" if r["score_iqm"] is None else
                 f"{r['score_iqm']:.3f} [{r['score_ci95'][0]:.3f}, {r['score_ci95'][1]:.3f}]")
        name = r["agent"] + (" (privileged)" if r.get("privileged") else "")
        lines.append(
            f"| {name} | {r['scenario']} | {r['successes']}/{r['episodes']} "
            f"[{100 * lo:.0f}, {100 * hi:.0f}] % | {score} | {t} "
            f"| {fmt(r['strokes_to_start_median'], '.0f')} | {fmt(r['bus_energy_j_median'], '.0f')} "
            f"| {r['peak_current_a']:.1f} | {fmt(r['rms_current_a_median'], '.1f')} "
            f"| {r['peak_pressure_bar']:.1f} | {fails} |")
    return "\n".join(lines)


# --- what a scenario tells a starter, and which starters take its observation ------------------
def drive_settings(u) -> DriveSettings:
    """What a hand-designed starter is told of a scenario's drive and sensors (its env's
    ``unwrapped``): commutation, control period, TDC window, observation and its delay."""
    return DriveSettings(u.commutation, u.control_period_s, u.tdc_window_mm, u.observation,
                         u.sensing["measurement_delay_periods"])


def runs_on(agent, observation: str) -> bool:
    """Whether a learned starter can act on a scenario's observation: a policy on the full
    observation needs it; one on the position alone (PositionOnly) takes obs[0] of any."""
    needs = getattr(agent, "observation", None) or {6: "full", 3: "rig", 1: "encoder"}.get(
        getattr(agent, "observation_size", 6), "full")
    return needs == "encoder" or needs == observation


def policy_runs_on(needs: str, observation: str) -> bool:
    """Whether a user's policy takes a scenario's observation: the same one, or any."""
    return needs == ANY_OBSERVATION or needs == observation


def scenario_record(sc: str, env: gym.Env) -> dict:
    """What a scenario's episodes ran on: its own id, kwargs, nominal plant, randomisation and
    sensing (not the nominal task's)."""
    u, spec = env.unwrapped, scenario_registry.get(sc)
    return {"env_id": spec.env_id, "description": spec.description,
            "seed_index": spec.seed_index, "held_out": spec.held_out,
            "env_kwargs": gym.spec(spec.env_id).kwargs, "plant": u.base_config.to_dict(),
            "randomization": dict(u.randomize) or None, "sensing": dict(u.sensing),
            "drive": u.drive, "commutation": u.commutation,
            "control_period_s": u.control_period_s}


# --- Ray workers (lg_env.tools.distributed) ----------------------------------------------
_WORKER_CELLS: dict[tuple, tuple] = {}   # (env_id, agent, model, mtime) -> (env, starter)


def _single_thread_torch() -> None:
    import torch
    torch.set_num_threads(1)   # a small MLP per step: threads only add overhead


def _cell_episodes(env: gym.Env, starter, trace_seed: int | None,
                   seeds: list[int]) -> list[tuple[dict, list | None]]:
    out = []
    for seed in seeds:
        trace = [] if seed == trace_seed else None
        out.append((asdict(run_episode(env, starter, seed, trace)), trace))
    return out


def run_episodes_chunk(env_id: str, agent: str | None, model: str | None, trace_seed: int | None,
                       seeds: list[int]) -> list[tuple[dict, list | None]]:
    """In a Ray worker: what the serial loop gives for these seeds of one shipped starter (or
    ``--model`` file) and scenario (the same env and starter reused across episodes), as
    (episode fields, trace of the trace_seed episode or None)."""
    key = (env_id, agent, model, None if model is None else Path(model).stat().st_mtime_ns)
    if key not in _WORKER_CELLS:         # (a policy file rewritten in place is loaded again)
        env = gym.make(env_id)
        u = env.unwrapped
        if model is not None or agent in LEARNED:
            _single_thread_torch()
            # (the plant and drive bind a policy that takes energy shaping's predictions)
            starter = (make_model_starter(model, u.base_config, drive_settings(u))
                       if model is not None else
                       make_starter(agent, u.base_config, drive_settings(u)))
        else:
            starter = make_starter(agent, u.base_config, drive_settings(u))
        _WORKER_CELLS[key] = (env, starter)
    env, starter = _WORKER_CELLS[key]
    return _cell_episodes(env, starter, trace_seed, seeds)


def run_policy_chunk(env_id: str, payload: PolicyPayload, trace_seed: int | None,
                     seeds: list[int]) -> list[tuple[dict, list | None]]:
    """In a Ray worker: run_episodes_chunk for a user's policy, rebuilt from its payload once
    per worker and scenario."""
    key = (env_id, "policy", payload.key())
    if key not in _WORKER_CELLS:
        env = gym.make(env_id)
        u = env.unwrapped
        starter = payload.starter()
        if "torch" in sys.modules:       # (a callable of numpy alone need not import it)
            _single_thread_torch()
        if hasattr(starter, "for_plant"):
            starter = starter.for_plant(u.base_config, drive_settings(u))
        _WORKER_CELLS[key] = (env, starter)
    env, starter = _WORKER_CELLS[key]
    return _cell_episodes(env, starter, trace_seed, seeds)


_WORKER_REFERENCES: list[References] = []   # one per worker


def solve_references_chunk(scenario: str, env_id: str, oracle_env_kwargs: dict | None,
                           seeds: list[int]) -> list[dict | None]:
    """In a Ray worker: per seed, the oracle entry solved here where the shipped one does not
    match the code or episode, None where it does (the driver checks and uses that)."""
    if not _WORKER_REFERENCES:
        _WORKER_REFERENCES.append(References(note=lambda message: None))
    references, out = _WORKER_REFERENCES[0], []
    for seed in seeds:
        before = references.recomputed
        entry = references.get(scenario, env_id, seed, oracle_env_kwargs)
        out.append(entry if references.recomputed > before else None)
    return out


# --- contenders: what makes a row --------------------------------------------------------------
@dataclass
class Contender:
    """One starter of an evaluation: its row name, its line in the record's ``agents``, how the
    serial loop gets its starter for a scenario, whether it takes a scenario's observation, and
    the worker function (of this module) with its arguments that rebuilds it on a Ray worker."""

    name: str
    description: str
    starter_for: Callable[[Any, DriveSettings, bool], Any]   # (unwrapped env, drive, on workers)
    takes: Callable[[str], bool]                             # scenario observation -> runs?
    job: Callable[[], tuple[str, tuple]]                     # (function, arguments) for workers
    skip_note: Callable[[str, str], str]                     # (scenario, observation) -> note


def shipped_contender(name: str) -> Contender:
    """A hand-designed starter of the catalogue: built for each scenario's nominal plant and
    drive (on workers: there, and only named here)."""
    def starter_for(u, drive, on_workers):
        return SimpleNamespace(name=name) if on_workers else make_starter(name, u.base_config,
                                                                          drive)
    return Contender(name, HAND_DESIGNED[name][0], starter_for, lambda observation: True,
                     lambda: ("run_episodes_chunk", (name, None)), lambda sc, obs: "")


def learned_contender(agent, catalogue_name: str | None = None) -> Contender:
    """A loaded learned starter: a catalogue one (``catalogue_name``) or a ``--model`` file."""
    def starter_for(u, drive, on_workers):
        # a policy on energy shaping's stroke predictions gets its observer here
        return agent.for_plant(u.base_config, drive) if hasattr(agent, "for_plant") else agent
    model = None if catalogue_name is not None else str(agent.path)
    return Contender(agent.name, f"PPO policy {agent.path}", starter_for,
                     lambda observation: runs_on(agent, observation),
                     lambda: ("run_episodes_chunk", (catalogue_name, model)),
                     lambda sc, obs: (f"note: {agent.name} acts on the full observation; "
                                      f"scenario {sc} observes {obs!r}: skipped"))


def policy_contender(policy: Any, name: str | None = None, observation: str | None = None,
                     reference: str | None = None) -> Contender:
    """A user's policy of any accepted kind (freepistonstart.policy_adapters); ``reference``:
    the ``module:attribute`` it was loaded from, which workers import again."""
    adapted = as_starter(policy, name, observation)
    needs = adapted.observation

    def starter_for(u, drive, on_workers):
        return adapted.for_plant(u.base_config, drive) if hasattr(adapted, "for_plant") \
            else adapted
    payloads: list[PolicyPayload] = []     # made once, for the first scenario's job

    def job() -> tuple[str, tuple]:
        if not payloads:
            payloads.append(payload_of(policy, adapted, reference))
        return "run_policy_chunk", (payloads[0],)
    kind = type(adapted).__name__.removesuffix("Starter").lower()
    what = f"your policy ({reference or kind}, on the {needs} observation)"
    return Contender(adapted.name, what, starter_for,
                     lambda obs: policy_runs_on(needs, obs), job,
                     lambda sc, obs: (f"note: {adapted.name} acts on the {needs} observation; "
                                      f"scenario {sc} observes {obs!r}: skipped"))


# --- one run over scenarios and contenders -----------------------------------------------------
def _quiet(message: str) -> None:
    pass


def _to_stderr(message: str) -> None:
    print(message, file=sys.stderr)


class SuiteRun:
    """Every scenario's oracle row and every contender's row, scenario by scenario, serially or
    with the episodes on Ray workers (:meth:`start_workers`). What is finished stays on the
    object (``rows``, ...), so that a caller interrupted in :meth:`run` keeps it.

    ``say``: progress lines and notes; ``after_scenario(scenario, run)``: called once a scenario's
    rows are made (evaluate.py draws the nominal plots there, while workers run the rest);
    ``keep_traces``: each contender's nominal episode 0 as an array in ``traces``."""

    def __init__(self, contenders: Sequence[Contender], scenarios: Sequence[str], episodes: int,
                 seed: int, say: Callable[[str], None] = _quiet,
                 after_scenario: Callable[[str, "SuiteRun"], None] | None = None,
                 keep_traces: bool = False) -> None:
        names = [c.name for c in contenders]
        if len(set(names)) < len(names) or REFERENCE in names:
            raise ValueError(f"every row needs its own name, and none may be {REFERENCE!r}; "
                             f"got {', '.join(names)}")
        self.contenders, self.scenarios = list(contenders), list(scenarios)
        self.episodes, self.seed, self.say = episodes, seed, say
        self.after_scenario, self.keep_traces = after_scenario, keep_traces
        self.seeds = {sc: episode_seeds(seed, sc, episodes) for sc in self.scenarios}
        self.rows: list[dict] = []
        self.traces: dict[str, np.ndarray] = {}
        self.policies: dict[str, dict] = {}
        self.scenario_info: dict[str, dict] = {}
        self.skipped: dict[str, list[str]] = {}
        self.window = (34.0, 35.5)
        self.references = References(note=say)
        self.on_workers = None

    def start_workers(self, workers: int | None, address: str | None,
                      fallback: bool = False) -> str | None:
        """Every scenario's oracle references and every contender's episodes, in chunks from
        one queue, run by ``workers`` workers (lg_env.tools.distributed.ScriptChunks); returns a
        note or None. In an embedded local cluster this process is one of the workers (from the
        start, while Ray starts) and Ray runs the others; on a cluster (``address``) Ray runs
        them all. ``fallback``: if Ray does not start, this process runs everything (with a
        note) instead of failing."""
        from lg_env.tools import distributed

        jobs = {}    # in the order run() takes them up: each scenario's oracle, then its cells
        for sc in self.scenarios:
            spec = scenario_registry.get(sc)
            jobs[("references", sc)] = distributed.Job(
                "solve_references_chunk", (sc, spec.env_id, spec.oracle_env_kwargs),
                self.seeds[sc], chunk=2)
            observation = gym.make(spec.env_id).unwrapped.observation
            trace_seed = self.seeds[sc][0] if sc == "nominal" and self.keep_traces else None
            for c in self.contenders:
                if c.takes(observation):
                    function, arguments = c.job()
                    jobs[("episodes", sc, c.name)] = distributed.Job(
                        function, (spec.env_id, *arguments, trace_seed), self.seeds[sc])
        if not distributed.will_embed(address):
            cluster, _ = distributed.start(address, workers, warm_ups=STARTER_WARM_UPS)
            chunks = distributed.ScriptChunks(WORKER_MODULE, jobs, cluster.workers)
            chunks.attach(cluster.workers)
            self.on_workers = chunks
            return None
        chunks = distributed.ScriptChunks(WORKER_MODULE, jobs, workers, local=True)
        self.on_workers = chunks
        try:
            cluster, _ = distributed.start(None, workers - 1, warm_ups=STARTER_WARM_UPS)
        except distributed.RayUnavailable as err:
            if not fallback:
                raise
            return f"note: running in this process alone, Ray did not start ({err})"
        chunks.attach(cluster.workers)
        return None

    def _adopt_worker_references(self, scenario: str) -> None:
        """The oracle entries the workers solved for a scenario, for references.get to use."""
        spec, seeds = scenario_registry.get(scenario), self.seeds[scenario]
        solved = [(seed, entry) for seed, entry in
                  zip(seeds, self.on_workers.results(("references", scenario)))
                  if entry is not None]
        for seed, entry in solved:
            remember_solved(spec.env_id, spec.oracle_env_kwargs, seed, entry)
        if solved:
            self.say(f"note: {len(solved)} oracle solutions of scenario {scenario} solved on "
                     "the workers (the shipped ones do not match this code / episode)")
        self.references.recomputed += len(solved)

    def run(self) -> None:
        on_workers = self.on_workers is not None
        for sc in self.scenarios:
            spec = scenario_registry.get(sc)
            env = gym.make(spec.env_id)
            u = env.unwrapped
            drive = drive_settings(u)
            self.window = drive.window_mm
            # Hand-designed starters get the scenario's nominal data (before randomisation) and
            # what the engineer knows of its sensors (the observation and its delay). On workers
            # they are built there: here only their names are needed (energy shaping's force
            # map would cost this process a second of the workers' two cores).
            starters = []
            for c in self.contenders:
                if c.takes(u.observation):
                    starters.append(c.starter_for(u, drive, on_workers))
                else:
                    self.skipped.setdefault(c.name, []).append(sc)
                    self.say(c.skip_note(sc, u.observation))
            self.scenario_info[sc] = scenario_record(sc, env)
            if on_workers:
                self._adopt_worker_references(sc)
            refs = {seed: self.references.get(sc, spec.env_id, seed, spec.oracle_env_kwargs)
                    for seed in self.seeds[sc]}
            t_opt = {seed: ref["t_opt_s"] for seed, ref in refs.items()}
            self.rows.append(optimal_row(env, sc, self.seeds[sc], refs, t_opt, self.seed))
            for agent in starters:
                if hasattr(agent, "path"):   # a learned starter: record which file it was
                    self.policies[agent.name] = {
                        "path": str(agent.path),
                        "sha256": hashlib.sha256(agent.path.read_bytes()).hexdigest()}
                t0 = time.perf_counter()
                cell = (self.on_workers.results(("episodes", sc, agent.name)) if on_workers
                        else None)
                episodes = []
                for k, seed in enumerate(self.seeds[sc]):
                    trace = [] if (self.keep_traces and sc == "nominal" and k == 0) else None
                    if cell is None:
                        episodes.append(run_episode(env, agent, seed, trace))
                    else:
                        fields, trace = cell[k]
                        episodes.append(Episode(**fields))
                    if trace is not None and self.keep_traces:
                        self.traces[agent.name] = np.array(trace)
                self.rows.append(summarise(agent.name, sc, episodes, t_opt, seed=self.seed))
                self.say(f"  {agent.name:22s} {sc:12s} {self.rows[-1]['successes']:4d}/"
                         f"{len(episodes)} started  ({time.perf_counter() - t0:.1f} s)")
            env.close()
            if self.after_scenario is not None:
                self.after_scenario(sc, self)

    def oracle_record(self) -> dict:
        return {"what": "privileged reference: the oracle's start of each episode, "
                        "found knowing its true plant and start state "
                        "(lg_env.optimal); score = T_opt / T_agent, 0 if failed",
                "solutions_file": str(self.references.path.name),
                "recomputed_episodes": self.references.recomputed,
                "code": self.references.data.get("code")}

    def result(self, command: list[str], agents: dict[str, str] | None = None) -> "Result":
        """What is finished so far; ``agents``: the record's name -> description (default: the
        contenders')."""
        described = {REFERENCE: "privileged reference: the oracle (lg_env.optimal)"} | (
            agents if agents is not None else {c.name: c.description for c in self.contenders})
        return Result(rows=list(self.rows), seed=self.seed, episodes=self.episodes,
                      seeds=dict(self.seeds), scenarios=dict(self.scenario_info),
                      agents=described, policies=dict(self.policies),
                      oracle=self.oracle_record(), command=list(command),
                      skipped={k: list(v) for k, v in self.skipped.items()})


# --- the result ----------------------------------------------------------------------------------
@dataclass
class Result:
    """Rows of one evaluation, as evaluate.py makes them: per scenario the privileged
    ``optimal`` row, then each starter's (the keys of evaluate.py --json's ``results``)."""

    rows: list[dict]
    seed: int
    episodes: int
    seeds: dict[str, list[int]]
    scenarios: dict[str, dict]
    agents: dict[str, str]                 # row name -> what it is
    policies: dict[str, dict]              # learned starters' files and their sha256
    oracle: dict                           # the record's "optimal" block
    command: list[str]
    skipped: dict[str, list[str]] = field(default_factory=dict)   # name -> scenarios not run
    policy: str | None = None              # the row name of the policy evaluated, if one

    def row(self, scenario: str, agent: str | None = None) -> dict:
        """The row of ``agent`` (default: the policy evaluated) on a scenario."""
        agent = agent or self.policy
        for r in self.rows:
            if r["scenario"] == scenario and r["agent"] == agent:
                return r
        have = sorted({f"{r['agent']} on {r['scenario']}" for r in self.rows})
        raise KeyError(f"no row of {agent!r} on {scenario!r}; rows: {', '.join(have)}")

    def table(self) -> str:
        return markdown_table(self.rows)

    def record(self, partial: dict | None = None) -> dict:
        """The record ``evaluate.py --json`` writes (lg_env.tools.leaderboard --add reads it)."""
        out = {"command": self.command, "seed": self.seed, "episodes": self.episodes,
               "seeds": self.seeds, "scenarios": self.scenarios, "agents": self.agents,
               "policies": self.policies, "optimal": self.oracle,
               "versions": package_versions(), "results": self.rows}
        if partial is not None:
            out["partial"] = partial
        return out

    def compare(self, against: str, workers: int = 1,
                address: str | None = None) -> list["PairedDifference"]:
        return compare(self, against, workers=workers, address=address)


# --- paired comparison -----------------------------------------------------------------------
SAME_S = 1e-9     # times are sums of float control periods: equal to within a few ulps


def sooner_same_later(episodes: list[dict], reference: list[dict]) -> tuple[int, int, int]:
    """On how many paired episodes a row started sooner than the reference, at the same control
    step, or later (a failure is later than a start; two failures are the same)."""
    counts = [0, 0, 0]
    for e, r in zip(episodes, reference):
        ok, ref_ok = e["outcome"] == "success", r["outcome"] == "success"
        if ok and ref_ok:
            k = (0 if e["time_s"] < r["time_s"] - SAME_S else
                 2 if e["time_s"] > r["time_s"] + SAME_S else 1)
        else:
            k = 1 if ok == ref_ok else (0 if ok else 2)
        counts[k] += 1
    return counts[0], counts[1], counts[2]


@dataclass(frozen=True)
class PairedDifference:
    """A row's score against a reference row's on the same episodes: the differences of the
    interquartile mean and of the mean with paired 95 % bootstrap intervals
    (lg_env.optimal.scores.paired_difference_ci95: episodes resampled with their pairs, the same
    resamples and seed as the rows' own intervals), over the episodes with an oracle start
    (``scored_episodes``), and the sooner / same / later counts over all of them."""

    agent: str
    against: str
    scenario: str
    episodes: int
    scored_episodes: int
    iqm_difference: float
    iqm_ci95: tuple[float, float]
    mean_difference: float
    mean_ci95: tuple[float, float]
    sooner: int
    same: int
    later: int


def paired_difference(row: dict, reference: dict, seed: int) -> PairedDifference:
    """One row against a reference row of the same scenario and episodes."""
    eps, ref = row["per_episode"], reference["per_episode"]
    if row["scenario"] != reference["scenario"] or [e["seed"] for e in eps] != [
            r["seed"] for r in ref]:
        raise ValueError(f"{row['agent']!r} and {reference['agent']!r} did not run the same "
                         f"episodes of {row['scenario']!r}")
    pairs = [(e["score"], r["score"]) for e, r in zip(eps, ref) if e["score"] is not None]
    if not pairs:
        raise ValueError(f"no episode of {row['scenario']!r} has an oracle start: nothing to "
                         "compare")
    a, b = [p[0] for p in pairs], [p[1] for p in pairs]
    d_iqm, ci_iqm = paired_difference_ci95(a, b, "iqm", seed)
    d_mean, ci_mean = paired_difference_ci95(a, b, "mean", seed)
    return PairedDifference(row["agent"], reference["agent"], row["scenario"], len(eps),
                            len(pairs), d_iqm, (ci_iqm[0], ci_iqm[1]), d_mean,
                            (ci_mean[0], ci_mean[1]), *sooner_same_later(eps, ref))


def compare(result: Result, against: str, workers: int = 1,
            address: str | None = None) -> list[PairedDifference]:
    """Every starter row of ``result`` (not the oracle's, not ``against``'s) against the shipped
    starter ``against`` on the same episodes, one PairedDifference per row and scenario. The
    reference's rows are taken from the result where it has them (``evaluate(...,
    against=...)``), else evaluated now on the result's scenarios, episodes and seed."""
    if against not in ALL_NAMES:
        raise ValueError(f"against must be a shipped starter; valid: {', '.join(ALL_NAMES)}; "
                         f"got {against!r}")
    scenarios = list(dict.fromkeys(r["scenario"] for r in result.rows))
    have = {r["scenario"] for r in result.rows if r["agent"] == against}
    missing = [sc for sc in scenarios if sc not in have]
    reference_rows = [r for r in result.rows if r["agent"] == against]
    if missing:
        extra = evaluate(against, scenarios=missing, episodes=result.episodes, seed=result.seed,
                         workers=workers, address=address)
        reference_rows += [r for r in extra.rows if r["agent"] == against]
    by_scenario = {r["scenario"]: r for r in reference_rows}
    out = []
    for row in result.rows:
        if row["agent"] in (REFERENCE, against) or row["scenario"] not in by_scenario:
            continue
        out.append(paired_difference(row, by_scenario[row["scenario"]], result.seed))
    return out


def comparison_table(differences: Iterable[PairedDifference]) -> str:
    """The paired differences as a markdown table."""
    lines = ["| starter | against | scenario | IQM difference [95 % CI] | mean difference "
             "[95 % CI] | sooner / same / later |", "|---|---|---|---|---|---|"]
    for d in differences:
        lines.append(f"| {d.agent} | {d.against} | {d.scenario} | {d.iqm_difference:+.4f} "
                     f"[{d.iqm_ci95[0]:+.4f}, {d.iqm_ci95[1]:+.4f}] | {d.mean_difference:+.4f} "
                     f"[{d.mean_ci95[0]:+.4f}, {d.mean_ci95[1]:+.4f}] | {d.sooner} / {d.same} "
                     f"/ {d.later} |")
    return "\n".join(lines)


# --- the public entry point --------------------------------------------------------------------
def check_scenarios(scenarios: Iterable[str] | None) -> list[str]:
    names = list(SCENARIOS) if scenarios is None else list(scenarios)
    if isinstance(scenarios, str):
        names = [scenarios]
    for name in names:
        if name not in SCENARIOS:
            raise ValueError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}")
    if not names:
        raise ValueError("scenarios must name at least one scenario")
    return names


def check_counts(episodes: int, seed: int, workers: int | None) -> None:
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not (
            1 <= episodes <= MAX_EPISODES):
        raise ValueError(f"episodes must be an integer in [1, {MAX_EPISODES}], got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"workers must be an integer >= 1 (or None with address), got "
                         f"{workers!r}")


def contender_of(policy: Any, name: str | None = None,
                 observation: str | None = None) -> Contender:
    """The contender of anything :func:`evaluate` accepts as its policy."""
    if isinstance(policy, str):
        if policy in HAND_DESIGNED:
            if name is not None or observation is not None:
                raise ValueError(f"{policy!r} is a shipped starter: it keeps its name and "
                                 "takes every observation (no name= or observation=)")
            return shipped_contender(policy)
        if policy in LEARNED:
            if name is not None or observation is not None:
                raise ValueError(f"{policy!r} is a shipped starter: it keeps its name and "
                                 "its observation (no name= or observation=)")
            return learned_contender(make_starter(policy, None, None), policy)
        if ":" not in policy:
            raise ValueError(f"policy {policy!r} is neither a shipped starter ("
                             f"{', '.join(ALL_NAMES)}) nor a module:attribute reference")
        return policy_contender(load_reference(policy), name, observation, reference=policy)
    return policy_contender(policy, name, observation)


def evaluate(policy: Any, scenarios: Sequence[str] | None = None,
             episodes: int = DEFAULT_EPISODES, seed: int = 0, workers: int | None = 1,
             address: str | None = None, name: str | None = None,
             observation: str | None = None, against: str | None = None,
             verbose: bool = False) -> Result:
    """Rows of ``policy`` on ``scenarios`` (module docstring), scored against the oracle on the
    episodes evaluate.py runs for the same ``seed`` and ``episodes``."""
    names = check_scenarios(scenarios)
    check_counts(episodes, seed, workers)
    if workers is None and not address:
        raise ValueError("workers=None (every CPU of the cluster) needs an address")
    if against is not None and against not in ALL_NAMES:
        raise ValueError(f"against must be a shipped starter; valid: {', '.join(ALL_NAMES)}; "
                         f"got {against!r}")
    contender = contender_of(policy, name, observation)
    contenders = [contender]
    if against is not None and against != contender.name:
        contenders.append(contender_of(against))
    say = _to_stderr if verbose else _quiet
    run = SuiteRun(contenders, names, episodes, seed, say=say)
    threads = _torch_threads()     # (a policy that uses torch has imported it by now)
    try:
        if (workers or 1) > 1 or address:
            note = run.start_workers(workers, address)
            if note:
                say(note)
        run.run()
    finally:
        _restore_torch_threads(threads)
    command = ["freepistonstart.benchmark.evaluate", f"policy={contender.name}",
               f"scenarios={','.join(names)}", f"episodes={episodes}", f"seed={seed}"]
    result = run.result(command)
    result.policy = contender.name
    return result


def _torch_threads() -> int | None:
    """torch's thread count before an evaluation, which sets it to one (as evaluate.py and the
    workers do: the same arithmetic, and no threads for a small MLP per step), or None."""
    torch = sys.modules.get("torch")
    if torch is None:
        return None
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    return before


def _restore_torch_threads(before: int | None) -> None:
    if before is not None:
        sys.modules["torch"].set_num_threads(before)
