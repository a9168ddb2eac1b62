"""RL Baselines3 Zoo hyperparameter files read into stable-baselines3 constructor arguments.

The Zoo's format (``hyperparams/<algo>.yml`` of rl-baselines3-zoo): one entry per env id, each
a mapping of the algorithm's constructor arguments plus the Zoo's own keys, which are not
constructor arguments and are taken out here:

* ``n_timesteps`` (the training budget), ``n_envs`` (parallel envs, default 1), ``env_kwargs``
  (for ``gym.make``), ``normalize`` (VecNormalize: not supported here, the env's observations
  are scaled already), ``policy`` (the first constructor argument);
* ``noise_type`` / ``noise_std``: the off-policy algorithms' action noise ("normal" or
  "ornstein-uhlenbeck", as the Zoo builds it);
* ``learning_rate: lin_3e-4`` (a linear schedule from 3e-4 to 0, as the Zoo's), and
  ``policy_kwargs`` as the Zoo writes it, a string ``"dict(net_arch=[64, 64])"``; only plain
  ``dict(...)`` of literals is read (the Zoo evaluates the string as Python, which a file read
  here must not do).

Anything left must be a keyword of the algorithm's constructor (checked; an unknown key is one
error naming it and the valid ones), so that the same file trains the same model with
``python -m rl_zoo3.train`` and with :func:`constructor_arguments`.
"""

from __future__ import annotations

import ast
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from lg_env.tools.atomic_files import read_yaml
from lg_env.config import configs_dir

ALGORITHMS = ("ppo", "sac", "td3")
# The Zoo's keys that are not constructor arguments.
ZOO_KEYS = frozenset(("n_timesteps", "n_envs", "env_kwargs", "normalize", "policy",
                      "noise_type", "noise_std"))
NOISE_TYPES = ("normal", "ornstein-uhlenbeck")


class HyperparameterError(ValueError):
    """A hyperparameter file or entry that cannot be used (one line naming the key)."""


@dataclass(frozen=True)
class ZooEntry:
    """One env id's entry of an RL Zoo file, split into what SB3 and the Zoo each take."""

    algo: str
    env_id: str
    n_timesteps: int
    n_envs: int
    policy: str
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    noise_type: str | None = None
    noise_std: float = 0.0
    constructor: Mapping[str, Any] = field(default_factory=dict)   # as written in the file
    source: str = ""                                               # the file it came from


def algorithm_class(algo: str) -> type:
    if algo not in ALGORITHMS:
        raise HyperparameterError(f"algo must be one of {', '.join(ALGORITHMS)}, got {algo!r}")
    import stable_baselines3
    return getattr(stable_baselines3, algo.upper())


def zoo_file(algo: str) -> Path:
    """The shipped file for ``algo``: configs/rl_zoo/<algo>.yml."""
    algorithm_class(algo)
    return configs_dir() / "rl_zoo" / f"{algo}.yml"


def read_entry(algo: str, env_id: str, path: str | Path | None = None) -> ZooEntry:
    """The entry of ``env_id`` in ``path`` (default: the shipped file of ``algo``), checked."""
    path = Path(path) if path is not None else zoo_file(algo)
    data = read_yaml(path, what=f"RL Zoo hyperparameter file ({algo})")
    if not isinstance(data, Mapping) or env_id not in data:
        ids = ", ".join(data) if isinstance(data, Mapping) else "none"
        raise HyperparameterError(f"{path}: no entry for {env_id} (entries: {ids})")
    raw = dict(data[env_id])
    n_timesteps = raw.get("n_timesteps")
    if not isinstance(n_timesteps, (int, float)) or n_timesteps < 1:
        raise HyperparameterError(f"{path}: {env_id}.n_timesteps must be a number >= 1, got "
                                  f"{n_timesteps!r}")
    n_envs = raw.get("n_envs", 1)
    if not isinstance(n_envs, int) or not 1 <= n_envs <= 4096:
        raise HyperparameterError(f"{path}: {env_id}.n_envs must be an integer in 1-4096, got "
                                  f"{n_envs!r}")
    if raw.get("normalize"):
        raise HyperparameterError(f"{path}: {env_id}.normalize is not supported (the env's "
                                  "observations are scaled to about [-1, 1] already)")
    noise_type = raw.get("noise_type")
    if noise_type is not None and noise_type not in NOISE_TYPES:
        raise HyperparameterError(f"{path}: {env_id}.noise_type must be one of "
                                  f"{', '.join(NOISE_TYPES)}, got {noise_type!r}")
    constructor = {k: v for k, v in raw.items() if k not in ZOO_KEYS}
    entry = ZooEntry(algo, env_id, int(n_timesteps), n_envs, str(raw.get("policy", "MlpPolicy")),
                     dict(raw.get("env_kwargs") or {}), noise_type,
                     float(raw.get("noise_std", 0.0)), constructor, str(path))
    check_constructor_keys(entry)
    return entry


