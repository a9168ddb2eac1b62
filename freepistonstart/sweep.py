"""Seed and config sweeps of train.py on Ray:
``python train.py [--config A.yaml [B.yaml ...]] --seeds 0 1 2 3 [--workers N]``.

One training run per seed, each a Ray task (lg_env.tools.distributed) running
agents/training_run.py's ``train_run`` (what ``python train.py`` runs) with the seed set: the
run folder OUT/NAME/seed<N>/ is what ``python train.py --seed N --out OUT/NAME --run-name
seed<N>`` writes, with the same weights and the same validations. With several configs every config runs every seed, each config's runs
under OUT/NAME/<config file stem>/seed<N>/ (the stems must differ). The sweep adds, in OUT/NAME/:

    summary.json        "runs": per run its seed, config (file stem), status (ok / kept /
                        failed), error, run_dir, final and best validation, steps, wall time;
                        "aggregates": counts, and per config ("by_config") across its seeds
                        that finished the interquartile mean of the final validation's
                        success rate, median start and task return with 95 % bootstrap
                        intervals (lg_env.optimal.scores, scipy.stats; configs never pooled);
                        "sweep": how it ran
    summary.md          the same as tables
    learning_curves.png validation success and median start against steps: the median over
                        seeds, the interquartile band, each seed thin

summary.json is rewritten (atomically) after every finished run; a SIGINT or SIGTERM marks the
runs not finished "interrupted" in it. A sweep stopped half-way is picked up with ``--resume``
(finished runs kept, unfinished ones continued from their last checkpoints). An existing
OUT/NAME/ is refused without ``--resume`` or ``--overwrite``; ``--overwrite`` removes only what
the sweep and its runs wrote (their manifest.txt files, lg_env.tools.run_folder).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import numpy as np

from lg_env.tools.distributed import RayUnavailable, TaskOutcome, call_script, run_tasks, start
from freepistonstart.agents.training import ConfigError, load_config
from lg_env.optimal.scores import iqm_ci95
from lg_env.tools import run_folder
from lg_env.tools.atomic_files import CorruptFile, read_json
from lg_env.tools.interruption import Interrupted, exit_code, raising, signal_name
from lg_env.tools.run_record import check_run_name, run_record
from freepistonstart.workers import STARTER_WARM_UPS

PROG = "train.py"
RUNNER = "freepistonstart.agents.training_run"   # the module whose sweep_run(cfg, run_dir, name) a worker runs
# Final-validation numbers aggregated across seeds: summary key -> record key.
AGGREGATED = {"final_success_rate": "success_rate", "final_median_start_s": "median_start_s",
              "final_mean_task_return": "mean_task_return"}


class SweepUsageError(ValueError):
    """A bad sweep argument or an existing sweep folder: one line, exit code 2."""


def seed_dir_name(seed: int) -> str:
    return f"seed{seed}"


def check_arguments(args: argparse.Namespace) -> None:
    if args.seed is not None:
        raise SweepUsageError("--seed and --seeds exclude each other; list every seed in --seeds")
    if len(set(args.seeds)) != len(args.seeds):
        raise SweepUsageError(f"--seeds must be distinct, got {' '.join(map(str, args.seeds))}")
    if min(args.seeds) < 0:
        raise SweepUsageError(f"--seeds must be >= 0, got {min(args.seeds)}")
    if args.workers is not None and args.workers < 1:
        raise SweepUsageError(f"--workers must be >= 1, got {args.workers}")
    if args.resume and args.overwrite:
        raise SweepUsageError("--resume and --overwrite exclude each other")


def check_folder(sweep_dir: Path, resume: bool, overwrite: bool) -> None:
    """Refuses an existing sweep folder unless --resume or --overwrite is given, and always one
    this project did not write (it has no manifest: nothing in it is ours to replace)."""
    if sweep_dir.is_symlink() or (sweep_dir.exists() and not sweep_dir.is_dir()):
        raise SweepUsageError(f"{sweep_dir} is not a folder (a link is never followed); pick "
                              "another --run-name")
    if not sweep_dir.exists() or not any(sweep_dir.iterdir()):
        return
    if not run_folder.has_manifest(sweep_dir):
        raise SweepUsageError(f"{sweep_dir} exists and holds no {run_folder.MANIFEST}: it was "
                              "not written by train.py, and is left alone; pick another "
                              "--run-name")
    if not (resume or overwrite):
        raise SweepUsageError(f"{sweep_dir} already exists; pass --resume (keep its finished "
                              "runs, continue the others from their last checkpoints) or "
                              "--overwrite (remove what train.py wrote there), or pick another "
                              "--run-name")


def prepare_folder(sweep_dir: Path, overwrite: bool, out: Path | None = None) -> None:
    """After check_folder and once Ray is up: --overwrite removes what the sweep and its runs
    wrote (their manifests, lg_env.tools.run_folder), only in a real folder directly inside ``out``
    (never a link, never anything outside); what else is there stays."""
    if overwrite and sweep_dir.exists():
        if out is not None and (sweep_dir.is_symlink()
                                or sweep_dir.resolve().parent != out.resolve()):
            raise SweepUsageError(f"--overwrite: {sweep_dir} is not a folder directly inside "
                                  f"{out}; nothing deleted")
        try:
            left = run_folder.remove_written(sweep_dir)
        except ValueError as err:
            raise SweepUsageError(f"--overwrite: {err}") from None
        if left:
            print(f"note: {sweep_dir}: kept {len(left)} path(s) train.py did not write "
                  f"(e.g. {left[0]})", file=sys.stderr)
    run_folder.Manifest(sweep_dir).folder.mkdir(parents=True, exist_ok=True)


def check_kept_configs(jobs: list["Job"]) -> None:
    """--resume: a finished run trained with another config than this sweep's is an error."""
    ignore = {"progress_bar"}
    for job in jobs:
        cfg = job.cfg
        record_file = job.run_dir / "record.json"
        if not record_file.is_file():
            continue
        kept_cfg = read_record(record_file).get("config")
        if ({k: v for k, v in kept_cfg.items() if k not in ignore}
                != {k: v for k, v in cfg.items() if k not in ignore}):
            raise SweepUsageError(f"{record_file.parent} was trained with another config; "
                                  "--resume needs the same --config and overrides (or pass "
                                  "--overwrite)")


