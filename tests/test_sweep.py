"""Sweeps on Ray, in the embedded local mode: train.py --seeds (a run in a sweep is the same run
alone), failures kept per run, the sweep folder guarded, evaluate.py --workers (the same rows as
serial), the compiled core warmed per node, and a two-trial Ray Tune + Optuna search. One
ray.init for the module, 2 CPUs, tiny budgets."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ray = pytest.importorskip("ray")
pytest.importorskip("stable_baselines3")
pytest.importorskip("optuna")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import evaluate  # noqa: E402
import train  # noqa: E402
from freepistonstart.agents.policy_file import read_state_dict  # noqa: E402
from freepistonstart import tune as lg_tune  # noqa: E402
from lg_env.tools import compiled_cache, distributed  # noqa: E402
from tiny_configs import TINY_DAGGER, TINY_PPO  # noqa: E402  (tests/, on the path under pytest)
import ray_tasks  # noqa: E402  (the tasks the workers run, by module name)

TINY = TINY_PPO


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    with ray_tasks.on_the_workers_path():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        yield
        ray.shutdown()


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY))
    return path


@pytest.fixture(scope="module")
def sweep(tiny_config, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep")
    assert train.main(["--config", str(tiny_config), "--seeds", "3", "4", "--workers", "2",
                       "--out", str(out), "--run-name", "s"]) == 0
    return out / "s"


def comparable(record: dict) -> dict:
    """A run record without what depends on the clock, the machine or the run's name."""
    history = [{k: v for k, v in h.items() if k != "wall_s"} for h in record["eval_history"]]
    return {"config": record["config"], "timesteps": record["timesteps"],
            "final_validation_episodes": record["final_validation_episodes"],
            "eval_history": history, "best_validation": record["best_validation"]}


def test_a_run_in_a_sweep_is_the_same_run_alone(sweep: Path, tiny_config, tmp_path) -> None:
    assert train.main(["--config", str(tiny_config), "--seed", "3", "--no-progress-bar",
                       "--out", str(tmp_path), "--run-name", "seed3"]) == 0
    alone, swept = tmp_path / "seed3", sweep / "seed3"
    for name in ("final_model.zip", "best_model.zip"):
        a, b = read_state_dict(alone / name), read_state_dict(swept / name)
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{name} {key}")
    record_alone = json.loads((alone / "record.json").read_text())
    record_swept = json.loads((swept / "record.json").read_text())
    assert comparable(record_alone) == comparable(record_swept)
    assert (alone / "config.yaml").read_text() == (swept / "config.yaml").read_text()


def test_summary_has_every_run_aggregates_and_plot(sweep: Path) -> None:
    summary = json.loads((sweep / "summary.json").read_text())
    assert [r["seed"] for r in summary["runs"]] == [3, 4]
    for run in summary["runs"]:
        record = json.loads((Path(run["run_dir"]) / "record.json").read_text())
        assert run["status"] == "ok" and run["error"] is None
        assert run["final_validation"] == record["final_validation"]
        assert [h["step"] for h in run["eval_history"]] == [512, 1024]
    assert summary["aggregates"]["runs_finished"] == 2
    assert summary["aggregates"]["runs_failed"] == 0
    assert list(summary["aggregates"]["by_config"]) == ["tiny"]
    agg = summary["aggregates"]["by_config"]["tiny"]
    rates = [r["final_validation"]["success_rate"] for r in summary["runs"]]
    assert agg["runs_finished"] == 2
    assert agg["final_success_rate"]["values"] == rates
    low, high = agg["final_success_rate"]["ci95"]
    assert low <= agg["final_success_rate"]["iqm"] <= high
    assert summary["sweep"]["workers"] == 2 and summary["sweep"]["versions"]["numba"]
    assert "| 3 | ok |" in (sweep / "summary.md").read_text()
    assert (sweep / "learning_curves.png").stat().st_size > 1000


def test_existing_sweep_is_refused_and_resume_keeps_finished_runs(sweep: Path, tiny_config,
                                                                  capsys) -> None:
    argv = ["--config", str(tiny_config), "--seeds", "3", "4", "--out", str(sweep.parent),
            "--run-name", sweep.name]
    before = (sweep / "seed3" / "record.json").read_text()
    assert train.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--resume" in err and "--overwrite" in err
    assert train.main(argv + ["--resume"]) == 0      # nothing to rerun: both are kept
    summary = json.loads((sweep / "summary.json").read_text())
    assert [r["status"] for r in summary["runs"]] == ["kept", "kept"]
    assert (sweep / "seed3" / "record.json").read_text() == before
    changed = ["--total-steps", "512"]
    assert train.main(argv + ["--resume"] + changed) == 2
    assert "another config" in capsys.readouterr().err


