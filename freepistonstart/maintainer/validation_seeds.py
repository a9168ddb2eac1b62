"""The learned starters against energy shaping on validation seeds 20000-20199 (outside every
training, validation and evaluate.py seed set): the numbers docs/guide/learned.md quotes for
choosing the rig teacher and for learned_robust against its teacher.

    python -m freepistonstart.maintainer.validation_seeds agents/policies/learned_robust.zip
    python -m freepistonstart.maintainer.validation_seeds agents/policies/learned_rig.zip --rig

Prints, for the policy and for energy shaping (behind the rig observer with --rig), the starts
out of 200, the median time to start and the failures; without --rig also the mean of
T_energy_shaping / T_policy over the episodes energy shaping started. ``--per-plant`` adds where
the two part (the diagnosis of the turning-point student without its direction input):

    python -m freepistonstart.maintainer.validation_seeds \
        docs/policies/dagger_turning_points_seed0.zip --per-plant

on how many plants the policy started sooner / at the same control step / later, and by how
much; on how many it pushed first the other way from energy shaping, and from which rest
positions; and, of the later ones, how many had a first current more than 10 A from energy
shaping's.
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.catalogue import DriveSettings, make_starter
from freepistonstart.agents.policy_file import PolicyLoadError
from freepistonstart.benchmark import run_episode
from freepistonstart.maintainer.command_line import ToolError, parser, run

FIRST_SEED = 20000      # validation reset seeds: FIRST_SEED, FIRST_SEED + 1, ...
MAX_EPISODES = 200      # 20000-20199: the range kept outside every other seed set


def compare(policy_file: Path, rig: bool, episodes: int, show_per_plant: bool) -> None:
    from freepistonstart.agents.ppo import PPOStarter      # torch: the train extra

    env = gym.make("FreePistonStartRig-v0" if rig else "FreePistonStartRandomized-v0")
    u = env.unwrapped
    drive = DriveSettings(u.commutation, u.control_period_s,
                          observation="rig" if rig else "full",
                          delay_periods=1 if rig else 0)
    # (for_plant gives a policy on energy shaping's stroke predictions its observer)
    try:
        policy = PPOStarter(policy_file, observation_size=3 if rig else 6)
    except PolicyLoadError as e:
        raise ToolError(str(e)) from None
    agents = {"policy": policy.for_plant(u.base_config, drive),
              "energy_shaping": make_starter("energy_shaping", u.base_config, drive)}
    seeds = range(FIRST_SEED, FIRST_SEED + episodes)
    runs, traces = {}, {}
    for name, agent in agents.items():
        traces[name] = [[] for _ in seeds]     # (t, x mm, i A, ...) after each control period
        runs[name] = eps = [run_episode(env, agent, s, tr) for s, tr in zip(seeds, traces[name])]
        ok = [e.time_s for e in eps if e.outcome == "success"]
        fails: dict[str, int] = {}
        for e in eps:
            if e.outcome != "success":
                fails[e.outcome] = fails.get(e.outcome, 0) + 1
        median = f"{np.median(ok) * 1e3:.1f} ms" if ok else "-"
        print(f"{name:15s} {len(ok)}/{len(eps)}  median {median}  {fails}")
    if not rig:
        ratio = [b.time_s / a.time_s if a.outcome == "success" else 0.0
                 for a, b in zip(runs["policy"], runs["energy_shaping"]) if b.outcome == "success"]
        print("mean T_energy_shaping / T_policy: "
              + (f"{np.mean(ratio):.3f}" if ratio else "- (energy shaping started none)"))
    if show_per_plant:
        per_plant(runs, traces)


def main(argv: list[str] | None = None) -> int:
    ap = parser("validation_seeds", __doc__)
    ap.add_argument("policy", type=Path, help="a policy file of train.py (.zip)")
    ap.add_argument("--rig", action="store_true", help="the rig env and the rig observation")
    ap.add_argument("--episodes", type=int, default=MAX_EPISODES,
                    help=f"validation seeds {FIRST_SEED}.. (1 to {MAX_EPISODES})")
    ap.add_argument("--per-plant", action="store_true", help="where the two part, plant by plant")

    def body() -> None:
        args = ap.parse_args(argv)
        if not 1 <= args.episodes <= MAX_EPISODES:
            ap.error(f"--episodes must be in [1, {MAX_EPISODES}], got {args.episodes}")
        if not args.policy.is_file():
            raise ToolError(f"{args.policy}: no such policy file")
        compare(args.policy, args.rig, args.episodes, args.per_plant)
    return run("validation_seeds", body)


def per_plant(runs: dict, traces: dict) -> None:
    """Where the policy and energy shaping part, on the plants both started."""
    later_ms, flipped, first_current_off = [], [], 0
    for a, b, ta, tb in zip(runs["policy"], runs["energy_shaping"], traces["policy"],
                            traces["energy_shaping"]):
        if a.outcome != "success" or b.outcome != "success":
            continue
        d_ms = round((a.time_s - b.time_s) * 1e3)       # whole control periods
        later_ms.append(d_ms)
        x0 = ta[0][1]                                   # after the first period, mm
        if np.sign(ta[3][1] - x0) != np.sign(tb[3][1] - tb[0][1]):
            flipped.append((x0, d_ms))                  # the first push the other way
        elif d_ms > 0 and abs(ta[0][2] - tb[0][2]) > 10.0:
            first_current_off += 1
    d = np.array(later_ms)
    print(f"per plant ({d.size} both started): sooner on {np.sum(d < 0)} "
          f"(by 1-2 ms {np.sum((d < 0) & (d >= -2))}, by more {np.sum(d < -2)}), the same on "
          f"{np.sum(d == 0)}, later on {np.sum(d > 0)} (by 1-2 ms {np.sum((d > 0) & (d <= 2))}, "
          f"by 3-9 ms {np.sum((d > 2) & (d < 10))}, by a stroke or more {np.sum(d >= 10)})")
    if flipped:
        xs = [x for x, _ in flipped]
        print(f"first push the other way on {len(flipped)}, resting at {min(xs):+.2f} to "
              f"{max(xs):+.2f} mm, later by {sorted({ms for _, ms in flipped})} ms")
    else:
        print("first push the other way on 0")
    print(f"later with the same first direction and a first current > 10 A off: "
          f"{first_current_off}")


if __name__ == "__main__":
    sys.exit(main())
