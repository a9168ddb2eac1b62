"""Where energy shaping loses to the oracle: the first push's direction.

    python -m research.first_direction --json docs/results/first_direction.json

Energy shaping can start from rest toward the *farther* head (the longer first push), while the
oracle often pushes toward the nearer one first (docs/research/first_push.md).
This runs, on the same episodes, energy shaping with each rule (``first_push="farther"``;
``"nearer"`` from an off-centre rest position, |x0| > 2 mm: the cogging rest positions at
+-10 mm; ``"planned"``, the shipped default: it simulates both on the
*data-sheet* plant with the scenario's drive, from start positions spread like the env's, and
takes the one that starts that model sooner on average)
and scores them against the oracle's shipped solutions (docs/results/evaluate.json's
``optimal`` rows of evaluate.py --seed 0). "Best of both" takes, per episode, the faster of
farther and nearer in hindsight: a privileged reference (it knows which one pays), not a
starter. Also on validation seeds 20000-20199 of the randomised plants (no oracle there), and
of the square-wave env, the seeds the planned rule was checked on before it was shipped:
starts and the per-plant difference in control periods. A report: nothing is trained or tuned.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.energy_shaping import EnergyShapingStarter
from freepistonstart.benchmark import Episode, drive_settings, run_episode, summarise
from lg_env import scenarios
from lg_env.tools.run_record import run_record

ROOT = Path(__file__).resolve().parents[1]

RULES = ("farther", "nearer", "planned")


def starters(env: gym.Env) -> dict[str, EnergyShapingStarter]:
    u, drive = env.unwrapped, drive_settings(env.unwrapped)
    return {f"{rule}_first": EnergyShapingStarter(
        u.base_config, commutation=drive.commutation, control_period_s=drive.control_period_s,
        window_mm=drive.window_mm, first_push=rule, name=f"energy_shaping_{rule}")
        for rule in RULES}


def best_of(a: Episode, b: Episode) -> Episode:
    if a.outcome != "success":
        return b
    if b.outcome != "success":
        return a
    return a if a.time_s <= b.time_s else b


def paired_ms(a: list[Episode], b: list[Episode]) -> dict[int, int]:
    """T_b - T_a in control periods (1 ms), over the episodes both started."""
    d = [round((y.time_s - x.time_s) * 1e3) for x, y in zip(a, b)
         if x.outcome == y.outcome == "success"]
    k, n = np.unique(d, return_counts=True)
    return {int(i): int(j) for i, j in zip(k, n)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=["nominal", "randomized", "square_wave",
                                                       "generalization"])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    shipped = json.loads((ROOT / "docs/results/evaluate.json").read_text())
    out = {"scenarios": {}, "validation": {}}
    for sc in args.scenarios:
        opt = next(r for r in shipped["results"] if r["agent"] == "optimal"
                   and r["scenario"] == sc)
        t_opt = {e["seed"]: (e["time_s"] if e["outcome"] == "success" else None)
                 for e in opt["per_episode"]}
        seeds = [e["seed"] for e in opt["per_episode"]]
        env = gym.make(scenarios.get(sc).env_id)
        runs = {name: [run_episode(env, s, seed) for seed in seeds]
                for name, s in starters(env).items()}
        runs["best_of_both"] = [best_of(a, b) for a, b in zip(runs["farther_first"],
                                                               runs["nearer_first"])]
        rows = {}
        for name, eps in runs.items():
            row = summarise(name, sc, eps, t_opt)
            rows[name] = {k: row[k] for k in ("successes", "episodes", "score_iqm",
                                              "score_ci95", "time_to_start_s_median")}
            print(f"{sc:15s} {name:15s} {row['successes']}/{row['episodes']}  score IQM "
                  f"{row['score_iqm']:.4f} {np.round(row['score_ci95'], 3).tolist()}  median "
                  f"{row['time_to_start_s_median']:.4f} s")
        rows["nearer_minus_farther_ms"] = paired_ms(runs["farther_first"], runs["nearer_first"])
        print(f"{'':15s} T_nearer - T_farther (ms: episodes) {rows['nearer_minus_farther_ms']}")
        out["scenarios"][sc] = rows
    seeds = list(range(20000, 20200))     # outside every training, validation and test set
    for env_id in ("FreePistonStartRandomized-v0", "FreePistonStartSquareWave-v0"):
        env = gym.make(env_id)
        runs = {name: [run_episode(env, s, seed) for seed in seeds]
                for name, s in starters(env).items()}
        out["validation"][env_id] = {
            "seeds": [seeds[0], seeds[-1]],
            "starts": {n: sum(e.outcome == "success" for e in eps) for n, eps in runs.items()},
            "nearer_minus_farther_ms": paired_ms(runs["farther_first"], runs["nearer_first"])}
        print(f"{env_id} seeds 20000-20199: {out['validation'][env_id]}")
    if args.json:
        args.json.write_text(json.dumps({"what": __doc__.splitlines()[0], **out,
                                         **run_record(seed=0, command=" ".join(
                                             ["python", "-m", "research.first_direction",
                                              *sys.argv[1:]]))}, indent=1))


if __name__ == "__main__":
    main()
