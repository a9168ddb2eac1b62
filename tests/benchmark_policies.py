"""Policies of every kind freepistonstart.benchmark accepts, for tests/test_benchmark_api.py:
made when this module is imported, from fixed seeds, so that a Ray worker importing it by name
(``--policy benchmark_policies:PPO_MODEL``) gets the same weights as the test's process.

The SB3 models are untrained (any fixed model will do: the tests compare the rows of two ways of
running it, not how well it starts).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO, SAC, TD3

import lg_env  # noqa: F401  (registers the FreePistonStart environments)


def push_with_velocity(obs: np.ndarray, info: dict) -> np.ndarray:
    """A callable policy: full current along the velocity (obs[1]), pushed positive at rest."""
    return np.array([1.0 if obs[1] >= 0.0 else -1.0], dtype=np.float32)


class PushEveryOther:
    """A starter-like class (reset / act): built with no arguments by ``--policy``."""

    def __init__(self) -> None:
        self.steps = 0

    def reset(self) -> None:
        self.steps = 0

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        self.steps += 1
        return np.array([0.8 if (self.steps // 20) % 2 == 0 else -0.8], dtype=np.float32)


NOT_A_POLICY = 42

# One thread while the weights are drawn, as on a Ray worker (which starts with one): the
# orthogonal initialisation of PPO's layers is a QR decomposition, whose last bits depend on the
# number of threads.
_THREADS = torch.get_num_threads()
torch.set_num_threads(1)
_ENV = gym.make("FreePistonStart-v0")
PPO_MODEL = PPO("MlpPolicy", _ENV, seed=0, device="cpu", n_steps=64, batch_size=32)
SAC_MODEL = SAC("MlpPolicy", _ENV, seed=0, device="cpu", buffer_size=1000,
                learning_starts=0)
TD3_MODEL = TD3("MlpPolicy", _ENV, seed=0, device="cpu", buffer_size=1000,
                learning_starts=0)
try:
    from sb3_contrib import RecurrentPPO
except ImportError:          # the ``learned`` extra: without it the recurrent case is skipped
    RECURRENT_MODEL = None
else:
    RECURRENT_MODEL = RecurrentPPO("MlpLstmPolicy", _ENV, seed=0, device="cpu", n_steps=64,
                                   batch_size=32, policy_kwargs={"lstm_hidden_size": 16})
_ENV.close()

torch.manual_seed(0)
TORCH_MODULE = torch.nn.Sequential(torch.nn.Linear(6, 16), torch.nn.Tanh(),
                                   torch.nn.Linear(16, 1), torch.nn.Tanh())
torch.set_num_threads(_THREADS)
