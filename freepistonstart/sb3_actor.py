"""A trained stable-baselines3 PPO, SAC or TD3 model's deterministic action, computed in numpy.

``model.predict(obs, deterministic=True)`` costs about 160 us per call on one core (tensor
conversion, checks, ``torch.no_grad``) where the environment's step costs about 9 us, so an
evaluation of 2-s episodes (2000 steps each) spends nearly all its time there. The policy's
network is small (two hidden layers of 64): :class:`NumpyActor` copies its layers and computes the
same action in numpy, about ten times faster. Its construction checks it against
``model.predict`` on random observations (float32 arithmetic in another order: equal to
:data:`AGREEMENT`), and refuses a model it does not know how to copy.

What the deterministic action is, as SB3 computes it:

* PPO (``ActorCriticPolicy``, no squashing): ``action_net(mlp_extractor.policy_net(obs))``,
  clipped to the action space;
* SAC: ``tanh(actor.mu(actor.latent_pi(obs)))``, rescaled from [-1, 1] to the action space;
* TD3: ``actor.mu(obs)`` (ending in tanh), rescaled the same way.
"""

from __future__ import annotations

from typing import Any

import numpy as np

AGREEMENT = 1e-5          # largest |numpy - predict| accepted on the check's observations
CHECK_OBSERVATIONS = 64


class UnsupportedModel(TypeError):
    """A model whose policy network is not a plain stack of Linear, ReLU and Tanh layers."""


def _layers(module: Any) -> list[tuple[str, np.ndarray | None, np.ndarray | None]]:
    """A torch Sequential (or one Linear) as [(kind, weight, bias)], kind linear/relu/tanh."""
    import torch.nn as nn
    modules = list(module) if isinstance(module, nn.Sequential) else [module]
    out = []
    for m in modules:
        if isinstance(m, nn.Linear):
            out.append(("linear", m.weight.detach().cpu().numpy().astype(np.float32).T.copy(),
                        m.bias.detach().cpu().numpy().astype(np.float32).copy()))
        elif isinstance(m, nn.ReLU):
            out.append(("relu", None, None))
        elif isinstance(m, nn.Tanh):
            out.append(("tanh", None, None))
        elif isinstance(m, nn.Sequential):
            out += _layers(m)
        else:
            raise UnsupportedModel(f"layer {type(m).__name__} is not Linear, ReLU or Tanh")
    return out


def _forward(layers, x: np.ndarray) -> np.ndarray:
    for kind, w, b in layers:
        if kind == "linear":
            x = x @ w + b
        elif kind == "relu":
            x = np.maximum(x, 0.0)
        else:
            x = np.tanh(x)
    return x


class NumpyActor:
    """``actor(obs, info) -> action``: the model's deterministic action (module docstring)."""

    def __init__(self, model: Any, name: str | None = None) -> None:
        from gymnasium import spaces
        from stable_baselines3 import PPO, SAC, TD3
        from stable_baselines3.common.torch_layers import FlattenExtractor
        policy = model.policy
        space = model.action_space
        if not isinstance(space, spaces.Box) or not isinstance(model.observation_space,
                                                                spaces.Box):
            raise UnsupportedModel("only Box observation and action spaces are copied")
        if getattr(model, "_vec_normalize_env", None) is not None:
            raise UnsupportedModel("a model trained with VecNormalize is not copied")
        if isinstance(model, PPO):
            if not isinstance(policy.features_extractor, FlattenExtractor) or getattr(
                    policy, "squash_output", False):
                raise UnsupportedModel("PPO: only MlpPolicy without squashing is copied")
            self._layers = _layers(policy.mlp_extractor.policy_net) + _layers(policy.action_net)
            self._squash = False
        elif isinstance(model, SAC):
            if not isinstance(policy.actor.features_extractor, FlattenExtractor) or getattr(
                    policy.actor, "use_sde", False):
                raise UnsupportedModel("SAC: only MlpPolicy without gSDE is copied")
            self._layers = _layers(policy.actor.latent_pi) + _layers(policy.actor.mu) + [
                ("tanh", None, None)]
            self._squash = True
        elif isinstance(model, TD3):
            if not isinstance(policy.actor.features_extractor, FlattenExtractor):
                raise UnsupportedModel("TD3: only MlpPolicy is copied")
            self._layers = _layers(policy.actor.mu)
            self._squash = True
        else:
            raise UnsupportedModel(f"{type(model).__name__} is not PPO, SAC or TD3")
        self.low = space.low.astype(np.float32)
        self.high = space.high.astype(np.float32)
        self.name = name or type(model).__name__.lower()
        self.observation_space = model.observation_space
        self._check(model)

    def __call__(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        a = _forward(self._layers, np.asarray(obs, dtype=np.float32))
        if self._squash:
            a = self.low + 0.5 * (a + 1.0) * (self.high - self.low)
        return np.clip(a, self.low, self.high).astype(np.float32)

    def _check(self, model: Any) -> None:
        rng = np.random.default_rng(0)
        low = np.maximum(self.observation_space.low, -2.0)
        high = np.minimum(self.observation_space.high, 2.0)
        obs = rng.uniform(low, high, (CHECK_OBSERVATIONS, *low.shape)).astype(np.float32)
        expected, _ = model.predict(obs, deterministic=True)
        got = np.array([self(o) for o in obs])
        worst = float(np.max(np.abs(got - np.asarray(expected).reshape(got.shape))))
        if not worst <= AGREEMENT:
            raise UnsupportedModel(f"the numpy copy of {type(model).__name__}'s policy differs "
                                   f"from model.predict by {worst:.2g} (> {AGREEMENT})")
