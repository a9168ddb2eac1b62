"""How well, and how fast, does the rig observer identify the plant, and what is each part worth?

Energy shaping behind the rig observer (agents/encoder_observer.py, agents/rig_identification.py)
on generalisation-rig plants, validation seeds only: episode k of base seed 7 with the
generalisation-rig scenario's seed index (evaluate.py's test episodes are base seed 0).

    python -m research.rig_identification --episodes 100 --json docs/results/rig_identification.json

Prints (1) after the n-th fit of an episode, the median absolute error of each estimate against
the episode's true plant, beside the data sheet's; (2) starts out of --episodes for the observer
with each part of the identification, the reversal hold and the rig aim dropped in turn.
"""

from __future__ import annotations

import argparse
import sys
import time

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents import catalogue
from freepistonstart.agents.encoder_observer import REVERSAL_M, RigObserver
from freepistonstart.agents.episode import play_episode
from freepistonstart.agents.rig_identification import PARTS
from freepistonstart.benchmark import drive_settings
from lg_env import scenarios
from lg_env.tools.atomic_files import write_json
from lg_env.config import load_plant_config
from lg_env.tools.run_record import package_versions

BASE_SEED = 7
ESTIMATES = {"mass": ("translator_mass", 1.0), "friction": ("coulomb_friction", 1.0),
             "cogging_peak": ("cogging_peak", 1.0), "clearance": ("clearance_length", 1e3),
             "index": ("polytropic_index", 1.0)}       # estimate -> (plant parameter, to its unit)
VARIANTS = {    # name -> (identify parts, reversal hold m, aim fraction)
    "all parts, hold, aim 0.3": (PARTS, REVERSAL_M, catalogue.RIG_AIM_FRACTION),
    "data sheet, no hold, aim 0.5 (1.0.0)": (None, 0.0, 0.5),
    "all parts, no hold, aim 0.5": (PARTS, 0.0, 0.5),
    "no charge": (("mechanics", "gas"), REVERSAL_M, catalogue.RIG_AIM_FRACTION),
    "no gas": (("mechanics", "charge"), REVERSAL_M, catalogue.RIG_AIM_FRACTION),
    "no mechanics": (("gas", "charge"), REVERSAL_M, catalogue.RIG_AIM_FRACTION),
    "no hold": (PARTS, 0.0, catalogue.RIG_AIM_FRACTION),
    "aim 0.5": (PARTS, REVERSAL_M, 0.5),
}


def make(env, parts, reversal_m: float, aim: float) -> RigObserver:
    u, nominal = env.unwrapped, load_plant_config()
    drive = drive_settings(u)
    starter = catalogue._energy_shaping(nominal, drive, aim_fraction=aim)
    return RigObserver(starter, nominal, drive.control_period_s, drive.delay_periods,
                       identify=parts, reversal_m=reversal_m, commutation=drive.commutation)


def convergence(env, seeds: list[int]) -> dict[str, list]:
    """Per fit number n (1, 2, ...): each estimate's absolute error on every episode."""
    observer = make(env, *VARIANTS["all parts, hold, aim 0.3"])
    ident = observer.identifier
    errors: dict[int, dict[str, list[float]]] = {}
    sheet = {name: [] for name in ESTIMATES}
    fit = ident._fit

    def recording_fit() -> None:
        before = ident.estimate.fits
        fit()
        if ident.estimate.fits > before:
            row = errors.setdefault(ident.estimate.fits, {name: [] for name in ESTIMATES})
            for name, (param, unit) in ESTIMATES.items():
                row[name].append(abs(getattr(ident.estimate, name) * unit
                                     - env.unwrapped.config.values[param]))
    ident._fit = recording_fit
    nominal = load_plant_config().values
    for seed in seeds:
        play_episode(env, observer, seed)
        for name, (param, _) in ESTIMATES.items():
            sheet[name].append(abs(nominal[param] - env.unwrapped.config.values[param]))
    table = {"data sheet": {n: float(np.median(v)) for n, v in sheet.items()}}
    for n in sorted(errors):
        table[f"fit {n}"] = {name: float(np.median(v)) for name, v in errors[n].items()}
        table[f"fit {n}"]["episodes"] = len(errors[n]["mass"])
    return table


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--json", default=None)
    ap.add_argument("--scenario", default="generalization_rig", choices=["generalization_rig", "rig"])
    ap.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS),
                    metavar="NAME", help="variants to play (default: all)")
    ap.add_argument("--no-convergence", action="store_true", help="skip the convergence table")
    args = ap.parse_args(argv)
    env = gym.make(scenarios.get(args.scenario).env_id)
    seeds = scenarios.episode_seeds(BASE_SEED, args.scenario, args.episodes)
    t0 = time.perf_counter()
    table = {} if args.no_convergence else convergence(env, seeds)
    if table:
        print("median absolute error (kg, N, N, mm, -):")
    for row, values in table.items():
        print(f"  {row:11s} " + "  ".join(f"{k} {v:.3g}" for k, v in values.items()))
    starts, times = {}, {}
    for name in args.variants:
        observer = make(env, *VARIANTS[name])
        infos = [play_episode(env, observer, s) for s in seeds]
        starts[name] = sum(bool(i["is_success"]) for i in infos)
        # time to start per episode (None: no start), for paired comparisons between variants
        times[name] = [float(i["sim_time_s"]) if i["is_success"] else None for i in infos]
        print(f"  {name:38s} {starts[name]}/{len(seeds)}", flush=True)
    if args.json:
        record = {"command": " ".join(["python -m research.rig_identification", *sys.argv[1:]]), "scenario": args.scenario,
                  "base_seed": BASE_SEED, "episodes": args.episodes,
                  "median_abs_error": table, "starts": starts, "time_to_start_s": times,
                  "wall_s": time.perf_counter() - t0, "versions": package_versions()}
        write_json(args.json, record, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
