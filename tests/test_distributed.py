"""The embedded Ray cluster as the project starts it (lg_env.tools.distributed.start): every port its
processes listen on is a loopback one, and a worker killed in the middle of an evaluation or a
sweep costs a rerun of its chunk or run, not the results (they equal the serial run's). One
cluster for the module, 2 CPUs; sockets and processes read from /proc (Linux)."""

from __future__ import annotations

import ipaddress
import json
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

ray = pytest.importorskip("ray")
if not Path("/proc/net/tcp").exists():
    pytest.skip("reads sockets and processes from /proc", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import train  # noqa: E402
from freepistonstart import benchmark  # noqa: E402
from freepistonstart.agents.policy_file import read_state_dict  # noqa: E402
from lg_env.tools import distributed  # noqa: E402
from tiny_configs import TINY_PPO  # noqa: E402  (tests/, on the path under pytest)
import ray_tasks  # noqa: E402  (the tasks the workers run, by module name)

TINY = {**TINY_PPO, "checkpoint_every_steps": 512}


@pytest.fixture(scope="module", autouse=True)
def cluster():
    if ray.is_initialized():          # another module's cluster: this one is started here
        ray.shutdown()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    with ray_tasks.on_the_workers_path():
        started, _ = distributed.start(None, 2)
        yield started
        ray.shutdown()


# --- the process tree and its sockets, from /proc ------------------------------------------
def process_tree(root: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            children.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(entry))
    tree, todo = [], [root]
    while todo:
        pid = todo.pop()
        tree.append(pid)
        todo += children.get(pid, [])
    return tree


def command(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ").strip()
    except OSError:
        return ""


def listening(pids: list[int]) -> set[tuple[str, int, str]]:
    """(address, port, process) of every TCP socket in LISTEN state that these processes
    hold; the process named by its command's first word (gcs_server, raylet, ray::IDLE ...)."""
    owner: dict[str, str] = {}
    for pid in pids:
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                owner[link[8:-1]] = Path(command(pid).split(" ")[0]).name
    found = set()
    for table, family in (("tcp", socket.AF_INET), ("tcp6", socket.AF_INET6)):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] != "0A" or fields[9] not in owner:      # 0A: LISTEN
                continue
            hex_address, hex_port = fields[1].split(":")
            raw = bytes.fromhex(hex_address)   # 32-bit words in host (little-endian) order
            raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
            found.add((socket.inet_ntop(family, raw), int(hex_port, 16), owner[fields[9]]))
    return found


def is_loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address)
    # an IPv6 socket bound to ::ffff:127.0.0.1 accepts 127.0.0.1 only
    return ip.is_loopback or bool(getattr(ip, "ipv4_mapped", None)
                                  and ip.ipv4_mapped.is_loopback)


def test_the_embedded_cluster_listens_on_loopback_only() -> None:
    """Sampled while tasks run on both workers: the GCS, the raylet, the workers, the driver
    and Ray's agents listen on 127.0.0.1 (or its IPv4-mapped form) and nowhere else."""
    seen: set[tuple[str, int, str]] = set()
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            seen.update(listening(process_tree(os.getpid())))
            time.sleep(0.1)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    try:
        outcomes = distributed.run_tasks(distributed.call_script,
                                         [(ray_tasks.MODULE, "slow_pid", x) for x in range(4)],
                                         workers=2)
    finally:
        done.set()
        sampler.join()
    assert all(o.error is None for o in outcomes)
    assert len({o.value for o in outcomes}) == 2                  # both workers ran tasks
    processes = {name for _, _, name in seen}
    assert {"gcs_server", "raylet"} <= processes, seen            # the probe sees Ray's servers
    assert any(name.startswith("ray::") for name in processes), seen   # and its workers
    assert [s for s in seen if not is_loopback(s[0])] == []


# --- a worker killed under a task ----------------------------------------------------------
class Killer:
    """SIGKILLs the first Ray worker of this process tree found running a task (Ray titles a
    worker ``ray::<function>`` while it runs one), once it has run ``after_s``."""

    def __init__(self, after_s: float = 0.0) -> None:
        self.after_s, self.killed = after_s, None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        first_seen: dict[int, float] = {}
        while not self._stop.is_set():
            for pid in process_tree(os.getpid()):
                if not command(pid).startswith("ray::call_script"):
                    continue
                if time.perf_counter() - first_seen.setdefault(pid, time.perf_counter()) \
                        >= self.after_s:
                    os.kill(pid, signal.SIGKILL)
                    self.killed = pid
                    return
            time.sleep(0.01)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def test_a_worker_killed_mid_evaluation_costs_a_rerun_not_the_rows() -> None:
    """evaluate.py's episode chunks (what SuiteRun.start_workers sends) on the two workers, one of
    them killed while it runs a chunk: the lost chunk runs again, and every episode and trace
    equals the serial loop's."""
    spec = benchmark.scenario_registry.get("nominal")
    seeds = benchmark.episode_seeds(0, "nominal", 360)
    jobs = {("episodes", "nominal", agent): distributed.Job(
        "run_episodes_chunk", (spec.env_id, agent, None, seeds[0]), seeds, chunk=90)
        for agent in ("energy_shaping", "bang_bang_400n")}
    chunks = distributed.ScriptChunks("freepistonstart.benchmark", jobs, 2)
    killer = Killer()
    chunks.attach(2)
    try:
        on_workers = {key: chunks.results(key) for key in jobs}
    finally:
        killer.stop()
    assert killer.killed is not None
    assert chunks.reruns >= 1
    for key, job in jobs.items():
        serial = benchmark.run_episodes_chunk(*job.arguments, seeds)
        assert on_workers[key] == serial, key


def test_a_worker_killed_mid_sweep_run_reruns_it_to_the_serial_result(tmp_path) -> None:
    """train.py --seeds with one worker killed two seconds into its training run: the run is
    started again in a clean folder, the sweep finishes, and the run's weights and validations
    equal the same run alone."""
    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    killer = Killer(after_s=2.0)
    try:
        code = train.main(["--config", str(config), "--seeds", "3", "4", "--workers", "2",
                           "--out", str(tmp_path / "sweep"), "--run-name", "s"])
    finally:
        killer.stop()
    assert killer.killed is not None
    summary = json.loads((tmp_path / "sweep" / "s" / "summary.json").read_text())
    assert code == 0, summary["runs"]
    assert [r["status"] for r in summary["runs"]] == ["ok", "ok"]
    rerun = [r for r in summary["runs"] if r.get("attempts", 1) > 1]
    assert len(rerun) == 1
    seed = rerun[0]["seed"]
    assert train.main(["--config", str(config), "--seed", str(seed), "--no-progress-bar",
                       "--out", str(tmp_path / "alone"), "--run-name", f"seed{seed}"]) == 0
    swept, alone = Path(rerun[0]["run_dir"]), tmp_path / "alone" / f"seed{seed}"
    for name in ("final_model.zip", "best_model.zip"):
        a, b = read_state_dict(alone / name), read_state_dict(swept / name)
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name} {key}")
    records = [json.loads((d / "record.json").read_text()) for d in (alone, swept)]
    assert records[0]["final_validation_episodes"] == records[1]["final_validation_episodes"]
    assert ([{k: v for k, v in h.items() if k != "wall_s"} for h in records[0]["eval_history"]]
            == [{k: v for k, v in h.items() if k != "wall_s"} for h in records[1]["eval_history"]])
