"""Standard algorithms on the benchmark: PPO, SAC and TD3 trained from the shipped RL Zoo files.

    python -m freepistonstart.standard_algorithms --algos ppo sac td3 --seeds 0 1 2 3 4 \\
        --workers 2 --out docs/results --figure docs/figures/standard_algorithms.png

Every (algorithm, seed) is one run: stable-baselines3's algorithm built from the entry for
``FreePistonStartShaped-v0`` in ``configs/rl_zoo/<algo>.yml`` (the RL Baselines3 Zoo format,
read by :mod:`freepistonstart.zoo_hyperparameters`; its ``n_timesteps`` is the budget), trained
on the training variant FreePistonStartShaped-v0 (the nominal task with the potential-based
energy shaping and a 0.6 s limit, lg_env/envs/__init__.py) in the batched env
(lg_env.envs.sb3_vec: DummyVecEnv's steps, faster), with torch on one thread. While it trains,
the success rate of its training episodes (``info["is_success"]`` at each episode's end) is
logged against steps; its training time is recorded. The final policy, acting
deterministically, is then evaluated on the test scenarios that observe the full state
(:data:`TEST_SCENARIOS`: nominal, randomized, square_wave, bus_60v and the held-out
generalization; the encoder and rig scenarios need another observation) with evaluate.py's
seeds and oracle references (the same episodes as the leaderboard's first ``--episodes``).

With ``--workers`` above 1 or ``--address``, the runs are Ray tasks (lg_env.tools.distributed, as
train.py's seed sweeps); else they run one after the other in this process. Results:

    OUT/standard_algorithms.json   config, seeds, versions, per run its hyperparameters,
                                   training time, learning curve and per-scenario evaluation,
                                   and per algorithm the aggregates across seeds
    OUT/standard_algorithms.md     the tables
    FIGURE                         training success rate against steps (default
                                   OUT/standard_algorithms.png)
    POLICIES/<algo>_seed<N>.zip    the final models (default runs/standard_algorithms/)

Aggregates across seeds (:mod:`freepistonstart.seed_aggregates`): per algorithm and scenario,
and over all test scenarios, the interquartile mean of the runs' success rates and mean scores
with a 95 % stratified bootstrap interval. The JSON is rewritten after every finished run, so
an interrupted table keeps what finished. Every file goes through lg_env.tools.atomic_files.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from lg_env.tools import atomic_files
from lg_env import scenarios as scenario_registry
from lg_env.envs import TRAINING_VARIANTS
from lg_env.tools.run_record import run_record

PROG = "python -m freepistonstart.standard_algorithms"
TRAIN_ID = "FreePistonStartShaped-v0"
REPORT_ID = TRAINING_VARIANTS[TRAIN_ID].report_on
# The test scenarios a policy trained on the full observation runs on.
TEST_SCENARIOS: tuple[str, ...] = tuple(
    name for name, sc in scenario_registry.SCENARIOS.items() if sc.sensing["observation"] == "full")
DEFAULT_EPISODES = 50
CURVE_POINTS = 40          # learning-curve bins per run
RECORD_NAME = "standard_algorithms"


class UsageError(ValueError):
    """A bad argument: one line, exit code 2."""


# --- one run ----------------------------------------------------------------------------------
def success_curve(ends: Sequence[tuple[int, bool]], total_steps: int,
                  points: int = CURVE_POINTS) -> list[dict[str, Any]]:
    """Training episodes' ends (step, success) binned into ``points`` equal step intervals:
    per bin its last step, the episodes that ended in it and the fraction that started
    (None in a bin without an episode end)."""
    if total_steps < 1 or points < 1:
        raise ValueError(f"total_steps and points must be >= 1, got {total_steps}, {points}")
    edges = np.linspace(0, total_steps, points + 1)
    steps = np.array([s for s, _ in ends], dtype=float)
    ok = np.array([bool(v) for _, v in ends], dtype=bool)
    # an end at step s (1..total) falls in the bin (edge_k, edge_k+1]
    index = np.clip(np.searchsorted(edges, steps, side="left") - 1, 0, points - 1)
    out = []
    for k in range(points):
        in_bin = index == k
        n = int(in_bin.sum())
        out.append({"steps": int(round(edges[k + 1])), "episodes": n,
                    "success_rate": float(ok[in_bin].mean()) if n else None})
    return out


def _episode_ends_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeEnds(BaseCallback):
        """Notes (step, is_success) of every training episode's end."""

        def __init__(self) -> None:
            super().__init__()
            self.ends: list[tuple[int, bool]] = []

        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"]):
                if done:
                    self.ends.append((int(self.num_timesteps), bool(info.get("is_success"))))
            return True

    return EpisodeEnds()


