"""How the headline results depend on the drive's estimates: phase inductance and bus voltage.

    python -m research.drive_sensitivity --json docs/results/drive_sensitivity.json

For each phase inductance L in 0.5-4 mH (the estimate is 2 mH):
  * the best starter's time to start: energy shaping on the nominal plant, reset seeds
    0-19, median;
  * the lowest bus voltage (5 V steps) at which the bus no longer limits the force at the peak
    speed of a start (5.5 m/s; lg_env.paper.force_speed), and at 150 V the mean force there as a
    share of the low-speed one.
For the shipped L, the mean force at 5.5 m/s against the bus voltage.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import gymnasium as gym

import lg_env  # noqa: F401  (registers the environments)
from freepistonstart.agents.catalogue import DriveSettings, make_starter
from lg_env.config import load_plant_config
from lg_env.paper.force_speed import force_at_speed
from lg_env.tools.run_record import run_record

INDUCTANCES_MH = (0.5, 1.0, 2.0, 3.0, 4.0)
PEAK_SPEED_M_S = 5.5
SEEDS = range(20)


def start_time(config, seeds=SEEDS) -> tuple[float, int]:
    env = gym.make("FreePistonStart-v0", plant=config)
    times, ok = [], 0
    for seed in seeds:
        starter = make_starter("energy_shaping", config, DriveSettings())
        obs, info = env.reset(seed=seed)
        starter.reset()
        while True:
            obs, _, te, tr, info = env.step(starter.act(obs))
            if te or tr:
                break
        if info["is_success"]:
            ok += 1
            times.append(info["sim_time_s"])
    return (statistics.median(times) if times else float("nan")), ok


def bus_to_hold(config, speed=PEAK_SPEED_M_S) -> float:
    """Lowest bus (5-V steps) at which the bus no longer limits the force at this speed: the
    mean force is within 2 % of the 600-V one (what remains is the commutation at the
    regulator's own bandwidth, which no bus voltage removes)."""
    unlimited = force_at_speed(config.replace(bus_voltage=600.0), speed)["mean_force_n"]
    for vbus in range(100, 601, 5):
        if force_at_speed(config.replace(bus_voltage=float(vbus)), speed)["mean_force_n"] >= (
                0.98 * unlimited):
            return float(vbus)
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", type=Path, required=True)
    args = ap.parse_args()
    base = load_plant_config()
    rows = []
    for ind in INDUCTANCES_MH:
        c = base.replace(phase_inductance=ind)
        t, ok = start_time(c)
        low = force_at_speed(c, 0.5)["mean_force_n"]
        at_peak = force_at_speed(c, PEAK_SPEED_M_S)["mean_force_n"]
        row = {"phase_inductance_mh": ind, "energy_shaping_median_start_s": t,
               "energy_shaping_successes": ok, "episodes": len(SEEDS),
               "force_at_5_5_m_s_share_of_low_speed": at_peak / low,
               "bus_voltage_not_limiting_at_5_5_m_s_v": bus_to_hold(c)}
        print(row, flush=True)
        rows.append(row)
    bus_rows = []
    low = force_at_speed(base, 0.5)["mean_force_n"]
    for vbus in (150.0, 175.0, 200.0, 250.0, 300.0):
        r = force_at_speed(base.replace(bus_voltage=vbus), PEAK_SPEED_M_S)
        bus_rows.append({"bus_voltage_v": vbus, "mean_force_n": r["mean_force_n"],
                         "share_of_low_speed": r["mean_force_n"] / low,
                         "peak_phase_current_a": r["peak_phase_current_a"]})
        print(bus_rows[-1], flush=True)
    record = {**run_record(config=base.to_dict(), seed=0,
                           command="python -m research.drive_sensitivity --json "
                                   + str(args.json)),
              "inductance": rows, "bus_at_peak_speed": bus_rows}
    args.json.write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