def read_record(path: Path) -> dict[str, Any]:
    """A run's record.json; a corrupt or truncated one is one line naming it."""
    try:
        record = read_json(path, "run record")
    except CorruptFile as err:
        raise SweepUsageError(f"{err}; pass --overwrite to run the sweep again") from None
    if not isinstance(record, dict):
        raise SweepUsageError(f"{path}: not a run record (not a JSON object)")
    return record


def kept_record(run_dir: Path) -> dict[str, Any] | None:
    """The record of a finished run to keep, or None: an unfinished run (interrupted, or no
    record) continues from its last checkpoint (agents/training_run.py, resume)."""
    record_file = run_dir / "record.json"
    if record_file.is_file():
        record = read_record(record_file)
        if record.get("status", "finished") == "finished":
            return record
    return None


def run_entry(job: "Job", status: str, record: dict[str, Any] | None,
              error: str | None = None, task_wall_s: float | None = None) -> dict[str, Any]:
    entry: dict[str, Any] = {"seed": job.seed, "config": job.label, "run_dir": str(job.run_dir),
                             "status": status, "error": error}
    if record is not None:
        entry |= {"final_validation": record["final_validation"],
                  "best_validation": record["best_validation"],
                  "timesteps": record["timesteps"], "wall_s": record["wall_s"],
                  "eval_history": [{k: h[k] for k in ("step", "success_rate", "median_start_s",
                                                      "mean_task_return")}
                                   for h in record["eval_history"]]}
    if task_wall_s is not None:
        entry["task_wall_s"] = task_wall_s
    return entry