def evaluate_policy(policy: Any, name: str, scenarios: Sequence[str], episodes: int,
                    seed: int) -> dict[str, dict[str, Any]]:
    """Per scenario the policy's success rate, mean and IQM score over evaluate.py's episodes
    (freepistonstart.benchmark.evaluate: the leaderboard's seeds and oracle references)."""
    from freepistonstart.benchmark import evaluate
    result = evaluate(policy, scenarios=list(scenarios), episodes=episodes, seed=seed,
                      workers=1, name=name)
    out = {}
    for sc in scenarios:
        row = result.row(sc)
        scores = [e["score"] for e in row["per_episode"] if e["score"] is not None]
        out[sc] = {"env_id": row["env_id"], "episodes": row["episodes"],
                   "successes": row["successes"], "success_rate": row["success_rate"],
                   "score_mean": float(np.mean(scores)) if scores else None,
                   "score_iqm": row["score_iqm"], "scored_episodes": row["scored_episodes"],
                   "time_to_start_s_median": row["time_to_start_s_median"],
                   "failures": row["failures"]}
    return out


def run_one(algo: str, seed: int, n_timesteps: int | None, episodes: int, eval_seed: int,
            policies_dir: str, scenarios: Sequence[str] = TEST_SCENARIOS,
            hyperparameter_file: str | None = None) -> dict[str, Any]:
    """Train ``algo`` with ``seed`` from its RL Zoo entry, save and evaluate the final policy;
    the run's record (runs in a Ray worker or in this process)."""
    import torch
    from lg_env.envs.sb3_vec import make_sb3_vec_env
    from freepistonstart import zoo_hyperparameters as zoo

    torch.set_num_threads(1)
    entry = zoo.read_entry(algo, TRAIN_ID, hyperparameter_file)
    budget = int(n_timesteps) if n_timesteps is not None else entry.n_timesteps
    venv = make_sb3_vec_env(TRAIN_ID, n_envs=entry.n_envs, seed=seed, **entry.env_kwargs)
    kwargs = zoo.constructor_arguments(entry, n_actions=int(np.prod(venv.action_space.shape)))
    model = zoo.algorithm_class(algo)(entry.policy, venv, seed=seed, device="cpu", verbose=0,
                                      **kwargs)
    ends = _episode_ends_callback()
    t0 = time.perf_counter()
    model.learn(total_timesteps=budget, callback=ends)
    training_s = time.perf_counter() - t0
    steps = int(model.num_timesteps)
    venv.close()
    folder = Path(policies_dir)
    folder.mkdir(parents=True, exist_ok=True)
    policy_path = folder / f"{algo}_seed{seed}.zip"
    with atomic_files.replaced(policy_path) as tmp:
        model.save(tmp)
    t1 = time.perf_counter()
    # The saved file as `evaluate.py --model` reads it: the deterministic policy in numpy,
    # unpickling nothing (model.predict's overhead would be 95 % of an evaluation step).
    from freepistonstart.agents.catalogue import make_model_starter
    evaluation = evaluate_policy(make_model_starter(policy_path), f"{algo}_seed{seed}",
                                 scenarios, episodes, eval_seed)
    successes = sum(ok for _, ok in ends.ends)
    return {"algo": algo, "seed": seed, "hyperparameters": zoo.as_record(entry),
            "n_timesteps": budget, "steps": steps,
            "training_s": round(training_s, 1), "steps_per_s": round(steps / training_s, 1),
            "evaluation_s": round(time.perf_counter() - t1, 1),
            "training_episodes": len(ends.ends), "training_successes": int(successes),
            "learning_curve": success_curve(ends.ends, budget),
            "policy": str(policy_path),
            "evaluated": "the final policy, deterministic, read from its zip as evaluate.py "
                         "--model reads it",
            "evaluation": evaluation}


