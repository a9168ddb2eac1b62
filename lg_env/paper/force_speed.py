"""Force-speed curve of the drive: mean force, ripple and peak phase current at constant speed.

    python -m lg_env.paper.force_speed --json docs/results/force_speed.json [--png FILE]
        [--plant KEY=VALUE ...] [--feed-forward on|off]

The translator is moved at a prescribed constant speed (the plant's P_PRESCRIBED mode: the same
compiled drive, commutation and event handling as in every episode, with the mechanics frozen)
with the full 34 A set point in the direction of motion. After a run-in of two electrical periods
the mean force is the motor's work over exactly one electrical period (2 pole pitches, all six
sectors) divided by its length; ripple is max - min of the force sampled every 2 us over it.

Beside it, the averaged reference ("L -> 0"): a DC-equivalent circuit, in which the current follows the set point instantly wherever the bus can drive it,
i(x) = min(i*, (V_bus - k(x) v) / R_eq), R_eq = 2R (six-step) or 1.5R (square wave).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from numba import njit

from lg_env.config import PlantConfig, load_plant_config
from lg_env.plant import layout
from lg_env.plant.commutation import force_constant, pattern_norm, phase_constants
from lg_env.plant.integrator import advance, reset_state
from lg_env.plant.model import pack
from lg_env.tools import atomic_files

SPEEDS_M_S = tuple(np.round(np.arange(0.25, 6.0001, 0.25), 2))
SAMPLE_S = 2e-6          # force sample spacing (and integrator substep) of the curve, s


@njit(cache=True, error_model="numpy")
def _run_at_speed(S, P, command, n_run_in, n_measure):
    """Run in, then sample the motor force every substep; returns (forces, peak |i_j|)."""
    for _ in range(n_run_in):
        advance(S, P, command, 1)
    forces = np.empty(n_measure)
    peak = 0.0
    for k in range(n_measure):
        advance(S, P, command, 1)
        ka, kb, kc = phase_constants(S[layout.S_X], P)
        forces[k] = ka * S[layout.S_IA] + kb * S[layout.S_IB] + kc * S[layout.S_IC]
        peak = max(peak, S[layout.S_PEAK_I])
    return forces, peak


def drive_params(config: PlantConfig, commutation: str, feed_forward: bool,
                 sample_s: float = SAMPLE_S) -> np.ndarray:
    """Packed parameters for a constant-speed run (fine substep, prescribed motion)."""
    P = pack(config.replace(substep=sample_s * 1e6), "current", commutation, feed_forward)
    P[layout.P_PRESCRIBED] = 1.0
    return P


def force_at_speed(config: PlantConfig, speed_m_s: float, commutation: str = "six_step",
                   feed_forward: bool = True, current_a: float | None = None,
                   sample_s: float = SAMPLE_S) -> dict[str, float]:
    """Mean force (N), ripple (N) and peak phase current (A) at a constant speed > 0.

    ``current_a``: the set point along the motion (negative: braking), default the limit.
    """
    if not speed_m_s > 0.0:
        raise ValueError(f"speed_m_s must be > 0, got {speed_m_s}")
    P = drive_params(config, commutation, feed_forward, sample_s)
    command = float(P[layout.P_IMAX]) if current_a is None else float(current_a)
    S = np.zeros(layout.N_STATE)
    reset_state(S, P, 0.0)
    S[layout.S_V], S[layout.S_STUCK], S[layout.S_DIR] = speed_m_s, 0.0, 1.0
    period = 2.0 * P[layout.P_POLE] / speed_m_s                  # one electrical period, s
    n_period = max(int(round(period / sample_s)), 60)
    n_run_in = max(2 * n_period, int(10 * P[layout.P_TAU_I] / sample_s))
    _run_at_speed(S, P, command, n_run_in, 0)
    x0, w0 = S[layout.S_X], S[layout.S_WMOT]
    forces, peak = _run_at_speed(S, P, command, 0, n_period)
    mean = (S[layout.S_WMOT] - w0) / (S[layout.S_X] - x0)
    return {"mean_force_n": float(mean), "ripple_n": float(forces.max() - forces.min()),
            "min_force_n": float(forces.min()), "max_force_n": float(forces.max()),
            "peak_phase_current_a": float(peak)}


def averaged_force(config: PlantConfig, speed_m_s: float, commutation: str = "six_step") -> float:
    """Mean force of the DC-equivalent (L -> 0) drive at constant speed, N."""
    P = pack(config, "current", commutation)
    x = np.linspace(0.0, 2.0 * P[layout.P_POLE], 6001)[:-1]
    k = np.array([force_constant(xi, P) for xi in x])
    r_eq = pattern_norm(int(P[layout.P_COMM])) * P[layout.P_R]
    i = np.minimum(P[layout.P_IMAX], (P[layout.P_VBUS] - k * speed_m_s) / r_eq)
    return float(np.mean(k * i))


# The force map the energy-shaping starter plans with (agents/stroke_model.py): set points as
# fractions of the limit along the motion (negative: braking), and speeds; 10-us samples are
# within 0.5 % of the 2-us curve (tests/test_drive.py) at a fifth of the cost.
MAP_FRACTIONS = (-1.0, -0.5, -0.25, 0.25, 0.5, 1.0)
MAP_SPEEDS_M_S = tuple(np.round(np.arange(0.5, 7.0001, 0.5), 2))
MAP_SAMPLE_S = 1e-5


def force_map(config: PlantConfig, commutation: str = "six_step", feed_forward: bool = True
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(fractions, speeds m/s, ratio[fraction, speed]): mean force at constant speed over the
    same set point's force at standstill (the sector-averaged force constant times the current).

    What a drive test bench gives the engineer; ratio 1 would be the ideal current source.
    Speed 0 is included with ratio 1.
    """
    P = pack(config, "current", commutation, feed_forward)
    x = np.linspace(0.0, 2.0 * P[layout.P_POLE], 6001)[:-1]
    k_mean = float(np.mean([force_constant(xi, P) for xi in x]))
    i_max = float(P[layout.P_IMAX])
    speeds = np.array((0.0,) + MAP_SPEEDS_M_S)
    ratio = np.ones((len(MAP_FRACTIONS), len(speeds)))
    for a, frac in enumerate(MAP_FRACTIONS):
        for b, speed in enumerate(MAP_SPEEDS_M_S, start=1):
            f = force_at_speed(config, float(speed), commutation, feed_forward, frac * i_max,
                               MAP_SAMPLE_S)["mean_force_n"]
            ratio[a, b] = f / (frac * i_max * k_mean)
    return np.array(MAP_FRACTIONS), speeds, ratio


