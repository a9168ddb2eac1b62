"""Does a short counter-push from rest make energy shaping start weak plants sooner?

The optimal reference's fastest starts on weak randomised plants (slow to start, 85-95 ms)
begin with a brief push one way, then a reversal, and need one full stroke fewer than a pump
that pushes along the motion from the first period. This study prepends such a push to energy
shaping: for the first k control periods the command is full current *against* energy
shaping's planned first push (the starter still sees every observation, so its observer and
fits run as usual), then energy shaping acts. Validation plants only: randomised seeds
20000-20199 (outside every training, validation and evaluate.py seed set).

    python -m research.counter_push --json docs/results/counter_push.json

Prints, per k: starts out of 200, median time, the mean of T_energy_shaping / T_k over the
plants both start (> 1: the counter-push is faster), and how many plants it makes sooner / later,
overall and on the weak plants (energy shaping slower than ``--weak-ms``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.catalogue import make_starter
from freepistonstart.benchmark import drive_settings
from lg_env.tools.run_record import package_versions

ENV_ID = "FreePistonStartRandomized-v0"
SEEDS = range(20000, 20200)
PUSH_MS = (0, 2, 4, 6, 8)


def start_time(env, starter, seed: int, push_steps: int) -> float | None:
    """Time to start (s) with a counter-push of push_steps periods first, or None."""
    obs, info = env.reset(seed=seed)
    starter.reset()
    k = 0
    while True:
        a = np.asarray(starter.act(obs, info), dtype=np.float32)
        if k < push_steps:
            a = np.array([-float(starter.direction)], dtype=np.float32)
        obs, _, terminated, truncated, info = env.step(a)
        k += 1
        if terminated or truncated:
            return info["sim_time_s"] if info["is_success"] else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the per-plant times here")
    ap.add_argument("--weak-ms", type=float, default=85.0,
                    help="a plant is weak if energy shaping takes longer than this (ms)")
    ap.add_argument("--plants", type=int, default=len(SEEDS), help="first N validation seeds")
    args = ap.parse_args(argv)
    env = gym.make(ENV_ID)
    u = env.unwrapped
    starter = make_starter("energy_shaping", u.base_config, drive_settings(u))
    dt_ms = u.control_period_s * 1e3
    seeds = list(SEEDS)[:args.plants]
    t0 = time.perf_counter()
    times = {k: [start_time(env, starter, s, int(round(k / dt_ms))) for s in seeds]
             for k in PUSH_MS}
    base = np.array([np.nan if t is None else t for t in times[0]])
    weak = base * 1e3 > args.weak_ms
    summary = {}
    print(f"{len(seeds)} validation plants of {ENV_ID}; {int(weak.sum())} weak "
          f"(energy shaping > {args.weak_ms:g} ms)")
    for k in PUSH_MS:
        t = np.array([np.nan if x is None else x for x in times[k]])
        both = ~np.isnan(t) & ~np.isnan(base)
        row = {}
        for name, mask in (("all", both), ("weak", both & weak)):
            r = base[mask] / t[mask]
            row[name] = {"plants": int(mask.sum()),
                         "mean_ratio": float(r.mean()) if r.size else None,
                         "sooner": int((t[mask] < base[mask] - 1e-9).sum()),
                         "later": int((t[mask] > base[mask] + 1e-9).sum())}
        row["starts"] = int((~np.isnan(t)).sum())
        row["median_s"] = float(np.nanmedian(t))
        summary[str(k)] = row
        a, w = row["all"], row["weak"]
        print(f"  counter-push {k} ms: {row['starts']}/{len(seeds)} started, median "
              f"{row['median_s'] * 1e3:.0f} ms; T_ES/T {a['mean_ratio']:.3f} "
              f"(sooner {a['sooner']}, later {a['later']}); weak plants "
              + (f"{w['mean_ratio']:.3f} (sooner {w['sooner']}, later {w['later']})"
                 if w["plants"] else "none"))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"what": __doc__.splitlines()[0], "env_id": ENV_ID, "seeds": seeds,
                       "push_ms": list(PUSH_MS), "weak_ms": args.weak_ms,
                       "times_s": {str(k): v for k, v in times.items()}, "summary": summary,
                       "command": ["python", "-m", "research.counter_push", *sys.argv[1:]],
                       "versions": package_versions(),
                       "wall_s": time.perf_counter() - t0}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
