"""Where sensing breaks each starter: success and score over encoder resolution, delay and noise.

    python -m freepistonstart.sensing_table                       # the full grid, 50 episodes
    python -m freepistonstart.sensing_table --markdown            # ... and the table on stdout
    python -m freepistonstart.sensing_table --agents energy_shaping learned_rig \\
        --resolutions 5 50 --delays 1 2 --noises 0.2 2 --episodes 20 --json out/s.json
    python -m freepistonstart.sensing_table --from-json docs/results/sensing_table.json \\
        --markdown                                                # redraw and print, no episodes

Every cell of the grid (encoder resolution x measurement delay x current noise, the current
offset held at the rig's 0.1 A) is ``FreePistonStartRig-v0`` with those sensing keywords: the
randomised plants of the ``rig`` scenario (DEFAULT_RANDOMIZATION), reset with exactly that
scenario's episode seeds (lg_env.scenarios.episode_seeds(--seed, "rig", --episodes)). Sensing
moves no plant state (the noise is drawn after the plant and the start position), so every cell
runs the same plants and start positions, and the ``rig`` scenario's shipped oracle references
(lg_env/optimal/data/evaluate_default.json, solved with ideal sensing) score them all: per
episode s = T_opt / T_agent, 0 for a failure; per cell and starter the success rate with its
exact 95 % interval and the score IQM with its bootstrap 95 % interval, as evaluate.py's rows
(its ``summarise``; lg_env.optimal.scores). Only seeds with a shipped reference can be scored:
another --seed, or more episodes than are shipped, is refused in one line.

Starters: by default every catalogue starter evaluate.py runs by default that acts on the rig's
observation (evaluate.py's ``build_agent_list`` and ``runs_on``); each is built per cell from the
nominal data sheet and that cell's drive settings, so the rig observer knows the cell's delay.

The figure (``--figure``): success rate and score IQM along each axis, the other two held at the
rig's values (5 um, 1 period, 0.2 A; the nearest grid value if absent), one line per starter;
next to it ``<figure>_heatmaps.png``: success rate over resolution x noise, one panel per starter
and delay. ``--json`` records the grid, the seeds, per cell and starter the row and the
per-episode outcomes and scores, the versions, the code commit and code hash.
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import sys
import time
from dataclasses import asdict
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the FreePistonStart environments)
from lg_env import scenarios as scenario_registry
from lg_env.tools.atomic_files import CorruptFile, NotWritable, check_writable, read_json, write_json
from lg_env.envs.freepiston_start import SENSING_RANGES
from lg_env.tools.interruption import exit_code, raising, signal_name
from lg_env.optimal.provenance import code_hash
from freepistonstart.oracle.references import References
from lg_env.tools.run_record import run_record
from freepistonstart.agents.catalogue import ALL_NAMES, HAND_DESIGNED, LEARNED, make_starter
from freepistonstart.benchmark import Episode, drive_settings, run_episode, runs_on, summarise
from freepistonstart.evaluate import build_agent_list

SCENARIO = "rig"                      # whose plants, seeds and oracle references every cell uses
ENV_ID = scenario_registry.get(SCENARIO).env_id
RIG = scenario_registry.RIG_SENSING
DEFAULT_RESOLUTIONS_UM = (1.0, 5.0, 20.0, 50.0)
DEFAULT_DELAYS = (0, 1, 2)
DEFAULT_NOISES_A = (0.0, 0.2, 1.0, 2.0)
DEFAULT_EPISODES = 50
DEFAULT_JSON = Path("docs/results/sensing_table.json")
DEFAULT_FIGURE = Path("docs/figures/sensing_table.png")
# grid axis -> (env keyword, label, unit)
AXES: dict[str, tuple[str, str, str]] = {
    "resolutions": ("encoder_resolution_um", "encoder resolution", "um"),
    "delays": ("measurement_delay_periods", "measurement delay", "periods"),
    "noises": ("current_noise_a", "current noise (std)", "A"),
}


class UsageError(Exception):
    """Reported as one line on stderr, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse prints usage + message; one line is enough
        raise UsageError(message)


