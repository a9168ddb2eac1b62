"""Hyperparameter search for train.py with Ray Tune and its Optuna searcher (TPE):

    python -m freepistonstart.tune --trials 20 --total-steps 200000 --workers 2 --run-name tune1
    python -m freepistonstart.tune --address HEAD:6379 --trials 100 --out /shared/runs ...   # a cluster

Each trial is one training run (agents/training_run.py, the same code as ``python train.py``) of
``--config`` with the trial's values of the keys in ``--space`` (configs/tune/ppo_space.yaml:
config key -> distribution), into OUT/NAME/runs/<trial id>/. Its objective is the final
validation's ``objective`` = success rate - 0.1 x median start in seconds (among equal success
rates the faster starter wins; 0 % success scores 0 - 0.1 x the 2 s limit). Ray Tune keeps the
experiment in OUT/NAME/; ``--resume --run-name NAME`` continues it (``Tuner.restore``: finished
trials kept, the search's own trial count); Ray Tune's state there is pickled, so resuming
unpickles it, and only a folder that this tool created (it holds freepistonstart_tune.json) and
that belongs to you is resumed. The search loop is Ray Tune's and the sampler
Optuna's, nothing of ours. OUT/NAME/trials.json lists every trial (values, objective,
run folder, error) and the best; on a cluster OUT must be a path every node sees (NFS).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from lg_env.config import read_yaml
from lg_env.tools.distributed import RayUnavailable, import_ray, start
from lg_env.tools.run_record import check_run_name, run_record
from freepistonstart.workers import STARTER_WARM_UPS
from lg_env.tools import atomic_files

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SPACE = ROOT / "configs" / "tune" / "ppo_space.yaml"
DEFAULT_CONFIG = ROOT / "configs" / "train" / "ppo.yaml"
DISTRIBUTIONS = ("loguniform", "uniform", "randint", "choice")
START_PENALTY_PER_S = 0.1
# Written into OUT/NAME when a search starts; --resume unpickles only a folder holding it.
MARKER = "freepistonstart_tune.json"
MARKER_FORMAT = "freepistonstart-tune/1"


class TuneUsageError(ValueError):
    """One line, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    def error(self, message: str):
        raise TuneUsageError(message)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = OneLineParser(prog="python -m freepistonstart.tune", description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG)
    p.add_argument("--space", type=Path, default=DEFAULT_SPACE)
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--total-steps", type=int, help="training steps per trial (default: config's)")
    p.add_argument("--seed", type=int, help="training seed of every trial (default: config's)")
    p.add_argument("--workers", type=int, help="trials at a time (default: every CPU)")
    p.add_argument("--address", metavar="HOST:PORT")
    p.add_argument("--out", type=Path, default=Path("runs"))
    p.add_argument("--run-name", default=None)
    p.add_argument("--resume", action="store_true",
                   help="continue the search in OUT/NAME (Ray Tune's Tuner.restore: finished "
                   "trials kept, unfinished and errored ones run again)")
    args = p.parse_args(argv)
    for flag in ("trials", "workers", "total_steps"):
        value = getattr(args, flag)
        if value is not None and value < 1:
            raise TuneUsageError(f"--{flag.replace('_', '-')} must be >= 1, got {value}")
    return args


def read_space(path: Path) -> dict[str, tuple[str, list]]:
    """config key -> (distribution, arguments), checked."""
    try:
        raw = read_yaml(path, "search space")
    except ValueError as err:
        raise TuneUsageError(str(err)) from None
    if not isinstance(raw, dict) or not raw:
        raise TuneUsageError(f"{path} must map config keys to distributions")
    space = {}
    for key, spec in raw.items():
        if not (isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in DISTRIBUTIONS
                and isinstance(next(iter(spec.values())), list)):
            raise TuneUsageError(f"{path}: {key}: give one of {', '.join(DISTRIBUTIONS)} "
                                 f"with a list, e.g. {{uniform: [0.1, 0.3]}}; got {spec!r}")
        (kind, values), = spec.items()
        space[key] = (kind, values)
    return space


def tune_space(space: dict[str, tuple[str, list]]) -> dict[str, Any]:
    from ray import tune
    make = {"loguniform": tune.loguniform, "uniform": tune.uniform, "randint": tune.randint,
            "choice": lambda *v: tune.choice(list(v))}
    return {key: make[kind](*values) for key, (kind, values) in space.items()}


def with_values(cfg: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """cfg with "section.key" -> value set (numbers as plain Python types)."""
    out = copy.deepcopy(cfg)
    for dotted, value in values.items():
        *sections, key = dotted.split(".")
        where = out
        for section in sections:
            where = where.setdefault(section, {})
        where[key] = value.item() if hasattr(value, "item") else value
    return out


def objective(final_validation: dict[str, Any], time_limit_s: float = 2.0) -> float:
    start = final_validation["median_start_s"]
    return final_validation["success_rate"] - START_PENALTY_PER_S * (
        time_limit_s if start is None else start)


def run_trial(values: dict[str, Any], base: dict[str, Any], runs_dir: str) -> None:
    """A Ray Tune function trainable: one training run with these values; reports once."""
    from ray import tune

    from freepistonstart.agents.training import SCHEMA, check_section
    from freepistonstart.agents.training_run import sweep_run
    cfg = with_values(base, values)
    check_section(cfg, SCHEMA, "")
    trial_id = tune.get_context().get_trial_id()
    record = sweep_run(cfg, str(Path(runs_dir) / trial_id), trial_id)
    final = record["final_validation"]
    tune.report({"objective": objective(final), "success_rate": final["success_rate"],
                 "median_start_s": final["median_start_s"], "run_dir":
                 str(Path(runs_dir) / trial_id), "timesteps": record["timesteps"]})


def search(args: argparse.Namespace) -> dict[str, Any]:
    from freepistonstart.agents.training import SCHEMA, ConfigError, load_config
    space = read_space(args.space)
    try:
        base = load_config(args.config, {"total_steps": args.total_steps, "seed": args.seed})
        for key in space:   # every searched key must be one train.py knows
            section = SCHEMA
            for part in key.split("."):
                if not isinstance(section, dict) or part not in section:
                    raise ConfigError(f"{args.space}: unknown config key '{key}'")
                section = section[part]
    except ConfigError as err:
        raise TuneUsageError(str(err)) from None
    base["progress_bar"] = False
    if args.resume and not args.run_name:
        raise TuneUsageError("--resume needs the --run-name of the search to continue")
    if args.run_name is not None:
        try:
            check_run_name(args.run_name)
        except ValueError as err:
            raise TuneUsageError(str(err)) from None
    name = args.run_name or "tune_" + time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    out = args.out.resolve()
    if (out / name).exists() and not args.resume:
        raise TuneUsageError(f"{out / name} already exists; pass --resume to continue it, or "
                             "pick another --run-name")
    if args.resume:
        check_resumable(out / name)
    runs_dir = out / name / "runs"

    import_ray()
    try:
        from ray import tune
        from ray.tune.search.optuna import OptunaSearch
    except ImportError as err:      # Ray alone (the parallel extra) has no Tune
        raise RayUnavailable(f"the search needs Ray Tune and Optuna ({err}): "
                             'pip install -e ".[sweep]"') from None

    t0 = time.perf_counter()
    cluster, warm = start(args.address, args.workers, warm_ups=STARTER_WARM_UPS)
    trainable = tune.with_resources(
        tune.with_parameters(run_trial, base=base, runs_dir=str(runs_dir)), {"cpu": 1})
    if args.resume:
        print(f"freepistonstart.tune: resuming {out / name}: Ray Tune unpickles its saved state "
              "(tuner.pkl and the trials'), which runs any code in it", file=sys.stderr)
        tuner = tune.Tuner.restore(str(out / name), trainable=trainable, resume_errored=True)
    else:
        (out / name).mkdir(parents=True)
        atomic_files.write_text((out / name / MARKER), json.dumps({"format": MARKER_FORMAT}) + "\n")
        tuner = tune.Tuner(
            trainable, param_space=tune_space(space),
            tune_config=tune.TuneConfig(
                search_alg=OptunaSearch(metric="objective", mode="max", seed=base["seed"]),
                num_samples=args.trials, max_concurrent_trials=cluster.workers),
            run_config=tune.RunConfig(storage_path=str(out), name=name, verbose=1))
    grid = tuner.fit()
    trials = []
    for result in grid:
        m = result.metrics or {}
        trials.append({"trial_id": m.get("trial_id") or Path(result.path).name,
                       "values": {k: result.config[k] for k in space},
                       "objective": m.get("objective"), "success_rate": m.get("success_rate"),
                       "median_start_s": m.get("median_start_s"), "run_dir": m.get("run_dir"),
                       "error": None if result.error is None else
                       str(result.error).strip().splitlines()[-1]})
    finished = [t for t in trials if t["objective"] is not None]
    best = max(finished, key=lambda t: t["objective"]) if finished else None
    summary = run_record(command=["python", "-m", "freepistonstart.tune", *sys.argv[1:]],
                         config=str(args.config), space={k: {kind: v} for k, (kind, v)
                                                         in space.items()},
                         trials_requested=args.trials, workers=cluster.workers,
                         nodes=cluster.nodes, numba_warm=warm,
                         wall_s=round(time.perf_counter() - t0, 1), trials=trials, best=best)
    atomic_files.write_text((out / name / "trials.json"), json.dumps(summary, indent=1))
    return summary


def check_resumable(folder: Path) -> None:
    """Refuse a folder to resume unless this tool created it and it is yours: resuming
    unpickles Ray Tune's state in it, so a folder from anyone else could run their code."""
    if not (folder / "tuner.pkl").is_file():
        raise TuneUsageError(f"no search to resume in {folder}")
    marker = folder / MARKER
    try:
        ok = json.loads(marker.read_text(encoding="utf-8")).get("format") == MARKER_FORMAT
    except (OSError, ValueError, AttributeError):
        ok = False
    if not ok:
        raise TuneUsageError(f"{folder} was not created by freepistonstart.tune (no {MARKER}); resuming "
                             "unpickles its tuner state, which could run any code, so only "
                             "folders this tool wrote are resumed")
    for path in (folder, folder / "tuner.pkl", marker):
        if path.is_symlink() or (hasattr(os, "getuid") and path.lstat().st_uid != os.getuid()):
            raise TuneUsageError(f"{path} is a link or another user's; resuming unpickles the "
                                 "tuner state, so only your own folders are resumed")


def main(argv: list[str] | None = None) -> int:
    try:
        summary = search(parse_args(argv))
    except (TuneUsageError, RayUnavailable) as err:
        print(f"freepistonstart.tune: error: {err}", file=sys.stderr)
        return 2
    best = summary["best"]
    failed = sum(t["error"] is not None for t in summary["trials"])
    print(f"freepistonstart.tune: {len(summary['trials'])} trials ({failed} failed); best: "
          + ("none" if best is None else f"objective {best['objective']:.3f} with {best['values']}"
             f" -> {best['run_dir']}"))
    return 0 if best is not None else 1


if __name__ == "__main__":
    sys.exit(main())
