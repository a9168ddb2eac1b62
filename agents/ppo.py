"""A learned starter: a stable-baselines3 PPO policy behind the common starter interface.

    starter = PPOStarter("agents/policies/ppo_default.zip")

loads the policy zip written by ``train.py`` and, if a file ``<stem>_vecnormalize.pkl`` lies
next to it, the VecNormalize statistics it was trained with (observations are normalised with
them, frozen). It acts deterministically (the mean of the Gaussian policy, clipped to [-1, 1]). For speed
(stable-baselines3's ``predict`` costs ~0.6 ms per call, more than the plant) the actor MLP is
copied into numpy when it is a plain Linear / Tanh / ReLU stack; the copy is checked against
``predict`` on random observations at load, and ``predict`` is used if they differ.
A policy trained on the discrete action space (-I_max, 0, +I_max) is mapped onto the same
fractions of the continuous one. A policy trained with ``frame_stack: k`` (train.py writes k into
the zip) gets the last k observations, oldest first and zeros before the first, as in training.
A missing, corrupt or mismatched file raises :class:`PolicyLoadError` saying which file and what
to do.

Uses: the observation only (whatever the policy was trained on). Never the info dict.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_POLICY = Path(__file__).resolve().parent / "policies" / "ppo_default.zip"


class PolicyLoadError(ValueError):
    """A policy file that cannot be used (missing, corrupt, or for another task)."""


def vecnormalize_path(policy_path: Path) -> Path:
    """Where train.py puts the VecNormalize statistics of a policy: ``<stem>_vecnormalize.pkl``."""
    return policy_path.with_name(policy_path.stem + "_vecnormalize.pkl")


class PPOStarter:
    """A trained PPO policy acting deterministically."""

    def __init__(self, path: str | Path = DEFAULT_POLICY, name: str | None = None,
                 observation_size: int = 6) -> None:
        self.path = Path(path)
        self.name = name or f"ppo:{self.path.stem}"
        if not self.path.is_file():
            raise PolicyLoadError(f"PPO policy file not found: {self.path} (train one with "
                                  "`python train.py` and pass its .zip)")
        try:
            from stable_baselines3 import PPO
        except ImportError:
            raise PolicyLoadError("loading a PPO policy needs stable-baselines3: "
                                  "pip install -e .[train]") from None
        try:
            self.model = PPO.load(self.path, device="cpu")
        except Exception as err:  # sb3 raises many kinds (zipfile, pickle, KeyError, ...)
            raise PolicyLoadError(f"cannot load PPO policy {self.path}: not a stable-baselines3 "
                                  f"PPO zip ({type(err).__name__}: {err})") from None
        obs_space, act_space = self.model.observation_space, self.model.action_space
        self.frame_stack = int(getattr(self.model, "frame_stack", 1))
        self.observation_size = observation_size
        if obs_space.shape != (observation_size * self.frame_stack,):
            stacked = f" x {self.frame_stack} stacked frames" if self.frame_stack > 1 else ""
            raise PolicyLoadError(
                f"PPO policy {self.path} expects observations of shape {obs_space.shape}, the "
                f"environment gives ({observation_size},){stacked}: was it trained on another "
                "observation?")
        self.discrete = hasattr(act_space, "n")
        if self.discrete and act_space.n != 3:
            raise PolicyLoadError(f"PPO policy {self.path} has {act_space.n} discrete actions; "
                                  "FreePistonStart's discrete space has 3")
        if not self.discrete and act_space.shape != (1,):
            raise PolicyLoadError(f"PPO policy {self.path} has actions of shape "
                                  f"{act_space.shape}; FreePistonStart's are (1,)")
        self.normalizer = self._load_normalizer(vecnormalize_path(self.path))
        self.layers = _numpy_actor(self.model)
        if self.layers is not None and not self._numpy_matches_predict():
            self.layers = None
        self.reset()

    @staticmethod
    def _load_normalizer(path: Path):
        if not path.is_file():
            return None
        try:
            with path.open("rb") as f:
                vn = pickle.load(f)
        except Exception as err:
            raise PolicyLoadError(f"cannot read VecNormalize statistics {path} "
                                  f"({type(err).__name__}: {err}); delete it if the policy was "
                                  "trained without normalisation") from None
        if not hasattr(vn, "normalize_obs"):
            raise PolicyLoadError(f"{path} does not hold stable-baselines3 VecNormalize statistics")
        vn.training = False          # frozen statistics at evaluation
        return vn

    def _numpy_matches_predict(self, n: int = 64) -> bool:
        rng = np.random.default_rng(0)
        for o in rng.uniform(-1.5, 1.5, (n, self.model.observation_space.shape[0])):
            o = o.astype(np.float32)
            mine = _forward(self.layers, o)
            mine = np.argmax(mine) if self.discrete else np.clip(mine, -1.0, 1.0)
            ref, _ = self.model.predict(o, deterministic=True)
            if not np.allclose(np.asarray(ref, np.float64).reshape(-1),
                               np.asarray(mine, np.float64).reshape(-1), atol=1e-4):
                return False
        return True

    def reset(self) -> None:
        """A new episode: the frame stack (if any) starts from zeros; the MLP has no state."""
        self._stack = np.zeros(self.observation_size * self.frame_stack, dtype=np.float32)

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        if self.normalizer is not None:
            o = self.normalizer.normalize_obs(o).astype(np.float32)
        if self.frame_stack > 1:
            self._stack = np.concatenate([self._stack[self.observation_size:], o.reshape(-1)])
            o = self._stack
        if self.layers is not None:
            action = _forward(self.layers, o)
            action = np.argmax(action) if self.discrete else action
        else:
            action, _ = self.model.predict(o, deterministic=True)
        if self.discrete:
            return np.array([float(int(action) - 1)], dtype=np.float32)
        return np.clip(np.asarray(action, dtype=np.float32).reshape(1), -1.0, 1.0)


def _numpy_actor(model) -> list[tuple[np.ndarray, np.ndarray, str]] | None:
    """(weight, bias, activation) of the deterministic actor, or None if not a plain MLP."""
    import torch.nn as nn
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    if getattr(policy, "squash_output", False) or not isinstance(
            policy.pi_features_extractor, FlattenExtractor):
        return None
    layers: list[tuple[np.ndarray, np.ndarray, str]] = []
    for module in [*policy.mlp_extractor.policy_net, policy.action_net]:
        if isinstance(module, nn.Linear):
            layers.append((module.weight.detach().numpy().astype(np.float32),
                           module.bias.detach().numpy().astype(np.float32), "linear"))
        elif isinstance(module, (nn.Tanh, nn.ReLU)) and layers:
            w, b, _ = layers[-1]
            layers[-1] = (w, b, "tanh" if isinstance(module, nn.Tanh) else "relu")
        else:
            return None
    return layers


def _forward(layers, o: np.ndarray) -> np.ndarray:
    h = o.reshape(-1)
    for w, b, act in layers:
        h = w @ h + b
        if act == "tanh":
            h = np.tanh(h)
        elif act == "relu":
            h = np.maximum(h, 0.0)
    return h
