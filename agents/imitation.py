"""DAgger: a neural starter distilled from a hand-designed one (Ross, Gordon & Bagnell, 2011).

The student is a stable-baselines3 PPO ``MlpPolicy`` (so that it is saved, loaded, evaluated and
fine-tuned like every learned starter here, agents/ppo.py); the expert is any starter with the
common interface, by default energy shaping built from the nominal plant data. Round r:

1. Roll out episodes in which each step's action is the expert's with probability
   beta_r = beta0^r (round 0: the expert alone), else the student's (deterministic mean);
   at every visited observation record the expert's action. The expert is called at every step
   either way, so its internal state (identified mass and friction, aim point) follows the
   episode as if it were acting; what it would do there is the label.
2. Aggregate all rounds' (observation stack, expert action) pairs; fit the student's mean action
   to them by mean squared error (Adam), from the previous round's weights.
3. Validate the deterministic student on held-out reset seeds; the best round is kept.

Teacher-student (privileged) variant: ``teacher_observation(env)`` gives the expert another view
of the same step than the student gets, e.g. the full ideal state while the student sees the
rig's delayed, quantised sensors (:func:`full_state_observation`); only training uses it.

Stroke-prediction inputs (``student_features``, agents/stroke_features.py): the student also
gets, after its stack, what the expert's fitted stroke model predicts for the present stroke.
In training the expert is that observer (it is called at every step anyway); in validation and
in use the student carries its own (agents/ppo.py's ``for_plant``).

DAgger's point over plain behaviour cloning: from round 1 on, the data come from the states the
*student* visits, so it learns to recover from its own errors. The student sees the last
``frame_stack`` observations (oldest first, zeros before the first), as agents/ppo.py feeds it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch

from freepistonstart.agents.base import Starter
from freepistonstart.agents.episode import play_episode
from freepistonstart.agents.frame_stack import FrameStack
from freepistonstart.agents.stroke_features import FEATURES, StrokeFeatures, feature_count

FeatureFunction = Callable[[Any, np.ndarray], np.ndarray]   # (observer after act(obs), obs)


@dataclass
class DaggerSettings:
    rounds: int = 8
    episodes_per_round: int = 48
    beta0: float = 0.5             # expert share in round r: beta0 ** r
    epochs: int = 30               # passes over the aggregated data per round
    batch_size: int = 256
    learning_rate: float = 1e-3
    lr_decay: float = 1.0          # learning rate of round r: learning_rate * lr_decay ** r
    validation_episodes: int = 50
    validation_seed_start: int = 10_000
    train_seed_start: int = 2_000_000   # far from evaluate.py's and validation's seeds


def student_mean(policy, obs: torch.Tensor) -> torch.Tensor:
    """The Gaussian policy's mean action (what the deterministic starter applies, unclipped)."""
    features = policy.extract_features(obs, policy.pi_features_extractor)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


def _student_action(policy, x: np.ndarray) -> float:
    with torch.no_grad():
        a = student_mean(policy, torch.as_tensor(x[None, :]))
    return float(np.clip(a.numpy().ravel()[0], -1.0, 1.0))


def full_state_observation(env: gym.Env) -> np.ndarray:
    """The ideal full observation [x, v, i, p1, p2, last turning point] of the env's present
    state, whatever the env shows the agent (privileged: for a teacher in training only)."""
    from lg_env.envs import task
    u = env.unwrapped
    settings = u.T.copy()
    settings[task.T_OBS_MODE] = task.OBS_FULL
    out = np.zeros(task.OBS_SIZES[task.OBS_FULL], dtype=np.float32)
    task.observe(u.S, u.P, settings, out)
    return out


