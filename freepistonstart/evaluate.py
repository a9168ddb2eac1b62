"""Compare starters on a fixed scenario suite: ``freepiston-evaluate`` (``python evaluate.py``).

Runs every starter (the paper's bang-bang variants, the energy-shaping starter, the shipped PPO
policy, any ``--model PATH``) over the scenarios below, N episodes each, and prints one markdown
table: success rate, time to start (median and interquartile range), turning points to start,
bus energy to start, peak and RMS phase current, peak compression pressure, failures by reason.

    python evaluate.py                                   # everything, default episodes and seed
    python evaluate.py --agents energy_shaping bang_bang_350n --scenarios nominal --episodes 5
    python evaluate.py --model runs/ppo_seed0/best_model.zip --json out/eval.json --plots out/
    python evaluate.py --workers 1     # serially, without Ray (the same table)
    python evaluate.py --list-agents   # the starters with one line each; --list-scenarios too

In a checkout evaluate.py is a shim of this module (freepistonstart.evaluate); installed, the
same command is ``freepiston-evaluate``.

``--workers`` (default ``auto``) splits the episodes over Ray workers, one per core, when Ray is
installed (the ``parallel`` extra) and the run has at least AUTO_MIN_EPISODES episodes; a
smaller run, or one without Ray, runs serially (Ray's start-up of about 5 s would cost more
than it saves). The table and the JSON rows are the same either way.

Scenarios are defined in lg_env/scenarios.py (environment, kwargs, description, seed index).
Seeds: episode k of scenario s resets with seed SeedSequence([--seed, seed index of s, k]), the
seed index written down with the scenario (not its position), the same for every agent, so agents are compared on the same plants and start positions (paired), and the
same --seed gives the same table. ``--json`` writes the same numbers plus the per-episode rows,
the configuration, the seeds and the package versions. Plots (``--plots``, default out/): the
nominal-plant episode 0 of every agent as in the paper's Fig. 13 (displacement, with current and
both cylinder pressures under it), and the distribution of the time to start.

Definitions (per agent and scenario): time to start, strokes (turning points) and bus energy
are over the successful episodes; peak current and peak pressure are the maxima over all
episodes; RMS current is the median over episodes of each episode's RMS phase current (over
the three phases and the episode; six-step at a steady 34 A gives sqrt(2/3) 34 = 27.8 A).
The JSON also has, per episode and as a median, the largest |turning point| reached
(``max_turning_point_mm``): how close a failed start came to the window; and the peak speed
(``peak_speed_m_s``, at the control steps; maximum over episodes), which sets the back-EMF.
Bad arguments, an unknown agent or a missing / corrupt policy: one line on stderr, exit code 2.

The ``optimal`` row of every scenario (always present, also when --agents names a subset) is a
privileged reference, not a starter: the oracle's start of each episode (lg_env.optimal), found
knowing the episode's true plant and start state, replayed through the environment. Scores:
per episode s = T_opt / T_agent for a start, 0 for a failed episode (the oracle scores 1; a
starter that ties it can score 1 +- a few ulps, as the times are float sums), None
where the oracle found no start; per row the interquartile mean of s with a 95 % bootstrap
interval (``score_iqm``, ``score_ci95``) and the success rate's exact binomial 95 % interval
(``success_ci95``), computed by scipy.stats (lg_env.optimal.scores). ``oracle_beaten`` counts
episodes a starter started faster than the oracle (a miss of the oracle's search: it is a
search, not a proof). The oracle's
solutions for the default seeds are shipped (lg_env/optimal/data/evaluate_default.json, with
what they were computed from); an episode whose entry does not match the present code and
episode, or does not replay, is solved afresh (a few s each).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the FreePistonStart environments)
from lg_env import __version__
from lg_env import scenarios as scenario_registry
from lg_env.atomic_files import NotWritable, check_writable, write_json
from lg_env.interruption import exit_code, raising, signal_name
from lg_env.run_record import package_versions
from freepistonstart.agents.catalogue import (ALL_NAMES, DEFAULT_NAMES, HAND_DESIGNED, LEARNED, DriveSettings,
                              make_model_starter, make_starter)
from freepistonstart.agents.episode import play_episode
from freepistonstart.agents.ppo import PolicyLoadError
from lg_env.optimal.replay_starter import ReplayStarter
from lg_env.optimal.scores import TIE_TOLERANCE, episode_score, iqm_ci95, success_ci95
from lg_env.optimal.search import MissingOptimiser
from lg_env.optimal.solutions import References, remember_solved

# name -> (Gymnasium id, what it tests), from lg_env/scenarios.py (which also fixes the seeds).
SCENARIOS: dict[str, tuple[str, str]] = {
    name: (sc.env_id, sc.description) for name, sc in scenario_registry.SCENARIOS.items()}
DEFAULT_EPISODES = 100
AUTO_MIN_EPISODES = 500      # --workers auto goes parallel from this many episodes in all
FAILURES = ("over_compression", "head_strike", "overcurrent_trip", "timeout")


class UsageError(Exception):
    """Reported as one line on stderr, exit code 2."""


def workers_arg(text: str) -> int | str:
    """``--workers``: "auto" or an integer >= 1."""
    if text == "auto":
        return text
    try:
        value = int(text)
    except ValueError:
        raise UsageError(f"--workers must be an integer >= 1 or 'auto', got {text!r}") from None
    if value < 1:
        raise UsageError(f"--workers must be >= 1, got {value}")
    return value


def resolve_workers(workers: int | str, address: str | None, episodes: int,
                    cores: int | None, ray_installed: bool) -> tuple[int | None, str | None]:
    """``--workers`` as a number (None: every CPU of the ``--address`` cluster) and a note for
    the user, if any. ``auto``: every core when Ray is installed and the run has at least
    AUTO_MIN_EPISODES episodes (Ray's start-up, about 5 s, is more than it saves on fewer);
    serial otherwise."""
    if workers != "auto":
        return int(workers), None
    if address:
        return None, None
    cores = cores or 1
    if cores < 2 or episodes < AUTO_MIN_EPISODES:
        return 1, None
    if not ray_installed:
        return 1, (f"note: running serially on one of {cores} cores; with Ray installed "
                   "(pip install -e \".[parallel]\") evaluate.py uses all of them "
                   "(--workers 1 silences this)")
    return cores, None


class OneLineParser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse prints usage + message; we want one line
        raise UsageError(message)


def catalogue_lines() -> list[str]:
    """``--list-agents``: every starter with its one-line description (agents/catalogue.py)."""
    width = max(map(len, ALL_NAMES))
    lines = [f"{name:{width}s}  {(HAND_DESIGNED.get(name) or LEARNED[name])[0]}"
             + ("" if name in DEFAULT_NAMES else "  [ablation: only when named]")
             for name in ALL_NAMES]
    return lines + [f"{'optimal':{width}s}  privileged reference, always evaluated: the oracle's "
                    "start of each episode (lg_env.optimal), not a starter"]


def scenario_lines() -> list[str]:
    """``--list-scenarios``: every scenario, its environment id and one line (lg_env/scenarios.py)."""
    width = max(map(len, scenario_registry.SCENARIOS))
    id_width = max(len(sc.env_id) for sc in scenario_registry.SCENARIOS.values())
    return [f"{name:{width}s}  {sc.env_id:{id_width}s}  {sc.description}"
            for name, sc in scenario_registry.SCENARIOS.items()]


class PrintLines(argparse.Action):
    """A flag that prints lines and exits, like --version (before the other checks)."""

    def __init__(self, option_strings, dest, lines, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)
        self.lines = lines

    def __call__(self, parser, namespace, values, option_string=None):
        print("\n".join(self.lines()))
        parser.exit()


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = OneLineParser(description=__doc__.split("\n\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    p.add_argument("--list-agents", action=PrintLines, lines=catalogue_lines,
                   help="print every starter with one line on it, and exit")
    p.add_argument("--list-scenarios", action=PrintLines, lines=scenario_lines,
                   help="print every scenario with its environment id and one line, and exit")
    p.add_argument("--agents", nargs="+", metavar="NAME",
                   help=f"starters (default: all but the energy_shaping_* ablations); known: "
                   f"{', '.join(ALL_NAMES)}")
    p.add_argument("--scenarios", nargs="+", metavar="NAME",
                   help=f"subset of scenarios (default: all); known: {', '.join(SCENARIOS)}")
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES,
                   help=f"episodes per agent and scenario (default {DEFAULT_EPISODES})")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--model", action="append", default=[], metavar="PATH",
                   help="also evaluate this PPO policy zip (repeatable; default: none)")
    p.add_argument("--json", type=Path, metavar="FILE",
                   help="write the results as JSON (default: none, the table only)")
    p.add_argument("--plots", type=Path, default=Path("out"), metavar="DIR",
                   help="directory for the PNG plots (default out/)")
    p.add_argument("--no-plots", action="store_true",
                   help="skip the plots (default: off, plots drawn)")
    p.add_argument("--workers", default="auto", metavar="N|auto",
                   help="split the agent x scenario x episode work over N Ray workers; the "
                   "same table (default auto: every core when Ray is installed and the run has "
                   f"at least {AUTO_MIN_EPISODES} episodes, else serial; 1: serial, no Ray; "
                   "with --address: every CPU of the cluster)")
    p.add_argument("--address", metavar="HOST:PORT",
                   help="run the workers on this Ray cluster (default: with --workers, "
                   "$RAY_ADDRESS if set, else an embedded local cluster)")
    args = p.parse_args(argv)
    args.workers = workers_arg(args.workers)
    if not 1 <= args.episodes <= 100_000:
        raise UsageError(f"--episodes must be in [1, 100000], got {args.episodes}")
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    for name in args.scenarios or []:
        if name not in SCENARIOS:
            raise UsageError(f"unknown scenario {name!r}; valid: {', '.join(SCENARIOS)}")
    for name in args.agents or []:
        if name not in ALL_NAMES:
            raise UsageError(f"unknown agent {name!r}; valid: {', '.join(ALL_NAMES)}")
    # Output locations and the plotting library are checked before a run of minutes, not after.
    if not args.no_plots and importlib.util.find_spec("matplotlib") is None:
        raise UsageError("the plots need matplotlib: pip install -e \".[plots]\", or pass "
                         "--no-plots")
    try:
        if not args.no_plots:
            check_writable(args.plots, "--plots", folder=True)
            args.plots.mkdir(parents=True, exist_ok=True)
        if args.json:
            check_writable(args.json, "--json")
            args.json.parent.mkdir(parents=True, exist_ok=True)
    except NotWritable as err:
        raise UsageError(str(err)) from None
    except OSError as err:
        raise UsageError(f"cannot create output location: {err}") from None
    return args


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


# --- output --------------------------------------------------------------------------------------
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


def plot_traces(traces: dict[str, np.ndarray], window_mm, out_dir: Path,
                columns: int = 4) -> list[Path]:
    """Fig. 13 analogue: per agent, displacement over time, current and pressures under it;
    agents in rows of ``columns`` panels so that each stays readable."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(traces)
    cols = min(n, columns)
    blocks = math.ceil(n / cols)
    fig = plt.figure(figsize=(3.6 * cols + 0.6, 4.4 * blocks + 0.4), layout="constrained")
    outer = fig.add_gridspec(blocks, cols)
    for k, (agent, tr) in enumerate(traces.items()):
        t, x, i, p1, p2 = tr.T
        c = k % cols
        inner = outer[k // cols, c].subgridspec(3, 1, height_ratios=[2, 1, 1], hspace=0.05)
        ax = fig.add_subplot(inner[0])
        ax_i = fig.add_subplot(inner[1], sharex=ax)
        ax_p = fig.add_subplot(inner[2], sharex=ax)
        ax.plot(t, x, lw=0.8)
        for sign in (1, -1):
            ax.axhspan(sign * window_mm[0], sign * window_mm[1], color="tab:green", alpha=0.3,
                       lw=0)
        ax.set_title(agent, fontsize=9)
        ax_i.plot(t, i, lw=0.8, color="tab:orange")
        ax_p.plot(t, p1, lw=0.8, label="p1 (+x)")
        ax_p.plot(t, p2, lw=0.8, label="p2 (-x)")
        ax_p.set_xlabel("time (s)")
        for a in (ax, ax_i):
            a.tick_params(labelbottom=False)
        if c == 0:
            ax.set_ylabel("displacement (mm)")
            ax_i.set_ylabel("current (A)")
            ax_p.set_ylabel("pressure (bar)")
        if k == 0:
            ax_p.legend(fontsize=7)
    fig.suptitle("Nominal plant, episode 0 (green: TDC windows)", fontsize=10)
    path = out_dir / "nominal_traces.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def plot_time_to_start(rows: list[dict], out_dir: Path) -> Path:
    """Box plot of the time to start per agent (successful episodes), one panel per scenario."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import ScalarFormatter

    agents = list(dict.fromkeys(r["agent"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(1, len(scenarios), figsize=(3.4 * len(scenarios) + 1.5,
                                                         0.4 * len(agents) + 1.6),
                             sharex=True, sharey=True, squeeze=False)
    for j, sc in enumerate(scenarios):
        ax = axes[0, j]
        for k, agent in enumerate(agents):
            r = next((r for r in rows if r["agent"] == agent and r["scenario"] == sc), None)
            if r is None:
                continue
            t = [e["time_s"] for e in r["per_episode"] if e["outcome"] == "success"]
            if t:
                ax.boxplot([t], positions=[k], orientation="horizontal", widths=0.6)
            ax.text(1.02, k, f"{r['successes']}/{r['episodes']}", va="center", fontsize=7,
                    transform=ax.get_yaxis_transform())
        ax.set_xscale("log")
        ax.set_xlim(0.03, 3.0)
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.set_xlabel("time to start (s)")
        ax.set_title(sc, fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    axes[0, 0].set_yticks(range(len(agents)), agents, fontsize=8)
    axes[0, 0].invert_yaxis()
    fig.suptitle("Time to start, successful episodes (right of each panel: successes / episodes)",
                 fontsize=10)
    fig.tight_layout()
    path = out_dir / "time_to_start.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
    return summarise("optimal", scenario, episodes, t_opt, privileged=True, seed=base_seed)


# --- Ray workers (--workers N > 1; lg_env.distributed) ---------------------------------------
_WORKER_CELLS: dict[tuple, tuple] = {}   # (env_id, agent, model, mtime) -> (env, starter)


def drive_settings(u) -> DriveSettings:
    """What a hand-designed starter is told of a scenario's drive and sensors (its env's
    ``unwrapped``): commutation, control period, TDC window, observation and its delay."""
    return DriveSettings(u.commutation, u.control_period_s, u.tdc_window_mm, u.observation,
                         u.sensing["measurement_delay_periods"])


def run_episodes_chunk(env_id: str, agent: str | None, model: str | None, trace_seed: int | None,
                       seeds: list[int]) -> list[tuple[dict, list | None]]:
    """In a Ray worker: what the serial loop of main() gives for these seeds of one agent and
    scenario (the same env and starter reused across episodes), as (episode fields, trace of
    the trace_seed episode or None)."""
    key = (env_id, agent, model, None if model is None else Path(model).stat().st_mtime_ns)
    if key not in _WORKER_CELLS:         # (a policy file rewritten in place is loaded again)
        env = gym.make(env_id)
        u = env.unwrapped
        if model is not None or agent in LEARNED:
            import torch
            torch.set_num_threads(1)
            # (the plant and drive bind a policy that takes energy shaping's predictions)
            starter = (make_model_starter(model, u.base_config, drive_settings(u))
                       if model is not None else
                       make_starter(agent, u.base_config, drive_settings(u)))
        else:
            starter = make_starter(agent, u.base_config, drive_settings(u))
        _WORKER_CELLS[key] = (env, starter)
    env, starter = _WORKER_CELLS[key]
    out = []
    for seed in seeds:
        trace = [] if seed == trace_seed else None
        out.append((asdict(run_episode(env, starter, seed, trace)), trace))
    return out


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


def adopt_worker_references(on_workers, scenario: str, seeds: list[int],
                            references: References) -> None:
    """The oracle entries the workers solved for a scenario, for references.get to use."""
    spec = scenario_registry.get(scenario)
    solved = [(seed, entry) for seed, entry in
              zip(seeds, on_workers.results(("references", scenario))) if entry is not None]
    for seed, entry in solved:
        remember_solved(spec.env_id, spec.oracle_env_kwargs, seed, entry)
    if solved:
        print(f"note: {len(solved)} oracle solutions of scenario {scenario} solved on the "
              "workers (the shipped ones do not match this code / episode)", file=sys.stderr)
    references.recomputed += len(solved)


def episodes_on_workers(args, scenarios: list[str], seeds: dict[str, list[int]],
                        agent_names: list[str], learned: list, fallback: bool = False):
    """Every scenario's oracle references and every starter's episodes, in chunks from one
    queue, run by ``--workers`` workers (lg_env.distributed.ScriptChunks), and a note or None;
    ``.results(("episodes", scenario, agent name))`` waits for one cell: [(episode fields,
    trace or None)]; see adopt_worker_references. In an embedded local cluster this process is
    one of the workers (from the start, while Ray starts) and Ray runs the others; on a cluster
    (``--address``) Ray runs them all. ``fallback``: if Ray does not start, this process runs
    everything (with a note) instead of failing."""
    from lg_env import distributed

    # (row name, catalogue name or None, policy file or None, loaded learned starter or None),
    # as main() builds them: catalogue learned starters first, then the --model files
    hand = [(n, n, None, None) for n in agent_names if n in HAND_DESIGNED]
    catalogue_learned = [n for n in agent_names if n in LEARNED]
    learned_specs = [(a.name, n, None, a) for n, a in zip(catalogue_learned, learned)] + [
        (m.name, None, str(m.path), m) for m in learned[len(catalogue_learned):]]
    jobs = {}    # in the order main() takes them up: each scenario's oracle, then its cells
    for sc in scenarios:
        spec = scenario_registry.get(sc)
        jobs[("references", sc)] = distributed.Job(
            "solve_references_chunk", (sc, spec.env_id, spec.oracle_env_kwargs), seeds[sc],
            chunk=2)
        observation = gym.make(spec.env_id).unwrapped.observation
        trace_seed = seeds[sc][0] if sc == "nominal" else None
        for name, agent, model, starter in hand + learned_specs:
            if starter is None or runs_on(starter, observation):
                jobs[("episodes", sc, name)] = distributed.Job(
                    "run_episodes_chunk", (spec.env_id, agent, model, trace_seed), seeds[sc])
    script = "freepistonstart.evaluate"   # each worker imports this module by name
    if not distributed.will_embed(args.address):
        cluster, _ = distributed.start(args.address, args.workers)
        chunks = distributed.ScriptChunks(script, jobs, cluster.workers)
        chunks.attach(cluster.workers)
        return chunks, None
    chunks = distributed.ScriptChunks(script, jobs, args.workers, local=True)
    try:
        cluster, _ = distributed.start(None, args.workers - 1)
    except distributed.RayUnavailable as err:
        if not fallback:
            raise
        return chunks, f"note: running in this process alone, Ray did not start ({err})"
    chunks.attach(cluster.workers)
    return chunks, None


# --- main ----------------------------------------------------------------------------------------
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


def runs_on(agent, observation: str) -> bool:
    """Whether a learned starter can act on a scenario's observation: a policy on the full
    observation needs it; one on the position alone (PositionOnly) takes obs[0] of any."""
    needs = getattr(agent, "observation", None) or {6: "full", 3: "rig", 1: "encoder"}.get(
        getattr(agent, "observation_size", 6), "full")
    return needs == "encoder" or needs == observation


def build_agent_list(args) -> tuple[list[str], list[str]]:
    """Names to evaluate and notes to print. A missing default PPO policy is skipped unless it
    was asked for by name."""
    names = list(args.agents or DEFAULT_NAMES)
    notes = []
    for name in [n for n in names if n in LEARNED and not LEARNED[n][1].is_file()]:
        policy = LEARNED[name][1]
        if args.agents:
            raise UsageError(f"agent {name!r}: its policy {policy} is missing "
                             "(train one with `python train.py`, or pass --model PATH)")
        names.remove(name)
        notes.append(f"note: skipping agent {name!r}: its policy {policy} is "
                     "missing (not shipped yet; train one with `python train.py`)")
    return names, notes


def load_learned(args, agent_names: list[str]) -> list:
    """The learned starters, each loaded once before any episode: a bad file fails early."""
    learned = ([make_starter(n, None, None) for n in agent_names if n in LEARNED]
               + [make_model_starter(path) for path in args.model])
    names = [a.name for a in learned]
    if len(set(names)) < len(names):
        raise UsageError(f"two --model files get the same name ({', '.join(names)}); "
                         "rename one of them")
    if learned:
        import torch
        torch.set_num_threads(1)   # a 64x64 MLP per step: threads only add overhead
    return learned


def main(argv: list[str] | None = None) -> int:
    wall0 = time.perf_counter()
    try:
        args = parse_args(argv)
        agent_names, notes = build_agent_list(args)
        scenarios = list(args.scenarios or SCENARIOS)
        auto = args.workers == "auto"
        args.workers, note = resolve_workers(
            args.workers, args.address,
            (len(agent_names) + len(args.model) + 1) * len(scenarios) * args.episodes,
            os.cpu_count(), importlib.util.find_spec("ray") is not None)
        notes += [note] if note else []
        learned = load_learned(args, agent_names)
        seeds = {sc: episode_seeds(args.seed, sc, args.episodes) for sc in scenarios}
        on_workers = None
        if (args.workers or 1) > 1 or args.address:
            on_workers, note = episodes_on_workers(args, scenarios, seeds, agent_names, learned,
                                                   fallback=auto)
            notes += [note] if note else []
    except (UsageError, PolicyLoadError, ValueError, RuntimeError) as err:
        print(f"evaluate.py: error: {err}", file=sys.stderr)
        return 2
    for note in notes:
        print(note, file=sys.stderr)

    rows, traces, policies, window, scenario_info = [], {}, {}, (34.0, 35.5), {}
    references = References()
    plots: list[Path] = []
    interrupted = None    # a SIGINT / SIGTERM: the cells finished are kept, marked partial
    try:
        with raising():
            for sc in scenarios:
                spec = scenario_registry.get(sc)
                env = gym.make(spec.env_id)
                u = env.unwrapped
                drive = drive_settings(u)
                window = drive.window_mm
                # Hand-designed starters get the scenario's nominal data (before randomisation) and
                # what the engineer knows of its sensors (the observation and its delay). On workers
                # they are built there: here only their names are needed (energy shaping's force
                # map would cost this process a second of the workers' two cores).
                starters = [make_starter(n, u.base_config, drive) if on_workers is None
                            else SimpleNamespace(name=n) for n in agent_names if n in HAND_DESIGNED]
                for agent in learned:
                    if runs_on(agent, u.observation):
                        # a policy on energy shaping's stroke predictions gets its observer here
                        starters.append(agent.for_plant(u.base_config, drive)
                                        if hasattr(agent, "for_plant") else agent)
                    else:
                        print(f"note: {agent.name} acts on the full observation; scenario {sc} "
                              f"observes {u.observation!r}: skipped", file=sys.stderr)
                scenario_info[sc] = scenario_record(sc, env)
                if on_workers is not None:
                    adopt_worker_references(on_workers, sc, seeds[sc], references)
                refs = {seed: references.get(sc, spec.env_id, seed, spec.oracle_env_kwargs)
                        for seed in seeds[sc]}
                t_opt = {seed: ref["t_opt_s"] for seed, ref in refs.items()}
                rows.append(optimal_row(env, sc, seeds[sc], refs, t_opt, args.seed))
                for agent in starters:
                    if hasattr(agent, "path"):   # a learned starter: record which file it was
                        policies[agent.name] = {"path": str(agent.path), "sha256": hashlib.sha256(
                            agent.path.read_bytes()).hexdigest()}
                    t0 = time.perf_counter()
                    cell = (None if on_workers is None else
                            on_workers.results(("episodes", sc, agent.name)))
                    episodes = []
                    for k, seed in enumerate(seeds[sc]):
                        trace = [] if (sc == "nominal" and k == 0) else None
                        if cell is None:
                            episodes.append(run_episode(env, agent, seed, trace))
                        else:
                            fields, trace = cell[k]
                            episodes.append(Episode(**fields))
                        if trace is not None:
                            traces[agent.name] = np.array(trace)
                    rows.append(summarise(agent.name, sc, episodes, t_opt, seed=args.seed))
                    print(f"  {agent.name:22s} {sc:12s} {rows[-1]['successes']:4d}/{len(episodes)} "
                          f"started  ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
                env.close()
                if sc == "nominal" and traces and not args.no_plots:
                    # drawn now, while workers (if any) run the other scenarios, not after them
                    plots += plot_traces(traces, window, args.plots)
    except (PolicyLoadError, ValueError, MissingOptimiser, RuntimeError) as err:
        print(f"evaluate.py: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        interrupted = err

    if rows:
        print(markdown_table(rows))
        print(f"\n{args.episodes} episodes per cell, --seed {args.seed}. Time to start, strokes "
              "(turning points) and bus energy: over the successful episodes; peak current and "
              "pressure: maximum over all episodes; RMS current: median of the episodes' RMS.")
    if not args.no_plots and interrupted is None:
        plots.append(plot_time_to_start(rows, args.plots))
    if args.json:
        record = {
            "command": ["evaluate.py", *(sys.argv[1:] if argv is None else argv)],
            "seed": args.seed, "episodes": args.episodes,
            "seeds": seeds,
            "scenarios": scenario_info,
            "agents": {"optimal": "privileged reference: the oracle (lg_env.optimal)"}
                      | {n: (HAND_DESIGNED[n][0] if n in HAND_DESIGNED else LEARNED[n][0])
                         for n in agent_names} | {m.name: f"PPO policy {m.path}" for m in learned},
            "policies": policies,
            "optimal": {"what": "privileged reference: the oracle's start of each episode, "
                                "found knowing its true plant and start state "
                                "(lg_env.optimal); score = T_opt / T_agent, 0 if failed",
                        "solutions_file": str(references.path.name),
                        "recomputed_episodes": references.recomputed,
                        "code": references.data.get("code")},
            "versions": package_versions(),
            "results": rows,
        }
        if interrupted is not None:
            record["partial"] = {"interrupted_by": signal_name(interrupted),
                                 "cells_finished": len(rows)}
        write_json(args.json, record)
    if interrupted is not None:
        wrote = f"; written to {args.json}, marked partial" if args.json else ""
        print(f"evaluate.py: interrupted by {signal_name(interrupted)}: {len(rows)} agent x "
              f"scenario cells finished{wrote}", file=sys.stderr)
        return exit_code(interrupted)
    print(f"evaluate.py: {len(rows)} agent x scenario cells, {args.episodes} episodes each, "
          f"wall {time.perf_counter() - wall0:.0f} s"
          + (f"; plots in {args.plots}/" if plots else ""), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
