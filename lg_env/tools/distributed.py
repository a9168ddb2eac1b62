"""Fanning work out over Ray: a local embedded cluster or a running one, the compiled core
warmed on every node first, tasks run at most ``workers`` at a time, a task whose worker died
under it run again (:data:`RETRIES`), other failures kept per task.

Used by ``train.py --seeds`` (freepistonstart.sweep), ``evaluate.py --workers`` and
``freepistonstart.tune``.
Ray is an optional dependency (the ``sweep`` extra); without it :func:`connect` raises
:class:`RayUnavailable` with the install command.

Connecting: ``address`` (``--address HOST:PORT``), else ``$RAY_ADDRESS``, else an embedded
local cluster of ``workers`` CPUs (default: every core) started in this process and stopped
with it, every port of it on 127.0.0.1 (:func:`init_on_loopback`). A process that already
called ``ray.init`` (a test module, a notebook) keeps its cluster.

numba: the compiled core's cache is a folder per source hash (lg_env.tools.compiled_cache). In the
embedded local cluster the workers share the driver's (lg_env/__pycache__/numba-<hash>); on a
cluster every node's workers use a node-local one, $TMPDIR/freepistonstart-numba-USER/numba-<hash>
(set through the job's runtime_env, FREEPISTONSTART_NUMBA_CACHE_ROOT), so that a checkout on a
shared filesystem does not share a cache between machines. :func:`start` connects and has the
core compiled before any work is submitted: each machine compiles once, and no two workers race
to write the same cache (measured by freepistonstart.bench_sweep: without it, every fresh worker
on a cold cache compiled for itself). On a cluster, :func:`warm_every_node` runs
:func:`lg_env.tools.compiled_cache.warm` and the caller's ``warm_ups`` (functions of the layers above,
such as the energy-shaping starter's compiled balance and fits: freepistonstart.workers) once on
every alive node, one task per node, and waits for all of them; in the embedded cluster the
driver warms the shared folder itself while Ray starts.
"""

from __future__ import annotations

import importlib
import os
import socket
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, Callable, Sequence

from lg_env.tools.compiled_cache import CACHE_ROOT_VARIABLE

INSTALL_HINT = ('pip install -e ".[parallel]" (Ray alone; the hyperparameter search, '
                'freepistonstart.tune, needs ".[sweep]")')


class RayUnavailable(RuntimeError):
    """Ray is not installed, or the cluster cannot be reached: one line for the user."""


@dataclass(frozen=True)
class Cluster:
    address: str | None        # None: the embedded local cluster
    workers: int               # tasks run at a time
    nodes: int
    cpus: float
    connect_s: float           # time to start or join the cluster


def node_local_cache_root() -> str:
    """Where a cluster's workers keep the compiled core: a local temporary folder (the same path
    on every node, each its own disk), one per user (compiled_cache.private_folder checks that
    it is that user's alone before numba reads anything from it)."""
    import getpass
    return os.environ.get(CACHE_ROOT_VARIABLE) or str(
        Path(tempfile.gettempdir()) / f"freepistonstart-numba-{getpass.getuser()}")


