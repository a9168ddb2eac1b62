"""What training a learned starter is made of, importable from the package: the training
config (schema, loading, checks), the training and validation environments, the PPO model, and
validation on fixed held-out reset seeds with its callback.

``train.py`` is the script around these (arguments, the run folder, records, sweeps); the
benchmark (freepistonstart.bench), the sweeps (freepistonstart.sweep) and the search
(freepistonstart.tune) build their runs from this module too, so each measures exactly what training runs.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack, VecNormalize

from freepistonstart.agents.stroke_features import FEATURES
from lg_env import scenarios
from lg_env.config import read_yaml
from lg_env.envs.sb3_vec import make_sb3_vec_env

# --- config schema: key -> type (a dict is a nested section) -------------------------------------
# PPO arguments passed through to stable_baselines3.PPO; anything else there is an error.
PPO_KEYS: dict[str, type | tuple[type, ...]] = {
    "learning_rate": float, "n_steps": int, "batch_size": int, "n_epochs": int, "gamma": float,
    "gae_lambda": float, "clip_range": float, "ent_coef": float, "vf_coef": float,
    "max_grad_norm": float, "target_kl": (float, type(None)), "use_sde": bool,
    "sde_sample_freq": int, "normalize_advantage": bool, "policy_kwargs": dict,
}
# DAgger (algo: dagger, agents/imitation.py): a student MlpPolicy distilled from a starter.
DAGGER_KEYS: dict[str, type | tuple[type, ...]] = {
    "expert": str, "expert_view": str, "rounds": int, "episodes_per_round": int, "beta0": float,
    "epochs": int, "batch_size": int, "learning_rate": float, "lr_decay": float,
    "student_features": str,     # extra student inputs from the expert (agents/stroke_features.py)
}
ALGOS = ("ppo", "dagger")
SCHEMA: dict[str, Any] = {
    "algo": str,                 # "ppo" (default) or "dagger" (imitation of a starter)
    "dagger": DAGGER_KEYS,
    "env_id": str,
    "env_kwargs": dict,          # passed to gym.make; the env validates names and ranges
    "n_envs": int,
    "vec_env": str,              # "batched" (lg_env's compiled VecEnv) or "dummy" (SB3 DummyVecEnv)
    "lr_schedule": str,          # "constant" or "linear" (decays ppo.learning_rate to 0)
    "total_steps": int,
    "seed": int,
    "torch_threads": int,        # 1 is fastest for a 64x64 MLP on a shared 2-core machine
    "normalize": (bool, dict),   # false, true, or VecNormalize kwargs (norm_obs, norm_reward, ...)
    "frame_stack": int,          # the policy sees the last k observations (SB3 VecFrameStack)
    "progress_bar": bool,
    "checkpoint_every_steps": int,
    "ppo": PPO_KEYS,
    "eval": {
        "env_id": str, "env_kwargs": dict, "every_steps": int, "seed_start": int,
        "n_episodes": int, "deterministic": bool,
    },
}


class ConfigError(ValueError):
    """A bad training config: reported as one line, exit code 2."""


def check_section(raw: dict, schema: dict, where: str) -> None:
    for key, value in raw.items():
        name = f"{where}{key}"
        if key not in schema:
            raise ConfigError(f"unknown key '{name}'; valid keys: {', '.join(schema)}")
        want = schema[key]
        if isinstance(want, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"'{name}' must be a mapping, got {value!r}")
            check_section(value, want, name + ".")
            continue
        types = want if isinstance(want, tuple) else (want,)
        ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
        if float in types and isinstance(value, int) and not isinstance(value, bool):
            ok = True  # an int where a float is expected is fine (gamma: 1)
        if not ok:
            hint = ""
            if float in types and isinstance(value, str) and _is_number(value):
                hint = " (YAML 1.1 reads 3e-4 as text: write 3.0e-4)"
            names = "/".join("null" if t is type(None) else t.__name__ for t in types)
            raise ConfigError(f"'{name}' must be {names}, got {value!r}{hint}")


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def load_config(path: Path, overrides: dict[str, Any]) -> dict[str, Any]:
    """Read and validate a training config; command-line overrides win."""
    try:
        raw = read_yaml(path, "config")
    except ValueError as err:
        raise ConfigError(str(err)) from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path} must hold a mapping of config keys")
    check_section(raw, SCHEMA, "")
    algo = raw.get("algo", "ppo")
    if algo not in ALGOS:
        raise ConfigError(f"'algo' must be one of {', '.join(ALGOS)}, got {algo!r}")
    required = (("env_id", "total_steps", "n_envs", "seed", "ppo", "eval") if algo == "ppo"
                else ("env_id", "seed", "dagger", "eval"))
    missing = [k for k in required if k not in raw]
    if missing:
        raise ConfigError(f"{path}: missing required key(s) {', '.join(missing)}")
    if algo == "dagger":
        for key in ("total_steps", "n_envs"):
            if overrides.get(key) is not None:
                raise ConfigError(f"--{key.replace('_', '-')} does not apply to algo: dagger "
                                  "(it counts dagger.rounds of dagger.episodes_per_round)")
        for key in ("rounds", "episodes_per_round", "epochs", "batch_size"):
            if raw["dagger"].get(key, 1) < 1:
                raise ConfigError(f"'dagger.{key}' must be >= 1, got {raw['dagger'][key]}")
        for key, lo, hi in (("beta0", 0.0, 1.0), ("lr_decay", 0.0, 1.0)):
            if not lo <= raw["dagger"].get(key, hi) <= hi:
                raise ConfigError(f"'dagger.{key}' must be in [{lo}, {hi}], "
                                  f"got {raw['dagger'][key]}")
        if not raw["dagger"].get("learning_rate", 1e-3) > 0.0:
            raise ConfigError("'dagger.learning_rate' must be > 0, got "
                              f"{raw['dagger']['learning_rate']}")
        view = raw["dagger"].get("expert_view", "same")
        if view not in ("same", "full_state"):
            raise ConfigError(f"'dagger.expert_view' must be same or full_state, got {view!r}")
        features = raw["dagger"].get("student_features")
        if features is not None and features not in FEATURES:
            raise ConfigError(f"'dagger.student_features' must be one of "
                              f"{', '.join(FEATURES)}, got {features!r}")
        if features is not None and view != "same":
            raise ConfigError("'dagger.student_features' needs 'dagger.expert_view: same' (the "
                              "expert is the student's observer in training)")
    cfg = {"algo": "ppo", "env_kwargs": {}, "vec_env": "batched", "lr_schedule": "constant",
           "torch_threads": 1, "normalize": False, "frame_stack": 1, "progress_bar": True,
           "checkpoint_every_steps": 100_000, "ppo": {},
           **({"total_steps": 1, "n_envs": 1} if algo == "dagger" else {}), **raw}
    cfg["eval"] = {"env_id": cfg["env_id"], "env_kwargs": {}, "every_steps": 50_000,
                   "seed_start": 10_000, "n_episodes": 100, "deterministic": True, **raw["eval"]}
    cfg.update({k: v for k, v in overrides.items() if v is not None})
    for key in ("n_envs", "total_steps", "torch_threads", "frame_stack"):
        if cfg[key] < 1:
            raise ConfigError(f"'{key}' must be >= 1, got {cfg[key]}")
    for key in ("every_steps", "n_episodes"):
        if cfg["eval"][key] < 1:
            raise ConfigError(f"'eval.{key}' must be >= 1, got {cfg['eval'][key]}")
    for key, choices in (("vec_env", ("batched", "dummy")), ("lr_schedule", ("constant", "linear"))):
        if cfg[key] not in choices:
            raise ConfigError(f"'{key}' must be one of {', '.join(choices)}, got {cfg[key]!r}")
    if cfg["seed"] < 0 or cfg["eval"]["seed_start"] < 0:
        raise ConfigError("'seed' and 'eval.seed_start' must be >= 0")
    check_not_held_out(cfg)
    return cfg


def check_not_held_out(cfg: dict[str, Any]) -> None:
    """Held-out scenarios (lg_env/scenarios.py: the generalisation test) are never trained or
    validated on: their id, or their randomisation passed as a kwarg, is a config error."""
    held = {s.env_id: s.name for s in scenarios.SCENARIOS.values() if s.held_out}
    ranges = [s.randomization for s in scenarios.SCENARIOS.values() if s.held_out]
    for where, section in (("", cfg), ("eval.", cfg["eval"])):
        randomize = section["env_kwargs"].get("randomize")
        if section["env_id"] in held or (randomize and {k: tuple(v) for k, v in
                                                        dict(randomize).items()} in ranges):
            name = held.get(section["env_id"], "generalization")
            raise ConfigError(f"'{where}env_id'/'{where}env_kwargs' select the held-out scenario "
                              f"{name!r} (lg_env/scenarios.py): it is never used for training, "
                              "validation or tuning")



# --- evaluation on fixed held-out seeds ---------------------------------------------------------
def make_eval_env(env_id: str, env_kwargs: dict, n: int):
    """The batched environment (``n`` sub-envs in one compiled call) used for evaluation."""
    from gymnasium.vector import AutoresetMode
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.NEXT_STEP, **env_kwargs)


def evaluate(model, venv, seeds: list[int], deterministic: bool = True,
             obs_normalizer=None, frame_stack: int = 1) -> dict[str, Any]:
    """One episode per reset seed, ``venv.num_envs`` episodes at a time; the result of each is
    taken at its first end. Returns success rate, median time to start, the mean task return
    (``info["reward_task"]``) and the mean shaped return (the reward trained on), the failures
    by kind and the episodes. train.py's validation and freepistonstart.bench's success rate
    both run it.

    With frame_stack = k the policy gets the last k (normalised) observations, oldest first,
    zeros before the first, as SB3's VecFrameStack gives them in training. A batch is cut off
    at its time limit plus 10 % in steps, so that an episode that never ends (an integrator
    fault) counts as a "stalled" failure instead of hanging the run."""
    episodes: list[dict[str, Any]] = []
    n = venv.num_envs
    cap = int(1.1 * venv.get_attr("time_limit_s")[0] / venv.get_attr("control_period_s")[0])
    shaped_total, stalled = 0.0, 0
    for first in range(0, len(seeds), n):
        batch = seeds[first:first + n]
        obs, _ = venv.reset(seed=batch + [None] * (n - len(batch)))  # padding rows are ignored
        done = np.zeros(n, dtype=bool)
        done[len(batch):] = True
        returns, shaped = np.zeros(n), np.zeros(n)
        stack = None
        for _ in range(cap):
            if done.all():
                break
            o = obs if obs_normalizer is None else obs_normalizer(obs)
            if frame_stack > 1:     # episodes are taken at their first end: no resets inside
                stack = (np.concatenate([np.zeros_like(o)] * (frame_stack - 1) + [o], axis=1)
                         if stack is None else np.concatenate([stack[:, o.shape[1]:], o], axis=1))
                o = stack
            actions, _ = model.predict(o, deterministic=deterministic)
            obs, reward, terminated, truncated, info = venv.step(actions)
            returns += np.where(done, 0.0, info["reward_task"])
            shaped += np.where(done, 0.0, reward)
            for j in np.flatnonzero((terminated | truncated) & ~done):
                done[j] = True
                episodes.append({"seed": batch[j], "success": bool(info["is_success"][j]),
                                 "failure": info["failure"][j],
                                 "time_s": round(float(info["sim_time_s"][j]), 6),
                                 "return": round(float(returns[j]), 6)})
        for j in np.flatnonzero(~done):     # cut off at the cap
            stalled += 1
            episodes.append({"seed": batch[j], "success": False, "failure": "stalled",
                             "time_s": None, "return": round(float(returns[j]), 6)})
        shaped_total += float(shaped[:len(batch)].sum())
    times = [e["time_s"] for e in episodes if e["success"]]
    failures: dict[str, int] = {}
    for e in episodes:
        if not e["success"]:
            key = e["failure"] or "timeout"
            failures[key] = failures.get(key, 0) + 1
    return {"n_episodes": len(episodes),
            "success_rate": float(np.mean([e["success"] for e in episodes])),
            "median_start_s": float(np.median(times)) if times else None,
            "mean_task_return": float(np.mean([e["return"] for e in episodes])),
            "mean_shaped_return": shaped_total / len(episodes),
            "stalled_episodes": stalled,
            "failures": failures, "seeds": [seeds[0], seeds[-1]],
            "episodes": sorted(episodes, key=lambda e: e["seed"])}


def make_training_env(cfg: dict[str, Any]) -> VecEnv:
    """n_envs training environments; sub-env i is seeded with seed + i at the first reset (SB3's
    convention). The validation seeds (eval.seed_start ...) are far from these."""
    if cfg["vec_env"] == "batched":
        env = make_sb3_vec_env(cfg["env_id"], cfg["n_envs"], seed=cfg["seed"], **cfg["env_kwargs"])
    else:
        env = make_vec_env(cfg["env_id"], n_envs=cfg["n_envs"], seed=cfg["seed"],
                           env_kwargs=cfg["env_kwargs"])
    if cfg["normalize"]:
        vn_kwargs = cfg["normalize"] if isinstance(cfg["normalize"], dict) else {}
        env = VecNormalize(env, gamma=cfg["ppo"].get("gamma", 0.99), **vn_kwargs)
    if cfg["frame_stack"] > 1:   # after VecNormalize: the statistics stay per observation
        env = VecFrameStack(env, n_stack=cfg["frame_stack"])
    return env


def make_model(cfg: dict[str, Any], env: VecEnv, tb_dir: Path | None) -> PPO:
    ppo_kwargs = copy.deepcopy(cfg["ppo"])
    if cfg["lr_schedule"] == "linear":
        lr0 = float(ppo_kwargs.get("learning_rate", 3e-4))
        ppo_kwargs["learning_rate"] = lambda progress_remaining: progress_remaining * lr0
    model = PPO("MlpPolicy", env, seed=cfg["seed"], verbose=0, device="cpu",
                tensorboard_log=None if tb_dir is None else str(tb_dir), **ppo_kwargs)
    model.frame_stack = cfg["frame_stack"]   # saved in the zip: agents/ppo.py stacks as trained
    model.vecnormalize = bool(cfg["normalize"])   # saved too: the loader then needs the stats
    return model


class SuccessEval(BaseCallback):
    """Every ``every_steps`` env steps: evaluate the policy on the validation seeds, log success
    rate and median time to start to TensorBoard, and save the best policy so far."""

    def __init__(self, venv, seeds: list[int], every_steps: int, deterministic: bool,
                 save_best, frame_stack: int = 1, t_launch: float | None = None) -> None:
        super().__init__()
        self.t_launch = time.perf_counter() if t_launch is None else t_launch
        self.venv, self.seeds, self.every_steps = venv, seeds, every_steps
        self.frame_stack = frame_stack
        self.deterministic, self.save_best = deterministic, save_best
        self.next_eval = every_steps
        self.history: list[dict[str, Any]] = []
        self.last: dict[str, Any] = {}
        self.best: dict[str, Any] = {}

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_eval:
            self.next_eval += self.every_steps
            self.run()
        return True

    def run(self) -> dict[str, Any]:
        vn = self.model.get_vec_normalize_env()
        res = evaluate(self.model, self.venv, self.seeds, self.deterministic,
                       None if vn is None else vn.normalize_obs, self.frame_stack)
        self.logger.record("eval/success_rate", res["success_rate"])
        self.logger.record("eval/median_start_s", res["median_start_s"] or float("nan"))
        self.logger.record("eval/mean_task_return", res["mean_task_return"])
        self.logger.dump(self.num_timesteps)
        # Best = highest success rate, then the fastest median start.
        key = (res["success_rate"], -(res["median_start_s"] or 1e9))
        if not self.best or key > self.best["key"]:
            self.best = {"key": key, "step": self.num_timesteps,
                         "success_rate": res["success_rate"],
                         "median_start_s": res["median_start_s"]}
            self.save_best()
        self.last = res
        wall = round(time.perf_counter() - self.t_launch, 1)
        self.history.append({"step": self.num_timesteps, "wall_s": wall,
                             **{k: v for k, v in res.items() if k != "episodes"}})
        start = "-" if res["median_start_s"] is None else f"{res['median_start_s'] * 1e3:.0f} ms"
        print(f"step {self.num_timesteps}: validation success {res['success_rate']:.0%}, median "
              f"start {start}, failures {res['failures']} (wall {wall} s)", flush=True)
        return res
