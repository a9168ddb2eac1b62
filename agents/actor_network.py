"""The deterministic actor of a stable-baselines3 policy, in numpy: for one observation, what
``model.predict(obs, deterministic=True)`` returns, rebuilt from the weights alone.

An actor is an optional LSTM (RecurrentPPO), linear layers each followed by an activation
(torch.nn's, with their default arguments, as SB3 instantiates ``activation_fn()``), then the
action: the argmax of the logits or Q-values (a Discrete action space; QR-DQN's quantiles
averaged first), or the output squashed by tanh and
rescaled from [-1, 1] to the action bounds (SAC, TQC, TD3, DDPG: ``squash``), or clipped to the
bounds (PPO, A2C). Arithmetic is float32 as in torch; the LSTM's state is the caller's
(:meth:`ActorNetwork.initial_state`), so that copies of one starter do not share it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from scipy import special

Layer = tuple[np.ndarray, np.ndarray, str]      # (weight, bias, activation after it)
LstmState = tuple[tuple[np.ndarray, np.ndarray], ...]   # (h, c) of each LSTM layer


def _f32(x: float) -> np.float32:
    return np.float32(x)


# SELU's constants, as torch.nn.SELU defines them.
_SELU_ALPHA, _SELU_SCALE = 1.6732632423543772848170429916717, 1.0507009873554804934193349852946


def _softplus(x: np.ndarray) -> np.ndarray:
    """torch.nn.Softplus(beta=1, threshold=20): linear above the threshold."""
    return np.where(x > 20, x, np.log1p(np.exp(np.minimum(x, 20))))


def _relu6(x: np.ndarray) -> np.ndarray:
    return np.clip(x, _f32(0.0), _f32(6.0))


# torch.nn activation class name -> its function with the default arguments. Each keeps float32.
ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "Identity": lambda x: x,
    "ReLU": lambda x: np.maximum(x, _f32(0.0)),
    "Tanh": np.tanh,
    "Sigmoid": special.expit,
    "ELU": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0))),
    "CELU": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0))),
    "SELU": lambda x: (_f32(_SELU_SCALE) * np.where(
        x > 0, x, _f32(_SELU_ALPHA) * np.expm1(np.minimum(x, 0)))).astype(np.float32),
    "LeakyReLU": lambda x: np.where(x > 0, x, x * _f32(0.01)),
    # eval mode: the mean of RReLU's default slope range [1/8, 1/3]
    "RReLU": lambda x: np.where(x >= 0, x, x * _f32((1.0 / 8.0 + 1.0 / 3.0) / 2.0)),
    "GELU": lambda x: (x * _f32(0.5) * (_f32(1.0) + special.erf(x * _f32(np.sqrt(0.5))))
                       ).astype(np.float32),
    "SiLU": lambda x: x * special.expit(x),
    "Mish": lambda x: x * np.tanh(_softplus(x)),
    "Softplus": _softplus,
    "Softsign": lambda x: x / (_f32(1.0) + np.abs(x)),
    "Tanhshrink": lambda x: x - np.tanh(x),
    "LogSigmoid": lambda x: -_softplus(-x),
    "Hardtanh": lambda x: np.clip(x, _f32(-1.0), _f32(1.0)),
    "ReLU6": _relu6,
    "Hardsigmoid": lambda x: _relu6(x + _f32(3.0)) / _f32(6.0),
    "Hardswish": lambda x: x * _relu6(x + _f32(3.0)) / _f32(6.0),
    "Hardshrink": lambda x: np.where(np.abs(x) > _f32(0.5), x, _f32(0.0)),
    "Softshrink": lambda x: np.where(x > _f32(0.5), x - _f32(0.5),
                                     np.where(x < _f32(-0.5), x + _f32(0.5), _f32(0.0))),
}
LINEAR = "linear"       # no activation after a layer (the last one of most actors)


def apply(activation: str, x: np.ndarray) -> np.ndarray:
    """x after the named activation (a key of ACTIVATIONS, or ``linear``)."""
    if activation == LINEAR:
        return x
    return np.asarray(ACTIVATIONS[activation](x), dtype=np.float32)


@dataclass(frozen=True)
class LstmLayer:
    """One layer of torch.nn.LSTM: gates i, f, g, o stacked in the rows, as torch stores them."""

    w_ih: np.ndarray
    w_hh: np.ndarray
    b_ih: np.ndarray
    b_hh: np.ndarray

    @property
    def hidden_size(self) -> int:
        return self.w_hh.shape[1]

    def step(self, x: np.ndarray, h: np.ndarray, c: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        gates = self.w_ih @ x + self.b_ih + (self.w_hh @ h + self.b_hh)
        i, f, g, o = np.split(gates, 4)
        c = special.expit(f) * c + special.expit(i) * np.tanh(g)
        return special.expit(o) * np.tanh(c), c


@dataclass(frozen=True)
class ActorNetwork:
    """What predict(obs, deterministic=True) computes, for one observation."""

    layers: list[Layer]
    discrete: bool = False
    squash: bool = False                  # tanh, then rescaled from [-1, 1] to [low, high]
    mean_clip: float | None = None        # SAC/TQC with gSDE: Hardtanh(-c, c) before the squash
    low: np.ndarray | None = None         # the action bounds (a Box action space)
    high: np.ndarray | None = None
    lstm: list[LstmLayer] = field(default_factory=list)
    quantiles: int = 0                    # QR-DQN: outputs are n_quantiles x n_actions, averaged

    @property
    def n_actions(self) -> int:
        outputs = self.layers[-1][0].shape[0]
        return outputs // self.quantiles if self.quantiles else outputs

    def initial_state(self) -> LstmState:
        """The LSTM's state at an episode start (zeros); () for a feed-forward actor."""
        return tuple((np.zeros(layer.hidden_size, np.float32),
                      np.zeros(layer.hidden_size, np.float32)) for layer in self.lstm)

    def act(self, obs: np.ndarray, state: LstmState = ()) -> tuple[np.ndarray, LstmState]:
        """(the action as predict returns it, the LSTM's next state)."""
        h = obs.reshape(-1)
        new_state = []
        for layer, (hidden, cell) in zip(self.lstm, state):
            hidden, cell = layer.step(h, hidden, cell)
            new_state.append((hidden, cell))
            h = hidden
        for w, b, activation in self.layers:
            h = apply(activation, w @ h + b)
        if self.quantiles:
            h = h.reshape(self.quantiles, -1).mean(axis=0)
        if self.discrete:
            return np.asarray(np.argmax(h)), tuple(new_state)
        if self.mean_clip is not None:
            h = np.clip(h, _f32(-self.mean_clip), _f32(self.mean_clip))
        if self.squash:
            h = np.tanh(h)
            if self.low is not None:
                h = self.low + (_f32(0.5) * (h + _f32(1.0)) * (self.high - self.low))
        elif self.low is not None:
            h = np.clip(h, self.low, self.high)
        return h, tuple(new_state)
