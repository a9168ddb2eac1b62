"""What no controller can exceed within an episode, from the lower bound's own argument.

    python -m lg_env.optimal.ceiling --json docs/results/ceiling_60v.json

The lower bound (lg_env.optimal.bound, inequalities (1) and (1')) holds at every time t of
every admissible start, so it also caps what any controller can reach by the end of the
episode, t <= T (the time limit):

    1/2 M v^2 + X_1 + X_2 + U_cog(x)  <=  E_budget = U_cog(x0) + min(F_max D_free(T), P_cap T).

Each exergy X_s >= 0 and U_cog >= -U_peak (its amplitude), so every closed cylinder holds at
most X_s <= E_gas = E_budget + U_peak. With the bound's one assumption (every trapped charge
keeps at least m_low, ``leak_allowance`` of it lost at most):

* **turning point**: X(m, V) grows with m at fixed V above ambient density, so the translator
  can only be where X+(m_low, V_s(x)) <= E_gas: the ceiling A_s is the largest such x on each
  side (it stays short of the head, where V_s = 0, for any m_low > 0);
* **pressure**: p depends on the density rho alone, and X = m w(rho) <= E_gas with
  w(rho) = int_{rho_a}^{rho} (p(r) - p_a) / r^2 dr increasing, so rho <= w^-1(E_gas / m): the
  lightest admissible charge m_low gives the ceiling.

Without the assumption (``leak_allowance = 1``, m_low = 0) neither is capped: the turning point
only by the head, the pressure not at all (a vanishing charge can be squeezed into a vanishing
volume). Nothing beyond the bound's (1) and (1') is assumed, so the ceilings are as loose as the
bound is: they count no loss (friction, blow-by, port openings) and no back-EMF. Over a 2 s
episode the bus's power alone allows far more energy than a start needs, and the ceiling says
nothing about whether the plant starts; it is reported so that the README's answer for the 60 V
rig rests on a number, not on "no ceiling follows".
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lg_env.optimal.bound import (DEFAULT_LEAK_ALLOWANCE, RelaxedPlant, _free_distance,
                                  power_cap_w)
from lg_env.tools import atomic_files
from lg_env.plant.cylinder import cylinder_closed

GRID_M = 1e-6               # resolution of the turning-point ceiling, m


@dataclass(frozen=True)
class Ceiling:
    time_limit_s: float
    leak_allowance: float
    energy_budget_j: float          # E_budget: the most E~ can hold by the time limit
    energy_by_force_j: float        # F_max D_free(T)
    energy_by_power_j: float        # P_cap T (inf without a bus)
    gas_energy_cap_j: float         # E_gas: the most one closed cylinder's exergy can hold
    turning_point_mm: float         # the larger of the two sides' ceilings
    head_mm: float                  # where the cylinder's volume vanishes (x_tdc + clearance)
    peak_pressure_bar: float        # inf without the assumption
    start_needs_j: float            # the floor X+(m_low, V) at the window's lower edge, the
                                    # lighter side: the least a turning point there holds (0
                                    # without the assumption)


def _density_cap(rp: RelaxedPlant, e_per_kg: float) -> float:
    """The largest density rho with w(rho) <= e_per_kg (w: exergy per kilogram), kg/m^3."""
    def w(rho: float) -> float:
        return float(rp.exergy(1.0, 1.0 / rho))
    lo, hi = rp.rho_a, 2.0 * rp.rho_a
    while w(hi) < e_per_kg:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if w(mid) <= e_per_kg else (lo, mid)
    return lo


def ceiling(config, commutation: str, x0_m: float, time_limit_s: float, window_lo_m: float, *,
            leak_allowance: float = DEFAULT_LEAK_ALLOWANCE, drive: str = "current") -> Ceiling:
    """The ceilings of the module docstring for a start from rest at x0, SI in, mm / bar out."""
    if not 0.0 <= leak_allowance <= 1.0:
        raise ValueError(f"leak_allowance must be in [0, 1] (1: no assumption on blow-by), "
                         f"got {leak_allowance}")
    if not time_limit_s > 0.0:
        raise ValueError(f"time_limit_s must be > 0, got {time_limit_s}")
    rp = RelaxedPlant.from_config(config, commutation)
    p_cap = power_cap_w(config, drive)
    # the same free-mass head start and charges as lower_bound()
    x = np.arange(-(rp.x_tdc + rp.clearance), rp.x_tdc + rp.clearance + GRID_M / 2, GRID_M)
    m_port = rp.rho_a * float(rp.volume(rp.x_port, 1.0))
    m_low = tuple((1.0 - leak_allowance) * min(m_port, rp.rho_a * float(rp.volume(x0_m, s)))
                  for s in (1.0, -1.0))
    u_peak = rp.cog_peak * rp.cog_period / (2.0 * math.pi)
    e_start = float(rp.cogging_energy(x0_m))
    e0_kin = max(e_start + u_peak, 0.0)          # the cogging well's depth, as in the bound
    by_force = rp.f_max * _free_distance(e0_kin, time_limit_s, rp.f_max, rp.mass)
    by_power = p_cap * time_limit_s
    budget = e_start + min(by_force, by_power)
    e_gas = budget + u_peak
    head = rp.x_tdc + rp.clearance
    reach = 0.0
    for s, m in zip((1.0, -1.0), m_low):
        xs = x[cylinder_closed(x, s, rp.x_port) & (s * x < head)]
        vol = rp.volume(xs, s)
        dense = m / vol >= rp.rho_a
        gas = np.where(dense, rp.exergy(m, np.where(dense, vol, 1.0)), 0.0) if m > 0 else 0 * xs
        ok = s * xs[gas <= e_gas]
        reach = max(reach, float(ok.max()) if ok.size else rp.x_port)
    m_min = min(m_low)
    if m_min > 0.0:
        rho = _density_cap(rp, e_gas / m_min)
        p_bar = rp.p_a * (rho / rp.rho_a) ** rp.k / 1e5
    else:
        p_bar = math.inf
    v_edge = float(rp.volume(window_lo_m, 1.0))          # the same on either side
    need = min(float(rp.exergy(m, v_edge)) if m / v_edge >= rp.rho_a else 0.0 for m in m_low)
    return Ceiling(time_limit_s=time_limit_s, leak_allowance=leak_allowance,
                   energy_budget_j=budget, energy_by_force_j=by_force, energy_by_power_j=by_power,
                   gas_energy_cap_j=e_gas, turning_point_mm=reach * 1e3, head_mm=head * 1e3,
                   peak_pressure_bar=p_bar, start_needs_j=max(need, 0.0))


def episode_ceiling(ep, leak_allowance: float = DEFAULT_LEAK_ALLOWANCE) -> Ceiling:
    """The ceiling of one reset episode (lg_env.optimal.episode.Episode): its own plant,
    commutation, drive, start position, time limit and window."""
    u = ep.env.unwrapped
    return ceiling(u.config, u.commutation, ep.x0_mm * 1e-3, ep.time_limit_s,
                   ep.window_mm[0] * 1e-3, leak_allowance=leak_allowance, drive=u.drive)


def scenario_ceilings(scenario: str = "bus_60v", leak_allowance: float = DEFAULT_LEAK_ALLOWANCE
                      ) -> dict[str, Any]:
    """Every shipped episode of an evaluate.py scenario: its ceiling beside what the oracle
    reached (lg_env/optimal/data), and the ceiling's spread over the episodes."""
    import gymnasium as gym
    from lg_env.optimal.episode import make_episode
    from lg_env.optimal.solutions import load_file
    from lg_env.scenarios import SCENARIOS

    sc = SCENARIOS[scenario]                    # its id is registered with its kwargs
    shipped = load_file()["scenarios"][scenario]
    env = gym.make(sc.env_id)
    rows = []
    for seed, entry in shipped.items():
        ep = make_episode(sc.env_id, int(seed), env=env)
        c = episode_ceiling(ep, leak_allowance)
        row = {"seed": int(seed), "oracle_turning_point_mm": entry["max_turning_point_mm"],
               "oracle_peak_pressure_bar": entry["peak_pressure_bar"],
               "oracle_started": entry["t_opt_s"] is not None, **asdict(c)}
        rows.append(row)
    env.close()

    def spread(key: str) -> dict[str, float | None]:
        vals = [r[key] for r in rows]
        return {k: (None if math.isinf(v) else v) for k, v in
                (("min", min(vals)), ("median", statistics.median(vals)), ("max", max(vals)))}
    keys = ("energy_budget_j", "start_needs_j", "turning_point_mm", "peak_pressure_bar",
            "oracle_turning_point_mm", "oracle_peak_pressure_bar")
    never = all(r["oracle_turning_point_mm"] <= r["turning_point_mm"] and
                r["oracle_peak_pressure_bar"] <= r["peak_pressure_bar"] for r in rows)
    summary = {k: spread(k) for k in keys}
    for r in rows:                      # JSON has no infinity: null is "no ceiling"
        r["peak_pressure_bar"] = None if math.isinf(r["peak_pressure_bar"]) else \
            r["peak_pressure_bar"]
    return {"scenario": scenario, "env_id": sc.env_id, "episodes": len(rows),
            "leak_allowance": leak_allowance, "summary": summary,
            "never_exceeded": never, "episodes_detail": rows}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lg_env.optimal.ceiling",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="bus_60v", help="an evaluate.py scenario (default "
                    "bus_60v, the real rig's 60 V bus)")
    ap.add_argument("--leak-allowance", type=float, default=DEFAULT_LEAK_ALLOWANCE)
    ap.add_argument("--json", type=Path, help="write the result here")
    args = ap.parse_args(argv)
    from lg_env.tools.run_record import run_record
    from lg_env.scenarios import SCENARIOS
    names = list(SCENARIOS)
    if args.scenario not in names:
        ap.error(f"--scenario must be one of {', '.join(names)}, got {args.scenario!r}")
    if not 0.0 <= args.leak_allowance <= 1.0:
        ap.error(f"--leak-allowance must be in [0, 1], got {args.leak_allowance}")
    result = {a: scenario_ceilings(args.scenario, a) for a in sorted({args.leak_allowance, 1.0})}
    for a, r in result.items():
        s = r["summary"]
        print(f"{args.scenario}, leak allowance {a}: {r['episodes']} episodes; energy budget "
              f"{s['energy_budget_j']['median']:.0f} J (a start needs "
              f"{s['start_needs_j']['median']:.1f} J); ceilings: turning point "
              f"{s['turning_point_mm']['median']:.3f} mm (the head at "
              f"{r['episodes_detail'][0]['head_mm']:.3f} mm), peak pressure "
              f"{'none' if s['peak_pressure_bar']['median'] is None else '%.3g bar' % s['peak_pressure_bar']['median']}; "
              f"the oracle reached at most "
              f"{s['oracle_turning_point_mm']['max']:.2f} mm, "
              f"{s['oracle_peak_pressure_bar']['max']:.2f} bar; never exceeded: "
              f"{r['never_exceeded']}")
    if args.json:
        record = run_record(command=["python", "-m", "lg_env.optimal.ceiling",
                                     *(sys.argv[1:] if argv is None else argv)],
                            seeds=None, results={str(a): r for a, r in result.items()})
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_files.write_text(args.json, json.dumps(record, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
