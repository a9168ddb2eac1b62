"""Where a parallel evaluate.py run's time goes: the default run on Ray workers, traced per task.

    python docs/experiments/evaluate_trace.py                 # --workers 2, the default run
    git worktree add /tmp/old d4e4f2c && cd /tmp/old && PYTHONPATH=/tmp/old \
        python /path/to/this/checkout/docs/experiments/evaluate_trace.py

(from that checkout's own directory: Ray's workers import from the driver's working directory).

Runs that checkout's ``evaluate.py --workers W --no-plots`` in this process, with
``lg_env.distributed.ScriptChunks`` wrapped to note when each task's result arrives and its wall
time (submission to result: since tasks are queued one round deep in Ray, a task's wall includes
its wait in that queue, so walls sum to up to twice the work). Prints the time to the first task,
the sum of the task walls, the cells (scenario x starter) that took longest, and how long the
last task ended before the run.
"""

from __future__ import annotations

import argparse
import runpy
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import freepistonstart.agents as agents
from lg_env import distributed

CHECKOUT = Path(agents.__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--top", type=int, default=6)
    args = ap.parse_args()
    t0 = time.perf_counter()
    tasks: list[tuple[float, float, str]] = []     # (arrived s, wall s, cell)
    store = distributed.ScriptChunks._store

    def traced(self, outcome):
        tasks.append((time.perf_counter() - t0, outcome.wall_s, str(self._plan[outcome.index][0])))
        store(self, outcome)
    distributed.ScriptChunks._store = traced
    out = Path(tempfile.mkdtemp(prefix="evaluate_trace-")) / "evaluate.json"
    sys.argv = ["evaluate.py", "--workers", str(args.workers), "--no-plots", "--json", str(out)]
    sys.path.insert(0, str(CHECKOUT))
    try:
        runpy.run_path(str(CHECKOUT / "evaluate.py"), run_name="__main__")
    except SystemExit:
        pass
    end = time.perf_counter() - t0
    first = min(arrived - wall for arrived, wall, _ in tasks)
    cells: dict[str, float] = defaultdict(float)
    for _, wall, cell in tasks:
        cells[cell] += wall
    print(f"\n{CHECKOUT}: {len(tasks)} tasks on {args.workers} workers; run {end:.1f} s, "
          f"first task submitted at {first:.1f} s, last result {end - max(t[0] for t in tasks):.1f}"
          f" s before the end; task walls sum to {sum(t[1] for t in tasks):.1f} s", file=sys.stderr)
    for cell, wall in sorted(cells.items(), key=lambda kv: -kv[1])[:args.top]:
        print(f"  {wall:6.1f} s  {cell}", file=sys.stderr)


if __name__ == "__main__":
    main()
