"""PPO policy files that load without running code.

A stable-baselines3 zip holds ``data`` (JSON, in which SB3 cloudpickles whatever is not plain
JSON: the policy class, the spaces, the schedules), ``policy.pth`` (the weights) and optimiser
state. ``PPO.load`` unpickles those entries, and ``pickle.load`` of a VecNormalize file unpickles
that, so loading someone else's files runs their code. Here:

* :func:`read_policy` reads ``data`` as JSON without decoding its pickled entries, and the weights
  with ``torch.load(..., weights_only=True)`` (tensors only), and gives the deterministic actor as
  numpy layers. It reads SB3's ``MlpPolicy`` (tanh between linear layers, no feature layers) and
  refuses anything else with :class:`PolicyLoadError`.
* Observation-normalisation statistics travel as JSON, ``<stem>_vecnormalize.json``
  (:class:`ObsNormalizer`). A ``<stem>_vecnormalize.pkl`` is never opened.
* :func:`save_policy` (used by train.py) writes both, with every pickled entry of ``data``
  replaced by a plain description, so that no policy file we write holds code.
* ``data`` may name extra inputs after the stack (``student_features``, agents/stroke_features.py);
  :class:`PolicyFile` carries the name and their count, and an unknown name is refused.

Files written before: ``python -m agents.convert_policy --trust FILE.zip`` (it unpickles: trusted
files only).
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

from freepistonstart.agents.stroke_features import feature_count
from lg_env import atomic_files

NORMALIZER_FORMAT = "freepistonstart-vecnormalize/1"
REMOVED = ":removed:"          # marks a data entry whose pickled object save_policy dropped
# policy_kwargs that do not change the deterministic actor of an MlpPolicy.
_PLAIN_POLICY_KWARGS = frozenset(
    ("net_arch", "ortho_init", "log_std_init", "share_features_extractor", "optimizer_kwargs"))
_PARAMETER_PREFIXES = ("mlp_extractor.policy_net.", "mlp_extractor.value_net.", "action_net.",
                       "value_net.", "log_std")
_ACTOR_LAYER = re.compile(r"mlp_extractor\.policy_net\.(\d+)\.weight$")
_MLP_POLICY = "stable_baselines3.common.policies.ActorCriticPolicy"
# The most read of each file (bytes), far above what any MlpPolicy here needs (data ~6 kB,
# policy.pth ~0.25 MB) and far below what exhausts memory: a small zip can inflate to gigabytes.
MAX_READ_BYTES = {"data": 1 << 20, "policy.pth": 64 << 20, "statistics": 1 << 20}

Layer = tuple[np.ndarray, np.ndarray, str]      # (weight, bias, activation after it)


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
    layers: list[Layer]
    input_size: int               # observation size x frame_stack (+ extra features)
    discrete: bool                # logits of a Categorical (argmax), else a Gaussian's mean
    n_outputs: int
    frame_stack: int
    normalizer: ObsNormalizer | None
    features: str | None = None   # extra inputs after the stack (agents/stroke_features.py)
    n_features: int = 0


def read_state_dict(path: Path) -> dict[str, np.ndarray]:
    """The policy's parameters (``policy.pth``) as numpy arrays, tensors only."""
    with _open_zip(path) as z:
        return _read_weights(z, path)


def read_policy(path: str | Path) -> PolicyFile:
    """A policy zip (and its normalisation statistics) without executing anything in them."""
    path = Path(path)
    if not path.is_file():
        raise PolicyLoadError(f"PPO policy file not found: {path} (train one with "
                              "`python train.py` and pass its .zip)")
    with _open_zip(path) as z:
        data = _read_data(z, path)
        state = _read_weights(z, path)
    _check_mlp_policy(data, state, path)
    layers = _actor_layers(state, path)
    input_size, n_outputs = layers[0][0].shape[1], layers[-1][0].shape[0]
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
    return PolicyFile(path, layers, input_size, "log_std" not in state, n_outputs, frame_stack,
                      _read_normalizer(path, data), features, n_features)


def save_policy(model, path: Path) -> None:
    """``model.save(path)`` with no pickled object left in the zip, and the VecNormalize
    statistics of the model's environment (if any) as ``<stem>_vecnormalize.json``; each file
    appears whole or not at all (lg_env.atomic_files)."""
    path = Path(path)
    with atomic_files.replaced(path) as tmp:
        model.save(tmp)
        strip_pickles(tmp, {"observation_space": model.observation_space,
                            "action_space": model.action_space,
                            "policy_class": model.policy_class})
    vn = model.get_vec_normalize_env()
    if vn is not None:
        ObsNormalizer.from_vecnormalize(vn).write(vecnormalize_path(path))


def strip_pickles(path: Path, known: Mapping[str, Any]) -> list[str]:
    """Rewrite a policy zip with every pickled entry of ``data`` replaced by a plain
    description (spaces and classes from ``known``, the objects themselves); every other
    member is copied byte for byte. Returns the keys replaced."""
    with _open_zip(path) as z:
        data = _read_data(z, path)
        members = [(info, z.read(info)) for info in z.infolist()]
    replaced = [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]
    for key in replaced:
        data[key] = _describe(known.get(key), data[key][":type:"])
    with atomic_files.replaced(path) as tmp:
        with zipfile.ZipFile(tmp, "w") as out:
            for info, content in members:
                out.writestr(info, json.dumps(data, indent=4) if info.filename == "data"
                             else content)
    return replaced


