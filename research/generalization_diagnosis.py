"""Why energy shaping fails on the held-out generalisation scenario: what it does not know.

    python -m research.generalization_diagnosis --episodes 300 --json docs/results/generalization_diagnosis.json

Energy shaping is built from the nominal data sheet and identifies mass and friction online,
nothing else. On the generalisation scenario's episodes (evaluate.py's seeds, --seed 0) this
runs it (i) as shipped, with the correlation of each drawn parameter (position in its range)
with failure, and (ii) told the episode's true value of one group of parameters at a time:
the group whose knowledge removes the failures is what is missing. Diagnosis only: nothing is
tuned on these episodes.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.catalogue import DriveSettings, make_starter
from lg_env import scenarios
from lg_env.tools.run_record import run_record

GROUPS = {
    "nothing": [],
    "gas spring (clearance, polytropic index, port)": ["clearance_length", "polytropic_index",
                                                       "exhaust_port_from_bdc"],
    "clearance only": ["clearance_length"],
    "polytropic index only": ["polytropic_index"],
    "electrical (R, L, tau_i, bus)": ["phase_resistance", "phase_inductance",
                                      "current_loop_time_constant", "bus_voltage"],
    "blow-by and cogging": ["leak_area", "cogging_peak"],
    "everything drawn": list(scenarios.GENERALIZATION_RANGES),
}


def episode(env, agent, seed: int) -> str:
    obs, info = env.reset(seed=seed)
    agent.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
        if terminated or truncated:
            return "success" if info["is_success"] else (info["failure"] or "timeout")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--episodes", type=int, default=300)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    spec = scenarios.get("generalization")
    env = gym.make(spec.env_id)
    u = env.unwrapped
    drive = DriveSettings(u.commutation, u.control_period_s, (34.0, 35.5))
    ranges = scenarios.GENERALIZATION_RANGES
    seeds = scenarios.episode_seeds(0, spec, args.episodes)
    told, draws, failed = {}, [], []
    for label, names in GROUPS.items():
        counts = collections.Counter()
        for seed in seeds:
            env.reset(seed=seed)
            true = u.config.values
            if label == "nothing":
                draws.append([(true[k] - lo) / (hi - lo) for k, (lo, hi) in ranges.items()])
            config = u.base_config.replace(**{k: true[k] for k in names}) if names else \
                u.base_config
            outcome = episode(env, make_starter("energy_shaping", config, drive), seed)
            counts[outcome] += 1
            if label == "nothing":
                failed.append(outcome != "success")
        told[label] = dict(counts)
        print(f"told {label:48s} {counts['success']}/{len(seeds)}  {dict(counts)}", flush=True)
    x, y = np.array(draws), np.array(failed, dtype=float)
    corr: dict[str, float] | None = None
    if 0.0 < y.mean() < 1.0:        # (with no failure, or no start, there is nothing to correlate)
        corr = {k: float(np.corrcoef(x[:, j], y)[0, 1]) for j, k in enumerate(ranges)}
        for k, c in sorted(corr.items(), key=lambda kv: -abs(kv[1])):
            print(f"  corr(failure, {k}) = {c:+.2f}")
    else:
        print(f"  as shipped it {'failed' if y.mean() else 'started'} every episode: "
              "no correlation to report")
    if args.json:
        args.json.write_text(json.dumps({
            "episodes": args.episodes, "told": told, "failure_correlation": corr,
            "record": run_record(seed=0, command=["python", "-m", "research.generalization_diagnosis",
                                                  *sys.argv[1:]])}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
