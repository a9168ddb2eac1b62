"""Policy files that load without running code.

A stable-baselines3 zip holds ``data`` (JSON, in which SB3 cloudpickles whatever is not plain
JSON: the policy class, the spaces, the schedules, sometimes ``policy_kwargs``), ``policy.pth``
(the weights) and optimiser state. ``PPO.load`` (``SAC.load``, ...) unpickles those entries, and
``pickle.load`` of a VecNormalize file unpickles that, so loading someone else's files runs their
code. Here:

* :func:`read_policy` reads ``data`` as JSON and uses only its plain entries and the readable
  text SB3 writes next to each pickle (agents/sb3_policies.py), never decoding a pickle; the
  weights are read with ``torch.load(..., weights_only=True)`` (tensors only). It rebuilds the
  deterministic actor in numpy (agents/actor_network.py) of PPO, A2C, SAC, TD3, DDPG, DQN,
  TQC, QR-DQN and RecurrentPPO MlpPolicies with any of torch.nn's plain activations, and refuses
  anything else with :class:`PolicyLoadError`.
* Observation-normalisation statistics travel as JSON, ``<stem>_vecnormalize.json``
  (:class:`ObsNormalizer`). A ``<stem>_vecnormalize.pkl`` is never opened.
* :func:`save_policy` (used by train.py) writes SB3's own zip, which ``PPO.load`` opens, and the
  statistics as JSON.
* ``data`` may name extra inputs after the stack (``student_features``, agents/stroke_features.py);
  :class:`PolicyFile` carries the name and their count, and an unknown name is refused.

A pickled ``_vecnormalize.pkl`` of your own: ``python -m freepistonstart.agents.convert_policy --trust FILE.zip``
(it unpickles: trusted files only).
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from freepistonstart.agents import sb3_policies
from freepistonstart.agents.actor_network import ActorNetwork, Layer
from freepistonstart.agents.stroke_features import feature_count
from lg_env.tools import atomic_files

NORMALIZER_FORMAT = "freepistonstart-vecnormalize/1"
# The most read of each file (bytes), far above what any MlpPolicy here needs (data ~6 kB,
# policy.pth ~0.25 MB; SAC's default 256x256 actor and critics ~1 MB) and far below what
# exhausts memory: a small zip can inflate to gigabytes.
MAX_READ_BYTES = {"data": 1 << 20, "policy.pth": 64 << 20, "statistics": 1 << 20}


class PolicyLoadError(ValueError):
    """A policy file that cannot be used (missing, corrupt, unsafe, or for another task)."""


def vecnormalize_path(policy_path: Path) -> Path:
    """Where train.py puts the normalisation statistics of a policy."""
    return policy_path.with_name(policy_path.stem + "_vecnormalize.json")


def pickled_vecnormalize_path(policy_path: Path) -> Path:
    """Where stable-baselines3 puts them, as a pickle."""
    return policy_path.with_name(policy_path.stem + "_vecnormalize.pkl")


@dataclass(frozen=True)
class ObsNormalizer:
    """VecNormalize's observation normalisation, frozen: clip((o - mean) / sqrt(var + eps))."""

    mean: np.ndarray
    var: np.ndarray
    epsilon: float
    clip_obs: float
    norm_obs: bool = True

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Exactly VecNormalize.normalize_obs (float64 arithmetic, float32 result)."""
        if not self.norm_obs:
            return np.asarray(obs, dtype=np.float32)
        z = (obs - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    @classmethod
    def from_vecnormalize(cls, vn) -> "ObsNormalizer":
        return cls(np.asarray(vn.obs_rms.mean, np.float64), np.asarray(vn.obs_rms.var, np.float64),
                   float(vn.epsilon), float(vn.clip_obs), bool(vn.norm_obs))

    def write(self, path: Path) -> None:
        record = {"format": NORMALIZER_FORMAT, "norm_obs": self.norm_obs,
                  "obs_mean": self.mean.tolist(), "obs_var": self.var.tolist(),
                  "epsilon": self.epsilon, "clip_obs": self.clip_obs}
        atomic_files.write_json(path, record)

    @classmethod
    def read(cls, path: Path) -> "ObsNormalizer":
        try:
            raw = json.loads(_read_capped(path, "statistics"))
            if raw.get("format") != NORMALIZER_FORMAT:
                raise ValueError(f"format is {raw.get('format')!r}, not {NORMALIZER_FORMAT!r}")
            mean = np.array(raw["obs_mean"], dtype=np.float64)
            var = np.array(raw["obs_var"], dtype=np.float64)
            out = cls(mean, var, float(raw["epsilon"]), float(raw["clip_obs"]),
                      bool(raw["norm_obs"]))
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
            raise PolicyLoadError(f"cannot read normalisation statistics {path} "
                                  f"({type(err).__name__}: {err})") from None
        if mean.ndim != 1 or mean.shape != var.shape or (var < 0).any():
            raise PolicyLoadError(f"{path}: obs_mean and obs_var must be vectors of one length, "
                                  "obs_var >= 0")
        return out


@dataclass(frozen=True)
class PolicyFile:
    """What a starter needs of a policy file: the actor and how to feed it."""

    path: Path
    layers: list[Layer]           # the actor's linear layers (after its LSTM, if any)
    input_size: int               # observation size x frame_stack (+ extra features)
    discrete: bool                # logits of a Categorical (argmax), else a continuous action
    n_outputs: int
    frame_stack: int
    normalizer: ObsNormalizer | None
    features: str | None = None   # extra inputs after the stack (agents/stroke_features.py)
    n_features: int = 0
    network: ActorNetwork | None = None   # the whole actor: what predict computes
    algorithm: str = "PPO or A2C"


def read_data(path: Path) -> dict[str, Any]:
    """The zip's ``data`` as JSON, its pickled entries left encoded."""
    with _open_zip(path) as z:
        return _read_data(z, path)


