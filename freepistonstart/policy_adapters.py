"""Any policy as a starter (agents/base.py's interface: ``name``, ``reset()``, ``act(obs, info)``),
so that freepistonstart.benchmark runs it as it runs the shipped starters.

Accepted, in the order they are recognised (:func:`as_starter`):

* a stable-baselines3 or sb3-contrib model of any algorithm (anything with ``predict`` and an
  ``observation_space``): acts by ``predict(obs, state, episode_start, deterministic=True)``;
  the recurrent state a recurrent model returns (RecurrentPPO) is carried from step to step
  and dropped at every reset, ``episode_start`` is True on an episode's first step only;
* a ``torch.nn.Module``: called as is (put it in ``eval()`` mode yourself if it has dropout or
  batch norm) under ``torch.no_grad()`` on the observation as a float32 tensor of shape
  (n,), its output the action;
* an object with ``reset()`` and ``act(obs, info)`` (a starter; one with ``for_plant(config,
  drive)`` is bound to each scenario's nominal plant and drive, as the shipped learned ones);
* a callable ``(obs, info) -> action``.

The action is the environment's: the phase-current set point as a fraction of the current
limit, one value in [-1, 1] (clipped by the environment). Anything else is a TypeError of one
line naming what was given and what is accepted.

The observation a policy acts on (:func:`observation_of`) is read from its observation space's
shape where it has one (an SB3 model's ``observation_space``, a module's first linear layer, an
``observation_space`` / ``observation_size`` / ``observation`` attribute): (6,) the full
observation, (3,) the rig's, (1,) the encoder's. A policy without one is taken to act on the
full observation. ``"any"``: the policy takes every observation (it reads what it needs).

A policy named ``module:attribute`` (:func:`load_reference`, ``evaluate.py --policy``) is
imported by that module name, which runs the module's code; the attribute may be any of the
above, or a class, instantiated with no arguments. For Ray workers a policy travels as a
:class:`PolicyPayload`: a reference is imported again by name on the worker, an SB3 model goes
through its own ``save`` / ``load``, a torch module through ``torch.save``, any other object
through pickle, which names functions and classes by their module: each must be importable by
that name on every worker (not ``__main__``, not a lambda or a local function).
"""

from __future__ import annotations

import importlib
import io
import pickle
import sys
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from lg_env.envs.fields import OBSERVATIONS, obs_size

# observation size -> the observation of that size: 6 "full", 3 "rig", 1 "encoder"
OBSERVATION_BY_SIZE: dict[int, str] = {obs_size(name): name for name in OBSERVATIONS}
ANY_OBSERVATION = "any"
ACCEPTED = ("a callable (obs, info) -> action, an object with reset() and act(obs, info), a "
            "stable-baselines3 / sb3-contrib model, a torch.nn.Module, or 'module:attribute' "
            "naming one of these")


class PolicyReferenceError(ValueError):
    """A ``module:attribute`` that does not name a loadable policy: one line for the user."""


def qualified_name(obj: Any) -> str:
    kind = obj if isinstance(obj, type) else type(obj)
    return f"{kind.__module__}.{kind.__qualname__}"


def is_sb3_model(policy: Any) -> bool:
    """A stable-baselines3 / sb3-contrib model (BaseAlgorithm), or anything that predicts like
    one: a ``predict`` method and an ``observation_space``."""
    return (not isinstance(policy, type) and callable(getattr(policy, "predict", None))
            and hasattr(policy, "observation_space"))


def is_torch_module(policy: Any) -> bool:
    torch = sys.modules.get("torch")     # a torch module exists only if torch was imported
    return torch is not None and isinstance(policy, torch.nn.Module)


def is_starter_like(policy: Any) -> bool:
    return (not isinstance(policy, type) and callable(getattr(policy, "reset", None))
            and callable(getattr(policy, "act", None)))


def kind_of(policy: Any) -> str:
    """"sb3", "torch", "starter" or "callable"; TypeError of one line for anything else."""
    if is_sb3_model(policy):
        return "sb3"
    if is_torch_module(policy):
        return "torch"
    if is_starter_like(policy):
        return "starter"
    if callable(policy) and not isinstance(policy, type):
        return "callable"
    what = (f"the class {qualified_name(policy)} (pass an instance)" if isinstance(policy, type)
            else f"{qualified_name(policy)}")
    raise TypeError(f"policy must be {ACCEPTED}; got {what}")