def test_a_failed_run_is_reported_and_the_others_kept(tiny_config, tmp_path) -> None:
    """ray_tasks.sweep_run: seed 5 kills its worker, seed 6 has a config the env refuses."""
    args = train.parse_args(["--config", str(tiny_config), "--seeds", "3", "5", "6",
                             "--workers", "2", "--out", str(tmp_path), "--run-name", "f"])
    from freepistonstart.sweep import main as sweep_main
    assert sweep_main(args, ray_tasks.MODULE) == 1
    summary = json.loads((tmp_path / "f" / "summary.json").read_text())
    by_seed = {r["seed"]: r for r in summary["runs"]}
    assert by_seed[3]["status"] == "ok" and (tmp_path / "f" / "seed3" / "record.json").is_file()
    assert by_seed[5]["status"] == "failed" and "worker died" in by_seed[5]["error"]
    assert by_seed[6]["status"] == "failed" and "ConfigError" in by_seed[6]["error"]
    assert "shaping" in by_seed[6]["error"]
    assert summary["aggregates"]["runs_finished"] == 1
    assert summary["aggregates"]["runs_failed"] == 2
    assert "worker died" in (tmp_path / "f" / "summary.md").read_text()


def test_a_config_sweep_runs_every_config_with_every_seed(tiny_config, tmp_path) -> None:
    """Two configs x one seed: each config's runs in its own folder, aggregated apart; a run is
    the one its config gives alone."""
    other = tmp_path / "tiny_lr.yaml"
    other.write_text(yaml.safe_dump({**TINY, "ppo": {**TINY["ppo"], "learning_rate": 1.0e-4}}))
    assert train.main(["--config", str(tiny_config), str(other), "--seeds", "3",
                       "--workers", "2", "--out", str(tmp_path), "--run-name", "c"]) == 0
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert [(r["config"], r["seed"], r["status"]) for r in summary["runs"]] == [
        ("tiny", 3, "ok"), ("tiny_lr", 3, "ok")]
    assert list(summary["aggregates"]["by_config"]) == ["tiny", "tiny_lr"]
    assert all(a["runs_finished"] == 1 for a in summary["aggregates"]["by_config"].values())
    for label, lr in (("tiny", None), ("tiny_lr", 1.0e-4)):
        record = json.loads((tmp_path / "c" / label / "seed3" / "record.json").read_text())
        assert record["config"]["ppo"].get("learning_rate") == lr
        assert record["config"]["seed"] == 3
    text = (tmp_path / "c" / "summary.md").read_text()
    assert "| tiny_lr | 3 | ok |" in text and "| tiny_lr | success_rate |" in text


def test_a_dagger_sweep_summarises_its_runs(tmp_path) -> None:
    """A DAgger config sweeps like a PPO one (its validation has no task return: left out of
    the aggregates, not a crash of the sweep that loses the other runs)."""
    config = tmp_path / "tiny_dagger.yaml"
    config.write_text(yaml.safe_dump(TINY_DAGGER))      # --seeds replaces its seed
    assert train.main(["--config", str(config), "--seeds", "0", "1", "--workers", "2",
                       "--out", str(tmp_path), "--run-name", "d"]) == 0
    summary = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert [(r["seed"], r["status"]) for r in summary["runs"]] == [(0, "ok"), (1, "ok")]
    assert all((tmp_path / "d" / f"seed{s}" / "record.json").is_file() for s in (0, 1))
    aggregates = summary["aggregates"]["by_config"]["tiny_dagger"]
    assert aggregates["final_success_rate"]["n"] == 2
    assert aggregates["final_mean_task_return"] == {"iqm": None, "ci95": None, "n": 0,
                                                    "values": []}
    assert "| 0 | ok | " in (tmp_path / "d" / "summary.md").read_text()
    assert "(round " in (tmp_path / "d" / "summary.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--seeds", "1", "1"], "--seeds must be distinct"),
    (["--seeds", "1", "--workers", "0"], "--workers must be >= 1"),
    (["--seeds", "1", "--seed", "2"], "--seed and --seeds"),
    (["--seeds", "1", "--resume", "--overwrite"], "--resume and --overwrite"),
    (["--workers", "2"], "--workers needs --seeds"),
    (["--address", "127.0.0.1:1"], "--address needs --seeds"),
    (["--config", "configs/train/ppo.yaml", "configs/train/ppo_wide.yaml"],
     "several --config files need --seeds"),
    (["--config", "configs/train/ppo.yaml", "configs/train/ppo.yaml", "--seeds", "1"],
     "--config files need distinct names"),
])
def test_bad_sweep_arguments_are_one_line_and_exit_2(argv, message, tmp_path, capsys) -> None:
    assert train.main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not list(tmp_path.iterdir())


