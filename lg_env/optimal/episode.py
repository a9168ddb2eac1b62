"""One episode to optimise: the environment made from its id and kwargs, reset with a seed.

The oracle works on what ``env.reset(seed=N)`` leaves behind: the state, plant and task arrays
(``S``, ``P``, ``T``), the substeps per control period and the control period. For a randomised
scenario the plant is the one this seed draws. Bad input raises :class:`OracleInputError` with
one line naming the field and what is allowed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Mapping

import gymnasium as gym
import numpy as np

from lg_env.envs import task
from lg_env.optimal.bound import DEFAULT_LEAK_ALLOWANCE, LowerBound, lower_bound

import lg_env

SEED_RANGE = (0, 2**32 - 1)


class OracleInputError(ValueError):
    """Bad input to the oracle: reported as one line, never a traceback."""


@dataclass
class Episode:
    """The arrays of one reset episode (copies: the environment can be stepped meanwhile)."""

    env_id: str
    env_kwargs: dict[str, Any]
    seed: int
    env: gym.Env = field(repr=False)
    S0: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)
    T: np.ndarray = field(repr=False)
    n_substeps: int
    control_period_s: float
    x0_mm: float               # the start position this seed drew

    @property
    def time_limit_s(self) -> float:
        return self.env.unwrapped.time_limit_s

    @property
    def window_mm(self) -> tuple[float, float]:
        """The TDC window as the compiled task holds it (m, back to mm: 35.5 reads
        35.50000000000001). The oracle, its bound and its energy-shaping start were computed
        from this value; the shipped solutions stay bit for bit reproducible with it."""
        T = self.T
        return float(T[task.T_WIN_LO]) * 1e3, float(T[task.T_WIN_HI]) * 1e3

    @property
    def max_steps(self) -> int:
        return int(round(self.time_limit_s / self.control_period_s))

    def lower_bound(self, leak_allowance: float = DEFAULT_LEAK_ALLOWANCE) -> LowerBound:
        """T_lb of this episode (lg_env.optimal.bound): its own plant, commutation and drive,
        from its start position into its window."""
        u = self.env.unwrapped
        lo, hi = self.window_mm
        return lower_bound(u.config, u.commutation, self.x0_mm * 1e-3, (lo * 1e-3, hi * 1e-3),
                           leak_allowance=leak_allowance, drive=u.drive)


def check_env_id(env_id: str) -> None:
    if env_id not in lg_env.ENV_IDS:
        raise OracleInputError(f"env: unknown environment id {env_id!r}; known: "
                               f"{', '.join(lg_env.ENV_IDS)}")


def check_seed(seed: Any) -> int:
    lo, hi = SEED_RANGE
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not lo <= seed <= hi:
        raise OracleInputError(f"seed must be an integer in [{lo}, {hi}], got {seed!r}")
    return int(seed)


def parse_env_kwargs(text: str | None) -> dict[str, Any]:
    """--env-kwargs: a JSON object of keyword arguments for gym.make (e.g. a plant override)."""
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise OracleInputError(f"env-kwargs is not valid JSON ({err.msg}); give an object such "
                               "as '{\"plant\": {\"bus_voltage\": 60}}'") from None
    if not isinstance(value, dict):
        raise OracleInputError(f"env-kwargs must be a JSON object, got {type(value).__name__}")
    return value


def make_episode(env_id: str, seed: int, env_kwargs: Mapping[str, Any] | None = None,
                 env: gym.Env | None = None) -> Episode:
    """Make the environment (or reuse ``env``, made from the same id and kwargs), reset it with
    the seed and copy its arrays."""
    check_env_id(env_id)
    seed = check_seed(seed)
    kwargs = dict(env_kwargs or {})
    if kwargs.get("action_type", "continuous") != "continuous":
        raise OracleInputError("env-kwargs: the oracle optimises the continuous action space; "
                               "action_type must be 'continuous'")
    if env is None:
        try:
            env = gym.make(env_id, **kwargs)
        except (ValueError, TypeError) as err:
            raise OracleInputError(f"env-kwargs: {err}") from None
    u = env.unwrapped
    _, info = env.reset(seed=seed)
    ep = Episode(env_id=env_id, env_kwargs=kwargs, seed=seed, env=env, S0=u.S.copy(),
                 P=u.P.copy(), T=u.T.copy(), n_substeps=int(u.n_substeps),
                 control_period_s=float(u.control_period_s),
                 x0_mm=float(info["position_mm"]))
    return ep