def read_state_dict(path: Path) -> dict[str, np.ndarray]:
    """The policy's parameters (``policy.pth``) as numpy arrays, tensors only."""
    with _open_zip(path) as z:
        return _read_weights(z, path)


def read_policy(path: str | Path, action_space: Any = None) -> PolicyFile:
    """A policy zip (and its normalisation statistics) without executing anything in them.

    ``action_space``: the environment's (a gymnasium Box), whose bounds rescale or clip the
    actions when the file's own cannot be read exactly (numpy printed them with all 8 digits
    after the point, which may have cut them)."""
    path = Path(path)
    if not path.is_file():
        raise PolicyLoadError(f"policy file not found: {path} (train one with "
                              "`python train.py` and pass its .zip)")
    with _open_zip(path) as z:
        data = _read_data(z, path)
        state = _read_weights(z, path)
    try:
        network, algorithm = _actor(data, state, action_space)
    except sb3_policies.UnreadablePolicy as err:
        raise PolicyLoadError(f"cannot load policy {path}: {err}; not unpickled (that could "
                              "run code): a file you trust can be loaded by your own code and "
                              "given as --policy MODULE:ATTRIBUTE") from None
    input_size = (network.lstm[0].w_ih.shape[1] if network.lstm
                  else network.layers[0][0].shape[1])
    n_outputs = network.n_actions
    features = data.get("student_features")
    try:
        n_features = feature_count(features)
    except ValueError as err:
        raise PolicyLoadError(f"{path}: {err}") from None
    frame_stack = data.get("frame_stack", 1)
    stacked = input_size - n_features
    if not isinstance(frame_stack, int) or frame_stack < 1 or stacked < 1 or stacked % frame_stack:
        extra = f" less its {n_features} feature inputs" if n_features else ""
        raise PolicyLoadError(f"{path}: frame_stack {frame_stack!r} does not divide the actor's "
                              f"input size {input_size}{extra}")
    shape = _recorded_shape(data.get("observation_space"))
    if shape is not None and shape != [input_size]:
        raise PolicyLoadError(f"{path}: observation space of shape {shape} but an actor for "
                              f"{input_size} inputs")
    return PolicyFile(path, network.layers, input_size, network.discrete, n_outputs,
                      frame_stack, _read_normalizer(path, data), features, n_features, network,
                      algorithm)


def save_policy(model, path: Path) -> None:
    """``model.save(path)``: stable-baselines3's own zip (``PPO.load`` opens it; read_policy
    reads it without its pickles), and the VecNormalize statistics of the model's environment
    (if any) as ``<stem>_vecnormalize.json``; each file appears whole or not at all
    (lg_env.tools.atomic_files)."""
    path = Path(path)
    with atomic_files.replaced(path) as tmp:
        model.save(tmp)
    vn = model.get_vec_normalize_env()
    if vn is not None:
        ObsNormalizer.from_vecnormalize(vn).write(vecnormalize_path(path))


def _actor(data: Mapping[str, Any], state: Mapping[str, np.ndarray],
           action_space: Any) -> tuple[ActorNetwork, str]:
    """The numpy actor described by data and state, and the algorithms it comes from."""
    _, kind = sb3_policies.policy_kind(data)
    kwargs = sb3_policies.policy_kwargs(data)
    activation = sb3_policies.activation_name(kwargs, kind)
    discrete, n_actions, low, high = sb3_policies.action_bounds(data.get("action_space"))
    if not discrete and low is None:
        env_low = getattr(action_space, "low", None)
        if env_low is None or np.shape(env_low) != (n_actions,):
            raise sb3_policies.UnreadablePolicy(
                "its action space bounds are not readable exactly (numpy printed them with "
                "all 8 digits after the point) and no environment action space of the same "
                "shape was given to rescale with")
        low = np.asarray(env_low, np.float32)
        high = np.asarray(action_space.high, np.float32)
    network = sb3_policies.build_actor(kind, data, kwargs, state, activation, discrete, low,
                                       high)
    outputs = network.n_actions
    if outputs != n_actions:
        raise sb3_policies.UnreadablePolicy(
            f"the actor has {outputs} outputs but its action space "
            f"{'has ' + str(n_actions) + ' actions' if discrete else 'is of shape (' + str(n_actions) + ',)'}")
    return network, kind.algorithms