def check_constructor_keys(entry: ZooEntry) -> None:
    """Every key left is a keyword of the algorithm's constructor."""
    cls = algorithm_class(entry.algo)
    valid = [p for p in inspect.signature(cls.__init__).parameters
             if p not in ("self", "policy", "env")]
    unknown = sorted(k for k in entry.constructor if k not in valid)
    if unknown:
        raise HyperparameterError(f"{entry.source}: {entry.env_id}: {', '.join(unknown)} "
                                  f"{'is' if len(unknown) == 1 else 'are'} not "
                                  f"{cls.__name__} argument(s) nor RL Zoo keys; valid: "
                                  f"{', '.join(valid)}")


def linear_schedule(initial: float) -> Callable[[float], float]:
    """The Zoo's ``lin_<x>``: x times the remaining progress (1 at the start, 0 at the end)."""
    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial
    return schedule


def _literal_call(node: ast.AST, text: str) -> Any:
    """``dict(k=literal, ...)`` (nested allowed) or a literal; anything else is refused."""
    if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id == "dict" and not node.args):
        return {kw.arg: _literal_call(kw.value, text) for kw in node.keywords}
    try:
        return ast.literal_eval(node)
    except ValueError:
        raise HyperparameterError(f"policy_kwargs {text!r}: only dict(...) of literals is "
                                  "read (no names, calls or expressions)") from None


def policy_kwargs(value: Any) -> dict[str, Any]:
    """The Zoo's ``policy_kwargs`` (a string ``"dict(...)"`` or a mapping) as a dict."""
    if isinstance(value, Mapping):
        return dict(value)
    if not isinstance(value, str):
        raise HyperparameterError(f"policy_kwargs must be a string \"dict(...)\" or a mapping, "
                                  f"got {value!r}")
    try:
        tree = ast.parse(value, mode="eval")
    except SyntaxError:
        raise HyperparameterError(f"policy_kwargs {value!r} is not a Python expression") from None
    out = _literal_call(tree.body, value)
    if not isinstance(out, dict):
        raise HyperparameterError(f"policy_kwargs {value!r} is not a dict")
    return out


def constructor_arguments(entry: ZooEntry, n_actions: int = 1) -> dict[str, Any]:
    """The keyword arguments for ``ALGO(entry.policy, env, **kwargs)``, as the Zoo builds
    them: schedules, policy kwargs and the action noise resolved."""
    kwargs = dict(entry.constructor)
    for key in ("learning_rate", "clip_range"):
        value = kwargs.get(key)
        if isinstance(value, str):
            if not value.startswith("lin_"):
                raise HyperparameterError(f"{entry.source}: {entry.env_id}.{key}: a string "
                                          f"must be lin_<number>, got {value!r}")
            try:
                kwargs[key] = linear_schedule(float(value[4:]))
            except ValueError:
                raise HyperparameterError(f"{entry.source}: {entry.env_id}.{key}: "
                                          f"{value!r} is not lin_<number>") from None
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = policy_kwargs(kwargs["policy_kwargs"])
    if "train_freq" in kwargs and isinstance(kwargs["train_freq"], list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])     # [1, "episode"], as the Zoo
    if entry.noise_type is not None:
        import numpy as np
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
        noise = (NormalActionNoise if entry.noise_type == "normal"
                 else OrnsteinUhlenbeckActionNoise)
        kwargs["action_noise"] = noise(mean=np.zeros(n_actions),
                                       sigma=entry.noise_std * np.ones(n_actions))
    return kwargs


def as_record(entry: ZooEntry) -> dict[str, Any]:
    """The entry as written (JSON-ready) for a result record."""
    return {"file": entry.source, "env_id": entry.env_id, "n_timesteps": entry.n_timesteps,
            "n_envs": entry.n_envs, "policy": entry.policy, "env_kwargs": dict(entry.env_kwargs),
            "noise_type": entry.noise_type, "noise_std": entry.noise_std,
            "hyperparameters": dict(entry.constructor)}