def run_round(env: gym.Env, expert: Starter, policy, seeds: list[int], beta: float,
              frame_stack: int, rng: np.random.Generator,
              teacher_observation: Callable[[gym.Env], np.ndarray] | None = None,
              features: FeatureFunction | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Episodes of the beta-mixture; returns (student inputs, expert actions). The inputs
    are the stacked observations, and then ``features(expert, obs)`` if given."""
    size = env.observation_space.shape[0]
    stack = FrameStack(size, frame_stack)
    xs, ys = [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        expert.reset()
        stack.reset()
        while True:
            stacked = stack.push(np.asarray(obs, np.float32)).copy()
            seen = obs if teacher_observation is None else teacher_observation(env)
            label = float(np.asarray(expert.act(seen, info)).ravel()[0])
            if features is not None:
                stacked = np.concatenate([stacked, features(expert, obs)])
            xs.append(stacked)
            ys.append(label)
            a = label if rng.random() < beta else _student_action(policy, stacked)
            obs, _, terminated, truncated, info = env.step(np.array([a], np.float32))
            if terminated or truncated:
                break
    return np.array(xs, np.float32), np.array(ys, np.float32)


def fit(policy, x: np.ndarray, y: np.ndarray, settings: DaggerSettings,
        rng: np.random.Generator, optimizer: torch.optim.Optimizer) -> float:
    """Epochs of minibatch MSE between the student's mean and the expert's action."""
    xt, yt = torch.as_tensor(x), torch.as_tensor(y)[:, None]
    n = len(x)
    loss_value = math.nan
    for _ in range(settings.epochs):
        order = torch.as_tensor(rng.permutation(n))
        for start in range(0, n, settings.batch_size):
            idx = order[start:start + settings.batch_size]
            loss = torch.nn.functional.mse_loss(student_mean(policy, xt[idx]), yt[idx])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            loss_value = float(loss.detach())
    return loss_value


class StudentStarter:
    """The deterministic student as a starter (agents/base.py), its frame stack its memory."""

    name = "dagger_student"

    def __init__(self, policy, size: int, frame_stack: int,
                 feature_source: StrokeFeatures | None = None) -> None:
        self.policy, self.stack = policy, FrameStack(size, frame_stack)
        self.feature_source = feature_source

    def reset(self) -> None:
        self.stack.reset()
        if self.feature_source is not None:
            self.feature_source.reset()

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        x = self.stack.push(np.asarray(obs, np.float32))
        if self.feature_source is not None:
            x = np.concatenate([x, self.feature_source(obs, info)])
        return np.array([_student_action(self.policy, x)], np.float32)


def validate(env: gym.Env, policy, seeds: list[int], frame_stack: int,
             feature_source: StrokeFeatures | None = None) -> dict[str, float]:
    """Success rate and median time to start of the deterministic student."""
    student = StudentStarter(policy, env.observation_space.shape[0], frame_stack, feature_source)
    ends = [play_episode(env, student, seed) for seed in seeds]
    times = [info["sim_time_s"] for info in ends if info["is_success"]]
    return {"success_rate": len(times) / len(seeds),
            "median_start_s": float(np.median(times)) if times else None}


def dagger(model, train_env: gym.Env, validation_env: gym.Env, expert: Starter,
           settings: DaggerSettings, frame_stack: int, seed: int,
           log: Callable[[str], None] = print,
           teacher_observation: Callable[[gym.Env], np.ndarray] | None = None,
           student_features: str | None = None) -> list[dict[str, Any]]:
    """Train ``model.policy`` (an SB3 PPO model) by DAgger; leaves the best round's weights in
    it and returns the per-round history (that round's row marked ``kept``). With
    ``student_features`` (agents/stroke_features.py) the student takes stroke-prediction inputs:
    in training from the expert (an energy-shaping starter) itself, in validation from an
    observer of its own, built for the validation plant."""
    features, observer = None, None
    if student_features is not None:
        features = FEATURES[student_features].function
        uv = validation_env.unwrapped
        observer = StrokeFeatures.for_plant(student_features, uv.base_config, uv.commutation,
                                            uv.control_period_s, uv.tdc_window_mm)
    rng = np.random.default_rng(seed)
    policy = model.policy
    policy.set_training_mode(True)
    optimizer = torch.optim.Adam(policy.parameters(), lr=settings.learning_rate)
    val_seeds = list(range(settings.validation_seed_start,
                           settings.validation_seed_start + settings.validation_episodes))
    xs, ys, history = [], [], []
    best_key, best_state, kept = None, None, 0
    for r in range(settings.rounds):
        t0 = time.perf_counter()
        first = settings.train_seed_start + 100_000 * seed + r * settings.episodes_per_round
        seeds = list(range(first, first + settings.episodes_per_round))
        beta = settings.beta0 ** r
        for group in optimizer.param_groups:
            group["lr"] = settings.learning_rate * settings.lr_decay ** r
        x, y = run_round(train_env, expert, policy, seeds, beta, frame_stack, rng,
                         teacher_observation, features)
        xs.append(x)
        ys.append(y)
        loss = fit(policy, np.concatenate(xs), np.concatenate(ys), settings, rng, optimizer)
        val = validate(validation_env, policy, val_seeds, frame_stack, observer)
        row = {"round": r, "beta": beta, "samples": int(sum(len(a) for a in xs)),
               "loss": loss, **val, "wall_s": round(time.perf_counter() - t0, 1)}
        history.append(row)
        log(f"dagger round {r}: beta {beta:.3f}, {row['samples']} samples, loss {loss:.4f}, "
            f"validation {val['success_rate']:.0%} ({row['wall_s']} s)")
        # Best: highest validation success, then the faster median start.
        key = (val["success_rate"], -(val["median_start_s"] or math.inf))
        if best_key is None or key > best_key:
            best_key = key
            best_state = {k: v.detach().clone() for k, v in policy.state_dict().items()}
            kept = r
    policy.load_state_dict(best_state)
    history[kept]["kept"] = True        # the round whose weights the model now holds
    return history


# --- from a train.py config ------------------------------------------------------------------
EXPERT_VIEWS = ("same", "full_state")    # what the expert sees: the student's observation, or
                                         # the ideal full state (a privileged teacher)


def train_from_config(cfg: dict[str, Any], log: Callable[[str], None] = print):
    """Build the student, the expert and the environments of a train.py ``algo: dagger`` config,
    run DAgger, and return (model, history). The model's ``frame_stack`` (and
    ``student_features``, if any) are set for saving: agents/policy_file.py reads them."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecFrameStack

    from freepistonstart.agents.catalogue import DriveSettings, make_starter
    from lg_env.envs.sb3_vec import make_sb3_vec_env

    seed, k = cfg["seed"], cfg["frame_stack"]
    d = cfg.get("dagger", {})
    own = ("expert", "expert_view", "student_features")     # not DaggerSettings' fields
    settings = DaggerSettings(**{key: d[key] for key in d if key not in own},
                              validation_episodes=cfg["eval"]["n_episodes"],
                              validation_seed_start=cfg["eval"]["seed_start"])
    view = d.get("expert_view", "same")
    if view not in EXPERT_VIEWS:
        raise ValueError(f"dagger.expert_view must be one of {EXPERT_VIEWS}, got {view!r}")
    student_features = d.get("student_features")
    n_features = feature_count(student_features)
    if student_features is not None and view != "same":
        raise ValueError("dagger.student_features needs dagger.expert_view: same (the expert "
                         "is the student's observer in training)")
    torch.manual_seed(seed)
    # The student: an SB3 PPO MlpPolicy on the training env's (stacked) observation space.
    venv = make_sb3_vec_env(cfg["env_id"], n_envs=1, seed=seed, **cfg["env_kwargs"])
    if k > 1:
        venv = VecFrameStack(venv, n_stack=k)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu",
                policy_kwargs=cfg["ppo"].get("policy_kwargs", {}), _init_setup_model=False)
    if n_features:      # the stack and then the features: the policy is built on the wider space
        box = venv.observation_space
        model.observation_space = gym.spaces.Box(
            np.concatenate([box.low, np.full(n_features, -np.inf, np.float32)]),
            np.concatenate([box.high, np.full(n_features, np.inf, np.float32)]), dtype=np.float32)
        model.student_features = student_features
    model._setup_model()     # what PPO(...) does by default, on the space above
    model.frame_stack = k
    train_env = gym.make(cfg["env_id"], **cfg["env_kwargs"])
    validation_env = gym.make(cfg["eval"]["env_id"], **cfg["eval"]["env_kwargs"])
    u = train_env.unwrapped
    sensing = getattr(u, "sensing", {"observation": u.observation})
    drive = DriveSettings(u.commutation, u.control_period_s,
                          observation="full" if view == "full_state" else sensing["observation"],
                          delay_periods=(0 if view == "full_state"
                                         else sensing.get("measurement_delay_periods", 0)))
    # The expert is built from the nominal plant data, as evaluate.py builds it.
    expert = make_starter(d.get("expert", "energy_shaping"), u.base_config, drive)
    if student_features is not None and not hasattr(expert, "predicted_turning_points"):
        raise ValueError(f"dagger.student_features {student_features!r} reads an energy-"
                         f"shaping expert's stroke model; dagger.expert is {d.get('expert')!r}")
    history = dagger(model, train_env, validation_env, expert, settings, k, seed, log,
                     full_state_observation if view == "full_state" else None, student_features)
    return model, history