def import_ray() -> ModuleType:
    try:
        import ray
    except ImportError:
        raise RayUnavailable(f"Ray is not installed; --workers, --address and sweeps need "
                             f"it: {INSTALL_HINT}") from None
    return ray


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A HOST:PORT (or ray://HOST:PORT) that nothing listens on fails here in seconds, not in
    Ray's minutes of retries. "auto" and other forms are left to Ray."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as err:
        raise RayUnavailable(f"no Ray cluster at {address} ({err.strerror or err}); start one "
                             "with `ray start --head`, or leave out --address for a local "
                             "one") from None


LOOPBACK = "127.0.0.1"


def init_on_loopback(ray: ModuleType, **kwargs: Any) -> None:
    """``ray.init`` of an embedded local cluster whose every port (GCS, raylet, object manager,
    workers, this driver, the runtime-env agent) listens on 127.0.0.1 only: nothing but this
    machine's processes needs to reach them.

    Ray's servers bind to every interface unless the node's address is the loopback one, and
    ``ray.init(_node_ip_address="127.0.0.1")`` alone is turned back into the machine's outward
    address unless Ray thinks it cannot form clusters here (RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0,
    read once, into ``ray_constants.ENABLE_RAY_CLUSTER``, when Ray is imported). That switch is
    off for the length of the call only: afterwards the node's address is held by the started
    node, and a later join of a real cluster in this process is left as Ray would have it. If
    this Ray has no such switch, the cluster still starts, and a warning says it is not
    confined."""
    constants = getattr(getattr(ray, "_private", None), "ray_constants", None)
    switch = constants is not None and hasattr(constants, "ENABLE_RAY_CLUSTER")
    before = constants.ENABLE_RAY_CLUSTER if switch else None
    try:
        if switch:
            constants.ENABLE_RAY_CLUSTER = False
        ray.init(_node_ip_address=LOOPBACK, **kwargs)
    finally:
        if switch:
            constants.ENABLE_RAY_CLUSTER = before
    node_ip = ray.util.get_node_ip_address()
    if node_ip != LOOPBACK:
        print(f"warning: the local Ray cluster took address {node_ip}, not {LOOPBACK}: its "
              "ports may be reachable from other machines", file=sys.stderr)


def connect(address: str | None = None, workers: int | None = None) -> Cluster:
    """Start or join a Ray cluster; ``workers`` defaults to its CPU count."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")   # no reports home unless asked
    ray = import_ray()
    address = address or os.environ.get("RAY_ADDRESS") or None
    t0 = time.perf_counter()
    if not ray.is_initialized():
        if address:
            check_reachable(address)
        try:
            if address:
                node_local = {CACHE_ROOT_VARIABLE: node_local_cache_root()}
                ray.init(address=address, log_to_driver=True,
                         runtime_env={"env_vars": node_local})
            else:
                init_on_loopback(ray, num_cpus=workers or os.cpu_count(),
                                 include_dashboard=False, log_to_driver=True)
        except (ConnectionError, RuntimeError, ValueError) as err:
            where = address or "a local cluster"
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise RayUnavailable(f"cannot start or join Ray at {where}: {first}") from None
    nodes = worker_nodes(ray)
    cpus = float(ray.cluster_resources().get("CPU", 0))
    return Cluster(address, workers or max(int(cpus), 1), len(nodes), cpus,
                   round(time.perf_counter() - t0, 3))


# A warm-up of the layers above: a module-level function (a task pickles it by name) that fills
# a compiled cache, called with no arguments.
WarmUp = Callable[[], Any]


def start(address: str | None = None, workers: int | None = None,
          warm_ups: Sequence[WarmUp] = ()) -> tuple[Cluster, list[dict[str, Any]]]:
    """:func:`connect`, then the compiled core (and ``warm_ups``, each called once per cache
    folder) ready for every worker; returns the cluster and what warming cost.

    An embedded local cluster's workers share this process's cache folder, so the core is warmed
    here, in a thread while Ray starts (``ray.init`` itself must run in the main thread: from
    another its SIGTERM handler is not set and its shutdown at exit hangs), and the workers only
    read the cache; the two start-ups overlap instead of following each other. On a cluster, or
    in a process that started Ray before (whose workers may be anywhere), every node is warmed
    by :func:`warm_every_node` once connected."""
    ray = import_ray()
    embedded = not (address or os.environ.get("RAY_ADDRESS")) and not ray.is_initialized()
    if not embedded:
        cluster = connect(address, workers)
        return cluster, warm_every_node(warm_ups)
    with ThreadPoolExecutor(max_workers=1) as pool:    # leaving it waits for the warm-up
        warming = pool.submit(_warm, tuple(warm_ups))
        cluster = connect(None, workers)
    # result() raises the warm-up's error, if any; worker_age_s is for workers, not the driver
    return cluster, [{**warming.result(), "worker_age_s": None}]


def process_age_s() -> float | None:
    """Seconds since this process started (Linux /proc; None elsewhere)."""
    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None
    return round(uptime - ticks / os.sysconf("SC_CLK_TCK"), 3)


def _warm(warm_ups: Sequence[WarmUp] = ()) -> dict[str, Any]:
    """Runs in a worker: warm the compiled core and the caller's warm-ups; what it cost, and
    the worker's age after it (for a fresh worker: its whole start-up, interpreter, Ray, imports
    and numba)."""
    from lg_env.tools import compiled_cache
    warmed = compiled_cache.warm()
    t0 = time.perf_counter()
    for warm_up in warm_ups:
        warm_up()
    warmed["seconds"] = round(warmed["seconds"] + time.perf_counter() - t0, 3)
    return {**warmed, "node": os.uname().nodename, "worker_age_s": process_age_s()}


def warm_every_node(warm_ups: Sequence[WarmUp] = ()) -> list[dict[str, Any]]:
    """One warming task (the compiled core and ``warm_ups``) pinned to each node that runs
    tasks, all finished before this returns."""
    ray = import_ray()
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    task = ray.remote(num_cpus=1, max_retries=RETRIES)(_warm)     # (it only fills a cache)
    pending = [task.options(scheduling_strategy=NodeAffinitySchedulingStrategy(
        n["NodeID"], soft=False)).remote(tuple(warm_ups)) for n in worker_nodes(ray)]
    return ray.get(pending)


def worker_nodes(ray: ModuleType) -> list[dict[str, Any]]:
    """The alive nodes that can run a task of one CPU (a head started with --num-cpus=0 runs
    none, and a task pinned to it would wait for ever)."""
    return [n for n in ray.nodes()
            if n.get("Alive") and n.get("Resources", {}).get("CPU", 0) >= 1]


@dataclass
class TaskOutcome:
    index: int                 # position in the submitted list
    value: Any = None          # the function's return value, if it returned
    error: str | None = None   # one line: what went wrong, if it did not
    wall_s: float = 0.0        # from submission to result (queueing included)
    attempts: int = 1          # runs of the task: more than one where a worker died under it


# A task whose worker died under it (killed, out of memory, its node lost) is run again, at
# most this many times more: a chunk lost with its worker costs a rerun, not the whole table.
RETRIES = 2


def worker_died(err: BaseException) -> bool:
    """Whether a task failed because its worker or node went away, not by its own error."""
    ex = import_ray().exceptions
    return isinstance(err, (ex.WorkerCrashedError, ex.NodeDiedError, ex.OutOfMemoryError))


def describe_failure(err: BaseException) -> str:
    """One line for a failed task: the task's own exception, or how its worker died."""
    ray = import_ray()
    if isinstance(err, ray.exceptions.RayTaskError):
        cause = err.cause if getattr(err, "cause", None) is not None else err
        text = str(cause).strip().splitlines()
        return f"{type(cause).__name__}: {text[-1] if text else ''}".rstrip(": ")
    if isinstance(err, (ray.exceptions.WorkerCrashedError, ray.exceptions.ActorDiedError)):
        return "worker died (killed, out of memory or crashed) before the task finished"
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0] if text else ''}".rstrip(": ")


