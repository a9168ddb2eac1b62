"""How widely does the drive's energy balance miss its 1e-3 spec? A random search of the valid ranges.

    python -m research.energy_balance_search --draws 2000 --json docs/results/energy_balance_search.json
    python -m research.energy_balance_search --draws 400 --split-factor 2     # twice the RK4 steps
    python -m research.energy_balance_search --order      # convergence order, 3 plants

The drive's specification: every parameter set the config accepts keeps bus energy = motor work + copper
loss + change of magnetic energy within 1e-3 of the bus energy. tests/test_drive.py checks it on
60 derandomized Hypothesis examples, which found one failing corner (a 500 us substep). This
script draws many more sets, the same way (and in two more ways), runs each for 150 ms of the
property test's command rule (a set point each 1 ms, along the motion, 50-100 % of 34 A in
random amplitude) and reports the residual relative to max(|bus energy|, 1e-3 J):

uniform   the property test's distribution: each electrical and mechanical range uniform, the
          substep one of 25 / 100 / 200 / 250 / 500 us, six-step or square wave
boundary  the same, with tau_i then chosen so that h (1/tau_i + R/L) lies in [0.4, 0.5]: one
          RK4 step near the split limit STIFF_HL (the shipped plant sits at 0.45)
log_boundary  the same with the positive ranges drawn log-uniform (small R, L and tau_i as often
          as large ones)
stuck     the shipped plant's electrics (so h lambda = 0.45) with the translator held by static
          friction (coulomb_friction 1000 N): every joule goes into the regulator's transients

--split-factor K runs every set with K times the RK4 steps the split rule gives (STIFF_HL / K),
which is what a tighter rule would cost. --order instead runs lg_env.envs.drive_checks.BOTH_LEGS_CLIP
(a bang-bang start at 200 us), the same with square-wave commutation, and
the shipped plant, each at 1, 2, 4 and 8 times the RK4 steps, and prints the miss and its ratio
to the previous one (16 for a fourth-order method, 4 for second order). --scenarios N instead
runs the first N plants of every evaluate.py scenario (its reset seeds for --seed; the drawn
plant, the translator started at mid-stroke) under the property test's rule and under
full-current bang-bang with the motion: are the benchmark's own plants inside the spec?
Reads nothing, writes only --json.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from lg_env.config import load_plant_config
from lg_env.envs.drive_checks import BOTH_LEGS_CLIP
from lg_env.plant import layout
from lg_env.plant.model import Plant
from lg_env.tools.run_record import run_record

RANGES = {"phase_inductance": (0.05, 50.0), "phase_resistance": (0.01, 10.0),
          "current_loop_time_constant": (0.05, 5.0), "bus_voltage": (12.0, 600.0),
          "force_constant": (1.0, 100.0), "pole_pitch": (5.0, 100.0),
          "current_limit": (1.0, 200.0), "translator_mass": (1.0, 20.0),
          "coulomb_friction": (0.0, 1000.0)}          # tests/test_drive.py's ELECTRICAL
SUBSTEPS_US = (25.0, 100.0, 200.0, 250.0, 500.0)
SPEC = 1e-3
I_CMD = 34.0


def draw(kind: str, rng: np.random.Generator) -> tuple[dict[str, float], str]:
    if kind == "stuck":
        return {"coulomb_friction": 1000.0}, str(rng.choice(["six_step", "square_wave"]))
    values = {k: float(math.exp(rng.uniform(math.log(lo), math.log(hi))) if kind == "log_boundary"
                       and lo > 0.0 else rng.uniform(lo, hi)) for k, (lo, hi) in RANGES.items()}
    values["substep"] = float(rng.choice(SUBSTEPS_US))
    if kind in ("boundary", "log_boundary"):
        h = values["substep"] * 1e-6
        rate = values["phase_resistance"] / (values["phase_inductance"] * 1e-3)
        loop = rng.uniform(0.4, 0.5) / h - rate            # 1 / tau_i, 1/s
        if loop > 0.0 and 0.05 <= 1e3 / loop <= 5.0:
            values["current_loop_time_constant"] = 1e3 / loop
    return values, str(rng.choice(["six_step", "square_wave"]))


def motion_rule(seed: int, bang_bang: bool = False):
    """The property test's "random_with_motion" rule (plant -> command, A, each 1 ms): along the
    motion (the other way once stopped), 50-100 % of I_CMD at random, or all of it."""
    rng, state = np.random.default_rng(seed), {"d": 1.0, "moved": False}

    def rule(plant) -> float:
        v = plant.velocity_m_s
        if v != 0.0:
            state["d"], state["moved"] = float(np.sign(v)), True
        elif state["moved"]:
            state["d"] = -state["d"]
        return state["d"] * (1.0 if bang_bang else rng.uniform(0.5, 1.0)) * I_CMD
    return rule


def residual(values: dict[str, float], commutation: str, seed: int, split_factor: int,
             packed: np.ndarray | None = None, bang_bang: bool = False) -> dict:
    """150 ms of the property test's command rule (or full-current bang-bang with the motion)
    on the config's plant, or on an environment's drawn plant (packed)."""
    plant = Plant(load_plant_config().replace(**values), drive="current",
                  commutation=commutation)
    if packed is not None:
        plant.P = packed.copy()
    plant.P[layout.P_NSPLIT] *= split_factor
    plant.reset(0.0)
    rule = motion_rule(seed, bang_bang)
    for _ in range(150):
        plant.step(rule(plant), 1e-3)
        if plant.head_strike:
            break
    S, P = plant.S, plant.P
    magnetic = 0.5 * P[layout.P_L] * (S[layout.S_IA] ** 2 + S[layout.S_IB] ** 2
                                      + S[layout.S_IC] ** 2)
    e_bus = float(S[layout.S_EBUS])
    miss = e_bus - (S[layout.S_WMOT] + P[layout.P_R] * S[layout.S_I2] + magnetic)
    h, lam = P[layout.P_H], 1.0 / P[layout.P_TAU_I] + P[layout.P_R] / P[layout.P_L]
    return {"relative_miss": abs(miss) / max(abs(e_bus), 1e-3), "bus_energy_j": e_bus,
            "h_lambda_per_rk4_step": h * lam / P[layout.P_NSPLIT],
            "rk4_steps_per_substep": int(P[layout.P_NSPLIT]),
            "moved": bool(S[layout.S_WMOT] != 0.0), "commutation": commutation,
            "values": values, "seed": seed}


def convergence_order() -> None:
    for name, values, commutation in (("200-us miss, six-step", BOTH_LEGS_CLIP, "six_step"),
                                      ("200-us miss, square wave", BOTH_LEGS_CLIP,
                                       "square_wave"),
                                      ("shipped plant, six-step", {}, "six_step")):
        misses = [residual(values, commutation, 0, k)["relative_miss"] for k in (1, 2, 4, 8)]
        ratios = [f"{a / b:.1f}" for a, b in zip(misses, misses[1:])]
        print(f"{name:26s} miss at 1/2/4/8x the RK4 steps: "
              f"{' / '.join(f'{m:.2g}' for m in misses)}; ratios {' / '.join(ratios)}")


def scenario_plants(episodes: int, base_seed: int) -> dict:
    """The plants evaluate.py's scenarios draw (its reset seeds), each under both command rules."""
    import gymnasium as gym

    from lg_env import ENV_IDS            # importing lg_env registers the environments
    from lg_env.scenarios import SCENARIOS, episode_seeds
    out = {}
    for name, sc in SCENARIOS.items():
        assert sc.env_id in ENV_IDS
        env = gym.make(sc.env_id)
        misses = []
        for k, seed in enumerate(episode_seeds(base_seed, sc, episodes)):
            env.reset(seed=seed)
            for bang_bang in (False, True):
                misses.append(residual({}, "six_step", k, 1, packed=env.unwrapped.P,
                                       bang_bang=bang_bang)["relative_miss"])
        out[name] = {"plants": episodes, "runs": len(misses), "max_miss": max(misses),
                     "median_miss": float(np.median(misses)),
                     "over_spec": sum(int(m > SPEC) for m in misses)}
        print(f"{name:15s} {episodes} plants x 2 rules: max miss {max(misses):.2g}, median "
              f"{np.median(misses):.2g}, over {SPEC:g}: {out[name]['over_spec']}", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=400, help="parameter sets per kind")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--split-factor", type=int, default=1, choices=(1, 2, 3, 4, 8))
    ap.add_argument("--order", action="store_true", help="the convergence-order check only")
    ap.add_argument("--scenarios", type=int, metavar="N",
                    help="instead: the first N plants of every evaluate.py scenario")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if args.order:
        convergence_order()
        return
    if args.scenarios:
        results = scenario_plants(args.scenarios, args.seed)
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(run_record(
                command=["python", "-m", "research.energy_balance_search", "--scenarios",
                         str(args.scenarios), "--seed", str(args.seed)],
                seed=args.seed, spec=SPEC, results=results), indent=1))
        return
    t0, out = time.perf_counter(), {}
    for k, kind in enumerate(("uniform", "boundary", "log_boundary", "stuck")):
        rng = np.random.default_rng([args.seed, k])
        runs = [residual(*draw(kind, rng), seed=i, split_factor=args.split_factor)
                for i in range(args.draws if kind != "stuck" else min(args.draws, 50))]
        runs.sort(key=lambda r: -r["relative_miss"])
        misses = [r["relative_miss"] for r in runs]
        by_substep = {}
        for r in runs:
            cell = by_substep.setdefault(str(r["values"].get("substep", 200.0)), [0, 0])
            cell[0] += int(r["relative_miss"] > SPEC)
            cell[1] += 1
        out[kind] = {"draws": len(runs), "over_spec": sum(int(m > SPEC) for m in misses),
                     "median_miss": float(np.median(misses)), "max_miss": misses[0],
                     "over_spec_by_substep_us": by_substep, "worst": runs[:5],
                     "worst_by_substep_us": {sub: next(r for r in runs if str(r["values"].get(
                         "substep", 200.0)) == sub) for sub in by_substep}}
        print(f"{kind:12s} {out[kind]['over_spec']:4d} of {len(runs)} over {SPEC:g}; median "
              f"{out[kind]['median_miss']:.2g}, max {misses[0]:.2g}; over / drawn by substep "
              f"(us): {by_substep}", flush=True)
    print(f"{time.perf_counter() - t0:.0f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(run_record(
            command=["python", "-m", "research.energy_balance_search",
                     "--draws", str(args.draws), "--seed", str(args.seed),
                     "--split-factor", str(args.split_factor)],
            seed=args.seed, spec=SPEC, results=out), indent=1))


if __name__ == "__main__":
    main()