# --- aggregates and outputs -------------------------------------------------------------------
def aggregates(runs: Sequence[dict[str, Any]], scenarios: Sequence[str], seed: int = 0
               ) -> dict[str, Any]:
    """Per algorithm, across its finished runs: per scenario and over all scenarios the IQM
    of the runs' success rates and mean scores with 95 % stratified bootstrap intervals, and
    its training times."""
    from freepistonstart.seed_aggregates import stratified_bootstrap_ci95
    out: dict[str, Any] = {}
    for algo in dict.fromkeys(r["algo"] for r in runs):
        mine = [r for r in runs if r["algo"] == algo and r.get("evaluation")]
        if not mine:
            continue
        entry: dict[str, Any] = {"runs": len(mine), "seeds": [r["seed"] for r in mine]}
        times = [r["training_s"] for r in mine]
        entry["training_s"] = {"median": float(np.median(times)), "min": min(times),
                               "max": max(times)}
        entry["steps"] = mine[0]["steps"]
        for metric, key in (("success", "success_rate"), ("score", "score_mean")):
            matrix = np.array([[r["evaluation"][sc][key] if r["evaluation"][sc][key] is not None
                                else np.nan for sc in scenarios] for r in mine])
            per = {}
            for j, sc in enumerate(scenarios):
                column = matrix[:, j]
                column = column[np.isfinite(column)]
                if column.size:
                    point, ci = stratified_bootstrap_ci95(column, seed)
                    per[sc] = {"iqm": point, "ci95": ci, "per_seed": column.tolist()}
            entry[metric] = {"by_scenario": per}
        # Over the scenarios where the oracle starts some episode of every run (a score is
        # defined): one where nothing can start (bus_60v) would add the same zeros to every
        # algorithm's success and leave its score undefined.
        scored = [sc for sc in scenarios
                  if all(r["evaluation"][sc]["score_mean"] is not None for r in mine)]
        entry["all_scenarios"] = scored
        for metric, key in (("success", "success_rate"), ("score", "score_mean")):
            if scored:
                matrix = np.array([[r["evaluation"][sc][key] for sc in scored] for r in mine])
                point, ci = stratified_bootstrap_ci95(matrix, seed)
                entry[metric]["all_scenarios"] = {"iqm": point, "ci95": ci}
        out[algo] = entry
    return out


def _interval(stat: dict[str, Any] | None, percent: bool) -> str:
    if not stat:
        return "-"
    f = (lambda v: f"{100 * v:.0f} %") if percent else (lambda v: f"{v:.2f}")
    lo, hi = stat["ci95"]
    return f"{f(stat['iqm'])} [{f(lo)}, {f(hi)}]"


def markdown(record: dict[str, Any]) -> str:
    agg, scenarios = record["aggregates"], record["config"]["scenarios"]
    episodes = record["config"]["episodes"]
    lines = [f"Trained on `{TRAIN_ID}`, evaluated deterministically on {episodes} episodes per "
             f"test scenario (evaluate.py's seeds, `--seed {record['config']['eval_seed']}`). "
             "IQM across seeds with a 95 % stratified bootstrap interval; success: fraction of "
             "episodes started; score: mean of T_opt / T_agent (0 for a failure).", "",
             "\"All\": the test scenarios where the oracle starts (a score is defined): "
             + ", ".join(next(iter(agg.values()), {}).get("all_scenarios", [])) + ".", "",
             "| algorithm | seeds | steps | training time per run (median, range) | success "
             "(all) | score (all) |", "|---|---|---|---|---|---|"]
    for algo, a in agg.items():
        t = a["training_s"]
        lines.append(f"| {algo.upper()} | {a['runs']} | {a['steps']:,} | {t['median']:.0f} s "
                     f"({t['min']:.0f}-{t['max']:.0f} s) | "
                     f"{_interval(a['success'].get('all_scenarios'), True)} | "
                     f"{_interval(a['score'].get('all_scenarios'), False)} |")
    lines += ["", "| algorithm | scenario | success IQM [95 % CI] | score IQM [95 % CI] | "
              "success per seed |", "|---|---|---|---|---|"]
    for algo, a in agg.items():
        for sc in scenarios:
            s = a["success"]["by_scenario"].get(sc)
            per = ", ".join(f"{100 * v:.0f}" for v in s["per_seed"]) if s else "-"
            held = " (held out)" if scenario_registry.get(sc).held_out else ""
            lines.append(f"| {algo.upper()} | {sc}{held} | {_interval(s, True)} | "
                         f"{_interval(a['score']['by_scenario'].get(sc), False)} | {per} |")
    return "\n".join(lines) + "\n"


