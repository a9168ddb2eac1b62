"""Train PPO (stable-baselines3) to start the free-piston engine: ``python train.py``.

Reads a training config (default ``configs/train/ppo.yaml``), trains on the shaped task, evaluates
the deterministic policy on a held-out, fixed set of reset seeds of the nominal task every
``eval.every_steps`` steps, and writes the run folder ``runs/<name>/`` (policies, statistics,
checkpoints, TensorBoard logs, the resolved config and record.json; agents/training_run.py lists
them). The steps of a run, top to bottom, are agents/training_run.py's ``train_run``; the config,
environments, model and validation it builds on are agents/training.py.

Overrides: --config FILE --seed N --total-steps N --n-envs N --run-name NAME --out DIR.
Sweeps: ``--seeds 0 1 2 ... [--workers N] [--address HOST:PORT]`` runs one run per seed as Ray
tasks into OUT/NAME/seed<N>/ and writes OUT/NAME/summary.json, summary.md and
learning_curves.png (lg_env.sweep; README, "Sweeps on Ray"); ``--config A.yaml B.yaml --seeds
...`` runs every config with every seed, into OUT/NAME/<config stem>/seed<N>/.
A bad config (unknown key, wrong type, missing file, invalid env argument) prints one line and
exits with code 2.
"""

from __future__ import annotations

import time

T_LAUNCH = time.perf_counter()  # wall time is reported from here (imports and numba included)

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

try:
    import torch  # noqa: E402,F401
    import stable_baselines3  # noqa: E402,F401
except ImportError as _missing:   # the environment-only install: say what to install
    print(f"train.py: error: {_missing.name} is not installed; training needs the train extra: "
          'pip install torch==2.13.0 -e ".[train]" (see README, "Set-up")', file=sys.stderr)
    sys.exit(2)

# One run (train, validate, save, record) and the config it reads: importable from the package,
# so a sweep's and a search's workers run the same code (agents/training_run.py, training.py).
from agents.training import ConfigError, load_config  # noqa: E402
from agents.training_run import default_run_name, train_run  # noqa: E402

DEFAULT_CONFIG = Path(__file__).resolve().parent / "configs" / "train" / "ppo.yaml"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, nargs="+", default=[DEFAULT_CONFIG],
                        metavar="FILE", help="training config; with --seeds, several configs "
                        "sweep every config over every seed")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--total-steps", type=int)
    parser.add_argument("--n-envs", type=int)
    parser.add_argument("--run-name")
    parser.add_argument("--out", type=Path, default=Path("runs"))
    parser.add_argument("--no-progress-bar", action="store_true")
    sweep = parser.add_argument_group("sweeps on Ray (README, \"Sweeps on Ray\"; extra: sweep)")
    sweep.add_argument("--seeds", type=int, nargs="+", metavar="N",
                       help="one run per seed as Ray tasks, into OUT/NAME/seed<N>/, with "
                       "OUT/NAME/summary.json and summary.md")
    sweep.add_argument("--workers", type=int, metavar="N",
                       help="runs at a time (default: every CPU of the machine or cluster)")
    sweep.add_argument("--address", metavar="HOST:PORT",
                       help="a running Ray cluster (default: $RAY_ADDRESS, else an embedded "
                       "local one)")
    sweep.add_argument("--resume", action="store_true",
                       help="keep the finished runs of an existing sweep, rerun the others")
    sweep.add_argument("--overwrite", action="store_true",
                       help="delete an existing OUT/NAME/ first")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.seeds is not None:
        from lg_env.sweep import main as sweep_main   # Ray is imported only for a sweep
        return sweep_main(args)
    for flag in ("workers", "address", "resume", "overwrite"):
        if getattr(args, flag) not in (None, False):
            print(f"train.py: error: --{flag} needs --seeds (a sweep)", file=sys.stderr)
            return 2
    if len(args.config) > 1:
        print("train.py: error: several --config files need --seeds (a sweep over configs "
              "and seeds)", file=sys.stderr)
        return 2
    # 1. Config, environments and model: any error here is the config's, reported in one line.
    try:
        cfg = load_config(args.config[0], {"seed": args.seed, "total_steps": args.total_steps,
                                        "n_envs": args.n_envs})
        if args.no_progress_bar:
            cfg["progress_bar"] = False
        name = args.run_name or default_run_name(cfg["seed"])
        train_run(cfg, args.out / name, name, T_LAUNCH)
    except ConfigError as err:
        print(f"train.py: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
