"""SIGINT and SIGTERM as a normal end: train.py saves the run so far and exits in one line,
an unfinished run folder is refused unless --resume or --overwrite, a resumed run is
reproducible (and, as docs/guide/sweeps.md says, not the uninterrupted run bit for bit),
evaluate.py keeps its finished cells, a sweep records which runs finished."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import train  # noqa: E402
from freepistonstart.agents import training_run  # noqa: E402
from freepistonstart.agents.policy_file import read_state_dict  # noqa: E402
from lg_env.tools import run_folder  # noqa: E402

TINY = {
    "env_id": "FreePistonStart-v0",
    "env_kwargs": {"shaping": 1.0, "time_limit_s": 0.3},
    "n_envs": 4, "total_steps": 2048, "seed": 3, "progress_bar": False,
    "checkpoint_every_steps": 512, "normalize": True,
    "ppo": {"n_steps": 128, "batch_size": 128, "n_epochs": 2},
    "eval": {"every_steps": 512, "n_episodes": 4, "seed_start": 500},
}


def config_file(tmp_path: Path, **changes) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(TINY | changes))
    return path


def wait_for(path: Path, text: str, proc: subprocess.Popen, timeout: float = 300) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and text in path.read_text():
            return
        if proc.poll() is not None:
            raise AssertionError(f"ended early ({proc.returncode}): {path.read_text()[-2000:]}")
        time.sleep(0.2)
    raise AssertionError(f"{text!r} never appeared in {path}")


def test_sigint_saves_the_model_so_far_and_a_second_run_is_refused(tmp_path):
    """Ctrl-C gave a traceback and nothing saved; the same --run-name then reused the folder."""
    cfg = config_file(tmp_path, total_steps=10_000_000)
    out, log = tmp_path / "runs", tmp_path / "stdout.txt"
    with open(log, "w") as stdout:
        proc = subprocess.Popen([sys.executable, str(ROOT / "train.py"), "--config", str(cfg),
                                 "--out", str(out), "--run-name", "r"], stdout=stdout,
                                stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        wait_for(log, "step 1024:", proc)
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert len(err.strip().splitlines()) == 1 and "interrupted by SIGINT" in err, err
    run = out / "r"
    record = json.loads((run / "record.json").read_text())
    assert record["status"] == "interrupted" and record["signal"] == "SIGINT"
    assert record["timesteps"] >= 1024 and [h["step"] for h in record["eval_history"]][:2] == [
        512, 1024]
    step = record["timesteps"]
    assert record["checkpoint"] == f"checkpoints/ppo_{step}_steps.zip"
    for name in ("interrupted_model.zip", "interrupted_model_vecnormalize.json",
                 f"checkpoints/ppo_vecnormalize_{step}_steps.pkl",
                 f"checkpoints/ppo_state_{step}_steps.json"):
        assert (run / name).is_file(), name
    assert read_state_dict(run / "interrupted_model.zip")
    written = set(run_folder.entries(run))
    assert {"record.json", "interrupted_model.zip", record["checkpoint"]} <= written

    before = sorted(p for p in run.rglob("*"))
    proc = subprocess.run([sys.executable, str(ROOT / "train.py"), "--config", str(cfg),
                           "--out", str(out), "--run-name", "r"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and "unfinished" in err and "--resume" in err
    assert sorted(p for p in run.rglob("*")) == before


class StopAfter:
    """A stop request that turns true after n environment steps (a signal at a known step)."""

    signum = signal.SIGTERM

    def __init__(self, n: int) -> None:
        self.n, self.calls = n, 0

    def __bool__(self) -> bool:
        self.calls += 1
        return self.calls > self.n


def weights(path: Path) -> dict[str, np.ndarray]:
    return read_state_dict(path)


def test_resume_continues_from_the_checkpoint_reproducibly_not_bit_for_bit(tmp_path):
    """What docs/guide/sweeps.md claims: a resumed run starts from the checkpoint's weights,
    optimiser state, normaliser statistics and random states; resuming the same folder twice
    gives the same policy bit for bit; it is not the uninterrupted run's policy (the
    environments start new episodes at the resume)."""
    cfg = train.load_config(config_file(tmp_path), {})
    whole = tmp_path / "whole"
    training_run.train_run(cfg, whole, "whole", 0.0)

    cut = tmp_path / "cut"
    with pytest.raises(training_run.RunInterrupted) as stopped:
        training_run.train_run(cfg, cut, "cut", 0.0, stop=StopAfter(200))   # 200 x 4 steps
    assert stopped.value.exit_code == 143 and stopped.value.step == 804
    checkpoint = training_run.last_checkpoint(cut)
    assert checkpoint.name == "ppo_804_steps.zip"

    # the resumed model is the checkpoint's: weights, optimiser, normaliser, random states
    import torch
    from stable_baselines3 import PPO
    from freepistonstart.agents.training import make_training_env
    saved = PPO.load(checkpoint, device="cpu")
    model, state = training_run.resume_model(cfg, make_training_env(cfg), checkpoint, tmp_path)
    assert model.num_timesteps == 804
    for a, b in zip(model.policy.state_dict().values(), saved.policy.state_dict().values()):
        assert torch.equal(a, b)
    opt_a, opt_b = model.policy.optimizer.state_dict(), saved.policy.optimizer.state_dict()
    assert opt_a["state"].keys() == opt_b["state"].keys() and opt_a["state"]
    for k in opt_a["state"]:
        for name in ("exp_avg", "exp_avg_sq"):
            assert torch.equal(opt_a["state"][k][name], opt_b["state"][k][name])
    vn_saved = json.loads((cut / "interrupted_model_vecnormalize.json").read_text())
    assert np.array_equal(model.get_vec_normalize_env().obs_rms.mean, vn_saved["obs_mean"])
    assert torch.get_rng_state().tolist() == state["random_states"]["torch"]

    copies = []
    for k in range(2):
        copy = tmp_path / f"resumed{k}"
        shutil.copytree(cut, copy)
        record = training_run.train_run(cfg, copy, "resumed", 0.0, resume=True)
        assert record["status"] == "finished" and record["resumed_from_step"] == 804
        # whole rollouts (4 x 128 steps) from step 804 until total_steps is reached
        assert record["timesteps"] == 804 + 3 * 512
        assert not (copy / "interrupted_model.zip").exists()
        assert [h["step"] for h in record["eval_history"]] == [512, 1024, 1536, 2048, 2340]
        copies.append(weights(copy / "final_model.zip"))
    for name in copies[0]:
        assert np.array_equal(copies[0][name], copies[1][name]), name
    uninterrupted = weights(whole / "final_model.zip")
    assert any(not np.array_equal(uninterrupted[n], copies[0][n]) for n in uninterrupted)

    # a finished run is refused; --overwrite removes what the run wrote, then trains afresh
    with pytest.raises(train.ConfigError, match="finished run"):
        training_run.train_run(cfg, tmp_path / "resumed0", "resumed", 0.0, resume=True)
    (tmp_path / "resumed0" / "my_notes.txt").write_text("mine")
    training_run.train_run(cfg, tmp_path / "resumed0", "again", 0.0, overwrite=True)
    assert (tmp_path / "resumed0" / "my_notes.txt").read_text() == "mine"
    again = weights(tmp_path / "resumed0" / "final_model.zip")
    assert all(np.array_equal(uninterrupted[n], again[n]) for n in uninterrupted)


def test_evaluate_sigterm_writes_the_finished_cells_marked_partial(tmp_path):
    """Beside --json, as r.partial.json: the --json file itself (here a finished run's) is
    never replaced by an interrupted one."""
    out, err_log = tmp_path / "r.json", tmp_path / "stderr.txt"
    out.write_text('{"a finished run": true}')
    with open(err_log, "w") as stderr:
        proc = subprocess.Popen([sys.executable, str(ROOT / "evaluate.py"), "--agents",
                                 "bang_bang_350n", "energy_shaping", "--scenarios", "nominal",
                                 "randomized", "square_wave", "generalization", "rig",
                                 # enough cells that the signal lands before the last one
                                 "--episodes", "50", "--no-plots", "--workers", "1",
                                 "--json", str(out)], stdout=subprocess.PIPE, stderr=stderr,
                                text=True, cwd=tmp_path)
        wait_for(err_log, "started", proc, timeout=600)
        os.kill(proc.pid, signal.SIGTERM)
        stdout, _ = proc.communicate(timeout=120)
    err = err_log.read_text()
    assert proc.returncode == 143, err[-2000:]
    last = err.strip().splitlines()[-1]
    assert "interrupted by SIGTERM" in last and "marked partial" in last
    assert "Traceback" not in err
    assert out.read_text() == '{"a finished run": true}'
    assert str(tmp_path / "r.partial.json") in last
    record = json.loads((tmp_path / "r.partial.json").read_text())
    assert record["partial"]["interrupted_by"] == "SIGTERM"
    cells = {(r["agent"], r["scenario"]) for r in record["results"]}
    assert ("optimal", "nominal") in cells and ("bang_bang_350n", "nominal") in cells
    assert len(cells) < 15 and record["partial"]["cells_finished"] == len(cells)
    assert "bang_bang_350n" in stdout    # the table of the finished cells


def test_an_interrupted_sweep_records_which_runs_finished(tmp_path, monkeypatch, capsys):
    """A sweep stopped by a signal ended in a traceback with its unfinished runs "pending"."""
    pytest.importorskip("ray")
    from freepistonstart import sweep as sweep_module
    from lg_env.tools.distributed import Cluster, TaskOutcome
    from lg_env.tools.interruption import Interrupted
    from test_train import write_config

    def fake_start(address, workers, warm_ups=()):
        return Cluster(address=None, workers=2, nodes=1, cpus=2.0, connect_s=0.0), []

    record = {"final_validation": {"success_rate": 1.0, "median_start_s": 0.3,
                                   "mean_task_return": 1.0},
              "best_validation": {"step": 4, "success_rate": 1.0, "median_start_s": 0.3},
              "timesteps": 4, "wall_s": {"learn": 1.0},
              "eval_history": [{"step": 4, "success_rate": 1.0, "median_start_s": 0.3,
                                "mean_task_return": 1.0}]}

    def fake_run_tasks(fn, args, workers, on_result, **kwargs):
        on_result(TaskOutcome(0, value=record))
        raise Interrupted(signal.SIGTERM)

    monkeypatch.setattr(sweep_module, "start", fake_start)
    monkeypatch.setattr(sweep_module, "run_tasks", fake_run_tasks)
    code = train.main(["--config", str(write_config(tmp_path, TINY)), "--seeds", "0", "1", "2",
                       "--out", str(tmp_path / "out"), "--run-name", "s"])
    assert code == 143
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "interrupted by SIGTERM" in err[0] and "1 of 3 runs" in err[0]
    summary = json.loads((tmp_path / "out" / "s" / "summary.json").read_text())
    assert summary["sweep"]["status"] == "interrupted"
    assert [r["status"] for r in summary["runs"]] == ["ok", "interrupted", "interrupted"]