def observation_from_size(size: int, where: str) -> str:
    if size not in OBSERVATION_BY_SIZE:
        sizes = ", ".join(f"({n},) {name}" for n, name in OBSERVATION_BY_SIZE.items())
        raise ValueError(f"{where} has {size} inputs; the benchmark's observations are {sizes}")
    return OBSERVATION_BY_SIZE[size]


def observation_of(policy: Any) -> str:
    """The observation ("full", "rig", "encoder", "any") a policy acts on, from the shape of
    its observation space (module docstring); "full" where it declares none."""
    declared = getattr(policy, "observation", None)
    if isinstance(declared, str) and (declared in OBSERVATIONS or declared == ANY_OBSERVATION):
        return declared
    space = getattr(policy, "observation_space", None)
    shape = getattr(space, "shape", None)
    if shape is not None:
        if len(shape) != 1:
            raise ValueError(f"the policy's observation space has shape {tuple(shape)}; the "
                             "benchmark's observations are flat vectors")
        return observation_from_size(int(shape[0]), "the policy's observation space")
    size = getattr(policy, "observation_size", None)
    if isinstance(size, int):
        return observation_from_size(size, "the policy's observation_size")
    if is_torch_module(policy):
        first = next((m for m in policy.modules() if hasattr(m, "in_features")), None)
        if first is not None:
            return observation_from_size(int(first.in_features), "the module's first layer")
    return "full"


# --- the adapters -----------------------------------------------------------------------------
class CallableStarter:
    """A callable ``(obs, info) -> action``: no state of its own to reset."""

    def __init__(self, policy: Callable[[np.ndarray, dict], Any], name: str,
                 observation: str) -> None:
        self.policy, self.name, self.observation = policy, name, observation

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray, info: dict | None = None) -> Any:
        return self.policy(obs, info)


class ObjectStarter:
    """An object with ``reset()`` and ``act(obs, info)``, under the name given."""

    def __init__(self, policy: Any, name: str, observation: str) -> None:
        self.policy, self.name, self.observation = policy, name, observation

    def reset(self) -> None:
        self.policy.reset()

    def act(self, obs: np.ndarray, info: dict | None = None) -> Any:
        return self.policy.act(obs, info)

    def for_plant(self, config, drive) -> "ObjectStarter":
        """The policy bound to a scenario's nominal plant and drive, if it takes them."""
        bind = getattr(self.policy, "for_plant", None)
        return self if bind is None else ObjectStarter(bind(config, drive), self.name,
                                                       self.observation)


class SB3Starter:
    """An SB3 / sb3-contrib model through ``predict``, deterministic, its recurrent state (if
    it returns one) kept across the steps of an episode."""

    def __init__(self, model: Any, name: str, observation: str) -> None:
        self.model, self.name, self.observation = model, name, observation
        self.reset()

    def reset(self) -> None:
        self._state: Any = None
        self._start = True

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        action, self._state = self.model.predict(
            obs, state=self._state, episode_start=np.array([self._start]), deterministic=True)
        self._start = False
        return np.asarray(action).reshape(-1)


class TorchStarter:
    """A ``torch.nn.Module``: observation tensor (float32, shape (n,)) in, action tensor out."""

    def __init__(self, module: Any, name: str, observation: str) -> None:
        self.module, self.name, self.observation = module, name, observation

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        import torch
        with torch.no_grad():
            out = self.module(torch.as_tensor(np.asarray(obs), dtype=torch.float32))
        return np.asarray(out.detach().cpu().numpy(), dtype=np.float32).reshape(-1)


ADAPTERS: dict[str, type] = {"sb3": SB3Starter, "torch": TorchStarter, "starter": ObjectStarter,
                             "callable": CallableStarter}


def default_name(policy: Any) -> str:
    """``policy:<its name>``: apart from the shipped starters' names, so that a row of yours
    ranked into the leaderboard (lg_env.tools.leaderboard --add) is never taken for a shipped
    one."""
    label = getattr(policy, "name", None)
    if not isinstance(label, str) or not label:
        label = getattr(policy, "__name__", None) or type(policy).__name__
    return f"policy:{label}"


def as_starter(policy: Any, name: str | None = None, observation: str | None = None) -> Any:
    """The policy behind the starter interface (module docstring); ``observation`` (default:
    :func:`observation_of`) is the observation it acts on, kept as ``.observation``."""
    kind = kind_of(policy)
    needs = observation or observation_of(policy)
    if needs not in OBSERVATIONS and needs != ANY_OBSERVATION:
        raise ValueError(f"observation must be one of {', '.join(OBSERVATIONS)} or "
                         f"{ANY_OBSERVATION!r}, got {needs!r}")
    return ADAPTERS[kind](policy, name or default_name(policy), needs)


