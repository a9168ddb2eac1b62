"""Regenerate every artefact of the optimal-start reference: ``python -m freepistonstart.oracle.regenerate``.

    python -m freepistonstart.oracle.regenerate                  # solutions, then design curves
    python -m freepistonstart.oracle.regenerate --only solutions # evaluate.py's shipped oracle solutions
    python -m freepistonstart.oracle.regenerate --only curves    # docs/results/design_curves.json + PNGs

Solutions: for each of evaluate.py's scenarios and default reset seeds (``--seed 0``, 100
episodes), the oracle's result with its fingerprint, into lg_env/optimal/data/
evaluate_default.json; entries whose fingerprint and replay still hold are kept (``--force``
recomputes them all). About 8-10 s per episode on one core; ``--jobs 2`` uses two processes.

A code change that moves the oracle in some scenarios only (say, one that changes energy
shaping's first push with square-wave commutation alone) need not re-solve the rest:

    python -m freepistonstart.oracle.regenerate --only solutions --scenarios square_wave --force --jobs 2
    python -m freepistonstart.oracle.restamp      # checks every entry, stamps the new code on all

``--scenarios`` limits the solving to those scenarios; the other entries are kept as they are,
and restamp then refuses the file unless each of them still replays as stored. Say why the
other scenarios' searches cannot have changed: restamp checks replays, not re-solves (its
``--resolve N`` spot-checks N per scenario).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from lg_env.optimal.provenance import code_hash, versions
from lg_env.optimal.solutions import DATA_FILE, entry_is_current, entry_of, load_file
from lg_env.tools import atomic_files

DEFAULT_EPISODES = 100


def _solve(job):
    scenario, env_id, kwargs, seed = job
    from freepistonstart.oracle import solve_episode
    return scenario, seed, entry_of(solve_episode(env_id, seed, kwargs or None))


def regenerate_solutions(episodes: int, jobs: int, force: bool, out: Path,
                         scenarios: list[str] | None = None, base_seed: int = 0) -> None:
    # evaluate.py's scenarios and episode seeds are lg_env.scenarios' (one definition)
    from lg_env.scenarios import SCENARIOS, episode_seeds
    unknown = sorted(set(scenarios or ()) - set(SCENARIOS))
    if unknown:
        raise ValueError(f"--scenarios: unknown {', '.join(unknown)}; valid: "
                         f"{', '.join(SCENARIOS)}")
    data = load_file(out)
    data.setdefault("scenarios", {})
    todo = []
    for scenario, spec in SCENARIOS.items():
        if scenarios and scenario not in scenarios:
            continue
        env_id, kwargs = spec.env_id, spec.oracle_env_kwargs
        for seed in episode_seeds(base_seed, scenario, episodes):
            entry = data["scenarios"].get(scenario, {}).get(str(seed))
            if force or not entry_is_current(entry, env_id, seed, env_kwargs=kwargs):
                todo.append((scenario, env_id, kwargs, seed))
    print(f"solutions: {len(todo)} episodes to solve", file=sys.stderr)
    t0 = time.perf_counter()

    def save() -> None:
        data.update({"what": "oracle solutions of evaluate.py's episodes of "
                             f"--seed {base_seed}",
                     "command": "python -m freepistonstart.oracle.regenerate --only solutions"
                                + (f" --base-seed {base_seed}" if base_seed else "")
                                + (f" --scenarios {' '.join(scenarios)}" if scenarios else ""),
                     "base_seed": base_seed,
                     "episodes": episodes, "code": code_hash(), "versions": versions()})
        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_files.write_text(out, json.dumps(data, separators=(",", ":")))

    results = map(_solve, todo) if jobs == 1 else ProcessPoolExecutor(jobs).map(_solve, todo)
    for k, (scenario, seed, entry) in enumerate(results):
        data["scenarios"].setdefault(scenario, {})[str(seed)] = entry
        t = entry["t_opt_s"]
        print(f"  [{k + 1}/{len(todo)}] {scenario} {seed}: "
              + (f"{t:.3f} s (energy shaping {entry['energy_shaping_t_s']})" if t else
                 f"no start, largest turning point {entry['max_turning_point_mm']:.2f} mm")
              + f"  {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
        if k % 10 == 9:
            save()
    save()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m freepistonstart.oracle.regenerate",
                                description=__doc__.split("\n")[0])
    p.add_argument("--only", choices=("solutions", "curves"))
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--force", action="store_true")
    p.add_argument("--out", type=Path, default=DATA_FILE)
    p.add_argument("--base-seed", type=int, default=0,
                   help="evaluate.py's --seed whose episodes to solve (default 0: the shipped "
                   "file; another base seed needs --out)")
    p.add_argument("--scenarios", nargs="+", metavar="NAME",
                   help="solve only these scenarios' episodes (default: all)")
    args = p.parse_args(argv)
    if args.base_seed != 0 and args.out == DATA_FILE:
        p.error("--base-seed other than 0: give --out (the shipped file holds --seed 0's episodes)")
    if args.base_seed < 0:
        p.error(f"--base-seed must be >= 0, got {args.base_seed}")
    if args.only in (None, "solutions"):
        try:
            regenerate_solutions(args.episodes, args.jobs, args.force, args.out, args.scenarios,
                                 args.base_seed)
        except ValueError as err:
            p.error(str(err))
    if args.only in (None, "curves"):
        from freepistonstart import design_curves
        design_curves.main([])
    return 0


if __name__ == "__main__":
    sys.exit(main())