# --- arguments -----------------------------------------------------------------------------------
def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = OneLineParser(prog="python -m freepistonstart.sensing_table",
                      description=__doc__.split("\n\n")[0],
                      formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--agents", nargs="+", metavar="NAME", default=None,
                   help="starters (default: every default starter that acts on the rig's "
                   f"observation); known: {', '.join(ALL_NAMES)}")
    p.add_argument("--resolutions", nargs="+", type=float, metavar="UM",
                   default=list(DEFAULT_RESOLUTIONS_UM), help="encoder resolutions, um")
    p.add_argument("--delays", nargs="+", type=int, metavar="N", default=list(DEFAULT_DELAYS),
                   help="measurement delays, control periods")
    p.add_argument("--noises", nargs="+", type=float, metavar="A",
                   default=list(DEFAULT_NOISES_A), help="current noise (std), A")
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES,
                   help="episodes per cell and starter (the rig scenario's first N)")
    p.add_argument("--seed", type=int, default=0,
                   help="base seed (the shipped oracle references are those of 0)")
    p.add_argument("--json", type=Path, default=DEFAULT_JSON, metavar="FILE",
                   help="where to write the record")
    p.add_argument("--figure", type=Path, default=DEFAULT_FIGURE, metavar="FILE",
                   help="where to draw the figure (the heat maps go next to it)")
    p.add_argument("--no-figure", action="store_true", help="draw no figure")
    p.add_argument("--markdown", action="store_true", help="print the table as markdown")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="split the cells over N Ray workers (1: serially, without Ray)")
    p.add_argument("--from-json", type=Path, metavar="FILE", default=None,
                   help="run nothing: read a record this command wrote, print and draw it")
    args = p.parse_args(argv)
    check_args(args)
    return args


def check_args(args: argparse.Namespace) -> None:
    """Each bad value in one line naming the flag and its valid range; outputs tried first."""
    for axis, (keyword, _, unit) in AXES.items():
        low, high = SENSING_RANGES[keyword]
        values = getattr(args, axis)
        bad = [v for v in values if not (np.isfinite(v) and low <= v <= high)]
        if bad:
            raise UsageError(f"--{axis} must be in [{low:g}, {high:g}] {unit}, got {bad[0]:g}")
        if len(set(values)) < len(values):
            raise UsageError(f"--{axis} has a value twice: {values}")
    if not 1 <= args.episodes <= 100_000:
        raise UsageError(f"--episodes must be in [1, 100000], got {args.episodes}")
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    if args.workers < 1:
        raise UsageError(f"--workers must be an integer >= 1, got {args.workers}")
    for name in args.agents or []:
        if name not in ALL_NAMES:
            raise UsageError(f"unknown agent {name!r}; valid: {', '.join(ALL_NAMES)}")
    if not args.no_figure and importlib.util.find_spec("matplotlib") is None:
        raise UsageError("the figure needs matplotlib: pip install -e \".[plots]\", or pass "
                         "--no-figure")
    try:                          # before a run of an hour, not after it
        if not args.no_figure:
            check_writable(args.figure, "--figure")
        if args.from_json is None:
            check_writable(args.json, "--json")
    except NotWritable as err:
        raise UsageError(str(err)) from None


# --- the starters, the seeds and their references ------------------------------------------------
def rig_env(resolution_um: float, delay: int, noise_a: float) -> gym.Env:
    """One cell: the rig scenario's environment with this sensing (offset at the rig's)."""
    return gym.make(ENV_ID, encoder_resolution_um=float(resolution_um),
                    measurement_delay_periods=int(delay), current_noise_a=float(noise_a),
                    current_offset_a=RIG["current_offset_a"])


def starter_names(agents: list[str] | None) -> list[str]:
    """The starters asked for, or evaluate.py's default ones that act on the rig's observation;
    a starter named that cannot (a policy on the full observation) is refused."""
    names, notes = build_agent_list(SimpleNamespace(agents=agents))
    for note in notes:
        print(note, file=sys.stderr)
    env = rig_env(RIG["encoder_resolution_um"], RIG["measurement_delay_periods"],
                  RIG["current_noise_a"])
    u = env.unwrapped
    kept = [n for n in names if n in HAND_DESIGNED
            or runs_on(make_starter(n, u.base_config, drive_settings(u)), u.observation)]
    env.close()
    refused = [n for n in agents or [] if n not in kept]
    if refused:
        raise UsageError(f"agent {refused[0]!r} acts on the full observation, not on the rig's; "
                         "pick one that runs on it (see --help)")
    return kept