def test_evaluate_on_workers_gives_the_serial_rows(tmp_path) -> None:
    """Chunks of one episode spread over both workers (4 cells x 3 episodes, and the oracle
    references, solved on the workers where the shipped ones do not match): the same rows,
    per-episode results and scores as the serial loop."""
    common = ["--agents", "energy_shaping", "ppo", "--scenarios", "nominal", "randomized",
              "--episodes", "3", "--no-plots"]
    assert evaluate.main(common + ["--json", str(tmp_path / "serial.json")]) == 0
    assert evaluate.main(common + ["--workers", "2", "--json", str(tmp_path / "ray.json")]) == 0
    serial = json.loads((tmp_path / "serial.json").read_text())
    parallel = json.loads((tmp_path / "ray.json").read_text())
    assert serial["results"] == parallel["results"]
    assert serial["seeds"] == parallel["seeds"]
    assert serial["scenarios"] == parallel["scenarios"]
    # (optimal.recomputed_episodes is not compared: it counts the episodes solved afresh in
    # this process, so it depends on the tests that ran before)


def test_evaluate_in_a_fresh_process_starts_its_own_cluster_and_gives_the_serial_rows(
        tmp_path) -> None:
    """The embedded cluster of a process that has not started Ray (what `python evaluate.py
    --workers 2` does): the compiled core warmed in the driver while Ray starts, the workers
    reading its cache; the rows equal a serial run's."""
    import subprocess
    common = ["--agents", "energy_shaping", "--scenarios", "nominal", "--episodes", "2",
              "--no-plots"]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    for name, extra in (("serial", []), ("ray", ["--workers", "2"])):
        done = subprocess.run([sys.executable, "evaluate.py", *common, *extra, "--json",
                               str(tmp_path / f"{name}.json")], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-2000:]
    rows = [json.loads((tmp_path / f"{n}.json").read_text())["results"] for n in ("serial", "ray")]
    assert rows[0] == rows[1]


def test_no_more_than_workers_tasks_run_at_once_on_a_larger_cluster() -> None:
    """The module's cluster has 2 CPUs: with workers=1 the tasks run one after another (a
    second round is queued in Ray only where Ray itself holds them to the workers' count)."""
    outcomes = distributed.run_tasks(distributed.call_script,
                                     [(ray_tasks.MODULE, "interval", x) for x in range(4)],
                                     workers=1)
    spans = sorted(o.value for o in outcomes)
    assert all(later[0] >= earlier[1] for earlier, later in zip(spans, spans[1:]))
    both = distributed.run_tasks(distributed.call_script,
                                 [(ray_tasks.MODULE, "interval", x) for x in range(4)], workers=2)
    assert [o.index for o in both] == [0, 1, 2, 3] and all(o.error is None for o in both)