def curve(config: PlantConfig, feed_forward: bool = True,
          speeds: tuple[float, ...] = SPEEDS_M_S) -> list[dict]:
    v = config.values
    rows = []
    for comm in ("six_step", "square_wave"):
        for speed in speeds:
            row = {"commutation": comm, "speed_m_s": float(speed),
                   **force_at_speed(config, float(speed), comm, feed_forward),
                   "averaged_mean_force_n": averaged_force(config, float(speed), comm),
                   "bus_voltage_v": v["bus_voltage"], "phase_inductance_mh": v["phase_inductance"],
                   "phase_resistance_ohm": v["phase_resistance"],
                   "current_loop_time_constant_ms": v["current_loop_time_constant"],
                   "force_constant_n_per_a": v["force_constant"], "pole_pitch_mm": v["pole_pitch"],
                   "current_limit_a": v["current_limit"], "feed_forward": feed_forward}
            rows.append(row)
    return rows


def _plot(rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for comm, color in (("six_step", "C0"), ("square_wave", "C1")):
        r = [row for row in rows if row["commutation"] == comm]
        s = [row["speed_m_s"] for row in r]
        ax.plot(s, [row["mean_force_n"] for row in r], color=color, label=f"{comm}: per-phase")
        ax.fill_between(s, [row["min_force_n"] for row in r], [row["max_force_n"] for row in r],
                        color=color, alpha=0.15)
        ax.plot(s, [row["averaged_mean_force_n"] for row in r], "--", color=color,
                label=f"{comm}: averaged (L -> 0)")
    r0 = rows[0]
    ax.set(xlabel="speed (m/s)", ylabel="force (N)",
           title=f"Motor force at {r0['current_limit_a']:g} A, {r0['bus_voltage_v']:g} V bus, "
                 f"L = {r0['phase_inductance_mh']:g} mH (band: ripple)")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _parse_overrides(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--plant expects KEY=VALUE, got {item!r}")
        try:
            out[key] = float(value)
        except ValueError:
            raise ValueError(f"--plant {key}: {value!r} is not a number") from None
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, required=True, help="result file")
    ap.add_argument("--png", type=Path, help="plot (default: the JSON path with .png)")
    ap.add_argument("--plant", nargs="*", default=[], metavar="KEY=VALUE",
                    help="plant parameters in configs/plant/paper.yaml's units")
    ap.add_argument("--feed-forward", choices=("on", "off"), default="on")
    args = ap.parse_args(argv)
    try:
        config = load_plant_config(None, _parse_overrides(args.plant))
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from lg_env.tools.run_record import run_record
    rows = curve(config, args.feed_forward == "on", SPEEDS_M_S)
    record = {**run_record(config=config.to_dict(), seed=None,
                           command=" ".join(["python -m lg_env.paper.force_speed", *(argv or sys.argv[1:])])),
              "rows": rows}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    atomic_files.write_text(args.json, json.dumps(record, indent=1))
    png = args.png or args.json.with_suffix(".png")
    _plot(rows, png)
    low = {row["commutation"]: row["mean_force_n"] for row in rows[::-1]}   # the slowest row
    for row in rows:
        print(f"{row['commutation']:>11} {row['speed_m_s']:5.2f} m/s  {row['mean_force_n']:6.1f} N"
              f" ({100 * (row['mean_force_n'] / low[row['commutation']] - 1):+5.1f} %)"
              f"  ripple {row['ripple_n']:5.1f} N"
              f"  peak {row['peak_phase_current_a']:5.1f} A   averaged {row['averaged_mean_force_n']:6.1f} N")
    print(f"wrote {args.json} and {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