# --- reading ----------------------------------------------------------------------------------
def _open_zip(path: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as err:
        raise PolicyLoadError(f"cannot load PPO policy {path}: not a stable-baselines3 PPO zip "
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
        raise PolicyLoadError(f"cannot load PPO policy {path}: its {name} is larger than "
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
        raise PolicyLoadError(f"cannot load PPO policy {path}: not a stable-baselines3 PPO zip "
                              f"({type(err).__name__}: {err})") from None
    if not isinstance(data, dict):
        raise PolicyLoadError(f"cannot load PPO policy {path}: its 'data' is not a JSON object")
    return data


def _read_weights(z: zipfile.ZipFile, path: Path) -> dict[str, np.ndarray]:
    try:
        import torch
    except ImportError:
        raise PolicyLoadError("loading a PPO policy needs torch: "
                              'pip install torch==2.13.0 -e ".[train]"') from None
    try:
        blob = _read_member(z, "policy.pth", path)
    except (KeyError, zipfile.BadZipFile) as err:
        raise PolicyLoadError(f"cannot load PPO policy {path}: no policy.pth in it "
                              f"({type(err).__name__}: {err})") from None
    try:
        state = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as err:    # torch raises UnpicklingError, RuntimeError, EOFError, ...
        raise PolicyLoadError(f"cannot load PPO policy {path}: its policy.pth is not a plain "
                              "file of tensors and is not unpickled (that could run code) "
                              f"({type(err).__name__}: {str(err).splitlines()[0]})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise PolicyLoadError(f"cannot load PPO policy {path}: policy.pth is not a state dict")
    return {k: v.detach().cpu().numpy() for k, v in state.items()}


def _check_mlp_policy(data: Mapping[str, Any], state: Mapping[str, np.ndarray],
                      path: Path) -> None:
    """Only SB3's MlpPolicy with the default activation: what _actor_layers can copy."""
    policy_class = data.get("policy_class")
    if isinstance(policy_class, dict) and policy_class.get("class", _MLP_POLICY) != _MLP_POLICY:
        raise PolicyLoadError(f"{path}: policy class {policy_class['class']} is not SB3's "
                              "MlpPolicy (ActorCriticPolicy)")
    if isinstance(policy_class, dict) and ":serialized:" in policy_class and not str(
            policy_class.get("__init__", "")).startswith("<function ActorCriticPolicy.__init__"):
        raise PolicyLoadError(f"{path}: the policy class is not SB3's MlpPolicy "
                              "(ActorCriticPolicy)")
    kwargs = data.get("policy_kwargs", {})
    if not isinstance(kwargs, dict) or ":serialized:" in kwargs or REMOVED in kwargs:
        raise PolicyLoadError(f"{path}: policy_kwargs hold Python objects (e.g. an activation_fn "
                              "class); only MlpPolicy with its default tanh activation is read")
    unknown = sorted(set(kwargs) - _PLAIN_POLICY_KWARGS)
    if unknown:
        raise PolicyLoadError(f"{path}: policy_kwargs {unknown} are not read; supported: "
                              f"{sorted(_PLAIN_POLICY_KWARGS)}")
    extra = sorted(k for k in state if not k.startswith(_PARAMETER_PREFIXES))
    if extra:
        raise PolicyLoadError(f"{path}: parameters {extra[:3]} are not those of an MlpPolicy")


def _actor_layers(state: Mapping[str, np.ndarray], path: Path) -> list[Layer]:
    """mlp_extractor.policy_net (Linear, Tanh, Linear, Tanh, ...) then action_net (Linear)."""
    indices = sorted(int(m.group(1)) for k in state if (m := _ACTOR_LAYER.match(k)))
    if indices != list(range(0, 2 * len(indices), 2)) or "action_net.weight" not in state:
        raise PolicyLoadError(f"{path}: the actor is not a Linear/Tanh stack of an MlpPolicy")
    names = [f"mlp_extractor.policy_net.{i}" for i in indices] + ["action_net"]
    layers: list[Layer] = []
    for n, name in enumerate(names):
        w = state[f"{name}.weight"].astype(np.float32)
        b = state[f"{name}.bias"].astype(np.float32)
        chained = not layers or layers[-1][0].shape[0] == w.shape[1]
        if w.ndim != 2 or b.shape != (w.shape[0],) or not chained:
            raise PolicyLoadError(f"{path}: layer {name} has inconsistent shapes")
        layers.append((w, b, "tanh" if n < len(names) - 1 else "linear"))
    return layers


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
            f"if you trust it, convert it: python -m agents.convert_policy --trust {path}")
    if data.get("vecnormalize") is True:
        raise PolicyLoadError(f"{path} was trained with VecNormalize but {stats.name} is missing "
                              "next to it")
    return None


# --- writing ----------------------------------------------------------------------------------
def _describe(obj: Any, type_name: str) -> dict[str, Any]:
    """A plain-JSON stand-in for a pickled data entry."""
    from gymnasium import spaces

    if isinstance(obj, spaces.Box):
        return {"space": "Box", "shape": list(obj.shape), "dtype": str(obj.dtype),
                "low": obj.low.tolist(), "high": obj.high.tolist()}
    if isinstance(obj, spaces.Discrete):
        return {"space": "Discrete", "n": int(obj.n), "start": int(obj.start)}
    if isinstance(obj, type):
        return {"class": f"{obj.__module__}.{obj.__qualname__}"}
    return {":type:": type_name, REMOVED: "a pickled object, not needed to act"}
