"""A probe push, then a reversal: what choosing the first push after the start has begun buys.

    python -m research.first_push_probe --json docs/results/first_push_probe.json

The better first push (toward the farther or the nearer head) turns on the plant's friction
(research/first_push_knowledge.py), which shows only once the translator moves. So a
starter could push toward one head for a few control periods, identify, and then either keep
going or brake and reverse. This measures an upper bound on what that buys: the decision is
made by the plan told the episode's *true* friction (no identification error), and the probe is
energy shaping's own first push for ``p`` periods; after a reversal (full current against the
motion until the translator turns) energy shaping carries on, pushing along the motion. Against
energy shaping with the farther-first push (the shipped choice on these six-step plants).

Validation seeds 20000-20199 of the randomised env, the off-centre plants where the two first
pushes differ. A report: nothing is trained, tuned or shipped.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.base import current_action
from freepistonstart.agents.energy_shaping import EnergyShapingStarter
from freepistonstart.benchmark import run_episode
from lg_env.tools.run_record import run_record
from research.first_push_knowledge import ENV_ID, SEEDS, _env_and_starter, episodes, plans

PROBE_PERIODS = (1, 2, 3, 4)


class ProbeThenReverse:
    """Energy shaping whose first push goes toward ``probe`` ("nearer" or "farther"); after
    ``periods`` control periods, if ``reverse``, full current against the motion until the
    translator turns, then energy shaping again (it pushes along the motion)."""

    def __init__(self, starter: EnergyShapingStarter, periods: int) -> None:
        self.es, self.periods, self.reverse = starter, periods, False

    def reset(self) -> None:
        self.es.reset()
        self.k, self.braking = 0, None

    def act(self, obs, info=None):
        action = self.es.act(obs, info)      # every period: its fits follow the episode
        self.k += 1
        v = self.es.decode(obs).v_m_s
        if self.k > self.periods and self.reverse and self.braking is None:
            self.braking = 1 if v > 0.0 else -1
        if self.braking:
            if v * self.braking > 0.0:
                return current_action(-self.braking * self.es.i_max, self.es.i_max)
            self.braking = 0
        return action


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rows = episodes()                   # as first_push_knowledge.py: the same plants
    for r, nearer in zip(rows, plans(("coulomb_friction",), rows)):
        r["plan_nearer"] = nearer       # the plan told the true friction (True: nearer)
    env = gym.make(ENV_ID)

    def make(first: str):
        return _env_and_starter(first)[1]

    t_far = np.array([r["t_farther"] for r in rows])
    known = np.array([r["t_nearer"] if r["plan_nearer"] else r["t_farther"] for r in rows])
    best = np.minimum(t_far, [r["t_nearer"] for r in rows])
    out = {"plants": len(rows), "hindsight_gain_ms": float((t_far - best).mean() * 1e3),
           "friction_known_at_rest_gain_ms": float((t_far - known).mean() * 1e3), "probes": {}}
    print(f"{len(rows)} plants; hindsight {out['hindsight_gain_ms']:.2f} ms a start; the true "
          f"friction known at rest {out['friction_known_at_rest_gain_ms']:.2f} ms")
    for probe in ("nearer", "farther"):
        for p in PROBE_PERIODS:
            starter, times, failures = ProbeThenReverse(make(probe), p), [], 0
            reversals = 0
            for r in rows:
                starter.reverse = r["plan_nearer"] != (probe == "nearer")
                reversals += starter.reverse
                e = run_episode(env, starter, r["seed"])
                failures += e.outcome != "success"
                times.append(e.time_s if e.outcome == "success" else np.nan)
            key = f"{probe} {p}"
            out["probes"][key] = {"probe": probe, "periods": p, "failures": failures,
                                  "reversals": reversals,
                                  "gain_ms": float(np.nanmean(t_far - np.array(times)) * 1e3)}
            print(f"probe toward the {probe} head for {p} ms: {failures} failures, "
                  f"{reversals} reversals, gain {out['probes'][key]['gain_ms']:.2f} ms a start")
    if args.json:
        args.json.write_text(json.dumps({"what": __doc__.splitlines()[0], "env_id": ENV_ID,
                                         "seeds": [SEEDS[0], SEEDS[-1]], **out, "episodes": rows,
                                         **run_record(seed=0, command=" ".join(
                                             ["python", "-m", "research.first_push_probe",
                                              *sys.argv[1:]]))}, indent=1))


if __name__ == "__main__":
    main()