# --- module:attribute ---------------------------------------------------------------------------
def load_reference(text: str) -> Any:
    """The object ``module:attribute`` names (``attribute`` may be dotted), its module imported
    by name; a class is instantiated with no arguments. PolicyReferenceError, one line, if it
    is not one."""
    module_name, sep, attribute = text.partition(":")
    if not sep or not module_name or not attribute:
        raise PolicyReferenceError(f"policy reference must be module:attribute (e.g. "
                                   f"my_agents:policy), got {text!r}")
    try:
        obj: Any = importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        raise PolicyReferenceError(
            f"policy {text}: cannot import module {module_name!r} ({err}); it is imported by "
            "name: put its folder on PYTHONPATH or install it (Ray workers import it the same "
            "way)") from None
    except Exception as err:  # noqa: BLE001  (the user's module: any error it raises is theirs)
        raise PolicyReferenceError(f"policy {text}: importing {module_name!r} raised "
                                   f"{type(err).__name__}: {err}") from None
    for part in attribute.split("."):
        if not hasattr(obj, part):
            raise PolicyReferenceError(f"policy {text}: {module_name!r} has no attribute "
                                       f"{attribute!r}")
        obj = getattr(obj, part)
    if isinstance(obj, type):
        try:
            obj = obj()
        except Exception as err:  # noqa: BLE001  (their class)
            raise PolicyReferenceError(f"policy {text}: {attribute}() raised "
                                       f"{type(err).__name__}: {err}") from None
    kind_of(obj)       # a TypeError now, not on a worker
    return obj


# --- to a Ray worker ----------------------------------------------------------------------------
@dataclass(frozen=True)
class PolicyPayload:
    """A policy as a Ray worker rebuilds it: ``how`` "reference" (``data`` the module:attribute
    text, imported again), "sb3" (the bytes of ``model_class``'s ``save``), "torch"
    (``torch.save`` bytes) or "pickle"; ``name`` and ``observation`` as the driver's adapter."""

    how: str
    data: str | bytes
    name: str
    observation: str
    model_class: str | None = None     # module:qualname of an SB3 model's class

    def key(self) -> tuple:
        return (self.how, self.data, self.name, self.observation, self.model_class)

    def load(self) -> Any:
        """The policy object again (in the worker)."""
        if self.how == "reference":
            return load_reference(str(self.data))
        if self.how == "sb3":
            module_name, _, qualname = str(self.model_class).partition(":")
            cls: Any = importlib.import_module(module_name)
            for part in qualname.split("."):
                cls = getattr(cls, part)
            return cls.load(io.BytesIO(self.data), device="cpu")
        if self.how == "torch":
            import torch
            # bytes this evaluation's own process wrote a moment ago, not a file from elsewhere
            return torch.load(io.BytesIO(self.data), weights_only=False)
        return pickle.loads(self.data)  # noqa: S301  (as above: written by the driver)

    def starter(self) -> Any:
        return as_starter(self.load(), self.name, self.observation)


def payload_of(policy: Any, starter: Any, reference: str | None = None) -> PolicyPayload:
    """What a Ray worker needs to rebuild ``starter`` (the adapter of ``policy``); ValueError,
    one line, for a policy that cannot be sent (defined in ``__main__``, a lambda, a local
    function), with what to do instead."""
    name, needs = starter.name, starter.observation
    if reference is not None:
        return PolicyPayload("reference", reference, name, needs)
    kind = kind_of(policy)
    if kind == "sb3":
        cls = type(policy)
        buffer = io.BytesIO()
        policy.save(buffer)
        return PolicyPayload("sb3", buffer.getvalue(), name, needs,
                             f"{cls.__module__}:{cls.__qualname__}")
    # a function's module, or its class's: pickle names either by it
    modules = {getattr(policy, "__module__", None), type(policy).__module__}
    if "__main__" in modules:
        raise ValueError(f"policy {name} is defined in __main__ (a script or a notebook): Ray "
                         "workers import a policy by its module's name; put it in a module "
                         "importable by name, pass 'module:attribute', or use workers=1")
    try:
        if kind == "torch":
            import torch
            buffer = io.BytesIO()
            torch.save(policy, buffer)
            return PolicyPayload("torch", buffer.getvalue(), name, needs)
        return PolicyPayload("pickle", pickle.dumps(policy), name, needs)
    except (pickle.PicklingError, AttributeError, TypeError) as err:
        raise ValueError(f"policy {name} cannot be sent to Ray workers ({err}); define it at "
                         "the top level of a module importable by name, pass "
                         "'module:attribute', or use workers=1") from None
