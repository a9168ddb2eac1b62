"""Train PPO (stable-baselines3) to start the free-piston engine: ``freepiston-train``.

The same command as ``python train.py`` in a checkout (train.py there is a shim of this module).

Reads a training config (default ``configs/train/ppo.yaml``, shipped in the package), trains on the shaped task, evaluates
the deterministic policy on a held-out, fixed set of reset seeds of the nominal task every
``eval.every_steps`` steps, and writes the run folder ``runs/<name>/`` (policies, statistics,
checkpoints, TensorBoard logs, the resolved config and record.json; agents/training_run.py lists
them). The steps of a run, top to bottom, are agents/training_run.py's ``train_run``; the config,
environments, model and validation it builds on are agents/training.py.

Overrides: --config FILE --seed N --total-steps N --n-envs N --run-name NAME --out DIR.
Sweeps: ``--seeds 0 1 2 ... [--workers N] [--address HOST:PORT]`` runs one run per seed as Ray
tasks into OUT/NAME/seed<N>/ and writes OUT/NAME/summary.json, summary.md and
learning_curves.png (freepistonstart.sweep; docs/guide/sweeps.md); ``--config A.yaml B.yaml --seeds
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
from typing import TYPE_CHECKING  # noqa: E402

from lg_env import __version__  # noqa: E402
from lg_env.config import configs_dir  # noqa: E402

# One run (train, validate, save, record) and the config it reads live in the package, so a
# sweep's and a search's workers run the same code (agents/training_run.py, agents/training.py).
# They need torch and stable-baselines3 (the train extra) and take seconds to import, so they
# are imported on first use (a training run, or ``train.load_config`` & co. as the tests use
# them): --help and --version answer at once, also without the train extra.
_TRAINING = {"ConfigError": "freepistonstart.agents.training", "load_config": "freepistonstart.agents.training",
             "default_run_name": "freepistonstart.agents.training_run", "train_run": "freepistonstart.agents.training_run"}

if TYPE_CHECKING:   # bound at run time by _import_training
    from freepistonstart.agents.training import ConfigError, load_config
    from freepistonstart.agents.training_run import default_run_name, train_run


def missing_training_packages() -> str | None:
    """The first of torch, stable_baselines3 that is not installed, or None."""
    import importlib.util
    return next((m for m in ("torch", "stable_baselines3")
                 if importlib.util.find_spec(m) is None), None)


def _import_training() -> None:
    """Bind the training functions as this module's globals (kept if already set, e.g. by a
    test's monkeypatch)."""
    import importlib
    for name, module in _TRAINING.items():
        if name not in globals():
            globals()[name] = getattr(importlib.import_module(module), name)


def __getattr__(name: str):
    if name in _TRAINING:
        _import_training()
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

# The package's copy of configs/train/ppo.yaml (the checkout's configs/ in an editable install).
DEFAULT_CONFIG = configs_dir() / "train" / "ppo.yaml"


