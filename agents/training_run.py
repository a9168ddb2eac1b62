"""One training run into a folder: train (PPO or DAgger), validate, save the policies, write
the record. ``python train.py`` runs one; a sweep (freepistonstart.sweep) and a hyperparameter
search (freepistonstart.tune) run ``sweep_run`` in their Ray workers, so every run of each is the
same code.

A run folder holds:

    final_model.zip, best_model.zip   the last policy and the best one on the validation seeds,
                                      in stable-baselines3's own format (PPO.load opens them;
                                      --model reads them without unpickling,
                                      agents/policy_file.py)
    <stem>_vecnormalize.json          their observation-normalisation statistics (only if
                                      ``normalize`` is set; JSON, not a pickle)
    checkpoints/                      periodic checkpoints: ppo_<N>_steps.zip (stable-baselines3's
                                      own format, with pickles and the optimiser state),
                                      ppo_vecnormalize_<N>_steps.pkl (a pickle) and
                                      ppo_state_<N>_steps.json (random-number states, the
                                      validations so far): for resuming this run, not for sharing
    tb/                               TensorBoard logs (eval/success_rate, eval/median_start_s, ...)
    config.yaml                       the fully resolved config
    record.json                       config, seed, package versions, evaluations, wall time;
                                      "status": "finished", or "interrupted" (then
                                      interrupted_model.zip holds the policy so far)
    manifest.txt                      every path above that the run wrote (lg_env.tools.run_folder):
                                      what --overwrite removes

Every file is written atomically (lg_env.tools.atomic_files). A SIGINT or SIGTERM (``stop``) ends
training between two environment steps: a checkpoint, interrupted_model.zip and an interrupted
record are written and :class:`RunInterrupted` is raised. A folder holding an unfinished run is
refused unless ``resume`` (continue from its last checkpoint) or ``overwrite`` (remove what it
wrote) is given; docs/guide/sweeps.md ("Interrupted runs") says what a resumed run
equals.
"""

from __future__ import annotations

import os
import platform
import random
import re
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

import lg_env  # noqa: F401  (registers FreePistonStart-v0 and its variants)
from freepistonstart.agents.policy_file import save_policy as save_policy_file
from freepistonstart.agents.policy_file import vecnormalize_path
from freepistonstart.agents.training import (ConfigError, SuccessEval, make_eval_env, make_model,
                             make_training_env)
from lg_env.tools import run_folder
from lg_env.tools.atomic_files import CorruptFile, read_json, read_yaml
from lg_env.tools.interruption import Interrupted
from lg_env.tools.run_record import git_commit, package_versions

SETUP_ERRORS = (ConfigError, ValueError, TypeError, AssertionError, gym.error.Error)


def default_run_name(seed: int) -> str:
    return f"ppo_seed{seed}_" + datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")


class RunInterrupted(Interrupted):
    """Training stopped by a signal, with the run so far saved (``step``, ``run_dir``)."""

    def __init__(self, signum: int, step: int, run_dir: Path) -> None:
        super().__init__(signum)
        self.step, self.run_dir = step, run_dir


_CHECKPOINT = re.compile(r"ppo_(\d+)_steps\.zip$")
IGNORED_ON_RESUME = ("progress_bar",)     # config keys a resumed run may change


def record_status(record: dict[str, Any]) -> str:
    return record.get("status", "finished")