def shipped_seeds(seed: int, episodes: int) -> tuple[list[int], References]:
    """The rig scenario's episode seeds, each checked to have a shipped oracle reference: the
    references are what scores a cell, and solving 50 afresh would cost minutes."""
    seeds = scenario_registry.episode_seeds(seed, SCENARIO, episodes)
    references = References()
    shipped = references.data.get("scenarios", {}).get(SCENARIO, {})
    missing = [k for k, s in enumerate(seeds) if str(s) not in shipped]
    if missing:
        raise UsageError(
            f"--seed {seed} --episodes {episodes}: no shipped oracle reference for episode "
            f"{missing[0]} of scenario {SCENARIO} ({len(missing)} of {episodes} missing; "
            f"{references.path.name} holds {len(shipped)} episodes of --seed 0)")
    return seeds, references


def oracle_times(seeds: list[int], references: References) -> dict[int, float | None]:
    """The oracle's time to start on each seed (None where it found no start), as
    evaluate.py's optimal row takes it: References.get checks each entry against the present
    code and episode (and solves one afresh, with a note, where it does not match)."""
    spec = scenario_registry.get(SCENARIO)
    return {s: references.get(SCENARIO, spec.env_id, s, spec.oracle_env_kwargs)["t_opt_s"]
            for s in seeds}


# --- one cell: one starter on one sensing setting, every seed -------------------------------------
_CELLS: dict[tuple, tuple[gym.Env, Any]] = {}    # per process: (agent, sensing) -> (env, starter)


def run_cell(agent: str, resolution_um: float, delay: int, noise_a: float,
             seeds: list[int]) -> list[dict]:
    """The episodes of one starter in one cell (also a Ray task's work, so it takes and returns
    plain values). The starter is built for this cell's drive settings: the observer knows the
    delay, as the engineer who configured the drive would."""
    key = (agent, resolution_um, delay, noise_a)
    if key not in _CELLS:
        if len(_CELLS) >= 4:         # a process works through many cells, rarely back to one
            for env, _ in _CELLS.values():
                env.close()
            _CELLS.clear()
        if agent in LEARNED:
            import torch
            torch.set_num_threads(1)   # a small MLP per step: threads only add overhead
        env = rig_env(resolution_um, delay, noise_a)
        u = env.unwrapped
        _CELLS[key] = (env, make_starter(agent, u.base_config, drive_settings(u)))
    env, starter = _CELLS[key]
    return [asdict(run_episode(env, starter, s)) for s in seeds]


def cell_row(agent: str, sensing: dict[str, Any], episodes: list[dict],
             t_opt: dict[int, float | None], seed: int) -> dict:
    """evaluate.py's row for the cell, with its sensing, and the per-episode outcomes and
    scores in seed order in place of the full per-episode fields."""
    row = summarise(agent, SCENARIO, [Episode(**e) for e in episodes], t_opt, seed=seed)
    per_episode = row.pop("per_episode")
    return {"sensing": sensing, **row,
            "outcomes": [e["outcome"] for e in per_episode],
            "times_s": [e["time_s"] for e in per_episode],
            "scores": [e["score"] for e in per_episode]}


def cells_on_workers(workers: int, jobs: list[tuple], seeds: list[int]):
    """Every (agent, sensing) job as chunks of seeds over Ray (lg_env.tools.distributed), this
    process one of the workers; ``.results(index)`` waits for one job."""
    from lg_env.tools import distributed
    from freepistonstart.workers import STARTER_WARM_UPS
    chunks = distributed.ScriptChunks(
        "freepistonstart.sensing_table",
        {k: distributed.Job("run_cell", job, seeds) for k, job in enumerate(jobs)},
        workers, local=True)
    cluster, _ = distributed.start(None, workers - 1, warm_ups=STARTER_WARM_UPS)
    chunks.attach(cluster.workers)
    return chunks


# --- output --------------------------------------------------------------------------------------
def cell_text(row: dict) -> str:
    score = "-" if row["score_iqm"] is None else f"{row['score_iqm']:.2f}"
    return f"{row['successes']}/{row['episodes']} {score}"


def markdown_table(record: dict) -> str:
    """One line per starter, delay and noise; one column per encoder resolution; each entry
    successes/episodes and score IQM."""
    grid, rows = record["grid"], record["results"]
    by_key = {(r["agent"], *sensing_key(r["sensing"])): r for r in rows}
    head = ("| starter | delay (periods) | noise (A) | "
            + " | ".join(f"{res:g} um" for res in grid["resolutions"]) + " |")
    lines = [head, "|" + "---|" * (3 + len(grid["resolutions"]))]
    for agent in record["agents"]:
        for delay, noise in itertools.product(grid["delays"], grid["noises"]):
            entries = [by_key.get((agent, res, delay, noise)) for res in grid["resolutions"]]
            lines.append(f"| {agent} | {delay} | {noise:g} | "
                         + " | ".join("-" if r is None else cell_text(r) for r in entries) + " |")
    return "\n".join(lines)


