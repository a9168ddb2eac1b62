"""What a starter would have to know at rest to choose its first push per plant.

    python -m research.first_push_knowledge --jobs 2 --json docs/results/first_push_knowledge.json

On randomised plants the better first push (toward the farther or the nearer head) varies from
plant to plant, and choosing it in hindsight is worth about 4 ms a start (docs/research/first_push.md;
research/first_direction.py). Energy shaping plans it on the data sheet
(``plan_first_push``), which cannot tell the plants apart. This asks how much of the hindsight
gain the same plan recovers when it is given some of the episode's true plant parameters (an
oracle's knowledge: no starter has them at rest): for each subset of the randomised parameters,
the plan is made on the data sheet with those parameters replaced by the episode's values, and
the episode is scored with the direction it picks.

Validation seeds 20000-20199 of the randomised env (outside every training, validation and test
set); only the off-centre starts where the two directions differ count (the central ones have no
choice). A report: nothing is trained, tuned or shipped.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import gymnasium as gym

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.energy_shaping import EnergyShapingStarter, plan_first_push
from freepistonstart.benchmark import drive_settings, run_episode
from lg_env.config import load_plant_config
from lg_env.tools.run_record import run_record

ENV_ID = "FreePistonStartRandomized-v0"
SEEDS = range(20000, 20200)
SUBSETS: dict[str, tuple[str, ...]] = {
    "data sheet only (shipped)": (),
    "bus voltage": ("bus_voltage",),
    "mass": ("translator_mass",),
    "friction": ("coulomb_friction",),
    "leak area": ("leak_area",),
    "cogging peak": ("cogging_peak",),
    "mass + friction": ("translator_mass", "coulomb_friction"),
    "friction + leak": ("coulomb_friction", "leak_area"),
    "all five": ("translator_mass", "coulomb_friction", "leak_area", "bus_voltage",
                 "cogging_peak"),
}


def _env_and_starter(first: str):
    env = gym.make(ENV_ID)
    u, d = env.unwrapped, drive_settings(env.unwrapped)
    starter = EnergyShapingStarter(u.base_config, commutation=d.commutation,
                                   control_period_s=d.control_period_s, window_mm=d.window_mm,
                                   first_push=first)
    return env, starter


def episodes() -> list[dict]:
    """Per seed: the plant's randomised values and the time to start with either first push."""
    env, far = _env_and_starter("farther")
    _, near = _env_and_starter("nearer")
    u, rows = env.unwrapped, []
    for seed in SEEDS:
        a = run_episode(env, far, seed)
        plant = {k: u.config.values[k] for k in u.randomize}
        b = run_episode(env, near, seed)
        if a.outcome == b.outcome == "success" and abs(a.time_s - b.time_s) > 1e-4:
            rows.append({"seed": seed, "plant": plant, "t_farther": a.time_s,
                         "t_nearer": b.time_s})
    return rows


def plans(subset: tuple[str, ...], rows: list[dict]) -> list[bool]:
    """plan_first_push (True: nearer) on the data sheet with ``subset`` set to each episode's."""
    _, starter = _env_and_starter("farther")
    base, d = starter.config, drive_settings(gym.make(ENV_ID).unwrapped)
    options = dict(commutation=d.commutation, control_period_s=d.control_period_s,
                   window_mm=tuple(d.window_mm), aim_fraction=0.5, landing_gain=0.5,
                   push_first=True, brake_reserve=0.7, identify=True, lag_compensation=True,
                   lead_s=starter.lead_s, drive_map=True, identify_gas=True)
    return [plan_first_push(load_plant_config(None, {**base.values, **{
        k: r["plant"][k] for k in subset}}), **options) for r in rows]


def friction_bands(rows: list[dict], width: float = 10.0) -> dict[str, tuple[int, int]]:
    """Per band of the plant's Coulomb friction (N): (plants where nearer first is sooner,
    plants)."""
    out: dict[str, list[int]] = {}
    for r in sorted(rows, key=lambda r: r["plant"]["coulomb_friction"]):
        lo = width * (r["plant"]["coulomb_friction"] // width)
        k = out.setdefault(f"{lo:.0f}-{lo + width:.0f}", [0, 0])
        k[0] += r["t_nearer"] < r["t_farther"]
        k[1] += 1
    return {band: (k, m) for band, (k, m) in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rows = episodes()
    n = len(rows)
    best = sum(min(r["t_farther"], r["t_nearer"]) for r in rows)
    farther = sum(r["t_farther"] for r in rows)
    print(f"{n} off-centre validation plants where the direction matters; nearer sooner on "
          f"{sum(r['t_nearer'] < r['t_farther'] for r in rows)}; hindsight gain over farther "
          f"first {(farther - best) / n * 1e3:.2f} ms a start")
    bands = friction_bands(rows)
    for band, (k, m) in bands.items():
        print(f"Coulomb friction {band} N: nearer first sooner on {k} of {m}")
    with ProcessPoolExecutor(args.jobs) as pool:
        picks = dict(zip(SUBSETS, pool.map(plans, SUBSETS.values(), [rows] * len(SUBSETS))))
    out = {}
    for name, nearer in picks.items():
        t = sum(r["t_nearer"] if p else r["t_farther"] for r, p in zip(rows, nearer))
        right = sum((r["t_nearer"] < r["t_farther"]) == p for r, p in zip(rows, nearer))
        out[name] = {"parameters_known": list(SUBSETS[name]), "right_choices": right,
                     "nearer_chosen": sum(nearer),
                     "gain_over_farther_first_ms": (farther - t) / n * 1e3}
        print(f"{name:28s} right on {right:3d} of {n}  gain {out[name]['gain_over_farther_first_ms']:5.2f}"
              f" ms a start (hindsight {(farther - best) / n * 1e3:.2f})")
    if args.json:
        args.json.write_text(json.dumps({
            "what": __doc__.splitlines()[0], "env_id": ENV_ID, "seeds": [SEEDS[0], SEEDS[-1]],
            "plants": n, "nearer_sooner": sum(r["t_nearer"] < r["t_farther"] for r in rows),
            "hindsight_gain_ms": (farther - best) / n * 1e3, "subsets": out,
            "nearer_sooner_by_friction_band_n": bands, "episodes": rows,
            **run_record(seed=0, command=" ".join(["python", "-m", "research.first_push_knowledge",
                                                   *sys.argv[1:]]))}, indent=1))


if __name__ == "__main__":
    main()