def default_config_values() -> dict:
    """The default config's top-level values, for --help (read, not copied, so it cannot drift)."""
    import yaml
    try:
        values = yaml.safe_load(DEFAULT_CONFIG.read_text())
    except (OSError, yaml.YAMLError):
        values = None
    return values if isinstance(values, dict) else {}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    cfg = default_config_values()
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--config", type=Path, nargs="+", default=[DEFAULT_CONFIG],
                        metavar="FILE", help="training config; with --seeds, several configs "
                        "sweep every config over every seed (default: the shipped "
                        "configs/train/ppo.yaml)")
    parser.add_argument("--seed", type=int, metavar="N",
                        help=f"seed of the run (default: the config's seed; {cfg.get('seed')} in "
                        "ppo.yaml)")
    parser.add_argument("--total-steps", type=int, metavar="N",
                        help="environment steps to train (default: the config's total_steps; "
                        f"{cfg.get('total_steps')} in ppo.yaml)")
    parser.add_argument("--n-envs", type=int, metavar="N",
                        help="parallel training environments (default: the config's n_envs; "
                        f"{cfg.get('n_envs')} in ppo.yaml)")
    parser.add_argument("--run-name", metavar="NAME",
                        help="the run folder's name under --out (default: ppo_seed<SEED>_<UTC date-time>; "
                        "a sweep's: ppo_sweep_<UTC date-time>)")
    parser.add_argument("--out", type=Path, default=Path("runs"), metavar="DIR",
                        help="folder of the run folders (default: runs/)")
    parser.add_argument("--no-progress-bar", action="store_true",
                        help="no progress bar (default: off, the config's progress_bar decides; "
                        f"{cfg.get('progress_bar')} in ppo.yaml)")
    sweep = parser.add_argument_group("sweeps on Ray (docs/guide/sweeps.md; extra: sweep)")
    sweep.add_argument("--seeds", type=int, nargs="+", metavar="N",
                       help="one run per seed as Ray tasks, into OUT/NAME/seed<N>/, with "
                       "OUT/NAME/summary.json and summary.md (default: none, one run in this process)")
    sweep.add_argument("--workers", type=int, metavar="N",
                       help="runs at a time (default: every CPU of the machine or cluster)")
    sweep.add_argument("--address", metavar="HOST:PORT",
                       help="a running Ray cluster (default: $RAY_ADDRESS, else an embedded "
                       "local one)")
    folder = parser.add_argument_group("an existing run or sweep folder OUT/NAME/")
    folder.add_argument("--resume", action="store_true",
                        help="continue an unfinished run from its last checkpoint; in a sweep, "
                        "keep the finished runs and continue the others (default: off, an "
                        "unfinished folder is refused)")
    folder.add_argument("--overwrite", action="store_true",
                        help="remove what train.py wrote in OUT/NAME/ first (the files its "
                        "manifest.txt lists, nothing else) (default: off)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    missing = missing_training_packages()
    if missing is not None:
        print(f"train.py: error: {missing} is not installed; training needs the train extra: "
              'pip install torch==2.13.0 "freepistonstart[train]" (in a checkout: '
              'pip install torch==2.13.0 -e ".[train]"; see README, "Install")', file=sys.stderr)
        return 2
    if args.run_name is not None:
        from lg_env.tools.run_record import check_run_name
        try:
            check_run_name(args.run_name)
        except ValueError as err:
            print(f"train.py: error: {err}", file=sys.stderr)
            return 2
    if args.resume and args.overwrite:
        print("train.py: error: --resume and --overwrite exclude each other", file=sys.stderr)
        return 2
    from lg_env.tools.atomic_files import NotWritable, check_writable
    try:       # before any work: a run of hours must not fail at its first write
        check_writable(args.out, "--out", folder=True)
    except NotWritable as err:
        print(f"train.py: error: {err}", file=sys.stderr)
        return 2
    _import_training()
    if args.seeds is not None:
        from freepistonstart.sweep import main as sweep_main   # Ray is imported only for a sweep
        return sweep_main(args)
    for flag in ("workers", "address"):
        if getattr(args, flag) not in (None, False):
            print(f"train.py: error: --{flag} needs --seeds (a sweep)", file=sys.stderr)
            return 2
    if len(args.config) > 1:
        print("train.py: error: several --config files need --seeds (a sweep over configs "
              "and seeds)", file=sys.stderr)
        return 2
    # 1. Config, environments and model: any error here is the config's, reported in one line.
    # A SIGINT / SIGTERM ends training between two steps with the run so far saved.
    from lg_env.tools.interruption import StopRequest, exit_code, signal_name
    from freepistonstart.agents.training_run import RunInterrupted
    name = args.run_name
    try:
        with StopRequest() as stop:
            cfg = load_config(args.config[0], {"seed": args.seed, "total_steps": args.total_steps,
                                            "n_envs": args.n_envs})
            if args.no_progress_bar:
                cfg["progress_bar"] = False
            name = args.run_name or default_run_name(cfg["seed"])
            train_run(cfg, args.out / name, name, T_LAUNCH, resume=args.resume,
                      overwrite=args.overwrite, stop=stop)
    except ConfigError as err:
        print(f"train.py: error: {err}", file=sys.stderr)
        return 2
    except RunInterrupted as stopped:
        print(f"train.py: interrupted by {stopped.name} at step {stopped.step}: the model so "
              f"far is {stopped.run_dir}/interrupted_model.zip (record.json marked "
              f"interrupted); continue with --resume", file=sys.stderr)
        return stopped.exit_code
    except KeyboardInterrupt as err:   # a second signal, or one outside training
        where = "" if name is None else f"; {args.out / name} keeps its last checkpoint"
        print(f"train.py: interrupted by {signal_name(err)}{where}", file=sys.stderr)
        return exit_code(err)
    return 0


if __name__ == "__main__":
    sys.exit(main())
