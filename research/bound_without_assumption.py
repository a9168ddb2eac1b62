"""The lower bound with and without its one assumption, on evaluate.py's default episodes.

    python -m research.bound_without_assumption [--json FILE]

For every scenario and every one of its 100 default episodes: the shipped T_lb (leak allowance
0.30, lg_env/optimal/bound.py; recomputed here and checked equal to the shipped value to
rounding, freepistonstart.oracle.restamp.same), T_lb with no assumption on blow-by (allowance 1: the gas
part of the potential floor dropped, a bound for every controller), and the shipped T_opt;
prints per scenario the medians and the median gaps T_opt / T_lb.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import lg_env  # noqa: F401  (registers the environments)
from lg_env import scenarios
from lg_env.optimal.bound import DEFAULT_LEAK_ALLOWANCE
from lg_env.optimal.episode import make_episode
from freepistonstart.oracle.restamp import same
from freepistonstart.oracle.references import References
from lg_env.tools.run_record import run_record
from freepistonstart.benchmark import SCENARIOS, episode_seeds



def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    references, rows = References(), []
    for sc in SCENARIOS:
        spec = scenarios.get(sc)
        shipped, free, t_opt = [], [], []
        for seed in episode_seeds(0, sc, 100):
            entry = references.get(sc, spec.env_id, seed, spec.oracle_env_kwargs)
            ep = make_episode(spec.env_id, seed, spec.oracle_env_kwargs)
            again = ep.lower_bound(DEFAULT_LEAK_ALLOWANCE).t_lb_s
            if not same(again, entry["t_lower_bound_s"]):
                raise SystemExit(f"{sc} seed {seed}: T_lb {again} != shipped "
                                 f"{entry['t_lower_bound_s']}")
            shipped.append(entry["t_lower_bound_s"])
            free.append(ep.lower_bound(1.0).t_lb_s)
            t_opt.append(entry["t_opt_s"])
            ep.env.close()
        started = [k for k, t in enumerate(t_opt) if t is not None]
        gap = lambda lb: (float(np.median([t_opt[k] / lb[k] for k in started]))  # noqa: E731
                          if started else None)
        rows.append({"scenario": sc, "episodes": len(t_opt), "oracle_started": len(started),
                     "t_lb_median_s": float(np.median(shipped)),
                     "t_lb_no_assumption_median_s": float(np.median(free)),
                     "ratio_median": float(np.median(np.array(free) / np.array(shipped))),
                     "gap_median": gap(shipped), "gap_no_assumption_median": gap(free)})
        r = rows[-1]
        print(f"{sc:15s} T_lb {r['t_lb_median_s']:.4f} s -> {r['t_lb_no_assumption_median_s']:.4f}"
              f" s without the assumption (x{r['ratio_median']:.3f}); gap T_opt / T_lb "
              + ("-" if r["gap_median"] is None else
                 f"{r['gap_median']:.2f} -> {r['gap_no_assumption_median']:.2f}"))
    if args.json:
        record = {**run_record(command=["python", "-m", "research.bound_without_assumption",
                                        *sys.argv[1:]], seed=0,
                               config={"leak_allowance": [DEFAULT_LEAK_ALLOWANCE, 1.0]}),
                  "results": rows}
        args.json.write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