def aggregates_by_config(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts over every run, and per config (in the order given) the aggregates of its runs:
    runs of different configs are never pooled."""
    labels = list(dict.fromkeys(r["config"] for r in runs))
    return {"runs_finished": sum(bool(r.get("final_validation")) for r in runs),
            "runs_failed": sum(r["status"] == "failed" for r in runs),
            "by_config": {label: aggregates([r for r in runs if r["config"] == label])
                          for label in labels}}


def aggregates(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """IQM and 95 % bootstrap interval over the finished runs (None or absent values left
    out: a DAgger run's validation has no task return)."""
    finished = [r for r in runs if r.get("final_validation")]
    out: dict[str, Any] = {"runs_finished": len(finished), "runs_failed":
                           sum(r["status"] == "failed" for r in runs)}
    for name, key in AGGREGATED.items():
        values = [r["final_validation"][key] for r in finished
                  if r["final_validation"].get(key) is not None]
        point, ci = iqm_ci95(values) if values else (None, None)
        out[name] = {"iqm": point, "ci95": ci, "n": len(values),
                     "values": values}
    return out


def markdown_summary(summary: dict[str, Any]) -> str:
    sweep = summary["sweep"]
    several = len(sweep["configs"]) > 1
    lines = [f"# Sweep {sweep['name']}", "",
             f"`{' '.join(sweep['command'])}`: {len(summary['runs'])} runs of "
             f"{', '.join(sweep['configs'])}, {sweep['workers']} at a time on {sweep['nodes']} "
             f"node(s); wall {sweep.get('wall_s', '-')} s.", "",
             ("| config " if several else "") + "| seed | status | final success | final median "
             "start (s) | best success (step) | steps | learn wall (s) | error |",
             ("|---" if several else "") + "|---|---|---|---|---|---|---|---|"]
    for r in summary["runs"]:
        fv, bv = r.get("final_validation"), r.get("best_validation")
        success = "-" if not fv else f"{fv['success_rate']:.0%}"
        start = "-" if not fv or fv["median_start_s"] is None else f"{fv['median_start_s']:.3f}"
        best = "-"
        if bv:
            at = bv["step"] if "step" in bv else f"round {bv['round']}"   # DAgger keeps a round
            best = f"{bv['success_rate']:.0%} ({at})"
        learn = r["wall_s"]["learn"] if r.get("wall_s") else "-"
        lines.append((f"| {r['config']} " if several else "")
                     + f"| {r['seed']} | {r['status']} | {success} | {start} | {best} "
                     f"| {r.get('timesteps', '-')} | {learn} | {r['error'] or '-'} |")
    agg = summary["aggregates"]
    lines += ["", f"Across the {agg['runs_finished']} finished runs, per config (interquartile "
              "mean, 95 % bootstrap interval; lg_env.optimal.scores):", "",
              "| config | final validation | IQM | 95 % CI | runs |", "|---|---|---|---|---|"]
    for label, per in agg["by_config"].items():
        for name in AGGREGATED:
            a = per[name]
            ci = "-" if a["ci95"] is None else f"[{a['ci95'][0]:.3f}, {a['ci95'][1]:.3f}]"
            point = "-" if a["iqm"] is None else f"{a['iqm']:.3f}"
            lines.append(f"| {label} | {name.removeprefix('final_')} | {point} | {ci} "
                         f"| {a['n']} |")
    lines += ["", "Learning curves: learning_curves.png (median over seeds, interquartile band"
              + (", one colour per config)." if several else ").")]
    return "\n".join(lines) + "\n"


def plot_learning_curves(runs: list[dict[str, Any]], path: Path) -> Path | None:
    """Validation success and median start against steps, across seeds."""
    groups = {}
    for r in runs:
        if r.get("eval_history"):
            groups.setdefault(r["config"], []).append(r["eval_history"])
    if not groups:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (label, curves) in enumerate(groups.items()):
        colour = colours[k % len(colours)]
        name = f"{label}: " if len(groups) > 1 else ""
        steps = sorted(set.intersection(*[{h["step"] for h in c} for c in curves]))
        for ax, key in ((axes[0], "success_rate"), (axes[1], "median_start_s")):
            table = np.array([[next(h[key] for h in c if h["step"] == s) for s in steps]
                              for c in curves], dtype=float)   # None -> nan
            for row in table:
                ax.plot(steps, row, lw=0.6, color=colour, alpha=0.35)
            if steps and not np.all(np.isnan(table)):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)  # steps where no seed started
                    lo, mid, hi = np.nanpercentile(table, [25, 50, 75], axis=0)
                ax.fill_between(steps, lo, hi, color=colour, alpha=0.2,
                                label=f"{name}interquartile range over seeds")
                ax.plot(steps, mid, color=colour, lw=1.8,
                        label=f"{name}median of {len(curves)} seeds")
    for ax, label in ((axes[0], "validation success rate"),
                      (axes[1], "validation median start (s)")):
        if not ax.lines:
            ax.text(0.5, 0.5, "no validation start yet", transform=ax.transAxes, ha="center")
        ax.set_xlabel("environment steps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=8, loc="lower right")
    with run_folder.Manifest(path.parent).replaced(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def write_summary(sweep_dir: Path, summary: dict[str, Any]) -> None:
    """summary.json and summary.md, each atomically and listed in the sweep's manifest."""
    summary["aggregates"] = aggregates_by_config(summary["runs"])
    manifest = run_folder.Manifest(sweep_dir)
    manifest.write_json(sweep_dir / "summary.json", summary)
    manifest.write_text(sweep_dir / "summary.md", markdown_summary(summary))


@dataclass(frozen=True)
class Job:
    """One run of a sweep: a config (its label names its folder) and a seed."""

    label: str
    seed: int
    cfg: dict[str, Any]
    run_dir: Path


def config_labels(paths: list[Path]) -> list[str]:
    """The file stems of the configs; several configs need distinct stems (their folders)."""
    labels = [Path(p).stem for p in paths]
    if len(set(labels)) != len(labels):
        raise SweepUsageError(f"--config files need distinct names (each names a folder of the "
                              f"sweep), got {' '.join(map(str, paths))}")
    return labels


def make_jobs(args: argparse.Namespace, sweep_dir: Path) -> list[Job]:
    """Every (config, seed) run, configs in the order given; one config keeps the folder
    OUT/NAME/seed<N>/, several put each under OUT/NAME/<config stem>/seed<N>/."""
    paths = list(args.config)
    labels = config_labels(paths)
    jobs = []
    for path, label in zip(paths, labels):
        base = sweep_dir if len(paths) == 1 else sweep_dir / label
        for seed in args.seeds:
            try:
                cfg = load_config(path, {"seed": seed, "total_steps": args.total_steps,
                                         "n_envs": args.n_envs})
            except ConfigError as err:
                raise SweepUsageError(str(err) if len(paths) == 1 else f"{path}: {err}") from None
            cfg["progress_bar"] = False          # several runs share the terminal
            jobs.append(Job(label, seed, cfg, base / seed_dir_name(seed)))
    return jobs


def run_sweep(args: argparse.Namespace, runner: str = RUNNER,
              say: Callable[[str], None] = lambda m: print(m, flush=True)) -> dict[str, Any]:
    """The sweep of args.config x args.seeds; returns the summary (also written to OUT/NAME/).
    ``runner``: the module (or a script's path) whose ``sweep_run`` each task calls."""
    check_arguments(args)
    if args.run_name is not None:
        try:
            check_run_name(args.run_name)
        except ValueError as err:
            raise SweepUsageError(str(err)) from None
    name = args.run_name or ("ppo_sweep_" + datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S"))
    sweep_dir = args.out / name
    jobs = make_jobs(args, sweep_dir)
    check_folder(sweep_dir, args.resume, args.overwrite)
    if args.resume:
        check_kept_configs(jobs)

    t0 = time.perf_counter()
    cluster, warm = start(args.address, args.workers, warm_ups=STARTER_WARM_UPS)
    prepare_folder(sweep_dir, args.overwrite, args.out)
    kept = [kept_record(job.run_dir) for job in jobs]
    warm_s = ", ".join(f"{w['seconds']:.1f} s" for w in warm)
    configs = [str(p) for p in args.config]
    say(f"{PROG}: sweep {name}: {len(configs)} config(s) x {len(args.seeds)} seeds, "
        f"{cluster.workers} at a time on {cluster.nodes} node(s) ({cluster.cpus:.0f} CPUs); "
        f"compiled core ready on every node ({warm_s})")
    summary: dict[str, Any] = {
        "sweep": run_record(name=name, command=[PROG, *sys.argv[1:]], config=configs[0],
                            configs=configs, seeds=args.seeds, workers=cluster.workers,
                            nodes=cluster.nodes, cluster_cpus=cluster.cpus,
                            address=cluster.address, connect_s=cluster.connect_s,
                            numba_warm=warm),
        "runs": [run_entry(job, "kept", record) if record is not None else
                 run_entry(job, "pending", None) for job, record in zip(jobs, kept)],
    }
    manifest = run_folder.Manifest(sweep_dir)
    todo = [k for k, record in enumerate(kept) if record is None]
    for k in todo:      # listed before a worker writes there: the run's own manifest follows
        manifest.add_folder(jobs[k].run_dir)
    write_summary(sweep_dir, summary)

    def finished(outcome: TaskOutcome) -> None:
        k = todo[outcome.index]
        job = jobs[k]
        entry = (run_entry(job, "ok", outcome.value, task_wall_s=outcome.wall_s)
                 if outcome.error is None else
                 run_entry(job, "failed", None, outcome.error, outcome.wall_s))
        if outcome.attempts > 1:
            entry["attempts"] = outcome.attempts
        summary["runs"][k] = entry
        write_summary(sweep_dir, summary)
        what = f"{job.label} seed {job.seed}" if len(configs) > 1 else f"seed {job.seed}"
        again = (f" (run {outcome.attempts} times: a worker died under it)"
                 if outcome.attempts > 1 and outcome.error is None else "")
        say(f"{PROG}: {what}: {entry['status']}{again}"
            + (f" ({outcome.error})" if outcome.error else
               f", final validation success {entry['final_validation']['success_rate']:.0%}"))

    resume = (True,) if args.resume else ()     # an unfinished run continues (training_run)
    try:
        with raising():      # SIGINT / SIGTERM: the summary says which runs finished
            run_tasks(call_script, [(str(runner), "sweep_run", jobs[k].cfg,
                                     str(jobs[k].run_dir), seed_dir_name(jobs[k].seed), *resume)
                                    for k in todo],
                      cluster.workers, finished,
                      cpus_per_task=max(job.cfg["torch_threads"] for job in jobs),
                      again=lambda a: ("freepistonstart.sweep", "run_again", a[0], *a[2:]))
    except Interrupted as err:
        for k in todo:
            if summary["runs"][k]["status"] == "pending":
                summary["runs"][k]["status"] = "interrupted"
        summary["sweep"] |= {"status": "interrupted", "signal": err.name,
                             "wall_s": round(time.perf_counter() - t0, 1)}
        write_summary(sweep_dir, summary)
        raise SweepInterrupted(err.signum, summary) from None
    summary["sweep"]["status"] = "finished"
    summary["sweep"]["wall_s"] = round(time.perf_counter() - t0, 1)
    write_summary(sweep_dir, summary)
    plot_learning_curves(summary["runs"], sweep_dir / "learning_curves.png")
    return summary


class SweepInterrupted(Interrupted):
    """A sweep stopped by a signal; ``summary`` (also in summary.json) marks the runs that did
    not finish "interrupted"."""

    def __init__(self, signum: int, summary: dict[str, Any]) -> None:
        super().__init__(signum)
        self.summary = summary


def run_again(runner: str, cfg: dict[str, Any], run_dir: str, name: str,
              resume: bool = False) -> dict[str, Any]:
    """In a worker: a sweep run whose worker died under it, from its start, as the serial run
    is. The lost attempt's folder (a real folder the sweep gave that run, never a link) is
    removed first: its checkpoints and policy files belong to no finished run. Only what the
    attempt wrote goes (its manifest, lg_env.tools.run_folder)."""
    folder = Path(run_dir)
    if run_folder.has_manifest(folder) and not folder.is_symlink():
        run_folder.remove_written(folder)
    return call_script(runner, "sweep_run", cfg, run_dir, name)


def main(args: argparse.Namespace, runner: str = RUNNER) -> int:
    """train.py --seeds: 0 if every run finished, 1 if some failed (see summary.json), 2 for a
    bad argument."""
    try:
        summary = run_sweep(args, runner)
    except (SweepUsageError, RayUnavailable) as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    except SweepInterrupted as stopped:
        runs = stopped.summary["runs"]
        done = sum(r["status"] in ("ok", "kept", "failed") for r in runs)
        print(f"{PROG}: sweep interrupted by {stopped.name}: {done} of {len(runs)} runs "
              f"finished, the others marked interrupted in "
              f"{args.out / stopped.summary['sweep']['name']}/summary.json; continue with "
              "--resume", file=sys.stderr)
        return stopped.exit_code
    except KeyboardInterrupt as err:     # before the runs started (Ray starting, ...)
        print(f"{PROG}: sweep interrupted by {signal_name(err)} before its runs started",
              file=sys.stderr)
        return exit_code(err)
    agg = summary["aggregates"]
    sweep_dir = args.out / summary["sweep"]["name"]
    rates = []
    for label, per in agg["by_config"].items():
        rate = per["final_success_rate"]
        ci = "" if rate["ci95"] is None else f" [{rate['ci95'][0]:.2f}, {rate['ci95'][1]:.2f}]"
        iqm = "-" if rate["iqm"] is None else f"{rate['iqm']:.3f}"
        rates.append((f"{label} " if len(agg["by_config"]) > 1 else "") + f"{iqm}{ci}")
    print(f"{PROG}: sweep done: {agg['runs_finished']} finished, {agg['runs_failed']} failed; "
          f"final validation success IQM {'; '.join(rates)}; wall {summary['sweep']['wall_s']} s "
          f"-> {sweep_dir}/summary.md")
    return 0 if agg["runs_failed"] == 0 else 1