def sensing_key(sensing: dict[str, Any]) -> tuple[float, int, float]:
    return (float(sensing["encoder_resolution_um"]), int(sensing["measurement_delay_periods"]),
            float(sensing["current_noise_a"]))


def held_value(values: list[float], rig_value: float) -> float:
    """The grid value a line plot holds an axis at: the rig's, else the nearest to it."""
    return min(values, key=lambda v: (abs(v - rig_value), v))


def plot(record: dict, path: Path) -> list[Path]:
    """The line panels (success rate and score IQM along each axis, the others at the rig's
    values) at ``path``, and the heat maps of the success rate next to it."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid, agents = record["grid"], record["agents"]
    by_key = {(r["agent"], *sensing_key(r["sensing"])): r for r in record["results"]}
    held = {axis: held_value(grid[axis], RIG[keyword]) for axis, (keyword, _, _) in AXES.items()}
    order = list(AXES)
    colours = plt.get_cmap("tab10").colors
    markers, dashes = "os^vDP*Xhp<>", ("-", "--", ":", "-.")

    fig, axes = plt.subplots(2, 3, figsize=(13, 6.4), sharey="row", squeeze=False)
    for j, axis in enumerate(order):
        _, label, unit = AXES[axis]
        values = grid[axis]
        for a, agent in enumerate(agents):
            keys = []
            for v in values:
                point = dict(held, **{axis: v})
                keys.append((agent, *(point[o] for o in order)))
            rows = [by_key.get(k) for k in keys]
            success = [np.nan if r is None else r["success_rate"] for r in rows]
            iqm = [np.nan if r is None or r["score_iqm"] is None else r["score_iqm"] for r in rows]
            # coinciding lines stay visible: colour, marker and dash each cycle differently
            style = dict(color=colours[a % len(colours)], marker=markers[a % len(markers)],
                         ls=dashes[a % len(dashes)], ms=4, lw=1.2, mfc="none")
            axes[0, j].plot(range(len(values)), success, label=agent, **style)
            axes[1, j].plot(range(len(values)), iqm, **style)
        others = ", ".join(f"{AXES[o][1].split(' (')[0].split()[-1]} {held[o]:g} {AXES[o][2]}"
                           for o in order if o != axis)
        axes[0, j].set_title(f"along the {label}\n(held: {others})", fontsize=8.5)
        for ax in axes[:, j]:
            ax.set_xticks(range(len(values)), [f"{v:g}" for v in values])
            ax.set_ylim(-0.03, 1.03)
            ax.grid(alpha=0.3)
        axes[1, j].set_xlabel(f"{label} ({unit})")
    axes[0, 0].set_ylabel("success rate")
    axes[1, 0].set_ylabel("score IQM (T_opt / T_agent)")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="center right", fontsize=8,
               frameon=False)
    fig.suptitle(f"Sensing on the rig scenario's plants, {record['episodes']} episodes per point "
                 f"(current offset {RIG['current_offset_a']:g} A)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 0.82, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)

    # heat maps: one row per starter, one column per delay; noise down, resolution across
    res, noises, delays = grid["resolutions"], grid["noises"], grid["delays"]
    fig, axes = plt.subplots(len(agents), len(delays), squeeze=False,
                             figsize=(1.0 + max(2.4, 0.6 * len(res)) * len(delays),
                                      0.8 + (0.5 + 0.22 * len(noises)) * len(agents)))
    for a, agent in enumerate(agents):
        for d, delay in enumerate(delays):
            ax = axes[a, d]
            rate = np.array([[by_key[(agent, r, delay, n)]["success_rate"]
                              if (agent, r, delay, n) in by_key else np.nan for r in res]
                             for n in noises])
            ax.imshow(rate, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
            for (i, k), v in np.ndenumerate(rate):
                if np.isfinite(v):
                    ax.text(k, i, f"{100 * v:.0f}", ha="center", va="center", fontsize=6.5)
            ax.set_xticks(range(len(res)), [f"{r:g}" for r in res], fontsize=7)
            ax.set_yticks(range(len(noises)), [f"{n:g}" for n in noises], fontsize=7)
            ax.set_title(f"{agent}, delay {delay}", fontsize=7)
            if a == len(agents) - 1:
                ax.set_xlabel("encoder (um)", fontsize=7)
            if d == 0:
                ax.set_ylabel("noise (A)", fontsize=7)
    fig.suptitle("Success rate (%) per starter", fontsize=9)
    fig.tight_layout()
    heat = path.with_name(f"{path.stem}_heatmaps{path.suffix}")
    fig.savefig(heat, dpi=110)
    plt.close(fig)
    return [path, heat]


# --- main ----------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    wall0 = time.perf_counter()
    try:
        args = parse_args(argv)
        if args.from_json is not None:
            record = read_json(args.from_json, "sensing-table record")
            if not (isinstance(record, dict) and {"grid", "agents", "results"} <= set(record)):
                raise UsageError(f"--from-json {args.from_json}: not a record written by "
                                 "this command (no grid, agents and results)")
        else:
            seeds, references = shipped_seeds(args.seed, args.episodes)
            agents = starter_names(args.agents)
            t_opt = oracle_times(seeds, references)
    except (UsageError, CorruptFile, ValueError, RuntimeError) as err:
        print(f"sensing_table: error: {err}", file=sys.stderr)
        return 2

    interrupted = None
    if args.from_json is None:
        cells = list(itertools.product(args.resolutions, args.delays, args.noises))
        jobs = [(agent, *cell) for cell in cells for agent in agents]
        rows: list[dict] = []
        try:
            with raising():
                on_workers = (cells_on_workers(args.workers, jobs, seeds) if args.workers > 1
                              else None)
                for k, (agent, res, delay, noise) in enumerate(jobs):
                    t0 = time.perf_counter()
                    episodes = (run_cell(agent, res, delay, noise, seeds) if on_workers is None
                                else on_workers.results(k))
                    sensing = {"encoder_resolution_um": res, "measurement_delay_periods": delay,
                               "current_noise_a": noise,
                               "current_offset_a": RIG["current_offset_a"]}
                    rows.append(cell_row(agent, sensing, episodes, t_opt, args.seed))
                    print(f"  [{k + 1}/{len(jobs)}] {agent:22s} {res:4g} um  delay {delay}  "
                          f"noise {noise:4g} A  {cell_text(rows[-1])}  "
                          f"({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
        except (ValueError, RuntimeError) as err:
            print(f"sensing_table: error: {err}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as err:
            interrupted = err
        record = run_record(
            what="success and score per starter over the rig's sensing: encoder resolution x "
                 "measurement delay x current noise, on the rig scenario's plants and seeds",
            command=["python", "-m", "freepistonstart.sensing_table",
                     *(sys.argv[1:] if argv is None else argv)],
            seed=args.seed, episodes=args.episodes, scenario=SCENARIO, env_id=ENV_ID,
            grid={"resolutions": args.resolutions, "delays": args.delays,
                  "noises": args.noises, "current_offset_a": RIG["current_offset_a"]},
            rig_sensing=dict(RIG), randomization=dict(scenario_registry.DEFAULT_RANDOMIZATION),
            agents=agents, seeds=seeds,
            optimal={"what": "the rig scenario's oracle references (solved with ideal "
                             "sensing, which moves no plant state); score = T_opt / T_agent, "
                             "0 if failed",
                     "solutions_file": references.path.name,
                     "recomputed_episodes": references.recomputed,
                     "code": references.data.get("code"),
                     "t_opt_s": [t_opt[s] for s in seeds]},
            code_hash=code_hash(), wall_s=round(time.perf_counter() - wall0, 1),
            results=rows)
        if interrupted is not None:
            record["partial"] = {"interrupted_by": signal_name(interrupted),
                                 "cells_finished": len(rows)}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        write_json(args.json, record)

    if args.markdown:
        print(markdown_table(record))
    figures = [] if args.no_figure or interrupted is not None else plot(record, args.figure)
    if interrupted is not None:
        print(f"sensing_table: interrupted by {signal_name(interrupted)}: "
              f"{len(record['results'])} cells finished; written to {args.json}, marked partial",
              file=sys.stderr)
        return exit_code(interrupted)
    wrote = ([] if args.from_json is not None else [str(args.json)]) + [str(f) for f in figures]
    print(f"sensing_table: {len(record['results'])} starter x sensing cells, "
          f"{record['episodes']} episodes each, wall {time.perf_counter() - wall0:.0f} s"
          + (f"; wrote {', '.join(wrote)}" if wrote else ""), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
