"""Benchmark of the Ray sweeps, each against the same work done serially in the same run:

    python -m freepistonstart.bench_sweep --json docs/results/bench_sweep.json
    python -m freepistonstart.bench_sweep --only startup --json /tmp/b.json     # a part only

sweep     a seed sweep of configs/train/ppo.yaml (--seeds, --total-steps: the full 1M steps is
          ~3 min a run on a 2-core machine, so the default is 60k) as ``train.py --seeds ...
          --workers W`` against the same runs one after another, each its own ``train.py --seed
          N`` process (as by hand). Runs per hour of each, and their ratio (target >= 1.8 at 4
          seeds, 2 workers, the default 1M steps: docs/results/bench_sweep_default_steps.json),
          with the machine's ceiling (below) before and after.
evaluate  ``evaluate.py --workers W`` against ``--workers 1`` (serial, no Ray) on the default run
          (every starter, scenario, 100 episodes; --eval-episodes for fewer), wall times and
          their ratio (target >= 1.7 at 2 workers), and whether the rows are equal; with
          --repeat N the two alternate N times (ABBA: serial first in even pairs, parallel
          first in odd ones, so that a drift of the host favours neither) and the median ratio
          is reported. Around every pair, the machine's own ceiling (machine_ceiling): W copies
          of a fixed job (CEILING_JOB, the env stepping pre-sampled actions) run at once against
          one alone, ceiling = W t_alone / t_together, the most any W-way split could gain at
          that moment (W on an idle machine with W free cores; less when the host slows them).
startup   what a worker costs before it works: the compiled core compiled cold (an empty numba
          cache) and loaded warm, in a fresh process; a fresh Ray cluster's start; and in each of
          W fresh workers the package import and the compiled core's cache load.

Each part runs its commands as subprocesses of this checkout's train.py / evaluate.py, one after
the other (never both at once). Wall times depend on what else the machine runs: the load average
is recorded at the start and end of every part, and over every command the machine's busy and
stolen CPU seconds (steal: a virtual machine's CPUs given to another guest by the host).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from lg_env.tools.run_record import run_record
from lg_env.tools import atomic_files

ROOT = Path(__file__).resolve().parent.parent
PARTS = ("startup", "evaluate", "sweep")
PYTHON = sys.executable


def cpu_seconds() -> dict[str, float]:
    """This machine's CPU time so far, all cores (Linux /proc/stat; empty elsewhere), s: busy
    (user, nice, system) and steal, the time the hypervisor gave our virtual CPUs to another
    guest. A wall time measured while steal grows is the host's noise, not ours."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    except OSError:
        return {}
    tick = os.sysconf("SC_CLK_TCK")
    vals = [int(f) / tick for f in fields]
    return {"busy_s": vals[0] + vals[1] + vals[2], "steal_s": vals[7] if len(vals) > 7 else 0.0}


def timed(cmd: list[str], env: dict[str, str] | None = None) -> dict[str, Any]:
    """Run a command from the checkout; wall time, exit code, the load average around it, and
    the machine's busy and stolen CPU seconds over it (cpu_seconds)."""
    load0 = os.getloadavg()
    cpu0 = cpu_seconds()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, **(env or {})})
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: {proc.stderr[-1500:]}")
    cpu1 = cpu_seconds()
    return {"command": [Path(c).name if c == PYTHON else c for c in cmd],
            "wall_s": round(wall, 2), "load_avg_before": load0, "load_avg_after": os.getloadavg(),
            **{f"machine_{k}": round(cpu1[k] - cpu0[k], 1) for k in cpu0}}


def bench_sweep(seeds: list[int], total_steps: int, workers: int, out: Path) -> dict[str, Any]:
    common = ["--total-steps", str(total_steps), "--out", str(out)]
    ceiling_before = machine_ceiling(workers)
    serial = [timed([PYTHON, "train.py", "--seed", str(s), "--run-name", f"serial_seed{s}",
                     "--no-progress-bar", *common]) for s in seeds]
    swept = timed([PYTHON, "train.py", "--seeds", *map(str, seeds), "--workers", str(workers),
                   "--run-name", "sweep", *common])
    ceiling_after = machine_ceiling(workers)
    serial_wall = sum(r["wall_s"] for r in serial)
    summary = json.loads((out / "sweep" / "summary.json").read_text())
    same = all(json.loads((out / f"serial_seed{s}" / "record.json").read_text())
               ["final_validation_episodes"] ==
               json.loads((out / "sweep" / f"seed{s}" / "record.json").read_text())
               ["final_validation_episodes"] for s in seeds)
    return {"config": "configs/train/ppo.yaml", "seeds": seeds, "total_steps": total_steps,
            "workers": workers, "serial_runs": serial, "sweep": swept,
            "serial_wall_s": round(serial_wall, 2),
            "runs_per_hour_serial": round(3600 * len(seeds) / serial_wall, 1),
            "runs_per_hour_sweep": round(3600 * len(seeds) / swept["wall_s"], 1),
            "speedup": round(serial_wall / swept["wall_s"], 3), "target": 1.8,
            "ceiling_before": ceiling_before, "ceiling_after": ceiling_after,
            "ceiling": round(0.5 * (ceiling_before["ceiling"] + ceiling_after["ceiling"]), 3),
            "same_validation_episodes_as_serial": same,
            "sweep_numba_warm": summary["sweep"]["numba_warm"],
            "sweep_run_learn_s": [r["wall_s"]["learn"] for r in summary["runs"]]}


