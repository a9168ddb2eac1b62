"""Fit the plant parameters the paper does not give to the paper's own evidence.

    python -m lg_env.paper.calibrate [--out DIR] [--seed N] [--write-config]

Three parameters are not stated in the paper (Zulkifli, Karsiti & Aziz, IEEE VPPC 2008) but are
pinned by its figures. Each is fitted to one piece of evidence, in this order:

1. ``leak_area`` <- Fig. 9. Cranked through the full stroke at 440 cycles/min
   (x = -X cos(2 pi f t), prescribed, so mass and friction play no part), the leakage model's
   peak absolute pressure is 28 % below the leak-free ideal: p_peak = 0.72 p_ideal.
2. ``translator_mass`` <- Sec. V. With a constant force in the direction of motion (the paper's
   Fig. 13 simulation, ideal force source), the cyclic frequency at full amplitude, averaged over
   the four forces 280, 300, 350 and 400 N, is 25 Hz.
3. ``coulomb_friction`` <- Fig. 13. The paper plots 280 and 300 N over 1.0 s but 350 and 400 N
   over 0.5 s: the weak forces needed more than 0.5 s and at most 1.0 s to reach 34.5 mm. The
   280 N case is the most friction-sensitive one (the nearest to not reaching at all), so it pins
   friction: we take the friction at which 280 N reaches full amplitude at 0.75 s, the middle of
   its (0.5, 1.0] s window, which keeps the widest margin to both ends of the evidence.

Mass and friction interact weakly (friction shifts the frequency a little), so 3 and 2 are
iterated to a fixed point (friction first: the frequency needs every force to reach 34.5 mm). "Full amplitude" is interpolated in the turning-point sequence so that
the fitted quantities are continuous in the parameters: the amplitude envelope crosses 34.5 mm at
a time (reach time) and a frequency found by linear interpolation between the half-cycles around
it (half-cycle j from turning point j-1 to j: amplitude (|x_{j-1}| + |x_j|) / 2, frequency
1 / (2 (t_j - t_{j-1}))). The fit is deterministic (no random numbers); ``--seed`` is recorded.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from lg_env.config import PlantConfig, configs_dir, load_plant_config, DEFAULT_PLANT_FILE
from lg_env.plant.cranking import cranked_peak_pressure, ideal_peak_pressure
from lg_env.paper.resonance import constant_force_run
from lg_env.tools.run_record import package_versions
from lg_env.tools import atomic_files

FIG9_CPM = 440.0                    # cycles/min of the paper's cranking test
FIG9_REDUCTION = 0.28               # leakage model vs ideal, peak pressure
FIG13_FORCES = (280.0, 300.0, 350.0, 400.0)          # N
FIG13_WINDOWS = {280.0: 1.0, 300.0: 1.0, 350.0: 0.5, 400.0: 0.5}   # s, the plots' time spans
TARGET_FREQUENCY_HZ = 25.0
FRICTION_TARGET_FORCE = 280.0       # N
FRICTION_TARGET_TIME = 0.75         # s, middle of (0.5, 1.0]
FITTED = ("leak_area", "translator_mass", "coulomb_friction")
ROUNDING = {"leak_area": 3, "translator_mass": 3, "coulomb_friction": 1}


# --- the three fits -----------------------------------------------------------------------------
def leak_reduction(cfg: PlantConfig) -> float:
    """1 - (cranked peak with leakage) / (leak-free peak), full stroke at 440 cycles/min."""
    return 1.0 - cranked_peak_pressure(cfg, FIG9_CPM) / ideal_peak_pressure(cfg)


def fit_leak_area(cfg: PlantConfig) -> float:
    """leak_area (mm^2) with a 28 % peak-pressure reduction at 440 cycles/min (Fig. 9)."""
    lo, hi = cfg.parameters["leak_area"].low, cfg.parameters["leak_area"].high
    return float(brentq(lambda a: leak_reduction(cfg.replace(leak_area=a)) - FIG9_REDUCTION,
                        max(lo, 1e-3), hi, xtol=1e-5))


def mean_frequency(cfg: PlantConfig) -> float:
    """Mean over the Fig. 13 forces of the cyclic frequency at full amplitude, Hz."""
    f = [constant_force_run(cfg, F, 3.0, stop_after_full=True).frequency_hz for F in FIG13_FORCES]
    if not all(math.isfinite(v) for v in f):
        v = cfg.values
        raise RuntimeError("not every Fig. 13 force reaches full amplitude with translator_mass "
                           f"{v['translator_mass']} kg, coulomb_friction {v['coulomb_friction']} N, "
                           f"leak_area {v['leak_area']} mm^2")
    return float(np.mean(f))


def fit_mass(cfg: PlantConfig) -> float:
    """translator_mass (kg) with a 25 Hz mean frequency at full amplitude (sec. V)."""
    m0 = cfg.values["translator_mass"]
    f0 = mean_frequency(cfg)
    guess = m0 * (f0 / TARGET_FREQUENCY_HZ) ** 2         # a spring-mass scaling, then refine
    g = lambda m: mean_frequency(cfg.replace(translator_mass=m)) - TARGET_FREQUENCY_HZ
    return float(brentq(g, 0.9 * guess, 1.1 * guess, xtol=1e-5))


def reach_time(cfg: PlantConfig, force_n: float, duration_s: float = 3.0) -> float:
    """Envelope time to full amplitude, s (inf if it never gets there within duration_s)."""
    t = constant_force_run(cfg, force_n, duration_s, stop_after_full=True).envelope_time_s
    return t if math.isfinite(t) else math.inf


def friction_bracket(cfg: PlantConfig, force_n: float, window_s: float,
                     tol_n: float) -> tuple[float, float]:
    """(lo, hi), hi - lo <= tol_n: force_n reaches full amplitude within window_s with friction
    lo but not with hi. Bisection: the reach time grows with friction (to infinity where the
    force can no longer sustain 34.5 mm), so the bracket starts as [0 N, force_n]."""
    lo, hi = 0.0, force_n
    while hi - lo > tol_n:
        mid = 0.5 * (lo + hi)
        if reach_time(cfg.replace(coulomb_friction=mid), force_n) <= window_s:
            lo = mid
        else:
            hi = mid
    return lo, hi


def fit_friction(cfg: PlantConfig, tol_n: float = 0.01) -> float:
    """coulomb_friction (N) at which 280 N reaches full amplitude at 0.75 s (Fig. 13)."""
    if reach_time(cfg.replace(coulomb_friction=0.0), FRICTION_TARGET_FORCE) > FRICTION_TARGET_TIME:
        raise RuntimeError("even without friction 280 N needs more than 0.75 s")
    lo, hi = friction_bracket(cfg, FRICTION_TARGET_FORCE, FRICTION_TARGET_TIME, tol_n)
    return 0.5 * (lo + hi)


def largest_friction_within(cfg: PlantConfig, force_n: float, window_s: float,
                            tol_n: float = 0.05) -> float:
    """The largest friction (N) with which force_n still reaches full amplitude within window_s."""
    return friction_bracket(cfg, force_n, window_s, tol_n)[0]


def calibrate(cfg: PlantConfig, log=print, max_iterations: int = 8) -> dict:
    """Run the three fits (2 and 3 to a fixed point); returns the rounded values and a record."""
    leak = round(fit_leak_area(cfg), ROUNDING["leak_area"])
    cfg = cfg.replace(leak_area=leak)
    log(f"leak_area        = {leak:.3f} mm^2  (Fig. 9: reduction {leak_reduction(cfg):.4f}, "
        f"ideal peak {ideal_peak_pressure(cfg) / 1e5:.2f} bar, "
        f"leakage peak {cranked_peak_pressure(cfg, FIG9_CPM) / 1e5:.2f} bar)")
    history = []
    for it in range(max_iterations):
        # friction first: its fit needs only that 280 N can reach full amplitude at all, while
        # the frequency (mass fit) needs all four forces to reach it
        fric = round(fit_friction(cfg), ROUNDING["coulomb_friction"])
        cfg = cfg.replace(coulomb_friction=fric)
        mass = round(fit_mass(cfg), ROUNDING["translator_mass"])
        cfg = cfg.replace(translator_mass=mass)
        history.append({"iteration": it, "coulomb_friction": fric, "translator_mass": mass})
        log(f"iteration {it}: coulomb_friction = {fric:.1f} N, translator_mass = {mass:.3f} kg")
        if it > 0 and history[-2]["translator_mass"] == mass and \
                history[-2]["coulomb_friction"] == fric:
            break
    else:
        log("warning: mass/friction did not reach a fixed point in the rounding")
    runs = {F: constant_force_run(cfg, F, 3.0, stop_after_full=True) for F in FIG13_FORCES}
    for F, r in runs.items():
        log(f"  {F:.0f} N: full amplitude at {r.reach_time_s:.3f} s (envelope {r.envelope_time_s:.3f} s),"
            f" {r.frequency_hz:.2f} Hz")
    f_max = largest_friction_within(cfg, 280.0, 1.0)
    log(f"  for reference: the largest friction with which 280 N reaches 34.5 mm within 1.0 s "
        f"is {f_max:.1f} N (the paper's first estimate: 200 N)")
    return {
        "values": {"leak_area": leak, "translator_mass": cfg.values["translator_mass"],
                   "coulomb_friction": cfg.values["coulomb_friction"]},
        "iterations": history,
        "fig9_reduction": leak_reduction(cfg),
        "fig9_ideal_peak_bar": ideal_peak_pressure(cfg) / 1e5,
        "fig9_leak_peak_bar": cranked_peak_pressure(cfg, FIG9_CPM) / 1e5,
        "fig13": {str(int(F)): {"reach_time_s": r.reach_time_s, "envelope_time_s": r.envelope_time_s,
                                "frequency_hz": r.frequency_hz} for F, r in runs.items()},
        "largest_friction_280N_within_1s": f_max,
        "config": cfg,
    }


SOURCES = {
    "leak_area": "estimate, fitted to Fig. 9 by python -m lg_env.paper.calibrate (peak pressure 28 % "
                 "below the leak-free ideal, cranked over the full stroke at 440 cycles/min)",
    "translator_mass": "estimate, fitted to sec. V by python -m lg_env.paper.calibrate (mean cyclic "
                       "frequency at full amplitude 25 Hz over the Fig. 13 forces); similar "
                       "machines 4.8-7 kg",
    "coulomb_friction": "paper sec. IV-A: 200 N measured, 'adjusted in later stages'; fitted to "
                        "Fig. 13 by python -m lg_env.paper.calibrate (280 N reaches 34.5 mm at 0.75 s, "
                        "the middle of its 1.0-s plot) after leak_area (Fig. 9) and mass (sec. V)",
}


def write_config(path: Path, values: dict[str, float]) -> None:
    """Rewrite only the value and source lines of the fitted parameters in a plant YAML."""
    lines = path.read_text().splitlines(keepends=True)
    current = None
    for n, line in enumerate(lines):
        stripped = line.strip()
        if line.startswith("  ") and not line.startswith("   ") and stripped.endswith(":"):
            current = stripped[:-1]
        elif current in values and line.startswith("    value:"):
            lines[n] = f"    value: {values[current]}\n"
        elif current in values and line.startswith("    source:"):
            lines[n] = f"    source: {json.dumps(SOURCES[current])}\n"
    atomic_files.write_text(path, "".join(lines))
    reloaded = load_plant_config(path)            # the edit must leave a valid table
    for name, v in values.items():
        assert reloaded.values[name] == v, f"{name} not written"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("results/calibration"),
                    help="folder for calibration.json")
    ap.add_argument("--seed", type=int, default=0, help="recorded (the fit uses no random numbers)")
    ap.add_argument("--config", type=Path, default=None, help="plant YAML to start from")
    ap.add_argument("--write-config", action="store_true",
                    help="write the fitted values into the plant YAML (value/source lines only)")
    args = ap.parse_args(argv)
    try:
        path = args.config or configs_dir() / DEFAULT_PLANT_FILE
        np.random.seed(args.seed)
        result = calibrate(load_plant_config(path))
        cfg = result.pop("config")
        args.out.mkdir(parents=True, exist_ok=True)
        record = {"fitted": result, "rules": __doc__, "seed": args.seed, "config": cfg.to_dict(),
                  "start_config_file": str(path), "versions": package_versions()}
        atomic_files.write_text(args.out / "calibration.json", json.dumps(record, indent=2))
        print(f"wrote {args.out / 'calibration.json'}")
        if args.write_config:
            write_config(Path(path), result["values"])
            print(f"updated {path}: {result['values']}")
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