def will_embed(address: str | None) -> bool:
    """Whether :func:`start` would start an embedded local cluster in this process (no
    ``address``, no $RAY_ADDRESS, Ray not started before)."""
    if address or os.environ.get("RAY_ADDRESS"):
        return False
    return not import_ray().is_initialized()


def run_tasks(fn: Callable[..., Any], args: Sequence[tuple], workers: int,
              on_result: Callable[[TaskOutcome], None] | None = None,
              cpus_per_task: int = 1, take: Callable[[], int | None] | None = None,
              retries: int = RETRIES, again: Callable[[tuple], tuple] | None = None
              ) -> list[TaskOutcome]:
    """fn(*a) for each a in args as Ray tasks of ``cpus_per_task`` CPUs (at most the largest
    node's, or a task would wait for ever), at most ``workers`` running; results in the order
    of ``args``. A task that raises gets its error and the others go on. A task whose worker
    dies under it (:func:`worker_died`) is submitted again, up to ``retries`` times, with the
    arguments ``again(a)`` (default: the same; a task that writes files gives one that first
    clears what the lost attempt left), and fails with the worker's death after that. Ray's own
    retries stay off: they would rerun the same call into a half-written folder. ``take``: the
    next index of ``args`` to run, or None when none is left, from a queue shared with other
    consumers (:class:`ScriptChunks`' own thread); only the indices it gave are run."""
    ray = import_ray()
    largest = max((int(n["Resources"]["CPU"]) for n in worker_nodes(ray)), default=1)
    remote = ray.remote(num_cpus=min(cpus_per_task, largest), max_retries=0)(fn)
    again = again or (lambda a: a)
    # Where the cluster has no more CPUs than ``workers`` tasks need, Ray itself runs no more
    # than that at once: a second round of tasks waits in Ray's queue, so that a worker starts
    # its next task at once instead of idling through a round trip to this thread. Not from a
    # shared queue: a task waiting in Ray's queue is one another consumer cannot have.
    running = max(workers, 1)
    cpus = float(ray.cluster_resources().get("CPU", 0))
    limit = (2 * running if take is None and cpus <= running * min(cpus_per_task, largest)
             else running)
    outcomes: list[TaskOutcome | None] = [None] * len(args)
    pending = list(range(len(args)))
    take = take or (lambda: pending.pop(0) if pending else None)
    in_flight: dict[Any, tuple[int, float, int]] = {}    # ref -> index, submitted, attempt
    exhausted = False
    while not exhausted or in_flight:
        while not exhausted and len(in_flight) < limit:
            index = take()
            if index is None:
                exhausted = True
            else:
                in_flight[remote.remote(*args[index])] = (index, time.perf_counter(), 1)
        if not in_flight:
            break
        done, _ = ray.wait(list(in_flight), num_returns=1)
        for ref in done:
            index, t_submit, attempt = in_flight.pop(ref)
            outcome = TaskOutcome(index, attempts=attempt)
            try:
                outcome.value = ray.get(ref)
            except Exception as err:  # noqa: BLE001  (every failure is the task's to report)
                if worker_died(err) and attempt <= retries:
                    in_flight[remote.remote(*again(tuple(args[index])))] = (
                        index, t_submit, attempt + 1)
                    continue
                outcome.error = describe_failure(err)
                if attempt > 1:
                    outcome.error += f" ({attempt} attempts)"
            outcome.wall_s = round(time.perf_counter() - t_submit, 3)
            outcomes[index] = outcome
            if on_result is not None:
                on_result(outcome)
    return [o for o in outcomes if o is not None]


