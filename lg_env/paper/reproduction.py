"""Reproduce the seed paper's evidence with the calibrated plant, as figures and a target table.

    python -m lg_env.paper.reproduction --out DIR [--seed N] [--config PLANT.yaml]

Writes DIR/fig09_pressure_volume.png, DIR/fig12_starting_force.png,
DIR/fig13_constant_force.png and DIR/validation.json (every target: what the paper says, what
the model gives, the tolerance and pass/fail; plus the config, seed and package versions).
Targets (Zulkifli, Karsiti & Aziz, IEEE VPPC 2008):

  Fig. 9   cranked at 440 cycles/min, the leakage model's peak pressure is 28 % (+-3) below
           the leak-free ideal, and the ideal peak is on the figure's scale (16-17 bar)
  Fig. 12  the required single-stroke force (eq. 10) grows with speed over 6, 60, 120 and 240
           cycles/min and exceeds 5 kN at 240 cycles/min
  Fig. 13  280, 300, 350 and 400 N in the direction of motion all reach 34.5 mm; 350 and 400 N
           within 0.5 s, 280 and 300 N within 1.0 s; more force, sooner
  Sec. V   cyclic frequency at full amplitude 25 +- 2 Hz for all four forces

The targets are computed by the functions below (tests/test_validation.py calls them too); a
target the model misses is reported with its shortfall, never with a widened tolerance.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from lg_env.paper.calibrate import (FIG9_CPM, FIG9_REDUCTION, FIG13_FORCES, FIG13_WINDOWS,
                              TARGET_FREQUENCY_HZ)
from lg_env.paper.resonance import FULL_AMPLITUDE_MM, ResonanceRun, constant_force_run
from lg_env.tools.run_record import package_versions
from lg_env.config import PlantConfig, load_plant_config
from lg_env.plant import layout
from lg_env.plant.cylinder import gas_volume
from lg_env.plant.cranking import (cranked_pressures, ideal_peak_pressure,
                                   required_starting_force, single_stroke, sinusoid)
from lg_env.tools import atomic_files

FIG12_CPM = (6.0, 60.0, 120.0, 240.0)
FIG12_MIN_PEAK_N = 5000.0
FIG9_TOL = 0.03                     # +-3 percentage points on the 28 % reduction
FIG9_IDEAL_BAR = (16.0, 17.0)
FREQ_TOL_HZ = 2.0
FIG13_RUN_S = 1.2                   # long enough for every window plus the cycle after reaching


def _target(target: str, paper, model, tolerance: str, passed: bool, unit: str = "",
            notes: str = "") -> dict:
    return {"target": target, "paper": paper, "model": model, "tolerance": tolerance,
            "pass": bool(passed), "unit": unit, "notes": notes}


# --- Fig. 9 -----------------------------------------------------------------------------------
def fig9_data(cfg: PlantConfig) -> dict:
    """Cylinder-1 pressure over the last of two cranked cycles, ideal and with leakage."""
    prof = sinusoid(cfg.si["tdc_amplitude"], FIG9_CPM, 2)
    last = prof.t >= prof.t[-1] - 60.0 / FIG9_CPM
    P = cfg.pack()
    vol_cm3 = gas_volume(prof.x[last], 1.0, P[layout.P_XTDC], P[layout.P_CLEAR],
                         P[layout.P_AREA]) * 1e6
    p_leak, _ = cranked_pressures(cfg, prof)
    p_ideal, _ = cranked_pressures(cfg.replace(leak_area=0.0), prof)
    return {"x_mm": prof.x[last] * 1e3, "volume_cm3": vol_cm3,
            "p_ideal_bar": p_ideal[last] / 1e5, "p_leak_bar": p_leak[last] / 1e5}


def fig9_targets(cfg: PlantConfig, data: dict | None = None) -> list[dict]:
    d = data if data is not None else fig9_data(cfg)
    ideal, leak = float(np.max(d["p_ideal_bar"])), float(np.max(d["p_leak_bar"]))
    analytic = ideal_peak_pressure(cfg) / 1e5
    red = 1.0 - leak / ideal
    lo, hi = FIG9_IDEAL_BAR
    return [
        _target("Fig. 9: peak-pressure reduction by blow-by at 440 cycles/min, full stroke",
                round(FIG9_REDUCTION * 100, 6), round(red * 100, 2), f"+-{FIG9_TOL * 100:g} points",
                abs(red - FIG9_REDUCTION) <= FIG9_TOL, "%",
                f"absolute pressures: leakage peak {leak:.2f} bar vs ideal {ideal:.2f} bar "
                f"(gauge-pressure reduction {100 * (1 - (leak - 1.01325) / (ideal - 1.01325)):.1f} %)"),
        _target("Fig. 9: leak-free (ideal) peak pressure on the figure's scale",
                "16-17 (ideal curve near 16 on an 18-bar axis)", round(ideal, 2), f"[{lo}, {hi}]",
                lo <= ideal <= hi, "bar",
                f"closed-form p_a (V_port / V_tdc)^k = {analytic:.2f} bar"),
    ]


# --- Fig. 12 ----------------------------------------------------------------------------------
def fig12_data(cfg: PlantConfig) -> dict:
    """Single strokes TDC2 -> TDC1 at the four speeds: profile, compression force, eq. 10 force."""
    out = {}
    for cpm in FIG12_CPM:
        prof = single_stroke(cfg.si["tdc_amplitude"], cpm)
        p1, _ = cranked_pressures(cfg, prof)
        f_req = required_starting_force(cfg, prof)
        area = cfg.pack()[layout.P_AREA]
        out[cpm] = {"t": prof.t, "x_mm": prof.x * 1e3,
                    "compression_n": area * (p1 - cfg.si["ambient_pressure"]), "f_req_n": f_req}
    return out


def leak_area_for_fig12(cfg: PlantConfig) -> float:
    """The leak area (mm^2) at which the 240 cycles/min peak would just reach 5 kN (for notes)."""
    prof = single_stroke(cfg.si["tdc_amplitude"], 240.0)
    g = lambda a: float(np.max(required_starting_force(cfg.replace(leak_area=a), prof))) \
        - FIG12_MIN_PEAK_N
    return float(brentq(g, 0.0, cfg.values["leak_area"], xtol=1e-4)) if g(0.0) > 0 else math.nan


def fig12_targets(cfg: PlantConfig, data: dict | None = None) -> list[dict]:
    d = data if data is not None else fig12_data(cfg)
    peaks = [float(np.max(d[c]["f_req_n"])) for c in FIG12_CPM]
    grows = all(b > a for a, b in zip(peaks, peaks[1:]))
    peak240 = peaks[-1]
    notes = ""
    if peak240 <= FIG12_MIN_PEAK_N:
        a5 = leak_area_for_fig12(cfg)
        from lg_env.paper.calibrate import leak_reduction
        red = leak_reduction(cfg.replace(leak_area=a5)) if math.isfinite(a5) else math.nan
        notes = (f"short by {FIG12_MIN_PEAK_N - peak240:.0f} N "
                 f"({100 * (1 - peak240 / FIG12_MIN_PEAK_N):.1f} %). With this blow-by law 5 kN at "
                 f"240 cycles/min needs leak_area <= {a5:.3f} mm^2, which lowers the Fig. 9 "
                 f"reduction to {100 * red:.1f} % (paper: 28 %): Fig. 9 and Fig. 12 cannot both "
                 "hold with an orifice leak; leak_area is fitted to Fig. 9 (measured data).")
    return [
        _target("Fig. 12: required single-stroke force grows with speed (6, 60, 120, 240 cpm)",
                "increasing", [round(p) for p in peaks], "strictly increasing", grows, "N",
                "peak of eq. 10 over a half-sine stroke TDC2 -> TDC1, from rest with ambient gas"),
        _target("Fig. 12: peak required force at 240 cycles/min", "> 5000", round(peak240),
                "> 5000", peak240 > FIG12_MIN_PEAK_N, "N", notes),
    ]


# --- Fig. 13 and sec. V -----------------------------------------------------------------------
def fig13_data(cfg: PlantConfig) -> dict[float, ResonanceRun]:
    return {F: constant_force_run(cfg, F, FIG13_RUN_S) for F in FIG13_FORCES}


def fig13_targets(cfg: PlantConfig, runs: dict[float, ResonanceRun] | None = None) -> list[dict]:
    r = runs if runs is not None else fig13_data(cfg)
    times = {F: r[F].reach_time_s for F in FIG13_FORCES}
    first = [r[F].reach_amplitude_mm for F in FIG13_FORCES]
    after = "; ".join(
        f"{F:.0f} N: head strike at {r[F].t[-1]:.3f} s" if r[F].head_strike else
        f"{F:.0f} N: {r[F].final_amplitude_mm:.1f} mm at {FIG13_RUN_S} s" for F in FIG13_FORCES)
    out = [_target("Fig. 13: all four forces reach full amplitude", FULL_AMPLITUDE_MM,
                   [round(a, 2) if math.isfinite(a) else None for a in first],
                   f">= {FULL_AMPLITUDE_MM} mm within {FIG13_RUN_S} s",
                   all(math.isfinite(t) for t in times.values()), "mm",
                   "first turning point at |x| >= 34.5 mm, 280/300/350/400 N. Afterwards the "
                   "constant force keeps pumping until blow-by balances it: " + after)]
    for F in FIG13_FORCES:
        t, w = times[F], FIG13_WINDOWS[F]
        out.append(_target(f"Fig. 13: {F:.0f} N reaches 34.5 mm within the plot's {w} s",
                           f"<= {w}", round(t, 4) if math.isfinite(t) else None, f"<= {w} s",
                           math.isfinite(t) and t <= w, "s",
                           "time of the first turning point at |x| >= 34.5 mm"
                           + ("" if math.isfinite(t) else
                              f"; not reached, largest amplitude {r[F].max_amplitude_mm:.2f} mm")))
    seq = [times[F] for F in FIG13_FORCES]
    out.append(_target("Fig. 13: more force, sooner", "decreasing with force",
                       [round(t, 4) if math.isfinite(t) else None for t in seq],
                       "strictly decreasing", all(b < a for a, b in zip(seq, seq[1:])), "s"))
    return out


def sec5_targets(cfg: PlantConfig, runs: dict[float, ResonanceRun] | None = None) -> list[dict]:
    r = runs if runs is not None else fig13_data(cfg)
    out = []
    for F in FIG13_FORCES:
        f = r[F].frequency_hz
        out.append(_target(f"Sec. V: cyclic frequency at full amplitude, {F:.0f} N",
                           TARGET_FREQUENCY_HZ, round(f, 2) if math.isfinite(f) else None,
                           f"+-{FREQ_TOL_HZ} Hz",
                           math.isfinite(f) and abs(f - TARGET_FREQUENCY_HZ) <= FREQ_TOL_HZ, "Hz",
                           "interpolated at 34.5 mm between the half-cycles around it"))
    return out


# --- figures ----------------------------------------------------------------------------------
def plot_fig9(d: dict, path: Path) -> None:
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(d["volume_cm3"], d["p_ideal_bar"], label="ideal (no leakage)")
    ax[0].plot(d["volume_cm3"], d["p_leak_bar"], label="leakage model (fitted)")
    ax[0].set(xlabel="cylinder-1 volume (cm$^3$)", ylabel="pressure (bar abs)", ylim=(0, 18),
              title="Engine compression pressure vs volume, 440 cycles/min")
    ax[1].plot(d["x_mm"], d["p_ideal_bar"], label="ideal (no leakage)")
    ax[1].plot(d["x_mm"], d["p_leak_bar"], label="leakage model (fitted)")
    ax[1].set(xlabel="displacement x (mm)", ylabel="pressure (bar abs)", ylim=(0, 18),
              title="same cycle vs displacement")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend()
    fig.suptitle("Fig. 9 analogue (paper: leakage model 28 % below ideal)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_fig12(d: dict, path: Path) -> None:
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    for cpm in FIG12_CPM:
        e = d[cpm]
        lab = f"{60 / cpm / 2:g}-s stroke ({cpm:g} cpm)"
        ax[0].plot(e["t"] / e["t"][-1], e["x_mm"], label=lab)
        ax[1].plot(e["x_mm"], e["compression_n"], label=lab)
        ax[2].plot(e["x_mm"], e["f_req_n"], label=lab)
    ax[0].set(xlabel="time / stroke time", ylabel="displacement (mm)",
              title="displacement profiles: one half-sine, 5 / 0.5 / 0.25 / 0.125 s")
    ax[1].set(xlabel="displacement (mm)", ylabel="force (N)", title="engine compression force")
    ax[2].set(xlabel="displacement (mm)", ylabel="force (N)", ylim=(-6000, 6000),
              title="required starting force (eq. 10)")
    ax[2].axhline(FIG12_MIN_PEAK_N, ls="--", c="k", lw=0.8, label="5 kN (paper, 240 cpm)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("Fig. 12 analogue: single stroke TDC2 -> TDC1 at four speeds")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_fig13(runs: dict[float, ResonanceRun], path: Path) -> None:
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 2, figsize=(12, 7))
    for a, F in zip(ax.ravel(), (400.0, 350.0, 280.0, 300.0)):     # the paper's panel order
        r, w = runs[F], FIG13_WINDOWS[F]
        keep = r.t <= w
        a.plot(r.t[keep], r.x_mm[keep], lw=0.8)
        for s in (1, -1):
            a.axhline(s * FULL_AMPLITUDE_MM, ls="--", c="k", lw=0.7)
        if math.isfinite(r.reach_time_s):
            a.axvline(r.reach_time_s, c="r", lw=0.7, label=f"34.5 mm at {r.reach_time_s:.3f} s")
            a.legend(loc="lower right", fontsize=8)
        a.set(xlim=(0, w), ylim=(-40, 40), xlabel="time (s)", ylabel="displacement (mm)",
              title=f"{F:.0f} N continuous flat force")
        a.grid(alpha=0.3)
    fig.suptitle("Fig. 13 analogue: constant force in the direction of motion, from rest at x = 0")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def validate(cfg: PlantConfig, out: Path | None = None) -> list[dict]:
    """All targets; with ``out`` also the three figures."""
    d9, d12, runs = fig9_data(cfg), fig12_data(cfg), fig13_data(cfg)
    targets = (fig9_targets(cfg, d9) + fig12_targets(cfg, d12) + fig13_targets(cfg, runs)
               + sec5_targets(cfg, runs))
    if out is not None:
        import matplotlib
        matplotlib.use("Agg")
        plot_fig9(d9, out / "fig09_pressure_volume.png")
        plot_fig12(d12, out / "fig12_starting_force.png")
        plot_fig13(runs, out / "fig13_constant_force.png")
    return targets


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """``python -m lg_env.paper.reproduction``; ``prog``: the console script's name (freepiston-validate)."""
    from lg_env import __version__
    ap = argparse.ArgumentParser(prog=prog or "python -m lg_env.paper.reproduction",
                                 description="Reproduce the seed paper's figures and targets")
    ap.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    ap.add_argument("--out", type=Path, required=True, metavar="DIR",
                    help="folder for figures and validation.json (required, no default)")
    ap.add_argument("--seed", type=int, default=0,
                    help="recorded in validation.json; the runs are deterministic (default: 0)")
    ap.add_argument("--config", type=Path, default=None, metavar="FILE",
                    help="plant YAML (default: the shipped configs/plant/paper.yaml)")
    ap.add_argument("--no-plots", action="store_true",
                    help="validation.json only, no figures (default: off, figures drawn)")
    args = ap.parse_args(argv)
    if not args.no_plots and importlib.util.find_spec("matplotlib") is None:
        print('error: the figures need matplotlib: pip install -e ".[plots]", or pass --no-plots',
              file=sys.stderr)
        return 2
    try:
        cfg = load_plant_config(args.config)
        np.random.seed(args.seed)
        args.out.mkdir(parents=True, exist_ok=True)
        targets = validate(cfg, None if args.no_plots else args.out)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    record = {"targets": targets, "passed": sum(t["pass"] for t in targets), "total": len(targets),
              "figures": [] if args.no_plots else [
                  "fig09_pressure_volume.png", "fig12_starting_force.png",
                  "fig13_constant_force.png"],
              "config": cfg.to_dict(), "config_file": cfg.path, "seed": args.seed,
              "versions": package_versions()}
    atomic_files.write_text(args.out / "validation.json",
                            json.dumps(record, indent=2, allow_nan=False))
    for t in targets:
        print(f"[{'PASS' if t['pass'] else 'FAIL'}] {t['target']}: paper {t['paper']}, "
              f"model {t['model']} {t['unit']} (tolerance {t['tolerance']})")
        if t["notes"] and not t["pass"]:
            print(f"       {t['notes']}")
    print(f"{record['passed']}/{record['total']} targets met; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