def test_evaluate_rejects_bad_workers_in_one_line(capsys) -> None:
    assert evaluate.main(["--workers", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "evaluate.py: error: --workers must be >= 1, got 0"


def test_compiled_core_is_warm_on_every_node_before_work() -> None:
    distributed.warm_every_node()                # compiles, unless done before
    warm = distributed.warm_every_node()
    assert len(warm) == len(distributed.worker_nodes(ray)) == 1
    assert warm[0]["had_cache"] is True
    assert warm[0]["cache_dir"] == str(compiled_cache.cache_folder())   # the driver's own


def test_failed_tasks_keep_their_error_and_order() -> None:
    outcomes = distributed.run_tasks(distributed.call_script,
                                     [(ray_tasks.MODULE, "tenfold_or_fail", x) for x in range(4)],
                                     workers=2)
    assert [o.value for o in outcomes] == [0, None, None, 30]
    assert outcomes[1].error == "ValueError: bad x"
    assert outcomes[2].error.startswith("worker died")


def test_a_task_module_is_named_not_given_by_path(tmp_path) -> None:
    """A worker imports the task's module by name; a file path is refused in one line, before
    any file is read (its code would otherwise pass for part of the package)."""
    script = tmp_path / "tasks.py"
    script.write_text("raise SystemExit('ran')\n")
    for given in (str(script), "tasks.py", "sub/tasks"):
        with pytest.raises(ValueError, match="import name .* not a file path"):
            distributed.load_script(given)
    assert distributed.call_script(ray_tasks.MODULE, "tenfold_or_fail", 4) == 40


def test_script_chunks_share_one_queue_between_this_process_and_ray() -> None:
    """ScriptChunks(local=True): this process takes chunks from the start, Ray's workers from
    attach() on, from one queue; every job's results in item order, each chunk run once."""
    jobs = {k: distributed.Job("tagged_chunk", (k,), list(range(12)), chunk=2)
            for k in ("a", "b", "c")}
    chunks = distributed.ScriptChunks(ray_tasks.MODULE, jobs, workers=2, local=True)
    chunks.attach(1)
    results = {k: chunks.results(k) for k in jobs}
    for k in jobs:
        assert [(tag, value) for tag, value, _ in results[k]] == [(k, 10 * x) for x in range(12)]
    pids = {pid for k in jobs for _, _, pid in results[k]}
    assert os.getpid() in pids and len(pids) == 2      # both consumers ran chunks


def test_script_chunks_in_this_process_alone_and_a_failing_chunk() -> None:
    """Without attach() (Ray did not start) this process runs every chunk; a chunk that raises
    fails its own job's results() with the job's name, and the other jobs still complete."""
    jobs = {k: distributed.Job("tagged_chunk", (k,), list(range(5)), chunk=2)
            for k in ("a", "bad", "c")}
    chunks = distributed.ScriptChunks(ray_tasks.MODULE, jobs, workers=2, local=True)
    assert [v for _, v, _ in chunks.results("c")] == [0, 10, 20, 30, 40]
    assert {pid for _, _, pid in chunks.results("a")} == {os.getpid()}
    with pytest.raises(RuntimeError, match="bad: ValueError: bad chunk"):
        chunks.results("bad")


def test_two_trial_search_with_ray_tune_and_optuna(tiny_config, tmp_path) -> None:
    space = tmp_path / "space.yaml"
    space.write_text("ppo.learning_rate: {loguniform: [1.0e-4, 1.0e-3]}\n"
                     "ppo.n_epochs: {choice: [1, 2]}\n")
    assert lg_tune.main(["--config", str(tiny_config), "--space", str(space), "--trials", "2",
                         "--workers", "2", "--out", str(tmp_path), "--run-name", "t"]) == 0
    result = json.loads((tmp_path / "t" / "trials.json").read_text())
    assert len(result["trials"]) == 2
    for trial in result["trials"]:
        assert trial["error"] is None
        assert 1e-4 <= trial["values"]["ppo.learning_rate"] <= 1e-3
        record = json.loads((Path(trial["run_dir"]) / "record.json").read_text())
        assert record["config"]["ppo"]["n_epochs"] == trial["values"]["ppo.n_epochs"]
        assert trial["objective"] == pytest.approx(lg_tune.objective(record["final_validation"]))
    assert result["best"]["objective"] == max(t["objective"] for t in result["trials"])
    # continued: the two finished trials are kept, none is run again
    assert lg_tune.main(["--config", str(tiny_config), "--space", str(space), "--trials", "2",
                         "--out", str(tmp_path), "--run-name", "t", "--resume"]) == 0
    again = json.loads((tmp_path / "t" / "trials.json").read_text())
    assert sorted(t["trial_id"] for t in again["trials"]) == sorted(
        t["trial_id"] for t in result["trials"])
    assert len(list((tmp_path / "t" / "runs").iterdir())) == 2


def test_bad_search_space_is_one_line(tmp_path, capsys) -> None:
    space = tmp_path / "space.yaml"
    space.write_text("ppo.learnig_rate: {uniform: [0.1, 0.2]}\n")
    assert lg_tune.main(["--space", str(space), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown config key 'ppo.learnig_rate'" in err


def test_an_address_nothing_listens_on_fails_fast_in_one_line() -> None:
    import socket
    with socket.socket() as s:           # a port that was free a moment ago
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(distributed.RayUnavailable, match=f"no Ray cluster at 127.0.0.1:{port}"):
        distributed.check_reachable(f"127.0.0.1:{port}", timeout_s=2.0)
