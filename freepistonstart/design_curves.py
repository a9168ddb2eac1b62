"""Design curves: minimum time to start against bus voltage, current limit and translator mass.

    python -m freepistonstart.design_curves                 # docs/results/design_curves.json + PNGs
    python -m freepistonstart.design_curves --check         # is the shipped JSON still current?

For each value (one plant parameter changed from configs/plant/paper.yaml, everything else
nominal, reset seed ``--seed``), the oracle (freepistonstart.oracle, lg_env.optimal's search from energy shaping) and the energy-shaping starter
(built with the changed data sheet: the engineer knows the plant) solve the same episode, and
the lower bound is computed; a point where the oracle finds no start records its largest
turning point and peak pressure instead. Also: the lowest bus voltage at which the oracle
starts the plant at the nominal current limit (bisection to 1 V), and the 60 V point in full.
Along each sweep the previous value's start is also tried as it is (for a higher current limit
scaled to the same amperes: a start at the lower limit is a start at the higher one), so a
search miss cannot make the time rise with the current limit; every point keeps its actions.
"No start" is what the search found within the 2 s episode, not a proof; the bound's argument
(lg_env.optimal.bound) counts the bus's power but not its back-EMF limit, so it cannot exclude
a start at a low bus voltage; what it does cap at 60 V (lg_env.optimal.ceiling) is recorded
beside the oracle's 60 V point.

Every point records its fingerprint (lg_env.optimal.provenance); ``--check`` recomputes them
and exits 1 if any differs (the curves were computed from another plant or code version).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from lg_env.optimal.ceiling import episode_ceiling
from lg_env.optimal.episode import make_episode
from lg_env.optimal.provenance import ROOT, code_hash, fingerprint, versions
from lg_env.optimal.solve import DEFAULT_BUDGET
from freepistonstart.oracle import solve_episode
from lg_env.tools import atomic_files

ENV_ID = "FreePistonStart-v0"
SWEEPS: dict[str, tuple[str, list[float]]] = {
    "bus_voltage": ("V", [40, 50, 60, 70, 80, 90, 100, 120, 150, 175, 200]),
    "current_limit": ("A", [10, 15, 20, 25, 30, 34, 40, 50, 60]),
    "translator_mass": ("kg", [3.0, 3.5, 4.0, 4.523, 5.0, 5.5, 6.0, 7.0, 8.0]),
}
OUT_JSON = ROOT / "docs" / "results" / "design_curves.json"
OUT_DIR = ROOT / "docs" / "figures"


def point(parameter: str, value: float, seed: int, budget: int,
          guesses: Sequence[tuple[str, np.ndarray]] = ()) -> dict[str, Any]:
    r = solve_episode(ENV_ID, seed, {"plant": {parameter: value}}, budget=budget,
                      guesses=guesses)
    keep = ("t_opt_s", "energy_shaping_t_s", "t_lower_bound_s", "strokes",
            "max_turning_point_mm", "peak_pressure_bar", "replay_success", "strategy",
            "fingerprint", "evaluations", "wall_s")
    return {"parameter": parameter, "value": value, **{k: r[k] for k in keep},
            "actions": r["actions"]}


def neighbour_guess(parameter: str, previous: dict[str, Any] | None,
                    value: float) -> list[tuple[str, np.ndarray]]:
    """The previous (smaller) value's start as a candidate for this one. With a higher current
    limit its actions are scaled by I_prev / I, so the set points in amperes are the same: the
    plant then runs the same start, and the curve cannot rise with the limit by a search miss.
    For the bus voltage and the mass it is only a guess (the replay decides)."""
    if previous is None or previous["actions"] is None:
        return []
    scale = previous["value"] / value if parameter == "current_limit" else 1.0
    return [(f"{parameter} = {previous['value']:g}",
             np.asarray(previous["actions"], dtype=np.float64) * scale)]


def lowest_starting_bus(seed: int, budget: int, lo: float = 40.0, hi: float = 150.0,
                        resolution: float = 1.0, say=print) -> dict[str, Any]:
    """Bisection on the bus voltage between a value without a start and one with."""
    probes = []

    def starts(v: float) -> bool:
        p = point("bus_voltage", v, seed, budget)
        probes.append(p)
        say(f"  bus {v:.1f} V: " + ("start" if p["t_opt_s"] else "no start"))
        return p["t_opt_s"] is not None

    if starts(lo) or not starts(hi):
        return {"lowest_v": None, "probes": probes,
                "note": f"no change of outcome between {lo} and {hi} V"}
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        if starts(mid):
            hi = mid
        else:
            lo = mid
    return {"lowest_v": hi, "highest_without_start_v": lo, "resolution_v": resolution,
            "probes": probes}


def plot(record: dict[str, Any], out_dir: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for parameter, (unit, _) in SWEEPS.items():
        pts = [p for p in record["points"] if p["parameter"] == parameter]
        fig, ax = plt.subplots(figsize=(6.0, 3.8), layout="constrained")
        for key, label, style in (("t_opt_s", "oracle (privileged)", "o-"),
                                  ("energy_shaping_t_s", "energy shaping", "s--"),
                                  ("t_lower_bound_s", "lower bound (no controller faster)", ":")):
            xs = [p["value"] for p in pts if p[key] is not None]
            ys = [p[key] for p in pts if p[key] is not None]
            ax.plot(xs, ys, style, label=label, lw=1.2, ms=4)
        fails = [p["value"] for p in pts if p["t_opt_s"] is None]
        if fails:
            ax.plot(fails, [0.0] * len(fails), "rx", label="oracle: no start in 2 s")
        nominal = record["nominal"][parameter]
        ax.axvline(nominal, color="grey", lw=0.6)
        ax.set_xlabel(f"{parameter.replace('_', ' ')} ({unit})")
        ax.set_ylabel("time to start (s)")
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"Minimum time to start vs {parameter.replace('_', ' ')} "
                     f"(seed {record['seed']})", fontsize=9)
        path = out_dir / f"design_{parameter}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def check(path: Path) -> list[str]:
    """Points whose fingerprint no longer matches (empty: the file is current)."""
    record = json.loads(path.read_text())
    stale = []
    for p in record["points"] + record["lowest_starting_bus"].get("probes", []):
        kwargs = {"plant": {p["parameter"]: p["value"]}}
        ep = make_episode(ENV_ID, record["seed"], kwargs)
        fp = fingerprint(ENV_ID, kwargs, ep.S0, ep.P, ep.T)
        ep.env.close()
        if fp["config_hash"] != p["fingerprint"]["config_hash"]:
            stale.append(f"{p['parameter']}={p['value']}")
    return stale


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m freepistonstart.design_curves",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget", type=int, default=DEFAULT_BUDGET)
    ap.add_argument("--json", type=Path, default=OUT_JSON)
    ap.add_argument("--plots", type=Path, default=OUT_DIR)
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--check", action="store_true", help="only check the JSON's fingerprints")
    args = ap.parse_args(argv)
    if args.check:
        stale = check(args.json)
        print("design curves: " + ("current" if not stale else
                                   f"stale ({len(stale)} points: {', '.join(stale[:5])} ...); "
                                   "regenerate with python -m freepistonstart.design_curves"))
        return 1 if stale else 0
    t0 = time.perf_counter()
    say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    points = []
    for parameter, (unit, values) in SWEEPS.items():
        previous = None
        for v in values:
            p = point(parameter, float(v), args.seed, args.budget,
                      neighbour_guess(parameter, previous, float(v)))
            points.append(p)
            previous = p
            say(f"  {parameter} = {v} {unit}: oracle {p['t_opt_s']}, energy shaping "
                f"{p['energy_shaping_t_s']}, bound {p['t_lower_bound_s']:.4f} s; largest "
                f"turning point {p['max_turning_point_mm']:.2f} mm  ({time.perf_counter() - t0:.0f} s)")
    say("lowest starting bus voltage at the nominal current limit:")
    lowest = lowest_starting_bus(args.seed, args.budget, say=say)
    sixty = next(p for p in points if p["parameter"] == "bus_voltage" and p["value"] == 60.0)
    # What no controller can exceed there, from the lower bound's argument (optimal/ceiling.py)
    ep = make_episode(ENV_ID, args.seed, {"plant": {"bus_voltage": 60.0}})
    ceiling_60v = asdict(episode_ceiling(ep))
    ep.env.close()
    say(f"60 V: the oracle reached {sixty['max_turning_point_mm']:.2f} mm and "
        f"{sixty['peak_pressure_bar']:.2f} bar; the bound's ceiling {ceiling_60v['turning_point_mm']:.3f} mm "
        f"(the head at {ceiling_60v['head_mm']:.3f} mm), {ceiling_60v['peak_pressure_bar']:.3g} bar")
    from lg_env.config import load_plant_config
    nominal = load_plant_config().values
    record = {
        "what": "minimum time to start vs one plant parameter, oracle and energy shaping",
        "command": "python -m freepistonstart.design_curves", "env_id": ENV_ID, "seed": args.seed,
        "budget": args.budget, "code": code_hash(), "versions": versions(),
        "nominal": {k: nominal[k] for k in SWEEPS}, "points": points,
        "lowest_starting_bus": lowest,
        "bus_60v": {**{k: sixty[k] for k in ("t_opt_s", "max_turning_point_mm",
                                             "peak_pressure_bar")},
                    "ceiling_from_bound": ceiling_60v},
        "wall_s": time.perf_counter() - t0,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    atomic_files.write_text(args.json, json.dumps(record, indent=1))
    if not args.no_plots:
        args.plots.mkdir(parents=True, exist_ok=True)
        for path in plot(record, args.plots):
            say(f"wrote {path}")
    say(f"wrote {args.json} ({record['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
