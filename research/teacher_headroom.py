"""Is there a better teacher to distil? Energy shaping built from each episode's *true* plant.

    python -m research.teacher_headroom --episodes 100 --reserves 0.7 0.5 0.3

A DAgger student of energy shaping at best ties it (a learned starter's target is at least
energy shaping's score). A privileged teacher, energy shaping built from the episode's drawn
plant data instead of the nominal data sheet (so its identification has nothing left to find,
and its force map is the true drive's), with its brake reserve lowered (less authority kept for
model error, which it no longer has), would be headroom for a student only if it started the
plants faster. Runs both on randomised plants of validation seeds 20000-(20000 + N - 1) (outside
every training, validation and evaluate.py test set) and prints, per reserve, the starts and the
mean T_nominal / T_privileged over the plants both started (> 1: the privileged one is faster).
A report: nothing is trained or selected. Each privileged starter computes its own force map
(about 0.5 s a plant).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.catalogue import DriveSettings, make_starter
from freepistonstart.agents.energy_shaping import EnergyShapingStarter
from freepistonstart.benchmark import run_episode
from lg_env.tools.run_record import run_record


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--reserves", type=float, nargs="+", default=[0.7, 0.5, 0.3])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    env = gym.make("FreePistonStartRandomized-v0")
    u = env.unwrapped
    drive = DriveSettings(u.commutation, u.control_period_s, u.tdc_window_mm)
    nominal = make_starter("energy_shaping", u.base_config, drive)
    seeds = list(range(20000, 20000 + args.episodes))
    times: dict[str, list[float | None]] = {"nominal": [], **{f"privileged_{r}": []
                                                              for r in args.reserves}}
    for seed in seeds:
        e = run_episode(env, nominal, seed)
        times["nominal"].append(e.time_s if e.outcome == "success" else None)
        env.reset(seed=seed)
        true = u.config                  # this seed's drawn plant
        for r in args.reserves:
            priv = EnergyShapingStarter(true, commutation=drive.commutation,
                                        control_period_s=drive.control_period_s,
                                        window_mm=drive.window_mm, brake_reserve=r)
            e = run_episode(env, priv, seed)
            times[f"privileged_{r}"].append(e.time_s if e.outcome == "success" else None)
    rows = {}
    for name, ts in times.items():
        both = [(a, b) for a, b in zip(times["nominal"], ts) if a is not None and b is not None]
        ok = [t for t in ts if t is not None]
        rows[name] = {"starts": len(ok), "episodes": len(ts),
                      "median_start_s": float(np.median(ok)) if ok else None,
                      "mean_T_nominal_over_T": float(np.mean([a / b for a, b in both]))}
        print(f"{name:18s} {len(ok)}/{len(ts)}  median {rows[name]['median_start_s']:.4f} s  "
              f"mean T_nominal / T {rows[name]['mean_T_nominal_over_T']:.4f}")
    if args.json:
        args.json.write_text(json.dumps({"what": __doc__.splitlines()[0], "seeds": seeds,
                                         "rows": rows, "times": times,
                                         **run_record(seed=seeds[0], command=" ".join(
                                             ["python", "-m", "research.teacher_headroom",
                                              *sys.argv[1:]]))}, indent=1))


if __name__ == "__main__":
    main()