def open_run_folder(run_dir: Path, resume: bool = False, overwrite: bool = False
                    ) -> tuple[run_folder.Manifest, Path | None]:
    """Checks run_dir before any work: a new or empty folder is used; a finished run is
    refused; an unfinished one (interrupted, or stopped with no record) is refused unless
    ``resume`` (returns its last complete checkpoint, None if it has none) or ``overwrite``
    (what it wrote is removed first); a folder this project did not write is never used.
    Errors are ConfigError, one line."""
    if run_dir.is_symlink():
        raise ConfigError(f"{run_dir} is a link; a run folder must be a real folder")
    if run_dir.exists() and not run_dir.is_dir():
        raise ConfigError(f"{run_dir} is a file, not a run folder")
    if not run_dir.exists() or not any(run_dir.iterdir()):
        return run_folder.Manifest(run_dir), None
    record_file = run_dir / "record.json"
    if not run_folder.has_manifest(run_dir):
        if record_file.exists():
            raise ConfigError(f"{run_dir} already holds a finished run; pick another --run-name")
        raise ConfigError(f"{run_dir} exists and holds no {run_folder.MANIFEST}: it was not "
                          "written by train.py, and is left alone; pick another --run-name")
    if overwrite:
        left = run_folder.remove_written(run_dir)
        if left:
            print(f"note: {run_dir}: kept {len(left)} path(s) train.py did not write "
                  f"(e.g. {left[0]})", flush=True)
        return run_folder.Manifest(run_dir), None
    status, step = "unfinished", None
    if record_file.exists():
        try:
            record = read_json(record_file, "run record")
        except CorruptFile as err:
            raise ConfigError(f"{err}; pass --overwrite to start the run again") from None
        status, step = record_status(record), record.get("timesteps")
    if status == "finished":
        raise ConfigError(f"{run_dir} already holds a finished run; pick another --run-name")
    if not resume:
        at = f" (interrupted at step {step})" if step is not None else ""
        raise ConfigError(f"{run_dir} holds an unfinished run{at}; pass --resume (continue "
                          "from its last checkpoint) or --overwrite (remove what it wrote), or "
                          "pick another --run-name")
    checkpoint = last_checkpoint(run_dir)
    if checkpoint is None:      # nothing to continue from: the run starts again
        print(f"note: {run_dir}: no complete checkpoint to resume from; the run starts again",
              flush=True)
        run_folder.remove_written(run_dir)
        return run_folder.Manifest(run_dir), None
    for stem in ("interrupted_model",):    # the policy so far is superseded by the resumed run
        for path in (run_dir / f"{stem}.zip", vecnormalize_path(run_dir / f"{stem}.zip")):
            if path.is_file() and not path.is_symlink():
                path.unlink()
    return run_folder.Manifest(run_dir), checkpoint


def last_checkpoint(run_dir: Path) -> Path | None:
    """The latest checkpoint of run_dir that is complete (its state file written last) and
    listed in its manifest (never a file put there by someone else)."""
    listed = set(run_folder.entries(run_dir))
    found = []
    for path in (run_dir / "checkpoints").glob("ppo_*_steps.zip"):
        m = _CHECKPOINT.match(path.name)
        if m and f"checkpoints/{path.name}" in listed and checkpoint_state_path(
                path).is_file() and f"checkpoints/{checkpoint_state_path(path).name}" in listed:
            found.append((int(m.group(1)), path))
    return max(found)[1] if found else None


def checkpoint_state_path(checkpoint: Path) -> Path:
    return checkpoint.with_name(checkpoint.name.replace("ppo_", "ppo_state_", 1)
                                .removesuffix(".zip") + ".json")


def checkpoint_vecnormalize_path(checkpoint: Path) -> Path:
    return checkpoint.with_name(checkpoint.name.replace("ppo_", "ppo_vecnormalize_", 1)
                                .removesuffix(".zip") + ".pkl")


def random_states() -> dict[str, Any]:
    """torch's, numpy's global and Python's random-number states, as JSON."""
    np_state = np.random.get_state()
    py_state = random.getstate()
    return {"torch": torch.get_rng_state().tolist(),
            "numpy": [np_state[0], np_state[1].tolist(), *map(_plain, np_state[2:])],
            "python": [py_state[0], list(py_state[1]), py_state[2]]}


def _plain(value: Any) -> Any:
    return value.item() if hasattr(value, "item") else value


