"""Where a parallel evaluate.py run's time goes: the run on Ray workers, traced per task.

    python -m freepistonstart.maintainer.evaluate_trace                 # --workers 2, the default run
    python -m freepistonstart.maintainer.evaluate_trace --workers 2 -- --scenarios nominal --episodes 20

Runs ``freepistonstart.evaluate.main`` in this process with ``--workers W --no-plots --json TMP``
and the evaluate.py arguments given after ``--``, with ``lg_env.tools.distributed.ScriptChunks``
wrapped to note when each task's result arrives and its wall time (submission to result: since
tasks are queued one round deep in Ray, a task's wall includes its wait in that queue, so walls
sum to up to twice the work). Prints, after evaluate.py's own output, the time to the first
task, the sum of the task walls, the cells (job of a scenario and a starter, or a scenario's
oracle references) that took longest, and how long the last task ended before the run. Needs
the parallel extra (Ray). Writes only to a temporary folder.
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from freepistonstart.maintainer.command_line import ToolError, parser, run


@dataclass(frozen=True)
class Task:
    arrived_s: float         # since the run began
    wall_s: float            # submission to result
    cell: str                # the job's key


def traced_run(evaluate_argv: list[str]) -> tuple[int, float, list[Task]]:
    """(evaluate's exit code, the run's wall time, every task) of one evaluate run."""
    from freepistonstart import evaluate
    from lg_env.tools import distributed

    tasks: list[Task] = []
    store = distributed.ScriptChunks._store
    t0 = time.perf_counter()

    def traced(self, outcome):
        tasks.append(Task(time.perf_counter() - t0, outcome.wall_s,
                          str(self._plan[outcome.index][0])))
        store(self, outcome)
    distributed.ScriptChunks._store = traced
    try:
        code = evaluate.main(evaluate_argv)
    finally:
        distributed.ScriptChunks._store = store
    return code, time.perf_counter() - t0, tasks


def report(tasks: list[Task], run_s: float, workers: int, top: int) -> list[str]:
    first = min(t.arrived_s - t.wall_s for t in tasks)
    cells: dict[str, float] = defaultdict(float)
    for t in tasks:
        cells[t.cell] += t.wall_s
    lines = [f"{len(tasks)} tasks on {workers} workers; run {run_s:.1f} s, first task submitted "
             f"at {first:.1f} s, last result {run_s - max(t.arrived_s for t in tasks):.1f} s "
             f"before the end; task walls sum to {sum(t.wall_s for t in tasks):.1f} s"]
    lines += [f"  {wall:6.1f} s  {cell}"
              for cell, wall in sorted(cells.items(), key=lambda kv: -kv[1])[:top]]
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = parser("evaluate_trace", __doc__)
    ap.add_argument("--workers", type=int, default=2, help="Ray workers (>= 2)")
    ap.add_argument("--top", type=int, default=6, help="the longest cells to list (>= 1)")
    ap.add_argument("evaluate_args", nargs="*", metavar="-- EVALUATE_ARGS",
                    help="evaluate.py's arguments (not --workers, --json, --no-plots)")

    def body() -> int:
        args = ap.parse_args(argv)
        if args.workers < 2:
            ap.error(f"--workers must be >= 2 (one worker runs no Ray tasks), got {args.workers}")
        if args.top < 1:
            ap.error(f"--top must be >= 1, got {args.top}")
        taken = {"--workers", "--json", "--no-plots"} & {a.split("=")[0] for a in
                                                         args.evaluate_args}
        if taken:
            ap.error(f"evaluate.py's {', '.join(sorted(taken))}: set by this tool")
        with tempfile.TemporaryDirectory(prefix="evaluate_trace-") as out:
            code, run_s, tasks = traced_run([*args.evaluate_args, "--workers", str(args.workers),
                                             "--no-plots", "--json", str(Path(out) / "run.json")])
        if code != 0:
            return code
        if not tasks:
            raise ToolError("the run sent no task to a worker (did Ray start? evaluate.py's "
                            "notes above say)")
        print("\n".join(report(tasks, run_s, args.workers, args.top)), file=sys.stderr)
        return 0
    return run("evaluate_trace", body)


if __name__ == "__main__":
    sys.exit(main())
