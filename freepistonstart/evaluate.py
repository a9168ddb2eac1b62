"""Compare starters on a fixed scenario suite: ``freepiston-evaluate`` (``python evaluate.py``).

Runs every starter (the paper's bang-bang variants, the energy-shaping starter, the shipped PPO
policy, any ``--model PATH``) over the scenarios below, N episodes each, and prints one markdown
table: success rate, time to start (median and interquartile range), turning points to start,
bus energy to start, peak and RMS phase current, peak compression pressure, failures by reason.

    python evaluate.py                                   # everything, default episodes and seed
    python evaluate.py --agents energy_shaping bang_bang_350n --scenarios nominal --episodes 5
    python evaluate.py --model runs/ppo_seed0/best_model.zip --json out/eval.json --plots out/
    PYTHONPATH=. python evaluate.py --policy my_agent:policy --agents energy_shaping
    python evaluate.py --workers 1     # serially, without Ray (the same table)
    python evaluate.py --list-agents   # the starters with one line each; --list-scenarios too

In a checkout evaluate.py is a shim of this module (freepistonstart.evaluate); installed, the
same command is ``freepiston-evaluate``.

The work is done by freepistonstart.benchmark, the API behind this command (``evaluate(policy,
...)`` for a policy object in Python, the same rows); this module parses the arguments, prints
the table and writes the files. ``--policy MODULE:ATTRIBUTE`` imports the user's module by name
(running its code) and evaluates the object it names (freepistonstart.policy_adapters: a
callable, a starter-like object, a class instantiated with no arguments, an SB3 model, a torch
module) on the scenarios whose observation it takes; with ``--workers`` every Ray worker imports
the module by the same name, so it must be importable there too (PYTHONPATH or installed).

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
import importlib.util
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

import lg_env  # noqa: F401  (registers the FreePistonStart environments)
from lg_env import __version__
from lg_env import scenarios as scenario_registry
from lg_env.tools.atomic_files import NotWritable, check_writable, write_json
from lg_env.tools.interruption import exit_code, raising, signal_name
from lg_env.optimal.search import MissingOptimiser
from freepistonstart.agents.catalogue import (ALL_NAMES, DEFAULT_NAMES, HAND_DESIGNED, LEARNED,
                                              make_model_starter, make_starter)
from freepistonstart.agents.ppo import PolicyLoadError
from freepistonstart.benchmark import (DEFAULT_EPISODES, SCENARIOS, Contender, SuiteRun,
                                       learned_contender, markdown_table, policy_contender,
                                       shipped_contender)
from freepistonstart.benchmark import episode_seeds  # noqa: F401  (evaluate.episode_seeds)
from freepistonstart.policy_adapters import PolicyReferenceError, load_reference

AUTO_MIN_EPISODES = 500      # --workers auto goes parallel from this many episodes in all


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
    p.add_argument("--policy", action="append", default=[], metavar="MODULE:ATTRIBUTE",
                   help="also evaluate your policy: MODULE is imported by name and its code run "
                   "(it must be importable: on PYTHONPATH or installed, and so on every Ray "
                   "worker); ATTRIBUTE is a callable (obs, info) -> action, an object with "
                   "reset() and act(obs, info), a class (instantiated with no arguments), a "
                   "stable-baselines3 / sb3-contrib model or a torch.nn.Module (repeatable; "
                   "default: none)")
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

# --- output --------------------------------------------------------------------------------------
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


# --- main ----------------------------------------------------------------------------------------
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


def load_policies(args) -> list[Contender]:
    """The ``--policy`` contenders, each imported once before any episode: a bad reference
    fails early, in one line."""
    out = []
    for reference in args.policy:
        try:
            out.append(policy_contender(load_reference(reference), reference=reference))
        except (TypeError, ValueError) as err:
            raise UsageError(f"--policy {reference}: {err}" if not isinstance(
                err, PolicyReferenceError) else str(err).replace("policy ", "--policy ", 1)
                ) from None
    if out and "torch" in sys.modules:
        import torch
        torch.set_num_threads(1)   # as for the learned starters (and on the workers)
    return out


def contenders_of(agent_names: list[str], learned: list, policies: list[Contender]
                  ) -> list[Contender]:
    """The rows' starters in the table's order: the hand-designed ones, the learned ones of the
    catalogue, the --model files, the --policy objects."""
    catalogue_learned = [n for n in agent_names if n in LEARNED]
    return ([shipped_contender(n) for n in agent_names if n in HAND_DESIGNED]
            + [learned_contender(a, n) for n, a in zip(catalogue_learned, learned)]
            + [learned_contender(m) for m in learned[len(catalogue_learned):]]
            + policies)


def partial_path(json_path: str | Path) -> Path:
    """Where an interrupted run writes its finished cells: beside --json, ``NAME.partial.json``."""
    path = Path(json_path)
    return path.with_name(f"{path.stem}.partial{path.suffix or '.json'}")


def main(argv: list[str] | None = None) -> int:
    wall0 = time.perf_counter()
    plots: list[Path] = []

    def draw_nominal(sc: str, run: SuiteRun) -> None:
        if sc == "nominal" and run.traces and not args.no_plots:
            # drawn now, while workers (if any) run the other scenarios, not after them
            plots.extend(plot_traces(run.traces, run.window, args.plots))

    try:
        args = parse_args(argv)
        agent_names, notes = build_agent_list(args)
        scenarios = list(args.scenarios or SCENARIOS)
        auto = args.workers == "auto"
        args.workers, note = resolve_workers(
            args.workers, args.address,
            (len(agent_names) + len(args.model) + len(args.policy) + 1) * len(scenarios)
            * args.episodes, os.cpu_count(), importlib.util.find_spec("ray") is not None)
        notes += [note] if note else []
        learned = load_learned(args, agent_names)
        policies = load_policies(args)
        run = SuiteRun(contenders_of(agent_names, learned, policies), scenarios, args.episodes,
                       args.seed, say=lambda line: print(line, file=sys.stderr),
                       after_scenario=draw_nominal, keep_traces=True)
        if (args.workers or 1) > 1 or args.address:
            note = run.start_workers(args.workers, args.address, fallback=auto)
            notes += [note] if note else []
    except (UsageError, PolicyLoadError, ValueError, RuntimeError) as err:
        print(f"evaluate.py: error: {err}", file=sys.stderr)
        return 2
    for note in notes:
        print(note, file=sys.stderr)

    interrupted = None    # a SIGINT / SIGTERM: the cells finished are kept, marked partial
    try:
        with raising():
            run.run()
    except (PolicyLoadError, ValueError, MissingOptimiser, RuntimeError) as err:
        print(f"evaluate.py: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        interrupted = err

    rows = run.rows
    if rows:
        print(markdown_table(rows))
        print(f"\n{args.episodes} episodes per cell, --seed {args.seed}. Time to start, strokes "
              "(turning points) and bus energy: over the successful episodes; peak current and "
              "pressure: maximum over all episodes; RMS current: median of the episodes' RMS.")
    if not args.no_plots and interrupted is None:
        plots.append(plot_time_to_start(rows, args.plots))
    if args.json:
        agents = ({n: (HAND_DESIGNED[n][0] if n in HAND_DESIGNED else LEARNED[n][0])
                   for n in agent_names} | {m.name: f"PPO policy {m.path}" for m in learned}
                  | {c.name: c.description for c in policies})
        result = run.result(["evaluate.py", *(sys.argv[1:] if argv is None else argv)], agents)
        partial = (None if interrupted is None else
                   {"interrupted_by": signal_name(interrupted), "cells_finished": len(rows)})
        # An interrupted run never replaces the --json file: that may hold a finished run.
        json_path = args.json if partial is None else partial_path(args.json)
        write_json(json_path, result.record(partial))
    if interrupted is not None:
        wrote = f"; written to {partial_path(args.json)}, marked partial" if args.json else ""
        print(f"evaluate.py: interrupted by {signal_name(interrupted)}: {len(rows)} agent x "
              f"scenario cells finished{wrote}", file=sys.stderr)
        return exit_code(interrupted)
    print(f"evaluate.py: {len(rows)} agent x scenario cells, {args.episodes} episodes each, "
          f"wall {time.perf_counter() - wall0:.0f} s"
          + (f"; plots in {args.plots}/" if plots else ""), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