def plot_curves(runs: Sequence[dict[str, Any]], path: Path) -> Path | None:
    """Training episodes' success rate against steps per algorithm: the median over seeds
    (bold) and each seed (thin)."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print(f"{PROG}: matplotlib is not installed: no figure", file=sys.stderr)
        return None
    algos = list(dict.fromkeys(r["algo"] for r in runs if r.get("learning_curve")))
    if not algos:
        return None
    fig, axes = plt.subplots(1, len(algos), figsize=(4.2 * len(algos), 3.4), squeeze=False,
                             sharey=True)
    for ax, algo in zip(axes[0], algos):
        curves = []
        for r in runs:
            if r["algo"] != algo or not r.get("learning_curve"):
                continue
            x = np.array([p["steps"] for p in r["learning_curve"]]) / 1e3
            y = np.array([np.nan if p["success_rate"] is None else p["success_rate"]
                          for p in r["learning_curve"]])
            seen = np.isfinite(y)        # a bin where no training episode ended has no rate
            ax.plot(x[seen], 100 * y[seen], lw=0.7, alpha=0.5, color="C0", marker=".", ms=2)
            curves.append(y)
        if curves and len({len(c) for c in curves}) == 1:
            stacked = np.array(curves)
            seen = np.isfinite(stacked).any(axis=0)
            median = np.array([np.median(c[np.isfinite(c)]) if ok else np.nan
                               for c, ok in zip(stacked.T, seen)])
            ax.plot(x[seen], 100 * median[seen], lw=2, color="C0",
                    label=f"median of {len(curves)} seeds")
            ax.legend(loc="upper left", fontsize=8)
        ax.set_title(f"{algo.upper()} on {TRAIN_ID}", fontsize=9)
        ax.set_xlabel("training steps (thousands)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("training episodes started (%)")
    axes[0][0].set_ylim(-3, 103)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_files.replaced(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


# --- the command ------------------------------------------------------------------------------
def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--algos", nargs="+", default=["ppo", "sac", "td3"],
                   help="algorithms: ppo, sac, td3 (default: all three)")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4],
                   help="training seeds (default: 0 1 2 3 4)")
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES,
                   help=f"evaluation episodes per test scenario (1-100; default "
                        f"{DEFAULT_EPISODES}; 100 is the leaderboard's)")
    p.add_argument("--eval-seed", type=int, default=0,
                   help="evaluate.py's --seed of the evaluation episodes (default 0: the "
                        "leaderboard's, whose oracle references are shipped)")
    p.add_argument("--n-timesteps", type=int, default=None,
                   help="override every file's n_timesteps (a quick check; default: the files')")
    p.add_argument("--scenarios", nargs="+", default=list(TEST_SCENARIOS),
                   help=f"test scenarios (default: {' '.join(TEST_SCENARIOS)})")
    p.add_argument("--workers", type=int, default=1,
                   help="runs at a time as Ray tasks (default 1: in this process, serially)")
    p.add_argument("--address", default=None, help="a running Ray cluster, HOST:PORT")
    p.add_argument("--out", type=Path, default=Path("out"),
                   help="folder of standard_algorithms.json and .md (default out/)")
    p.add_argument("--figure", type=Path, default=None,
                   help="learning-curve figure (default OUT/standard_algorithms.png)")
    p.add_argument("--policies", type=Path, default=Path("runs") / "standard_algorithms",
                   help="folder of the final models (default runs/standard_algorithms/)")
    p.add_argument("--from-record", type=Path, default=None,
                   help="train nothing: the aggregates, table and figure of the runs in this "
                        "record again (written to --out and --figure)")
    args = p.parse_args(argv)
    from freepistonstart.zoo_hyperparameters import ALGORITHMS
    bad = [a for a in args.algos if a not in ALGORITHMS]
    if bad:
        raise UsageError(f"--algos: {', '.join(bad)} not one of {', '.join(ALGORITHMS)}")
    if len(set(args.seeds)) < len(args.seeds) or any(s < 0 for s in args.seeds):
        raise UsageError(f"--seeds must be distinct integers >= 0, got {args.seeds}")
    if not 1 <= args.episodes <= 100:
        raise UsageError(f"--episodes must be in 1-100, got {args.episodes}")
    if args.n_timesteps is not None and args.n_timesteps < 1:
        raise UsageError(f"--n-timesteps must be >= 1, got {args.n_timesteps}")
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    for sc in args.scenarios:
        if sc not in TEST_SCENARIOS:
            raise UsageError(f"--scenarios: {sc!r} is not a full-observation test scenario; "
                             f"valid: {', '.join(TEST_SCENARIOS)}")
    args.figure = args.figure or args.out / f"{RECORD_NAME}.png"
    return args


def write_outputs(record: dict[str, Any], out: Path) -> None:
    atomic_files.write_json(out / f"{RECORD_NAME}.json", record)
    if record["aggregates"]:
        atomic_files.write_text(out / f"{RECORD_NAME}.md", markdown(record))


def summarise_again(path: Path, out: Path, figure: Path) -> int:
    """--from-record: the aggregates, table and figure of a record's finished runs."""
    try:
        record = atomic_files.read_json(path, "standard-algorithms record")
        ok = [r for r in record["runs"] if r.get("status") == "ok"]
        record["aggregates"] = aggregates(ok, record["config"]["scenarios"], seed=0)
    except (atomic_files.CorruptFile, KeyError, TypeError) as err:
        print(f"{PROG}: error: {path}: not a standard-algorithms record ({err})",
              file=sys.stderr)
        return 2
    write_outputs(record, out)
    plot_curves(ok, figure)
    print(f"{PROG}: {len(ok)} runs of {path} summarised again into {out}", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = parse_args(argv)
        args.out.mkdir(parents=True, exist_ok=True)
        atomic_files.check_writable(args.out / f"{RECORD_NAME}.json", "--out")
    except (UsageError, atomic_files.NotWritable) as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    if args.from_record is not None:
        return summarise_again(args.from_record, args.out, args.figure)
    jobs = [(algo, seed) for algo in args.algos for seed in args.seeds]
    config = {"train_id": TRAIN_ID, "report_on": REPORT_ID, "algos": args.algos,
              "seeds": args.seeds, "episodes": args.episodes, "eval_seed": args.eval_seed,
              "scenarios": args.scenarios, "n_timesteps_override": args.n_timesteps,
              "workers": args.workers, "address": args.address, "torch_threads": 1}
    record: dict[str, Any] = run_record(
        command=[PROG, *(sys.argv[1:] if argv is None else argv)], config=config,
        seed=args.seeds, runs=[{"algo": a, "seed": s, "status": "pending"} for a, s in jobs],
        aggregates={})
    t0 = time.perf_counter()

    def finished(k: int, value: dict[str, Any] | None, error: str | None) -> None:
        algo, seed = jobs[k]
        record["runs"][k] = ({**value, "status": "ok"} if error is None else
                             {"algo": algo, "seed": seed, "status": "failed", "error": error})
        ok = [r for r in record["runs"] if r["status"] == "ok"]
        record["aggregates"] = aggregates(ok, args.scenarios, seed=0)
        record["wall_s"] = round(time.perf_counter() - t0, 1)
        write_outputs(record, args.out)
        what = (f"{value['training_s']:.0f} s training, "
                + ", ".join(f"{sc} {100 * v['success_rate']:.0f} %"
                            for sc, v in value["evaluation"].items())
                if error is None else error)
        print(f"{PROG}: {algo} seed {seed}: {record['runs'][k]['status']} ({what})", flush=True)

    call = [("freepistonstart.standard_algorithms", "run_one", algo, seed, args.n_timesteps,
             args.episodes, args.eval_seed, str(args.policies), list(args.scenarios))
            for algo, seed in jobs]
    write_outputs(record, args.out)
    if args.workers > 1 or args.address:
        from lg_env.tools.distributed import RayUnavailable, call_script, run_tasks, start
        try:
            cluster, _ = start(args.address, args.workers)
        except RayUnavailable as err:
            print(f"{PROG}: error: {err}", file=sys.stderr)
            return 2
        record["cluster"] = {"workers": cluster.workers, "nodes": cluster.nodes,
                             "cpus": cluster.cpus, "address": cluster.address}
        # seed by seed, every algorithm's run of a seed before the next seed's: a table
        # stopped early has every algorithm with its first seeds
        order = sorted(range(len(jobs)), key=lambda k: (args.seeds.index(jobs[k][1]),
                                                        args.algos.index(jobs[k][0])))
        run_tasks(call_script, [call[k] for k in order], cluster.workers,
                  lambda o: finished(order[o.index], o.value, o.error), cpus_per_task=1)
    else:
        from lg_env.tools.distributed import call_script
        for k, task in enumerate(call):
            try:
                value = call_script(*task)
            except (ValueError, RuntimeError) as err:
                finished(k, None, f"{type(err).__name__}: {err}")
            else:
                finished(k, value, None)
    record["wall_s"] = round(time.perf_counter() - t0, 1)
    record["status"] = "finished"
    write_outputs(record, args.out)
    figure = plot_curves([r for r in record["runs"] if r["status"] == "ok"], args.figure)
    failed = [r for r in record["runs"] if r["status"] != "ok"]
    print(f"{PROG}: {len(jobs) - len(failed)} of {len(jobs)} runs finished in "
          f"{record['wall_s']:.0f} s; {args.out / (RECORD_NAME + '.json')}"
          + (f", {figure}" if figure else ""), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
