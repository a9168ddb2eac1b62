"""FreePistonStart, natively batched: N plants stepped in one compiled call.

    envs = gym.make_vec("FreePistonStart-v0", num_envs=256)      # uses this class
    obs, info = envs.reset(seed=0)                               # sub-env i seeded with 0 + i
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())

Each sub-environment is row i of the packed arrays ``S`` (N x N_STATE), ``P`` (N x N_PARAMS) and
``T`` (N x N_TASK), stepped by the single environment's compiled ``task_step``; so sub-env i
follows exactly the trajectory of ``gym.make(id)`` reset with the same seed and fed the same
actions (tests/test_vector.py checks this against ``SyncVectorEnv``). Resets (rare: once per
episode) run the single environment's own ``reset`` on a template instance with sub-env i's
random generator, so the start-state distribution and the domain randomisation cannot drift.

Autoreset follows Gymnasium 1.x (``metadata["autoreset_mode"]``): ``NEXT_STEP`` (Gymnasium's
default; the step after an episode end resets that sub-env and returns its first observation with
reward 0), ``SAME_STEP`` (reset at once; the last observation and info are in
``info["final_obs"]`` / ``info["final_info"]``; used by the stable-baselines3 adapter, which needs
them in the same step) or ``DISABLED`` (``reset(options={"reset_mask": mask})``).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit, prange

from lg_env.envs import fields
from lg_env.envs import task
from lg_env.envs.freepiston_start import FreePistonStartEnv
from lg_env.envs.sensing import Sensors
from lg_env.plant import layout
from lg_env.plant.borrowed import borrowed

# outcome code -> info["failure"] (None when the step did not fail)
_FAILURES = np.array([task.FAILURE_NAMES.get(code) for code in range(task.TRUNCATED + 1)],
                     dtype=object)
_MASK_KEYS = tuple("_" + k for k in fields.INFO_KEYS)
# Attributes that differ between sub-environments (get_attr returns the row's value).
_PER_ENV = ("S", "P", "T", "config", "np_random", "np_random_seed")

# Module globals, so that numba compiles them into step_batch. The info matrix M
# (task.N_INFO x num_envs) has the single env's info rows (task.I_*).
task_step = task.task_step
info_column = task.write_info

# Not cached on disk: numba's cache would not notice changes in task.py or lg_env/plant (it only
# checks this file), and stale physics would silently break the equality with the single env.


def _step_batch(S, P, T, actions, active, discrete, n_substeps, obs, outcome, rewards,
                terminated, truncated, M) -> int:
    """One control step of every active row, exactly as FreePistonStartEnv.step.

    actions: raw float64 actions, checked and clipped here as the single env does; returns the
    index of the first invalid action (nothing is stepped then), or -1. Inactive rows (about to
    be reset) get outcome RUNNING and zero reward. Writes obs, outcome, rewards, flags and the
    info matrix M. Rows are independent: compiled with parallel=True, the stepping loop runs on
    numba's threads (prange is range otherwise), with the same numbers.
    """
    S, P, T, M = borrowed(S), borrowed(P), borrowed(T), borrowed(M)   # rows without refcounts
    n = S.shape[0]
    a = np.empty(n)
    for e in range(n):
        x = actions[e]
        if discrete:
            if not (x == 0.0 or x == 1.0 or x == 2.0):
                return e
            a[e] = x - 1.0
        else:
            if not np.isfinite(x):
                return e
            a[e] = min(max(x, -1.0), 1.0)
    for e in prange(n):
        if active[e]:
            o, r_task, r_shaping = task_step(S[e], P[e], T[e], a[e], n_substeps, obs[e])
        else:
            o, r_task, r_shaping = task.RUNNING, 0.0, 0.0
        outcome[e] = o
        rewards[e] = r_task + r_shaping
        terminated[e] = o != task.RUNNING and o != task.TRUNCATED
        truncated[e] = o == task.TRUNCATED
        info_column(S[e], P[e], o, r_task, r_shaping, M, e)
    return -1


step_batch = njit(cache=False, error_model="numpy")(_step_batch)
step_batch_parallel = njit(cache=False, error_model="numpy", parallel=True)(_step_batch)


@njit(cache=False, error_model="numpy")
def write_info_rows(S, P, outcome, rows, M) -> None:
    """Info column of every selected sub-env (after a reset: outcome RUNNING, no reward)."""
    for e in range(S.shape[0]):
        if rows[e]:
            info_column(S[e], P[e], outcome[e], 0.0, 0.0, M, e)


class FreePistonStartVectorEnv(VectorEnv):
    """``num_envs`` FreePistonStart environments stepped together (see the module docstring).

    Takes every keyword argument of :class:`FreePistonStartEnv` (validated by it, with the same
    errors) plus ``autoreset_mode`` and ``parallel`` (step the sub-envs on numba's threads:
    same numbers, ~2.4x on 2 cores at N = 256; default False, one thread). Info values are
    arrays over the sub-envs with ``"_key"``
    masks (Gymnasium's vector convention); ``info["pressure_bar"]`` is an (N, 2) float array
    where the single env gives a (p1, p2) tuple. Masks are shared and read-only.
    """

    def __init__(self, num_envs: int = 1, *,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 max_episode_steps: int | None = None, parallel: bool = False,
                 **env_kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if not isinstance(parallel, (bool, np.bool_)):
            raise ValueError(f"parallel must be True or False, got {parallel!r}")
        # parallel: step the rows on numba's threads (NUMBA_NUM_THREADS, default all cores).
        self._step_batch = step_batch_parallel if parallel else step_batch
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, "
                             f"got {autoreset_mode!r}") from None
        if max_episode_steps is not None:
            raise ValueError("max_episode_steps is not used by FreePistonStart: episodes are "
                             "truncated by the task itself; pass time_limit_s (seconds) instead")
        self.render_mode = env_kwargs.pop("render_mode", None)
        if self.render_mode == "human":
            raise ValueError("render_mode='human' is not supported by the batched environment; "
                             "use render_mode='rgb_array' or gym.make(...) for a window")
        # The template validates the arguments and provides spaces, settings and reset().
        self._template = FreePistonStartEnv(render_mode=self.render_mode, **env_kwargs)
        tpl, n = self._template, int(num_envs)
        self.num_envs = n
        self.metadata = {**FreePistonStartEnv.metadata, "render_modes": ["rgb_array"],
                         "autoreset_mode": self.autoreset_mode}
        self.single_observation_space = tpl.observation_space
        self.single_action_space = tpl.action_space
        self.observation_space = batch_space(tpl.observation_space, n)
        self.action_space = batch_space(tpl.action_space, n)
        self._discrete = tpl.action_type == "discrete"
        self.n_substeps = tpl.n_substeps

        self.S = np.zeros((n, layout.N_STATE))
        self.P = np.tile(tpl.P, (n, 1))
        self.T = np.tile(tpl.T, (n, 1))
        self.S[:] = tpl.S
        self.configs = [tpl.config] * n
        self._obs = np.zeros((n, tpl.observation_space.shape[0]), dtype=np.float32)
        # Sensing (lg_env/envs/sensing.py): the compiled step writes _raw, the sensor model
        # the observation; without sensing they are one array.
        ts = tpl._sensors
        self._sensors = None if ts is None else Sensors(
            ts.observation, ts.resolution_m, ts.delay, ts.noise_a, ts.offset_a, n)
        self._raw = self._obs if ts is None else np.zeros((n, tpl._raw.shape[0]), np.float32)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._seeds: list[int | None] = [None] * n
        self._outcome = np.zeros(n, dtype=np.int64)
        self._all = np.ones(n, dtype=bool)
        self._all.flags.writeable = False
        self._autoreset = np.zeros(n, dtype=bool)
        self._user_attrs: list[dict[str, Any]] = [{} for _ in range(n)]

    # --- Gymnasium VectorEnv API -----------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None):
        """Reset all sub-envs (or those in ``options["reset_mask"]``).

        ``seed``: None (keep each sub-env's generator, or draw one on first use), an int (sub-env
        i gets seed + i, as SyncVectorEnv) or a list of N ints/None. ``options["x0_mm"]``: a
        start position for all, or a sequence of N (None = drawn), as the single env's option.
        """
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be None, an int or a list of num_envs={n} seeds, "
                                 f"got a list of length {len(seeds)}")
        options = dict(options or {})
        mask = self._reset_mask(options.pop("reset_mask", None))
        x0 = options.pop("x0_mm", None)
        if x0 is not None and np.ndim(x0) == 0:
            x0 = [x0] * n
        if x0 is not None and len(x0) != n:
            raise ValueError(f"options['x0_mm'] must be a number or a sequence of num_envs={n} "
                             f"values, got length {len(x0)}")
        for i in np.flatnonzero(mask):
            row_options = dict(options)
            if x0 is not None and x0[i] is not None:
                row_options["x0_mm"] = x0[i]
            self._reset_row(int(i), seeds[i], row_options or None)
        self._autoreset[mask] = False
        self._outcome[mask] = task.RUNNING
        M = np.zeros((task.N_INFO, n))
        write_info_rows(self.S, self.P, self._outcome, mask, M)
        return self._obs.copy(), self._info_dict(M, self._outcome.copy(), mask)

    def step(self, actions):
        raw = self._raw_actions(actions)
        mode, n = self.autoreset_mode, self.num_envs
        if mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise RuntimeError(f"sub-envs {np.flatnonzero(self._autoreset).tolist()} ended; with "
                               "autoreset_mode=DISABLED reset them with "
                               "reset(options={'reset_mask': mask}) before stepping")
        resetting = self._autoreset if mode == AutoresetMode.NEXT_STEP else None
        active = ~resetting if resetting is not None else self._all
        rewards, M = np.empty(n), np.empty((task.N_INFO, n))
        terminated, truncated = np.empty(n, dtype=bool), np.empty(n, dtype=bool)
        bad = self._step_batch(self.S, self.P, self.T, raw, active, self._discrete,
                               self.n_substeps, self._raw, self._outcome, rewards, terminated,
                               truncated, M)
        if bad >= 0:
            what = "discrete action" if self._discrete else "action"
            allowed = "0, 1 or 2" if self._discrete else "finite"
            raise ValueError(f"{what} of sub-env {bad} must be {allowed}, got {raw[bad]}")
        if self._sensors is not None:
            rows = np.flatnonzero(active)
            commands = raw[rows] - 1.0 if self._discrete else np.clip(raw[rows], -1.0, 1.0)
            self._sensors.step_rows(rows, self._sensors.measure(
                self.S, self.P, self._raw, self._rngs, rows), commands, self._obs)
        if resetting is not None and resetting.any():   # NEXT_STEP: the episode ended last step
            self._reset_rows(resetting, M)
        ended = terminated | truncated
        extra: dict[str, Any] = {}
        if mode == AutoresetMode.SAME_STEP and ended.any():
            mask = ended.copy()
            mask.flags.writeable = False
            final_obs = np.full(n, None, dtype=object)
            for i in np.flatnonzero(ended):
                final_obs[i] = self._obs[i].copy()
            final_info = self._info_dict(M.copy(), self._outcome.copy(), mask)
            self._reset_rows(ended, M)
            extra = {"final_obs": final_obs, "_final_obs": mask, "final_info": final_info,
                     "_final_info": mask}
        self._autoreset = ended
        infos = self._info_dict(M, self._outcome, self._all)
        infos.update(extra)
        return self._obs.copy(), rewards, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            return None
        from lg_env.envs.rendering import draw_frame
        window = self._template.tdc_window_mm
        return tuple(draw_frame(self.S[i], self.P[i], window) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        self._template.close()

    # --- attributes per sub-env (used by the stable-baselines3 adapter) --------------------------
    @property
    def np_random(self) -> tuple[np.random.Generator | None, ...]:
        """Each sub-env's generator (None before its first reset), as SyncVectorEnv."""
        return tuple(self._rngs)

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:
        return tuple(self._seeds)

    def get_attr(self, name: str, indices: Sequence[int] | None = None) -> tuple[Any, ...]:
        """Per-sub-env values of an attribute (row values for S, P, T, config, np_random)."""
        rows = range(self.num_envs) if indices is None else list(indices)
        if name in ("S", "P", "T"):
            return tuple(getattr(self, name)[i] for i in rows)
        if name in _PER_ENV:
            source = {"config": self.configs, "np_random": self._rngs,
                      "np_random_seed": self._seeds}[name]
            return tuple(source[i] for i in rows)
        if any(name in attrs for attrs in self._user_attrs):
            missing = [i for i in rows if name not in self._user_attrs[i]]
            if missing:
                raise AttributeError(f"attribute {name!r} was not set on sub-envs {missing}")
            return tuple(self._user_attrs[i][name] for i in rows)
        if hasattr(self._template, name):
            return (getattr(self._template, name),) * len(rows)
        raise AttributeError(f"FreePistonStart has no attribute {name!r}")

    def set_attr(self, name: str, values: Any, indices: Sequence[int] | None = None) -> None:
        """Set a user attribute per sub-env (one value for all, or a list, one per index).

        The environment's own settings cannot be changed in place (they are packed into the
        compiled arrays at construction): make a new environment with the keyword instead.
        """
        if name in _PER_ENV or hasattr(self._template, name) or hasattr(self, name):
            raise AttributeError(f"cannot set FreePistonStart attribute {name!r} on a running "
                                 "batched env; create the environment with that keyword instead")
        rows = range(self.num_envs) if indices is None else list(indices)
        if not isinstance(values, (list, tuple)):
            values = [values] * len(rows)
        if len(values) != len(rows):
            raise ValueError(f"set_attr needs one value or one per sub-env ({len(rows)})")
        for i, value in zip(rows, values):
            self._user_attrs[i][name] = value

    # --- internals ---------------------------------------------------------------------------------
    def _reset_row(self, i: int, seed: int | None, options: dict | None) -> None:
        """Run the single env's reset with sub-env i's generator; copy the result into row i."""
        tpl, previous = self._template, self._rngs[i]
        if seed is None:
            tpl.np_random = previous   # None: drawn from OS entropy on first use, as gym.Env
        obs, _ = tpl.reset(seed=seed, options=options)
        self._rngs[i] = tpl.np_random
        if seed is not None or previous is None:
            self._seeds[i] = tpl.np_random_seed
        self.S[i], self.P[i], self.T[i] = tpl.S, tpl.P, tpl.T
        self.configs[i] = tpl.config
        self._obs[i] = obs
        if self._sensors is not None:
            self._raw[i] = tpl._raw
            self._sensors.copy_row(i, tpl._sensors)

    def _reset_mask(self, mask: Any) -> np.ndarray:
        if mask is None:
            return self._all
        if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_
                and mask.shape == (self.num_envs,)):
            raise ValueError(f"options['reset_mask'] must be a bool numpy array of shape "
                             f"({self.num_envs},), got {mask!r}")
        if not mask.any():
            raise ValueError("options['reset_mask'] must select at least one sub-env")
        return mask

    def _reset_rows(self, rows: np.ndarray, M: np.ndarray) -> None:
        """Autoreset: each selected sub-env restarts with its own generator (no new seed)."""
        for i in np.flatnonzero(rows):
            self._reset_row(int(i), None, None)
        self._outcome[rows] = task.RUNNING
        write_info_rows(self.S, self.P, self._outcome, rows, M)

    def _raw_actions(self, actions: Any) -> np.ndarray:
        """Batched actions -> float64 array of N (values checked and clipped in step_batch).
        The shape must be the action space's: (N, 1) for the Box, (N,) for MultiDiscrete."""
        n, shape = self.num_envs, self.action_space.shape
        if actions is None:
            raise ValueError(f"actions is None; expected an array of shape {shape}")
        try:
            arr = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"actions must be a numeric array of shape {shape}, "
                             f"got {actions!r}") from None
        if arr.shape != shape:
            raise ValueError(f"actions must have shape {shape}, got shape {arr.shape}")
        return np.ascontiguousarray(arr.reshape(n))

    @staticmethod
    def _info_dict(M: np.ndarray, outcome: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
        """The single env's info keys as arrays (views of M), each with a '_key' mask."""
        info = fields.batch_info(M, outcome == task.SUCCESS, _FAILURES[outcome])
        if mask.flags.writeable:
            mask = mask.copy()
            mask.flags.writeable = False
        info.update(dict.fromkeys(_MASK_KEYS, mask))
        return info