# --- reading ----------------------------------------------------------------------------------
def _open_zip(path: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as err:
        raise PolicyLoadError(f"cannot load policy {path}: not a stable-baselines3 zip "
                              f"({type(err).__name__}: {err})") from None


def _read_member(z: zipfile.ZipFile, name: str, path: Path) -> bytes:
    """One member, refused before reading if its header says it is larger than MAX_READ_BYTES,
    and read with that cap (the header may lie). KeyError if it is missing."""
    limit, declared = MAX_READ_BYTES[name], z.getinfo(name).file_size
    blob = b""
    if declared <= limit:
        with z.open(name) as f:
            blob = f.read(limit + 1)
    if declared > limit or len(blob) > limit:
        raise PolicyLoadError(f"cannot load policy {path}: its {name} is larger than "
                              f"{limit >> 20} MiB uncompressed, the most read; not read")
    return blob


def _read_capped(path: Path, what: str) -> bytes:
    limit = MAX_READ_BYTES[what]
    with path.open("rb") as f:
        blob = f.read(limit + 1)
    if len(blob) > limit:
        raise ValueError(f"larger than {limit >> 20} MiB, the most read; not read")
    return blob


def _read_data(z: zipfile.ZipFile, path: Path) -> dict[str, Any]:
    try:
        data = json.loads(_read_member(z, "data", path).decode("utf-8"))
    except PolicyLoadError:
        raise
    except (KeyError, UnicodeDecodeError, ValueError, zipfile.BadZipFile) as err:
        raise PolicyLoadError(f"cannot load policy {path}: not a stable-baselines3 zip "
                              f"({type(err).__name__}: {err})") from None
    if not isinstance(data, dict):
        raise PolicyLoadError(f"cannot load policy {path}: its 'data' is not a JSON object")
    return data


def _read_weights(z: zipfile.ZipFile, path: Path) -> dict[str, np.ndarray]:
    try:
        import torch
    except ImportError:
        raise PolicyLoadError("loading a policy file needs torch: "
                              'pip install torch==2.13.0 -e ".[train]"') from None
    try:
        blob = _read_member(z, "policy.pth", path)
    except (KeyError, zipfile.BadZipFile) as err:
        raise PolicyLoadError(f"cannot load policy {path}: no policy.pth in it "
                              f"({type(err).__name__}: {err})") from None
    try:
        state = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as err:    # torch raises UnpicklingError, RuntimeError, EOFError, ...
        raise PolicyLoadError(f"cannot load policy {path}: its policy.pth is not a plain "
                              "file of tensors and is not unpickled (that could run code) "
                              f"({type(err).__name__}: {_torch_reason(err)})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise PolicyLoadError(f"cannot load policy {path}: policy.pth is not a state dict")
    return {k: v.detach().cpu().numpy() for k, v in state.items()}


def _torch_reason(err: Exception) -> str:
    """torch's reason in one line: the global it refused (a pickled class or function), else
    its first line."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(err))
    found = re.search(r"Unsupported global: GLOBAL (\S+)", text)
    return f"it names {found.group(1)}" if found else text.splitlines()[0] if text else "?"


def _recorded_shape(space: Any) -> list[int] | None:
    """The observation shape recorded in ``data`` (SB3's readable ``_shape``, or ours)."""
    if not isinstance(space, dict):
        return None
    shape = space.get("shape", space.get("_shape"))
    return list(shape) if isinstance(shape, list) else None


def _read_normalizer(path: Path, data: Mapping[str, Any]) -> ObsNormalizer | None:
    stats, pickled = vecnormalize_path(path), pickled_vecnormalize_path(path)
    if stats.is_file():
        return ObsNormalizer.read(stats)
    if pickled.is_file():
        raise PolicyLoadError(
            f"{pickled} is a pickle and is not loaded (unpickling a file can run any code); "
            f"if you trust it, convert it: python -m freepistonstart.agents.convert_policy --trust {path}")
    if data.get("vecnormalize") is True:
        raise PolicyLoadError(f"{path} was trained with VecNormalize but {stats.name} is missing "
                              "next to it")
    return None