# The ceiling's fixed job: the single-env bench's loop (gym.make, pre-sampled actions), CPU-bound
# in the same mix of Python and compiled core as evaluate.py's episodes, about 5 s on one core.
# Every copy imports first and starts its timed loop at the same wall-clock instant (start_at),
# so that copies run together through the whole of their timed loops.
CEILING_JOB = """
import json, time, gymnasium as gym, numpy as np, lg_env
env = gym.make("FreePistonStart-v0")
env.reset(seed=0)
actions = np.random.default_rng(0).uniform(-1, 1, ({steps}, 1)).astype(np.float32)
for a in actions[:1000]:
    env.step(a)
env.reset(seed=0)
time.sleep(max({start_at} - time.time(), 0.0))
t0 = time.perf_counter()
for a in actions:
    if any(env.step(a)[2:4]):
        env.reset()
print(json.dumps({{"seconds": time.perf_counter() - t0}}))
"""


def machine_ceiling(workers: int, steps: int = 400_000, samples: int = 3) -> dict[str, Any]:
    """W copies of CEILING_JOB at once against one alone (each its own timer, imports excluded),
    ``samples`` times alternated: ceiling = W median(t_alone) / median(t_together), the speed-up
    a perfect W-way split would get now (one sample of a few seconds moves by +-30 % on a noisy
    host, hence the medians)."""

    def start(at: float) -> subprocess.Popen:
        return subprocess.Popen([PYTHON, "-c", CEILING_JOB.format(steps=steps, start_at=at)],
                                cwd=ROOT, stdout=subprocess.PIPE, text=True)

    def seconds(proc: subprocess.Popen) -> float:
        out, _ = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"the ceiling job exited {proc.returncode}")
        return json.loads(out)["seconds"]

    cpu0 = cpu_seconds()
    alone, together = [], []
    for _ in range(samples):
        alone.append(seconds(start(time.time() + 5.0)))
        at = time.time() + 5.0                # time enough for every copy's imports
        together.append(max(seconds(p) for p in [start(at) for _ in range(workers)]))
    cpu1 = cpu_seconds()
    return {"steps": steps, "alone_s": [round(t, 3) for t in alone],
            "together_s": [round(t, 3) for t in together],
            "ceiling": round(workers * statistics.median(alone) / statistics.median(together), 3),
            **{f"machine_{k}": round(cpu1[k] - cpu0[k], 1) for k in cpu0}}


def bench_evaluate(workers: int, episodes: int | None, out: Path,
                   repeat: int = 1) -> dict[str, Any]:
    """Serial and parallel, ``repeat`` pairs in ABBA order: each pair's ratio, the machine's
    ceiling before and after it (machine_ceiling), and the median ratio (a slow spell of the
    host moves one pair, not the median of several)."""
    extra = [] if episodes is None else ["--episodes", str(episodes)]
    pairs = []
    ceiling_after = machine_ceiling(workers)
    for k in range(repeat):
        runs = {}
        ceiling_before = ceiling_after            # shared with the pair before
        for w in ((1, workers) if k % 2 == 0 else (workers, 1)):
            runs[w] = timed([PYTHON, "evaluate.py", "--workers", str(w), *extra, "--json",
                             str(out / f"eval_w{w}_{k}.json"), "--plots",
                             str(out / f"plots_w{w}_{k}")])
        ceiling_after = machine_ceiling(workers)
        rows = [json.loads((out / f"eval_w{w}_{k}.json").read_text())["results"]
                for w in (1, workers)]
        speedup = runs[1]["wall_s"] / runs[workers]["wall_s"]
        ceiling = 0.5 * (ceiling_before["ceiling"] + ceiling_after["ceiling"])
        pairs.append({"order": "serial first" if k % 2 == 0 else "parallel first",
                      "serial": runs[1], "parallel": runs[workers],
                      "speedup": round(speedup, 3), "rows_equal": rows[0] == rows[1],
                      "ceiling_before": ceiling_before, "ceiling_after": ceiling_after,
                      "ceiling": round(ceiling, 3),
                      "share_of_ceiling": round(speedup / ceiling, 3)})
    median = statistics.median(p["speedup"] for p in pairs)
    return {"episodes": episodes or 100, "workers": workers, "serial": pairs[0]["serial"],
            "parallel": pairs[0]["parallel"], "pairs": pairs, "speedup": round(median, 3),
            "speedups": [p["speedup"] for p in pairs], "target": 1.7,
            "ceilings": [p["ceiling"] for p in pairs],
            "median_share_of_ceiling": round(statistics.median(
                p["share_of_ceiling"] for p in pairs), 3),
            "rows_equal": all(p["rows_equal"] for p in pairs)}