def load_script(module: str) -> ModuleType:
    """The module a task runs, imported by its name (``freepistonstart.benchmark``,
    ``freepistonstart.agents.training_run``): the same on every node that has the package
    installed, or the module's folder on its PYTHONPATH. A file path is refused: loading code by
    path would make a file outside the installed package look like part of it."""
    name = str(module)
    if name.endswith(".py") or "/" in name or "\\" in name:
        raise ValueError(f"a task's module is given by its import name (such as "
                         f"freepistonstart.benchmark), not a file path: {name!r}")
    return importlib.import_module(name)


def call_script(path: str, function: str, *args: Any) -> Any:
    """Runs in a worker: ``function(*args)`` from the module named ``path`` (load_script)."""
    return getattr(load_script(path), function)(*args)


def chunk_sizes(n_jobs: int, items_per_job: int, workers: int, tasks_per_worker: int = 64) -> int:
    """Items per task so that there are about ``tasks_per_worker`` tasks per worker (load balance
    against per-task overhead), at most a whole job per task."""
    total = n_jobs * items_per_job
    return max(1, min(items_per_job, -(-total // max(workers * tasks_per_worker, 1))))


@dataclass(frozen=True)
class Job:
    """``function(*arguments, chunk)`` from a script over consecutive chunks of ``items``;
    ``chunk``: items per task (None: chosen by :func:`chunk_sizes`)."""
    function: str
    arguments: tuple
    items: list
    chunk: int | None = None


class ScriptChunks:
    """Jobs (key -> :class:`Job`) from the module named ``script`` (load_script) in chunks of
    items, taken in job order from one queue by Ray tasks (at most ``workers`` at a time, once
    :meth:`attach` is called) and, with
    ``local``, by a thread of this process, which starts at once: in the embedded local cluster
    this process is one of the workers (it would otherwise only wait), and it works while Ray is
    still starting. :meth:`results` waits for one job's chunks only, so the caller can work
    through finished jobs while the rest run."""

    def __init__(self, script: str, jobs: dict[Any, Job], workers: int,
                 local: bool = False) -> None:
        auto = chunk_sizes(len(jobs), max((len(j.items) for j in jobs.values()), default=1),
                           workers)
        self._plan = [(key, first, job.chunk or auto) for key, job in jobs.items()
                      for first in range(0, len(job.items), job.chunk or auto)]
        self._outcomes: dict[int, TaskOutcome] = {}
        self.reruns = 0            # chunks run again because a worker died under them
        self._failure: BaseException | None = None
        self._ready = threading.Condition()
        self._args = [(str(script), jobs[key].function, *jobs[key].arguments,
                       jobs[key].items[first:first + size]) for key, first, size in self._plan]
        self._queue = list(range(len(self._args)))[::-1]      # popped from the end: job order
        if local:
            threading.Thread(target=self._run_local, daemon=True).start()

    def attach(self, workers: int) -> None:
        """Send chunks to the connected Ray cluster (:func:`start`), ``workers`` at a time."""
        threading.Thread(target=self._run, args=(workers,), daemon=True).start()

    def _take(self) -> int | None:
        with self._ready:
            return self._queue.pop() if self._queue else None

    def _run_local(self) -> None:
        while (index := self._take()) is not None:
            outcome, t0 = TaskOutcome(index), time.perf_counter()
            try:
                outcome.value = call_script(*self._args[index])
            except Exception as err:  # noqa: BLE001  (reported by results(), as a task's)
                outcome.error = f"{type(err).__name__}: {err}"
            outcome.wall_s = round(time.perf_counter() - t0, 3)
            self._store(outcome)

    def _run(self, workers: int) -> None:
        try:
            run_tasks(call_script, self._args, workers, self._store, take=self._take)
        except BaseException as err:  # noqa: BLE001  (handed to the waiting caller)
            with self._ready:
                self._failure = err
                self._ready.notify_all()

    def _store(self, outcome: TaskOutcome) -> None:
        with self._ready:
            self._outcomes[outcome.index] = outcome
            self.reruns += outcome.attempts - 1
            self._ready.notify_all()

    def results(self, key: Any) -> list:
        """The job's results in item order; RuntimeError naming the job if a chunk failed (a
        table with holes is no table)."""
        indices = [i for i, (k, _, _) in enumerate(self._plan) if k == key]
        with self._ready:
            self._ready.wait_for(lambda: self._failure is not None
                                 or all(i in self._outcomes for i in indices))
            if self._failure is not None:
                raise RuntimeError(f"Ray failed: {self._failure}") from self._failure
        out: list = []
        for i in indices:
            if self._outcomes[i].error is not None:
                raise RuntimeError(f"{key}: {self._outcomes[i].error}")
            out.extend(self._outcomes[i].value)
        return out