def set_random_states(states: dict[str, Any]) -> None:
    torch.set_rng_state(torch.tensor(states["torch"], dtype=torch.uint8))
    name, keys, *rest = states["numpy"]
    np.random.set_state((name, np.array(keys, dtype=np.uint32), *rest))
    version, internal, gauss = states["python"]
    random.setstate((version, tuple(internal), gauss))


class Checkpoints(BaseCallback):
    """Every ``every_steps`` environment steps (and on demand, :meth:`save`): the model with its
    optimiser, the VecNormalize statistics and ``ppo_state_<N>_steps.json`` (random-number
    states, the validations so far, the learning time so far), each written atomically and
    listed in the manifest; the state file last, so that a checkpoint without it is
    incomplete."""

    def __init__(self, folder: Path, every_steps: int, manifest: run_folder.Manifest,
                 evaluator: SuccessEval, learn_so_far: tuple[float, float],
                 total_wall: Any = None) -> None:
        super().__init__()
        self.folder, self.every_steps, self.manifest = folder, every_steps, manifest
        self.evaluator, self.learn_so_far = evaluator, learn_so_far
        self.total_wall = total_wall or (lambda: 0.0)
        self.t_learn, self.cpu_learn = time.perf_counter(), time.process_time()
        self.saved_at: int | None = None

    def learn_time(self) -> tuple[float, float]:
        """Learning wall and CPU time, this process's and the resumed ones' before it."""
        return (self.learn_so_far[0] + time.perf_counter() - self.t_learn,
                self.learn_so_far[1] + time.process_time() - self.cpu_learn)

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every_steps == 0:
            self.save()
        return True

    def save(self) -> Path:
        n = self.num_timesteps
        path = self.folder / f"ppo_{n}_steps.zip"
        if self.saved_at == n:
            return path
        with self.manifest.replaced(path) as tmp:
            self.model.save(tmp)
        vn = self.model.get_vec_normalize_env()
        if vn is not None:
            with self.manifest.replaced(checkpoint_vecnormalize_path(path)) as tmp:
                vn.save(tmp)
        ev = self.evaluator
        wall, cpu = self.learn_time()
        self.manifest.write_json(checkpoint_state_path(path), {
            "step": n, "random_states": random_states(),
            "evaluator": {"history": ev.history, "best": ev.best, "last": ev.last,
                          "next_eval": ev.next_eval},
            "learn_s": {"wall": wall, "cpu": cpu}, "total_wall_s": self.total_wall()})
        self.saved_at = n
        return path


class StopOnRequest(BaseCallback):
    """Ends learning at the next environment step once ``stop`` is true (a signal)."""

    def __init__(self, stop) -> None:
        super().__init__()
        self.stop = stop

    def _on_step(self) -> bool:
        return not self.stop


