"""stable-baselines3 adapter for the batched FreePistonStart environment.

SB3 does not take Gymnasium vector envs; this wraps :class:`FreePistonStartVectorEnv` (in
``SAME_STEP`` autoreset mode) as an SB3 ``VecEnv`` that behaves like ``DummyVecEnv`` over single
``gym.make`` environments, step for step (tests/test_vector.py checks it):

    from stable_baselines3 import PPO
    from lg_env.envs.sb3_vec import make_sb3_vec_env
    venv = make_sb3_vec_env("FreePistonStart-v0", n_envs=64, seed=0)
    PPO("MlpPolicy", venv, seed=0).learn(100_000)

SB3 conventions: ``seed(s)`` gives sub-env i the seed s + i at the next ``reset()``; infos are a
list of dicts (the single env's keys, plus ``"TimeLimit.truncated"``, and on an episode end the
last step's info with ``"terminal_observation"``; the new episode's reset info is in
``reset_infos``); rewards are float32 and ``dones = terminated | truncated``.
"""

from __future__ import annotations

import importlib
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from lg_env.envs.fields import info_pairs
from lg_env.envs.vector import FreePistonStartVectorEnv

_PAIRS = frozenset(info_pairs())
_VECTOR_ENTRY = f"{FreePistonStartVectorEnv.__module__}:{FreePistonStartVectorEnv.__name__}"


def info_rows(info: dict[str, Any], rows: Sequence[int] | None = None) -> list[dict[str, Any]]:
    """Gymnasium vector info (key -> array) -> one dict of Python values per sub-env."""
    keys = [k for k in info if not k.startswith("_") and k not in ("final_obs", "final_info")]
    columns = []
    for key in keys:
        values = info[key] if rows is None else info[key][rows]
        values = values.tolist()
        if key in _PAIRS:   # a tuple in the single env, e.g. (p1, p2)
            values = [tuple(v) for v in values]
        columns.append(values)
    return [dict(zip(keys, row)) for row in zip(*columns)]


class FreePistonStartSB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over a :class:`FreePistonStartVectorEnv` (all sub-envs in one call)."""

    def __init__(self, venv: FreePistonStartVectorEnv) -> None:
        if not isinstance(venv, FreePistonStartVectorEnv):
            raise TypeError(f"expected a FreePistonStartVectorEnv, got {type(venv).__name__}; "
                            "use make_sb3_vec_env(env_id, n_envs, seed)")
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError("the SB3 adapter needs autoreset_mode=AutoresetMode.SAME_STEP "
                             "(SB3 expects the terminal observation in the ending step)")
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # --- the VecEnv interface ----------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Reset every sub-env with the seeds/options set by ``seed()`` / ``set_options()``."""
        options: dict[str, Any] = {}
        per_env = [dict(o or {}) for o in self._options]
        unknown = {k for o in per_env for k in o} - {"x0_mm"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; FreePistonStart takes "
                             "only 'x0_mm'")
        if any("x0_mm" in o for o in per_env):
            options["x0_mm"] = [o.get("x0_mm") for o in per_env]
        obs, info = self.venv.reset(seed=list(self._seeds), options=options or None)
        self.reset_infos = info_rows(info)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv._raw_actions(actions)   # the vector env's check, raised here at the call
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async(actions)")
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos = info_rows(info)
        ended = np.flatnonzero(dones)
        if ended.size:
            finals = info_rows(info["final_info"], ended)
            for i, final in zip(ended, finals):
                self.reset_infos[i] = infos[i]   # the top-level info of a reset sub-env
                final["terminal_observation"] = info["final_obs"][i]
                infos[i] = final
        time_limit = (truncated & ~terminated).tolist()
        for row, flag in zip(infos, time_limit):
            row["TimeLimit.truncated"] = flag
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return list(self.venv.get_attr(attr_name, list(self._get_indices(indices))))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        rows = list(self._get_indices(indices))
        self.venv.set_attr(attr_name, [value] * len(rows), rows)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Supported: ``get_wrapper_attr(name)`` and ``render()`` (per sub-env)."""
        rows = list(self._get_indices(indices))
        if method_name == "get_wrapper_attr":
            return self.get_attr(*method_args, indices=rows)
        if method_name == "render":
            frames = self.venv.render()
            return [None if frames is None else frames[i] for i in rows]
        raise AttributeError(f"env_method({method_name!r}) is not available on the batched "
                             "FreePistonStart env (its sub-envs are rows of compiled arrays); "
                             "use DummyVecEnv over gym.make() for arbitrary methods")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]   # sub-envs are not gym.Env objects


def make_sb3_vec_env(env_id: str, n_envs: int, seed: int | None = None, *,
                     monitor: bool = True, **env_kwargs: Any) -> VecEnv:
    """Batched FreePistonStart as an SB3 VecEnv (wrapped in VecMonitor unless monitor=False).

    ``env_id`` is a registered FreePistonStart id; ``env_kwargs`` are the environment's
    keyword arguments. ``seed``: sub-env i is seeded with seed + i at the first reset, as
    SB3's ``make_vec_env``.
    """
    module, _, name = env_id.rpartition(":")
    if module:   # "package:Env-v0", as gym.make accepts
        importlib.import_module(module)
    entry = gym.spec(name).vector_entry_point
    if entry not in (FreePistonStartVectorEnv, _VECTOR_ENTRY):
        raise ValueError(f"{env_id} is not a FreePistonStart environment id (its vector entry "
                         f"point is {entry!r}); use SB3's make_vec_env for other environments")
    venv = gym.make_vec(name, num_envs=n_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
    env: VecEnv = FreePistonStartSB3VecEnv(venv.unwrapped)
    if seed is not None:
        env.seed(seed)
    return VecMonitor(env) if monitor else env
