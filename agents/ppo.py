"""A learned starter: a stable-baselines3 policy behind the common starter interface.

    starter = PPOStarter("agents/policies/ppo_default.zip")

reads the policy zip written by ``train.py`` (or by any stable-baselines3 ``model.save``: PPO,
A2C, SAC, TD3, DDPG, DQN, TQC, QR-DQN, RecurrentPPO MlpPolicies, docs/guide/policy-files.md)
and, if a file ``<stem>_vecnormalize.json`` lies next to it, the observation-normalisation
statistics it was trained with (frozen). Reading runs nothing from the files
(:mod:`freepistonstart.agents.policy_file`: the weights as tensors only, no unpickling), so a
policy from anyone can be evaluated. It acts as the policy's ``predict(obs, deterministic=True)``
does (the Gaussian's mean, squashed and rescaled or clipped as the algorithm does it, or the
best discrete action; then clipped to [-1, 1]) with a numpy copy of the actor
(stable-baselines3's ``predict`` costs ~0.6 ms per call, more than the plant); a recurrent
actor's LSTM state starts from zeros at each reset. A policy trained on the discrete action space
(-I_max, 0, +I_max) is mapped onto the same fractions of the continuous one. A policy trained
with ``frame_stack: k`` (train.py writes k into the zip) gets the last k observations, oldest
first and zeros before the first, as in training. A missing, corrupt, unsafe or mismatched file
raises :class:`PolicyLoadError` saying which file and what to do.

A policy trained with ``dagger.student_features`` (agents/stroke_features.py) also takes an
energy-shaping observer's stroke predictions after its stack; such a starter needs the nominal
plant data and the drive's settings as energy shaping does, given by :meth:`PPOStarter.for_plant`
(agents/catalogue.py's ``make_starter`` calls it).

Uses: the observation only (whatever the policy was trained on). Never the info dict.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from freepistonstart.agents.frame_stack import FrameStack
from freepistonstart.agents.policy_file import PolicyLoadError, read_policy, vecnormalize_path
from freepistonstart.agents.stroke_features import StrokeFeatures

__all__ = ["ACTION_SPACE", "DEFAULT_POLICY", "PPOStarter", "PolicyLoadError", "vecnormalize_path"]

DEFAULT_POLICY = Path(__file__).resolve().parent / "policies" / "ppo_default.zip"
# FreePistonStart's continuous action (the fraction of the current limit): a policy file whose own
# action bounds cannot be read exactly is rescaled or clipped to these.
ACTION_SPACE = spaces.Box(-1.0, 1.0, (1,), np.float32)


class PPOStarter:
    """A trained stable-baselines3 policy acting deterministically."""

    def __init__(self, path: str | Path = DEFAULT_POLICY, name: str | None = None,
                 observation_size: int = 6) -> None:
        self.path = Path(path)
        self.name = name or f"ppo:{self.path.stem}"
        policy = read_policy(self.path, ACTION_SPACE)
        self.frame_stack = policy.frame_stack
        self.observation_size = observation_size
        self.features, self.feature_source = policy.features, None
        if policy.input_size != observation_size * self.frame_stack + policy.n_features:
            stacked = f" x {self.frame_stack} stacked frames" if self.frame_stack > 1 else ""
            extra = f" + {policy.n_features} {policy.features} inputs" if policy.features else ""
            raise PolicyLoadError(
                f"policy {self.path} expects observations of shape ({policy.input_size},), "
                f"the environment gives ({observation_size},){stacked}{extra}: was it trained "
                "on another observation?")
        self.discrete = policy.discrete
        if self.discrete and policy.n_outputs != 3:
            raise PolicyLoadError(f"policy {self.path} has {policy.n_outputs} discrete "
                                  "actions; FreePistonStart's discrete space has 3")
        if not self.discrete and policy.n_outputs != 1:
            raise PolicyLoadError(f"policy {self.path} has actions of shape "
                                  f"({policy.n_outputs},); FreePistonStart's are (1,)")
        self.normalizer = policy.normalizer
        if self.normalizer is not None and self.normalizer.mean.shape != (observation_size,):
            raise PolicyLoadError(f"normalisation statistics of {self.path} are for "
                                  f"{self.normalizer.mean.shape[0]} observation values, the "
                                  f"environment gives {observation_size}")
        self.layers = policy.layers
        self.network = policy.network
        self.algorithm = policy.algorithm
        self._stack = FrameStack(observation_size, self.frame_stack)
        self.reset()

    def for_plant(self, config, drive) -> "PPOStarter":
        """This starter for a scenario's nominal plant data (a PlantConfig) and drive settings
        (agents/catalogue.py's DriveSettings): itself if its policy takes the observation alone,
        else a copy with its own observer, built as evaluate.py builds energy shaping."""
        if self.features is None:
            return self
        bound = copy.copy(self)
        bound._stack = FrameStack(self.observation_size, self.frame_stack)
        bound.feature_source = StrokeFeatures.for_plant(
            self.features, config, drive.commutation, drive.control_period_s, drive.window_mm)
        bound.reset()
        return bound

    def reset(self) -> None:
        """A new episode: the frame stack (if any) and the LSTM's state (a recurrent policy)
        start from zeros; an observer (if any) forgets its fits."""
        self._stack.reset()
        self._lstm_state = self.network.initial_state()
        if self.feature_source is not None:
            self.feature_source.reset()

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        if self.normalizer is not None:
            o = self.normalizer(o)
        if self.frame_stack > 1:
            o = self._stack.push(o)
        if self.features is not None:
            if self.feature_source is None:
                raise RuntimeError(
                    f"policy {self.path} takes energy shaping's {self.features} as inputs: "
                    "build its starter with freepistonstart.agents.catalogue.make_starter(name, config, drive) "
                    "or PPOStarter(...).for_plant(config, drive)")
            o = np.concatenate([o.reshape(-1), self.feature_source(obs, info)])
        action, self._lstm_state = self.network.act(o, self._lstm_state)
        if self.discrete:
            return np.array([float(int(action) - 1)], dtype=np.float32)
        return np.clip(np.asarray(action, dtype=np.float32).reshape(1), -1.0, 1.0)