def resume_model(cfg: dict[str, Any], env, checkpoint: Path, tb_dir: Path):
    """The model of a checkpoint on env: weights, optimiser state, step count and schedules
    (PPO.load: the checkpoint is this run's own file), the VecNormalize statistics and the
    random-number states; returns (model, the checkpoint's state)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize
    state = read_json(checkpoint_state_path(checkpoint), "checkpoint state")
    model = PPO.load(checkpoint, env=env, device="cpu", tensorboard_log=str(tb_dir))
    vn = model.get_vec_normalize_env()
    if vn is not None:
        saved = VecNormalize.load(str(checkpoint_vecnormalize_path(checkpoint)), vn.venv)
        vn.obs_rms, vn.ret_rms = saved.obs_rms, saved.ret_rms
    set_random_states(state["random_states"])
    return model, state


def train_run(cfg: dict[str, Any], run_dir: Path, name: str, t_launch: float,
              cpu_launch: float = 0.0, resume: bool = False, overwrite: bool = False,
              stop=None) -> dict[str, Any]:
    """One training run of a validated config into run_dir; returns its record (also written
    to run_dir/record.json). ``t_launch`` / ``cpu_launch``: the wall clock and process CPU time
    the run's totals count from. Setup errors (env arguments, PPO arguments, the folder) raise
    before anything is written, as ConfigError. ``resume`` / ``overwrite``: see
    open_run_folder. ``stop``: true once training should end (lg_env.tools.interruption.StopRequest);
    the run so far is then saved and RunInterrupted raised."""
    manifest, checkpoint = open_run_folder(run_dir, resume, overwrite)
    if checkpoint is not None:
        check_resumed_config(run_dir, cfg)
    torch.set_num_threads(cfg["torch_threads"])
    if cfg["algo"] == "dagger":
        if resume:   # a DAgger run has no checkpoints: it starts again
            run_folder.remove_written(run_dir)
            manifest = run_folder.Manifest(run_dir)
        return dagger_run(cfg, run_dir, name, t_launch, cpu_launch, manifest)
    ev = cfg["eval"]
    val_seeds = list(range(ev["seed_start"], ev["seed_start"] + ev["n_episodes"]))
    try:     # an error here is the config's (env or PPO arguments)
        eval_venv = make_eval_env(ev["env_id"], ev["env_kwargs"], min(ev["n_episodes"], 100))
        env = make_training_env(cfg)
        if checkpoint is None:
            model, state = make_model(cfg, env, run_dir / "tb"), None
        else:
            model, state = resume_model(cfg, env, checkpoint, run_dir / "tb")
    except SETUP_ERRORS as err:
        raise ConfigError(str(err)) from err
    manifest.write_yaml(run_dir / "config.yaml", cfg)
    manifest.add("tb", "tree")
    load_at_start = list(os.getloadavg())

    def save_policy(stem: str) -> None:
        """<stem>.zip, and <stem>_vecnormalize.json next to it (agents/ppo.py's convention)."""
        path = run_dir / f"{stem}.zip"
        manifest.add(path)
        manifest.add(vecnormalize_path(path))
        save_policy_file(model, path)

    # 2. Train, validating every eval.every_steps steps and checkpointing.
    evaluator = SuccessEval(eval_venv, val_seeds, ev["every_steps"], ev["deterministic"],
                            lambda: save_policy("best_model"), cfg["frame_stack"], t_launch)
    resumed_at = None
    if state is not None:
        resumed_at = state["step"]
        saved = state["evaluator"]
        evaluator.history, evaluator.last = saved["history"], saved["last"]
        evaluator.next_eval = saved["next_eval"]
        evaluator.best = saved["best"] and {**saved["best"], "key": tuple(saved["best"]["key"])}
        print(f"{name}: resuming from {checkpoint.relative_to(run_dir)} (step {resumed_at})",
              flush=True)
    learn_so_far = (0.0, 0.0) if state is None else (state["learn_s"]["wall"],
                                                     state["learn_s"]["cpu"])
    wall_before = 0.0 if state is None else state.get("total_wall_s", 0.0)

    def total_wall() -> float:
        """Wall time of the run: this process's and, resumed, the earlier ones' up to the
        checkpoint."""
        return wall_before + time.perf_counter() - t_launch

    every = max(cfg["checkpoint_every_steps"] // cfg["n_envs"], 1) * cfg["n_envs"]
    checkpoints = Checkpoints(manifest.add_folder(run_dir / "checkpoints"), every, manifest,
                              evaluator, learn_so_far, total_wall)
    callbacks = [evaluator, checkpoints] + ([StopOnRequest(stop)] if stop is not None else [])
    if state is None:
        model.learn(cfg["total_steps"], callback=callbacks, progress_bar=cfg["progress_bar"],
                    tb_log_name="ppo")
    else:
        model.learn(max(cfg["total_steps"] - model.num_timesteps, 0), callback=callbacks,
                    progress_bar=cfg["progress_bar"], tb_log_name="ppo",
                    reset_num_timesteps=False)
    learn_wall, learn_cpu = checkpoints.learn_time()
    if stop:
        return interrupted_run(cfg, run_dir, name, model, evaluator, checkpoints, manifest,
                               total_wall, cpu_launch, stop.signum, save_policy)
    save_policy("final_model")

    # 3. Validation of the final policy (unless the last periodic one was at this very step).
    if not evaluator.history or evaluator.history[-1]["step"] != model.num_timesteps:
        evaluator.run()
    final = evaluator.last
    total_wall_s = total_wall()
    best = {k: v for k, v in evaluator.best.items() if k != "key"}
    record = {
        "run_name": name, "algo": "PPO", "seed": cfg["seed"], "config": cfg,
        **code_provenance(),
        "timesteps": int(model.num_timesteps),
        "wall_s": {"learn": round(learn_wall, 1), "total_process": round(total_wall_s, 1)},
        "cpu_s": {"learn": round(learn_cpu, 1),
                  "total_process": round(time.process_time() - cpu_launch, 1)},
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "load_avg_start": load_at_start, "load_avg_end": list(os.getloadavg())},
        "validation": {"seeds": final["seeds"], "deterministic": ev["deterministic"],
                       "env_id": ev["env_id"], "env_kwargs": ev["env_kwargs"]},
        "best_validation": best,
        "final_validation": {k: v for k, v in final.items() if k != "episodes"},
        "final_validation_episodes": final["episodes"],
        "eval_history": evaluator.history,
    }
    if resumed_at is not None:
        record["resumed_from_step"] = resumed_at
    return write_record(run_dir, record,
                        f"{name}: {model.num_timesteps} steps, learn {learn_wall:.0f} s, total "
                        f"{total_wall_s:.0f} s wall; final validation success "
                        f"{final['success_rate']:.0%}, median start {start_text(final)}; best "
                        f"{best['success_rate']:.0%} at step {best['step']} -> {run_dir}",
                        manifest)


def check_resumed_config(run_dir: Path, cfg: dict[str, Any]) -> None:
    """--resume continues a run only with the config it was trained with."""
    try:
        kept = read_yaml(run_dir / "config.yaml", "run config")
    except CorruptFile as err:
        raise ConfigError(f"{err}; pass --overwrite to start the run again") from None
    if not isinstance(kept, dict) or ({k: v for k, v in kept.items()
                                       if k not in IGNORED_ON_RESUME}
                                      != {k: v for k, v in cfg.items()
                                          if k not in IGNORED_ON_RESUME}):
        raise ConfigError(f"{run_dir} was trained with another config; --resume needs the same "
                          "--config and overrides (or pass --overwrite)")


def interrupted_run(cfg, run_dir, name, model, evaluator, checkpoints, manifest, total_wall,
                    cpu_launch, signum, save_policy) -> dict[str, Any]:
    """After a signal: a checkpoint at this step, interrupted_model.zip and a record marked
    interrupted; then RunInterrupted."""
    checkpoint = checkpoints.save()
    save_policy("interrupted_model")
    learn_wall, learn_cpu = checkpoints.learn_time()
    best = {k: v for k, v in evaluator.best.items() if k != "key"}
    record = {
        "run_name": name, "algo": "PPO", "seed": cfg["seed"], "config": cfg,
        "status": "interrupted", "signal": signal_name(signum),
        **code_provenance(),
        "timesteps": int(model.num_timesteps), "checkpoint": str(checkpoint.relative_to(run_dir)),
        "wall_s": {"learn": round(learn_wall, 1), "total_process": round(total_wall(), 1)},
        "cpu_s": {"learn": round(learn_cpu, 1),
                  "total_process": round(time.process_time() - cpu_launch, 1)},
        "best_validation": best or None,
        "final_validation": None,
        "eval_history": evaluator.history,
    }
    write_record(run_dir, record, None, manifest)
    raise RunInterrupted(signum, int(model.num_timesteps), run_dir)


def signal_name(signum: int) -> str:
    import signal
    return signal.Signals(signum).name


def code_provenance() -> dict[str, Any]:
    """What a run record says about the code and packages it ran on."""
    return {"versions": package_versions(), "plant_commit": git_commit("configs/plant/paper.yaml"),
            "code_commit": git_commit("lg_env", "agents", "configs", "freepistonstart",
                                      "train.py")}


def start_text(validation: dict[str, Any]) -> str:
    t = validation["median_start_s"]
    return "-" if t is None else f"{t * 1e3:.0f} ms"


def write_record(run_dir: Path, record: dict[str, Any], summary: str | None,
                 manifest: run_folder.Manifest) -> dict[str, Any]:
    """record.json into run_dir (atomically), and the run's one-line summary on stdout."""
    record.setdefault("status", "finished")
    manifest.write_json(run_dir / "record.json", record)
    if summary:
        print(summary, flush=True)
    return record


def dagger_run(cfg: dict[str, Any], run_dir: Path, name: str, t_launch: float,
               cpu_launch: float = 0.0, manifest: run_folder.Manifest | None = None
               ) -> dict[str, Any]:
    """algo: dagger: agents/imitation.py's DAgger from the config's expert; the best round's
    student is final_model.zip (and best_model.zip, the same weights), validated like PPO's."""
    from freepistonstart.agents.imitation import train_from_config
    t_learn, cpu_learn = time.perf_counter(), time.process_time()
    try:
        model, history = train_from_config(cfg, log=lambda line: print(line, flush=True))
    except SETUP_ERRORS as err:
        raise ConfigError(str(err)) from err
    learn_wall, learn_cpu = time.perf_counter() - t_learn, time.process_time() - cpu_learn
    manifest = manifest or run_folder.Manifest(run_dir)
    manifest.write_yaml(run_dir / "config.yaml", cfg)
    for stem in ("final_model", "best_model"):
        path = run_dir / f"{stem}.zip"
        manifest.add(path)
        manifest.add(vecnormalize_path(path))
        save_policy_file(model, path)
    ev = cfg["eval"]
    best = next(r for r in history if r.get("kept"))
    total_wall = time.perf_counter() - t_launch
    record = {
        "run_name": name, "algo": "DAgger", "seed": cfg["seed"], "config": cfg,
        **code_provenance(),
        "samples": history[-1]["samples"], "timesteps": history[-1]["samples"],
        # a sweep's learning curves (freepistonstart/sweep.py) read this; for DAgger "step" is the round
        "eval_history": [{"step": r["round"] + 1, "success_rate": r["success_rate"],
                          "median_start_s": r["median_start_s"], "mean_task_return": None}
                         for r in history],
        "wall_s": {"learn": round(learn_wall, 1), "total_process": round(total_wall, 1)},
        "cpu_s": {"learn": round(learn_cpu, 1),
                  "total_process": round(time.process_time() - cpu_launch, 1)},
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "load_avg_end": list(os.getloadavg())},
        "validation": {"seeds": [ev["seed_start"], ev["seed_start"] + ev["n_episodes"] - 1],
                       "deterministic": True, "env_id": ev["env_id"],
                       "env_kwargs": ev["env_kwargs"]},
        "best_validation": best, "final_validation": best, "rounds": history,
    }
    return write_record(run_dir, record,
                        f"{name}: DAgger, {len(history)} rounds, {record['samples']} samples, "
                        f"learn {learn_wall:.0f} s; kept round {best['round']}: validation "
                        f"success {best['success_rate']:.0%}, median start {start_text(best)} "
                        f"-> {run_dir}", manifest)


def sweep_run(cfg: dict[str, Any], run_dir: str, name: str, resume: bool = False
              ) -> dict[str, Any]:
    """One run of a sweep, in a Ray worker (freepistonstart.sweep): the same as ``train.py`` alone with
    this seed, its totals counted from the task's start; ``resume``: an unfinished run in
    run_dir continues from its last checkpoint."""
    return train_run(cfg, Path(run_dir), name, time.perf_counter(), time.process_time(),
                     resume=resume)
