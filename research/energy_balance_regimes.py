"""Where does the energy balance's miss accrue: while the current regulator is in its linear regime,
or while a leg is clipped? What an exact update of the regulated current would and would not fix.

    python -m research.energy_balance_regimes --json docs/results/energy_balance_regimes.json

An exact update of the regulated current is one cure for the 1e-3 energy-balance misses
(docs/guide/limitations.md). With the default back-EMF feed-forward and no leg clipped,
every switched phase obeys di_j/dt = lambda (w_j i* - i_j), lambda = 1/tau_i + R/L, exactly
(drive.py: the feed-forward cancels e_j and R i_j*), a linear ODE an exponential solves exactly.
Where a leg is clipped, the phase voltages follow the rail, not the regulator, and no such closed
form holds. This script runs the property test's command rule (150 ms, a set point each 1 ms
along the motion, 50-100 % of 34 A; energy_balance_search.residual) one substep at a time and
books each substep's increment of the residual

    bus energy - (motor work + R int sum i^2 dt + L/2 sum i^2)

to one of two classes: "regulated" if the drive is in the linear regime at both ends of the
substep (each switched phase's di/dt equal to lambda (w_j i* - i_j) to 1e-9 of its scale) and
no sector boundary in it; "commutation" if a sector boundary is; else "clipped" (a leg at a
rail, a diode, a zero current). The last line per case: the miss if the regulated substeps'
share were removed (what an exact update of the regulated current could reach at best).
Cases: the two strict-xfail sets of tests/test_drive.py, the worst set of the search's
log-uniform draws, and the shipped plant, also (six-step and square wave) under a new random
set point each 1 ms, where its own miss is above the spec. Reads nothing, writes only --json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from lg_env.config import load_plant_config
from lg_env.envs.drive_checks import MISSES_ENERGY_BALANCE, command_rule, energy_residual
from lg_env.plant import layout
from lg_env.plant.commutation import pattern
from lg_env.plant.drive import phase_electrics
from lg_env.plant.model import Plant
from lg_env.tools.run_record import run_record

from research.energy_balance_search import motion_rule

# The two sets that missed with the split rule alone (lg_env.envs.drive_checks, as tests/test_drive.py
# checks them); the search's worst log-uniform set and the shipped plant.
CASES = {
    **MISSES_ENERGY_BALANCE,
    "search_worst_log_uniform": ("six_step", dict(
        phase_inductance=26.49, phase_resistance=0.028, current_loop_time_constant=1.139,
        bus_voltage=224.487, force_constant=46.088, pole_pitch=23.101, current_limit=1.109,
        substep=500.0, translator_mass=16.132, coulomb_friction=45.648)),
    "shipped_plant": ("six_step", {}),
}
# The shipped plant under a new random set point each 1 ms (tests/test_drive.py's "random" rule:
# what pre-sampled actions and PPO's exploration send), where its own miss is above the spec
# (research/energy_balance_control.py).
RANDOM_SET_POINTS = {"shipped_plant_random_set_points": ("six_step", {}),
                     "shipped_plant_square_wave_random_set_points": ("square_wave", {})}


def regulated(S, P, command: float) -> bool:
    """Whether every switched phase follows di/dt = lambda (w i* - i) at this state."""
    i_set = min(max(command, -P[layout.P_IMAX]), P[layout.P_IMAX])
    out = phase_electrics(S[layout.S_X], S[layout.S_V], S[layout.S_IA], S[layout.S_IB],
                          S[layout.S_IC], S[layout.S_Z], command, S[layout.S_SECTOR],
                          S[layout.S_OFF], False, P)
    w = pattern(S[layout.S_SECTOR], P)
    lam = 1.0 / P[layout.P_TAU_I] + P[layout.P_R] / P[layout.P_L]
    scale = lam * max(abs(i_set), 1e-3)
    for j in range(3):
        if j == int(w[3]):
            continue
        expected = lam * (w[j] * i_set - S[layout.S_IA + j])
        if abs(out[1 + j] - expected) > 1e-9 * scale:
            return False
    return True


def run(commutation: str, values: dict, seed: int = 0, random_set_points: bool = False) -> dict:
    plant = Plant(load_plant_config().replace(**values), drive="current",
                  commutation=commutation)
    plant.reset(0.0)
    S, P = plant.S, plant.P
    h = float(P[layout.P_H])
    per_period = int(round(1e-3 / h))
    # energy_balance_search.residual's rule, as drawn there, or the test's uniform random one
    rule = (command_rule("random", np.random.default_rng(seed)) if random_set_points
            else motion_rule(seed))
    books = {"regulated": [0.0, 0.0, 0], "clipped": [0.0, 0.0, 0], "commutation": [0.0, 0.0, 0]}
    before = energy_residual(plant)[0]
    for _ in range(150):
        command = rule(plant)
        for _ in range(per_period):
            start = regulated(S, P, command)
            sector0 = S[layout.S_SECTOR]
            plant.step(command, h)
            after = energy_residual(plant)[0]
            if S[layout.S_SECTOR] != sector0:
                kind = "commutation"
            else:
                kind = "regulated" if start and regulated(S, P, command) else "clipped"
            books[kind][0] += after - before
            books[kind][1] += abs(after - before)
            books[kind][2] += 1
            before = after
        if plant.head_strike:
            break
    total, e_bus = (float(r) for r in energy_residual(plant))
    return {"commutation": commutation, "values": values, "bus_energy_j": e_bus,
            "residual_j": total, "relative_miss": abs(total) / max(abs(e_bus), 1e-3),
            "h_lambda_per_rk4_step": h * (1.0 / P[layout.P_TAU_I] + P[layout.P_R] / P[layout.P_L])
            / P[layout.P_NSPLIT],
            **{k: {"net_j": b[0], "abs_j": b[1], "substeps": b[2]} for k, b in books.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    results = {}
    for name, (commutation, values) in {**CASES, **RANDOM_SET_POINTS}.items():
        r = results[name] = run(commutation, values, random_set_points=name in RANDOM_SET_POINTS)
        left = r["residual_j"] - r["regulated"]["net_j"]
        print(f"{name}: miss {r['relative_miss']:.2e} of {r['bus_energy_j']:.3g} J (residual "
              f"{r['residual_j']:.3g} J); without the regulated substeps' share "
              f"{abs(left) / max(abs(r['bus_energy_j']), 1e-3):.2e}")
        for kind in ("regulated", "clipped", "commutation"):
            b = r[kind]
            print(f"    {kind:12s} {b['substeps']:4d} substeps, net {b['net_j']:+.3g} J, "
                  f"|increments| {b['abs_j']:.3g} J")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(run_record(
            command=["python", "-m", "research.energy_balance_regimes",
                     *sys.argv[1:]], seed=0, results=results), indent=1))


if __name__ == "__main__":
    main()
