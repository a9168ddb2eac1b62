"""Functions the Ray tests run on workers. A worker imports a task's module by its name only
(lg_env.tools.distributed.load_script), so these live in a module of tests/, which the Ray test
modules put on the workers' path (``on_the_workers_path``) before Ray starts."""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

MODULE = "ray_tasks"
FOLDER = Path(__file__).resolve().parent


@contextmanager
def on_the_workers_path() -> Iterator[None]:
    """tests/ on PYTHONPATH while Ray runs (its workers inherit it from the process that starts
    Ray); the variable as it was afterwards."""
    before = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(FOLDER), *filter(None, [before])])
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = before


def interval(x: int) -> tuple[float, float]:
    """When the task ran: (start, end) around a 0.3 s sleep."""
    t = time.time()
    time.sleep(0.3)
    return t, time.time()


def slow_pid(x: int) -> int:
    """The worker's process id, after a second's sleep (so that both workers take tasks)."""
    time.sleep(1.0)
    return os.getpid()


def tenfold_or_fail(x: int) -> int:
    """1 raises, 2 kills its worker, every other x gives 10 x."""
    if x == 1:
        raise ValueError("bad x")
    if x == 2:
        os._exit(3)
    return x * 10


def tagged_chunk(tag: str, items: list[int]) -> list[tuple[str, int, int]]:
    """A chunk of a job: (tag, 10 x, process id) per item; the job tagged 'bad' raises."""
    time.sleep(0.05)
    if tag == "bad":
        raise ValueError("bad chunk")
    return [(tag, x * 10, os.getpid()) for x in items]


def sweep_run(cfg: dict, run_dir: str, name: str) -> dict:
    """A sweep's runner whose seed 5 kills its worker and seed 6 has a config the env refuses;
    other seeds train as the real runner does."""
    from freepistonstart.agents.training_run import sweep_run as real_run
    if cfg["seed"] == 5:
        os._exit(1)                                   # the worker dies
    if cfg["seed"] == 6:
        cfg = dict(cfg, env_kwargs={"shaping": -1.0})   # a config the env refuses
    return real_run(cfg, run_dir, name)
