"""Which stable-baselines3 policies a policy file may hold, and how each one's deterministic actor
is rebuilt from its weights and the readable text of the zip's ``data`` (never its pickles).

SB3 writes ``data`` as JSON; an entry that is not plain JSON (a class, a space, a schedule, a
``policy_kwargs`` holding a class) becomes ``{":type:": ..., ":serialized:": <base64 cloudpickle>,
...}`` followed by the object's attributes, each as JSON or as its ``str()``. Only that readable
part is used here: the policy class's ``__module__`` and ``__init__`` names, the activation's class
name (``"<class 'torch.nn.modules.activation.ReLU'>"``), the spaces' ``_shape``, ``low`` and
``high``. Whatever decides the actor and cannot be read that way is refused with
:class:`UnreadablePolicy` saying what was found.

Actors read (SB3 2.x, sb3-contrib 2.x):

=================================================  ===========  ==================================
policy class                                       algorithms   actor
=================================================  ===========  ==================================
stable_baselines3 ActorCriticPolicy (MlpPolicy)    PPO, A2C     policy_net, action_net; clipped
sb3_contrib RecurrentActorCriticPolicy             RecurrentPPO lstm_actor, then as PPO
(MlpLstmPolicy)
stable_baselines3 SACPolicy (MlpPolicy)            SAC          latent_pi, mu; tanh, rescaled
sb3_contrib TQCPolicy (MlpPolicy)                  TQC          as SAC
stable_baselines3 TD3Policy (MlpPolicy)            TD3, DDPG    mu (tanh last); rescaled
stable_baselines3 DQNPolicy (MlpPolicy)            DQN          q_net; argmax
sb3_contrib QRDQNPolicy (MlpPolicy)                QR-DQN       quantile_net; argmax of the mean
=================================================  ===========  ==================================
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from freepistonstart.agents.actor_network import (ACTIVATIONS, LINEAR, ActorNetwork, Layer,
                                                  LstmLayer)


class UnreadablePolicy(ValueError):
    """A policy whose actor cannot be rebuilt safely (one line: what was found, what to do)."""


@dataclass(frozen=True)
class PolicyKind:
    algorithms: str             # for messages
    actor: str                  # "actor_critic", "recurrent", "sac", "td3", "q_values", "quantiles"
    default_activation: str     # the policy class's default activation_fn
    parameter_prefixes: tuple[str, ...]   # every parameter of the policy's state dict


_ACTOR_CRITIC = ("mlp_extractor.policy_net.", "mlp_extractor.value_net.", "action_net.",
                 "value_net.", "log_std")
POLICY_KINDS: dict[str, PolicyKind] = {
    "stable_baselines3.common.policies.ActorCriticPolicy":
        PolicyKind("PPO or A2C", "actor_critic", "Tanh", _ACTOR_CRITIC),
    "sb3_contrib.common.recurrent.policies.RecurrentActorCriticPolicy":
        PolicyKind("RecurrentPPO", "recurrent", "Tanh",
                   _ACTOR_CRITIC + ("lstm_actor.", "lstm_critic.", "critic.")),
    "stable_baselines3.sac.policies.SACPolicy":
        PolicyKind("SAC", "sac", "ReLU", ("actor.", "critic.", "critic_target.")),
    "sb3_contrib.tqc.policies.TQCPolicy":
        PolicyKind("TQC", "sac", "ReLU", ("actor.", "critic.", "critic_target.")),
    "stable_baselines3.td3.policies.TD3Policy":
        PolicyKind("TD3 or DDPG", "td3", "ReLU",
                   ("actor.", "actor_target.", "critic.", "critic_target.")),
    "stable_baselines3.dqn.policies.DQNPolicy":
        PolicyKind("DQN", "q_values", "ReLU", ("q_net.", "q_net_target.")),
    "sb3_contrib.qrdqn.policies.QRDQNPolicy":
        PolicyKind("QR-DQN", "quantiles", "ReLU", ("quantile_net.", "quantile_net_target.")),
}
# policy_kwargs that do not change the deterministic actor, or that are read below.
KNOWN_POLICY_KWARGS = frozenset((
    "net_arch", "activation_fn", "ortho_init", "log_std_init", "full_std", "use_expln",
    "use_sde", "squash_output", "clip_mean", "share_features_extractor", "normalize_images",
    "optimizer_class", "optimizer_kwargs", "features_extractor_class",
    "features_extractor_kwargs", "n_critics", "n_quantiles", "lstm_hidden_size",
    "n_lstm_layers", "shared_lstm", "enable_critic_lstm", "lstm_kwargs"))
_FLATTEN = "<class 'stable_baselines3.common.torch_layers.FlattenExtractor'>"
_TORCH_ACTIVATION = re.compile(r"<class 'torch\.nn\.modules\.(?:activation|linear)\.(\w+)'>$")
_INIT = re.compile(r"<function (\w+)\.__init__ at ")
# Numpy prints at most 8 digits after the point (np.get_printoptions()['precision']); one with
# all 8 may have been cut, so it does not give the float32 exactly.
_PRINT_PRECISION = 8


def policy_kind(data: Mapping[str, Any]) -> tuple[str, PolicyKind]:
    """(the policy class's name, what it is), from ``data["policy_class"]``: the readable part of
    SB3's entry (its ``__module__`` and the class that defines its ``__init__``) or a plain
    ``{"class": name}``."""
    entry = data.get("policy_class")
    if not isinstance(entry, dict):
        raise UnreadablePolicy("its data names no policy_class")
    name = entry.get("class")
    if name is None:
        init = _INIT.match(str(entry.get("__init__", "")))
        name = f"{entry.get('__module__')}.{init.group(1)}" if init else None
    if name is None:
        raise UnreadablePolicy("its policy class cannot be read without unpickling it (no "
                               "__module__ and __init__ in its description); supported: "
                               f"{supported_text()}")
    if name not in POLICY_KINDS:
        raise UnreadablePolicy(f"policy class {name} is not read; supported: {supported_text()}")
    return name, POLICY_KINDS[name]


def supported_text() -> str:
    return ", ".join(f"{k.algorithms} ({name.rsplit('.', 1)[1]})"
                     for name, k in POLICY_KINDS.items())


def policy_kwargs(data: Mapping[str, Any]) -> dict[str, Any]:
    """The readable policy_kwargs (SB3 keeps their text next to the pickle), checked: only
    known keys, the default features extractor, no LSTM options."""
    raw = data.get("policy_kwargs") or {}
    if not isinstance(raw, dict):
        raise UnreadablePolicy(f"policy_kwargs is {type(raw).__name__}, not a mapping")
    kwargs = {k: v for k, v in raw.items() if not k.startswith(":")}
    if ":removed:" in raw and "activation_fn" not in kwargs:
        raise UnreadablePolicy("its policy_kwargs held a Python object that was removed and not "
                               "described; the activation cannot be read")
    unknown = sorted(set(kwargs) - KNOWN_POLICY_KWARGS)
    if unknown:
        raise UnreadablePolicy(f"policy_kwargs {unknown} are not read (they may change the "
                               f"actor); read: {sorted(KNOWN_POLICY_KWARGS)}")
    extractor = kwargs.get("features_extractor_class")
    if extractor is not None and extractor != _FLATTEN:
        raise UnreadablePolicy(f"features extractor {extractor} is not read; only SB3's "
                               "default FlattenExtractor (an MlpPolicy)")
    for key in ("features_extractor_kwargs", "lstm_kwargs"):
        if kwargs.get(key):
            raise UnreadablePolicy(f"policy_kwargs {key} {kwargs[key]!r} are not read; only "
                                   "the defaults")
    return kwargs


def activation_name(kwargs: Mapping[str, Any], kind: PolicyKind) -> str:
    """The activation_fn: its torch.nn class name from the readable text, else the policy
    class's default."""
    text = kwargs.get("activation_fn")
    if text is None:
        return kind.default_activation
    match = _TORCH_ACTIVATION.match(str(text))
    if match is None or match.group(1) not in ACTIVATIONS:
        raise UnreadablePolicy(f"activation_fn {text} is not read; supported: torch.nn's "
                               f"{', '.join(sorted(ACTIVATIONS))} (default arguments)")
    return match.group(1)


def action_bounds(space: Any) -> tuple[bool, int, np.ndarray | None, np.ndarray | None]:
    """(discrete, size, low, high) of data's action space; low/high None if not readable
    exactly (then the environment's are used)."""
    if not isinstance(space, dict):
        raise UnreadablePolicy("its data has no readable action_space")
    kind = space.get("space") or str(space.get(":type:", ""))
    if kind == "Discrete" or kind.endswith(".discrete.Discrete'>"):
        return True, int(str(space["n"])), None, None
    if not (kind == "Box" or kind.endswith(".box.Box'>")):
        raise UnreadablePolicy(f"action space {kind or '?'} is not read; only Box and Discrete")
    shape = space.get("shape", space.get("_shape"))
    if not (isinstance(shape, list) and len(shape) == 1 and isinstance(shape[0], int)):
        raise UnreadablePolicy(f"action space of shape {shape!r} is not read; only 1-D Box")
    low, high = (_floats(space.get(k), shape[0]) for k in ("low", "high"))
    if low is None or high is None:
        return False, shape[0], None, None
    return False, shape[0], low, high


def _floats(value: Any, n: int) -> np.ndarray | None:
    """A Box bound as float32: a JSON list, or numpy's printed array if it gives it exactly."""
    if isinstance(value, list):
        out = np.array(value, dtype=np.float32)
    elif isinstance(value, str) and re.fullmatch(r"\s*\[[-+.0-9eEinf\s]*\]\s*", value):
        tokens = value.strip()[1:-1].split()
        if any(_cut(t) for t in tokens):
            return None
        out = np.array([float(t) for t in tokens], dtype=np.float32)
    else:
        return None
    return out if out.shape == (n,) else None


def _cut(token: str) -> bool:
    mantissa = token.lower().split("e")[0]
    return "." in mantissa and len(mantissa.split(".")[1]) >= _PRINT_PRECISION


def build_actor(kind: PolicyKind, data: Mapping[str, Any], kwargs: Mapping[str, Any],
                state: Mapping[str, np.ndarray], activation: str,
                discrete: bool, low: np.ndarray | None, high: np.ndarray | None
                ) -> ActorNetwork:
    """The numpy actor of a policy of this kind from its state dict."""
    extra = sorted(k for k in state if not k.startswith(kind.parameter_prefixes))
    if extra:
        raise UnreadablePolicy(f"parameters {extra[:3]} are not those of SB3's "
                               f"{kind.algorithms} MlpPolicy")
    if discrete and kind.actor in ("sac", "td3"):
        raise UnreadablePolicy(f"a {kind.algorithms} policy with a Discrete action space")
    if not discrete and kind.actor in ("q_values", "quantiles"):
        raise UnreadablePolicy(f"a {kind.algorithms} policy without a Discrete action space")
    if kind.actor in ("actor_critic", "recurrent"):
        layers = _chain(state, "mlp_extractor.policy_net", activation, "action_net", LINEAR)
        squash = bool(kwargs.get("squash_output", False))
        if squash and not data.get("use_sde", False):
            raise UnreadablePolicy("squash_output without use_sde (SB3 refuses it too)")
        lstm = _lstm(state) if kind.actor == "recurrent" else []
        if lstm and layers[0][0].shape[1] != lstm[-1].hidden_size:
            raise UnreadablePolicy("the LSTM's output does not feed the policy network")
        return ActorNetwork(layers, discrete, squash, None, low, high, lstm)
    if kind.actor == "sac":
        clipped = "actor.mu.0.weight" in state      # gSDE: mu = Sequential(Linear, Hardtanh)
        mu = "actor.mu.0" if clipped else "actor.mu"
        clip = float(kwargs.get("clip_mean", 2.0)) if clipped else None
        if clipped and not (kwargs.get("use_sde") and clip and clip > 0):
            raise UnreadablePolicy("the actor's mean is clipped but policy_kwargs do not say "
                                   "use_sde with clip_mean > 0")
        return ActorNetwork(_chain(state, "actor.latent_pi", activation, mu, LINEAR),
                            False, True, clip, low, high)
    prefix = {"td3": "actor.mu", "q_values": "q_net.q_net",
              "quantiles": "quantile_net.quantile_net"}[kind.actor]
    indices = _linear_indices(state, prefix)    # create_mlp: the last Linear is the output
    if not indices:
        raise UnreadablePolicy(f"no {prefix} layers: not a {kind.algorithms} network")
    layers = _chain(state, prefix, activation, f"{prefix}.{indices[-1]}", LINEAR, indices[:-1])
    if kind.actor == "td3":
        return ActorNetwork(layers, False, True, None, low, high)
    quantiles = int(kwargs.get("n_quantiles", 200)) if kind.actor == "quantiles" else 0
    if quantiles and layers[-1][0].shape[0] % quantiles:
        raise UnreadablePolicy(f"{layers[-1][0].shape[0]} outputs are not n_quantiles "
                               f"{quantiles} per action")
    return ActorNetwork(layers, True, quantiles=quantiles)


def _linear_indices(state: Mapping[str, np.ndarray], prefix: str) -> list[int]:
    pattern = re.compile(re.escape(prefix) + r"\.(\d+)\.weight$")
    return sorted(int(m.group(1)) for k in state if (m := pattern.match(k)))


def _chain(state: Mapping[str, np.ndarray], prefix: str, activation: str, head: str,
           head_activation: str, indices: list[int] | None = None) -> list[Layer]:
    """Sequential(Linear, activation, Linear, activation, ...) at ``prefix`` (Linear at the even
    indices, as SB3's create_mlp and MlpExtractor build it), then the layer ``head``."""
    if indices is None:
        indices = _linear_indices(state, prefix)
    if indices != list(range(0, 2 * len(indices), 2)) or f"{head}.weight" not in state:
        raise UnreadablePolicy(f"the actor is not a stack of Linear and {activation} layers "
                               f"({prefix}, {head})")
    names = [(f"{prefix}.{i}", activation) for i in indices] + [(head, head_activation)]
    layers: list[Layer] = []
    for name, act in names:
        w = np.asarray(state[f"{name}.weight"], dtype=np.float32)
        b = state.get(f"{name}.bias")
        chained = not layers or layers[-1][0].shape[0] == (w.shape[1] if w.ndim == 2 else -1)
        if b is None or w.ndim != 2 or b.shape != (w.shape[0],) or not chained:
            raise UnreadablePolicy(f"layer {name} has inconsistent shapes")
        layers.append((w, np.asarray(b, dtype=np.float32), act))
    return layers


def _lstm(state: Mapping[str, np.ndarray]) -> list[LstmLayer]:
    layers: list[LstmLayer] = []
    while f"lstm_actor.weight_ih_l{len(layers)}" in state:
        n = len(layers)
        try:
            w_ih, w_hh, b_ih, b_hh = (np.asarray(state[f"lstm_actor.{k}_l{n}"], np.float32)
                                      for k in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"))
        except KeyError as err:
            raise UnreadablePolicy(f"the actor's LSTM has no {err.args[0]}") from None
        hidden = w_hh.shape[1] if w_hh.ndim == 2 else 0
        fits = (hidden > 0 and w_ih.ndim == 2 and w_ih.shape[0] == 4 * hidden
                and w_hh.shape == (4 * hidden, hidden) and b_ih.shape == b_hh.shape == (4 * hidden,)
                and (not layers or w_ih.shape[1] == layers[-1].hidden_size))
        if not fits:
            raise UnreadablePolicy(f"LSTM layer {n} of the actor has inconsistent shapes")
        layers.append(LstmLayer(w_ih, w_hh, b_ih, b_hh))
    if not layers:
        raise UnreadablePolicy("a RecurrentPPO policy without lstm_actor weights")
    unknown = sorted(k for k in state if k.startswith("lstm_actor.")
                     and not re.fullmatch(r"lstm_actor\.(weight|bias)_(ih|hh)_l\d+", k))
    if unknown:
        raise UnreadablePolicy(f"LSTM parameters {unknown[:3]} are not read (lstm_kwargs)")
    return layers