WARM = ("import json, time; t = time.perf_counter(); from lg_env.tools import compiled_cache; "
        "i = time.perf_counter() - t; print(json.dumps({**compiled_cache.warm(), 'import_s': i}))")
WORKERS = """
import json, os, sys, time
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
t0 = time.perf_counter()
import ray
ray.init(num_cpus={workers}, include_dashboard=False, log_to_driver=False)
t_init = time.perf_counter() - t0
from lg_env.tools import distributed
from freepistonstart.workers import STARTER_WARM_UPS
task = ray.remote(num_cpus=1)(distributed._warm)
t1 = time.perf_counter()
first = ray.get([task.remote(STARTER_WARM_UPS) for _ in range({workers})])
t_first = time.perf_counter() - t1
t2 = time.perf_counter()
again = ray.get([task.remote(STARTER_WARM_UPS) for _ in range({workers})])
print(json.dumps({{"ray_init_s": t_init, "fresh_workers_wall_s": t_first, "fresh": first,
                  "reused_workers_wall_s": time.perf_counter() - t2, "reused": again}}))
"""


def python_json(code: str, cache: Path | None = None) -> dict[str, Any]:
    env = {**os.environ, **({} if cache is None else {"NUMBA_CACHE_DIR": str(cache)})}
    return json.loads(subprocess.run([PYTHON, "-c", code], cwd=ROOT, capture_output=True,
                                     text=True, check=True, env=env).stdout)


def bench_startup(workers: int) -> dict[str, Any]:
    """Cold compile and warm load in a fresh process; then W fresh Ray workers with the cache
    warmed first (as the sweeps do), and W fresh workers on a cold cache without warming (each
    compiles for itself: what warming saves)."""
    cache = Path(tempfile.mkdtemp(prefix="numba-cold-"))
    try:
        cold = python_json(WARM, cache)
        warm = python_json(WARM, cache)
        shutil.rmtree(cache)
        cache.mkdir()
        unwarmed = python_json(WORKERS.format(workers=workers), cache)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    python_json(WARM)                    # the package's own cache, as warm_every_node leaves it
    warmed = python_json(WORKERS.format(workers=workers))
    return {"compile_cold_s": cold["seconds"], "cache_load_warm_s": warm["seconds"],
            "import_lg_env_s": round(warm["import_s"], 3), "workers": workers,
            "fresh_workers_warmed_cache": warmed,
            "fresh_workers_cold_cache_unwarmed": unwarmed,
            "worker_startup_s": [w["worker_age_s"] for w in warmed["fresh"]]}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m freepistonstart.bench_sweep",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, help="write the results to this JSON file")
    ap.add_argument("--only", action="append", choices=PARTS, help="run this part (repeatable)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--total-steps", type=int, default=60_000,
                    help="training steps per run of the sweep part (default 60000; the config's "
                    "1M is ~3 min a run)")
    ap.add_argument("--eval-episodes", type=int, help="episodes per cell (default: evaluate.py's)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="evaluate part: alternate serial and parallel this many times and "
                    "report the median ratio (default 1)")
    ap.add_argument("--out", type=Path, help="scratch folder (default: a temporary one)")
    args = ap.parse_args(argv)
    if args.workers < 2:
        ap.error(f"--workers must be >= 2 (the peer is serial), got {args.workers}")
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1, got {args.repeat}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    load_at_start = os.getloadavg()
    parts = args.only or list(PARTS)
    scratch = args.out or Path(tempfile.mkdtemp(prefix="bench_sweep-"))
    results: dict[str, Any] = {}
    for part in PARTS:
        if part not in parts:
            continue
        t0 = time.perf_counter()
        where = scratch / part
        if where.exists():
            shutil.rmtree(where)
        where.mkdir(parents=True)
        if part == "startup":
            results[part] = bench_startup(args.workers)
        elif part == "evaluate":
            results[part] = bench_evaluate(args.workers, args.eval_episodes, where,
                                            args.repeat)
        else:
            results[part] = bench_sweep(args.seeds, args.total_steps, args.workers, where)
        headline = {k: v for k, v in results[part].items() if not isinstance(v, (list, dict))}
        print(f"{part}: {json.dumps(headline)} ({time.perf_counter() - t0:.0f} s)", flush=True)
    record = run_record(command=["python", "-m", "freepistonstart.bench_sweep",
                                 *(sys.argv[1:] if argv is None else argv)],
                        seeds=args.seeds, total_steps=args.total_steps, workers=args.workers,
                        results=results)
    record["machine"] |= {"load_average_start": load_at_start,
                          "load_average_end": os.getloadavg()}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_files.write_text(args.json, json.dumps(record, indent=1))
    if args.out is None:
        shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
