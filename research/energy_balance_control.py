"""Would redoing a substep that misses the energy balance meet the drive's 1e-3 spec, and at what cost?

    git worktree add /tmp/before-exact 83d3272
    git show HEAD:lg_env/envs/drive_checks.py > /tmp/before-exact/lg_env/envs/drive_checks.py
    cd /tmp/before-exact && PYTHONPATH=/path/to/this/checkout python -m \
        research.energy_balance_control --draws 400 --json /tmp/energy_balance_control.json

Written against the integrator of 0.3.0 (CHANGELOG.md), before the exact regulated currents,
checked out as above (the working folder's lg_env comes first on sys.path, this study and
research.energy_balance_search from PYTHONPATH; lg_env.envs.drive_checks, which 0.3.0 lacks, is
copied in): the present integrator itself redoes a substep that misses the balance,
so run on the present code this script checks a checked integrator and measures nothing new.

The fixed split rule (P_NSPLIT RK4 steps per substep, h (1/tau_i + R/L) <= STIFF_HL) misses the
balance bus energy = motor work + copper loss + magnetic energy on some valid parameter sets
(docs/guide/limitations.md). This script tries the a-posteriori cure without touching the shipped
integrator: it drives the compiled ``substep`` from Python and, after each substep, checks the
spec's own measure on the state,

    |bus energy - (motor work + copper loss + magnetic energy)| <= tol * max(|bus energy|, 1 mJ),

and where it fails redoes the substep from its saved start with 2, 4, ... up to --cap times the
RK4 steps (the discarded steps are counted in the cost). tol = 5e-4 is half the spec. Tried as
a change to lg_env/plant/integrator.py alone, and not kept alone; this reproduces the
measurements behind that decision:

* cases: the two sets that missed with one RK4 step per substep (tests/test_drive.py
  MISSES_ENERGY_BALANCE), the both-legs-clip start, and the shipped plant (six-step and square
  wave) under three command rules of tests/test_drive.py: bang-bang with the motion, the
  property test's random-with-motion, and "random" (a new random set point every 1 ms, as
  pre-sampled actions and PPO's exploration give). Per case: the miss without and with the
  check, the substeps redone, and the RK4 steps with the check over those without it;
* ``--draws N``: energy_balance_search.py's uniform / boundary / log_boundary draws, N each, under
  random-with-motion, with the check: how many still miss the spec.

What it showed: both former misses pass (4.9e-4 and 4.9e-4 of their bus energy, from
1.01e-3 and 4.1e-2); the shipped six-step plant is never refined under bang-bang or
random-with-motion; but under "random" set points the shipped plant's fixed-step miss is itself
1.5e-3 (square wave 2.5e-3) of its bus energy, so the check redoes most of its substeps and
costs about 13x the RK4 steps. The single-env benchmark (pre-sampled random actions) and PPO's
exploration run exactly there. So the check alone was not the fix: the miss of each transient
had to shrink first. The integrator therefore takes the regulated intervals' currents from
their exact solution (integrator._rk4) and keeps this check on top, for the clipped corners
(docs/guide/limitations.md). Reads nothing, writes only --json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from lg_env.config import load_plant_config
from lg_env.envs.drive_checks import BOTH_LEGS_CLIP, MISSES_ENERGY_BALANCE, command_rule
from lg_env.plant import layout
from lg_env.plant.integrator import begin_period, end_period, substep
from lg_env.plant.model import Plant
from lg_env.tools.run_record import run_record

from research.energy_balance_search import draw

TOL, FLOOR_J, SPEC = 5e-4, 1e-3, 1e-3
CASES = {**MISSES_ENERGY_BALANCE, "both_legs_clip": ("six_step", BOTH_LEGS_CLIP),
         "shipped_six_step": ("six_step", {}), "shipped_square_wave": ("square_wave", {})}


def miss(S, P) -> float:
    """bus energy - (motor work + copper loss + magnetic energy), J."""
    magnetic = 0.5 * P[layout.P_L] * (S[layout.S_IA] ** 2 + S[layout.S_IB] ** 2
                                      + S[layout.S_IC] ** 2)
    return S[layout.S_EBUS] - (S[layout.S_WMOT] + P[layout.P_R] * S[layout.S_I2] + magnetic)


def run(values: dict, commutation: str, rule_kind: str, checked: bool, cap: int,
        periods: int = 150) -> dict:
    """periods x 1 ms of a command rule; the relative miss, substeps redone, RK4 steps."""
    plant = Plant(load_plant_config().replace(**values), drive="current", commutation=commutation)
    plant.reset(0.0)
    S, P = plant.S, plant.P
    rule = command_rule(rule_kind, np.random.default_rng(0))
    h, n0 = P[layout.P_H], P[layout.P_NSPLIT]
    redone = substeps = rk4 = 0
    for _ in range(periods):
        command = float(rule(plant))
        begin_period(S, P)
        for _ in range(int(round(1e-3 / h))):
            start, k = S.copy(), 1
            while True:
                P[layout.P_NSPLIT] = n0 * k
                before = S[layout.S_RK4]
                substep(S, P, command, h)
                rk4 += S[layout.S_RK4] - before
                if not checked or k >= cap or abs(miss(S, P)) <= TOL * max(
                        abs(S[layout.S_EBUS]), FLOOR_J):
                    break
                S[:] = start
                k *= 2
            P[layout.P_NSPLIT] = n0
            redone += k > 1
            substeps += 1
        end_period(S, P)
        if plant.head_strike:
            break
    e_bus = float(S[layout.S_EBUS])
    return {"relative_miss": abs(miss(S, P)) / max(abs(e_bus), FLOOR_J), "bus_energy_j": e_bus,
            "substeps": substeps, "substeps_redone": redone, "rk4_steps": int(rk4)}


def cases(cap: int) -> dict:
    out = {}
    for name, (commutation, values) in CASES.items():
        for rule_kind in ("bang_bang", "random_with_motion", "random"):
            plain = run(values, commutation, rule_kind, False, cap)
            ctl = run(values, commutation, rule_kind, True, cap)
            row = {"miss_fixed_steps": plain["relative_miss"], "miss_checked": ctl["relative_miss"],
                   "substeps_redone": ctl["substeps_redone"], "substeps": ctl["substeps"],
                   "rk4_cost_ratio": ctl["rk4_steps"] / plain["rk4_steps"]}
            out[f"{name}/{rule_kind}"] = row
            print(f"{name:20s} {rule_kind:19s} miss {row['miss_fixed_steps']:.2e} -> "
                  f"{row['miss_checked']:.2e}, redone {row['substeps_redone']:3d} of "
                  f"{row['substeps']}, cost x{row['rk4_cost_ratio']:.1f}", flush=True)
    return out


def search(draws: int, seed: int, cap: int) -> dict:
    rng, out = np.random.default_rng(seed), {}
    for kind in ("uniform", "boundary", "log_boundary"):
        misses, costs = [], []
        for _ in range(draws):
            values, commutation = draw(kind, rng)
            plain = run(values, commutation, "random_with_motion", False, cap)
            ctl = run(values, commutation, "random_with_motion", True, cap)
            misses.append((plain["relative_miss"], ctl["relative_miss"]))
            costs.append(ctl["rk4_steps"] / plain["rk4_steps"])
        fixed, checked = np.array(misses).T
        out[kind] = {"draws": draws, "over_spec_fixed_steps": int(np.sum(fixed > SPEC)),
                     "over_spec_checked": int(np.sum(checked > SPEC)),
                     "max_miss_checked": float(checked.max()),
                     "median_cost_ratio": float(np.median(costs)),
                     "max_cost_ratio": float(np.max(costs))}
        print(f"{kind:13s} over {SPEC:g}: {out[kind]['over_spec_fixed_steps']} of {draws} with "
              f"fixed steps, {out[kind]['over_spec_checked']} checked (max "
              f"{checked.max():.2g}); cost median x{np.median(costs):.2f}, max "
              f"x{np.max(costs):.1f}", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=0, help="parameter sets per kind (0: cases only)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cap", type=int, default=16, help="largest factor on the RK4 steps")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    if args.draws < 0 or args.cap < 1:
        ap.error(f"--draws must be >= 0 and --cap >= 1, got {args.draws} and {args.cap}")
    t0 = time.perf_counter()
    results = {"cases": cases(args.cap)}
    if args.draws:
        results["search"] = search(args.draws, args.seed, args.cap)
    print(f"{time.perf_counter() - t0:.0f} s")
    if args.json:
        record = run_record(command=["python", "-m", "research.energy_balance_control",
                                     "--draws", str(args.draws), "--seed", str(args.seed),
                                     "--cap", str(args.cap)], seed=args.seed)
        record.update({"tolerance": TOL, "spec": SPEC, "cap": args.cap, "results": results})
        args.json.write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
