"""Realistic sensing: what the controller is told about the plant, one control period at a time.

Shared by the single environment (one row) and the batched one (a row per sub-environment), so
that both give identical observations. The compiled step writes its observation from the true
state; when any sensing option is set, :class:`Sensors` rebuilds it from the state as the rig's
sensors would report it (SI inside, engineers' units only at the environment's keywords):

  position   x_m = r round(x / r)                  encoder of resolution r (r = 0: ideal)
  current    i_m = i + offset + std N(0, 1)         the drive's current feedback (the current
                                                   along the sector's pattern, from the phase-
                                                   current sensors); one normal draw per
                                                   measurement from the env's np_random, only
                                                   when std > 0 (so std = 0 draws nothing)
  delay      obs_k = m_(k - d), k >= d;  m_0 before   d control periods from sampling to the
                                                   controller; the reset's measurement fills
                                                   the pipeline (the plant starts at rest)

Only measured channels are delayed: in the ``"rig"`` observation [x_m / x_tdc, i_m / I_max,
u_(k-1)] the last command u (the clipped action, a fraction of its full scale) is the
controller's own and is reported as commanded. In the ``"full"`` observation every channel is
delayed and the position and current channels are quantised / noisy as above (velocity,
pressures and turning point stay ideal measurements, delayed).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from lg_env.envs import fields
from lg_env.plant import layout

# The controller's own channel: reported as commanded, never measured (so never delayed).
COMMAND_FIELD = "last_command"


class Sensors:
    """The sensor model of ``n`` rows (see the module docstring)."""

    def __init__(self, observation: str, resolution_m: float, delay_periods: int,
                 noise_a: float, offset_a: float, n: int = 1) -> None:
        self.observation = observation
        self.resolution_m, self.delay = float(resolution_m), int(delay_periods)
        self.noise_a, self.offset_a = float(noise_a), float(offset_a)
        self.rig = observation == "rig"
        # measured channels come first in every observation (lg_env/envs/fields.py)
        self.m = sum(f.name != COMMAND_FIELD for f in fields.OBSERVATIONS[observation])
        self.x_index = fields.obs_index(observation, "position")
        self.i_index = fields.obs_index(observation, "current")
        self.command_index = fields.obs_index(observation, COMMAND_FIELD)
        # the delay pipeline: row, age (0 = oldest, reported), channel
        self.pipe = np.zeros((n, self.delay + 1, self.m), dtype=np.float32)
        self.last_command = np.zeros(n, dtype=np.float32)

    @property
    def size(self) -> int:
        return self.m + (1 if self.rig else 0)

    def measure(self, S: np.ndarray, P: np.ndarray, raw: np.ndarray,
                rngs: Sequence[np.random.Generator], rows: np.ndarray) -> np.ndarray:
        """Measurements (rows x m, float32) of the selected rows of S: the compiled raw
        observation with position and current replaced by their measured values."""
        rows, indices = _basic(rows)
        m = np.empty((len(indices), self.m), dtype=np.float32)
        if not self.rig:
            m[:] = raw[rows]
        x = S[rows, layout.S_X]
        if self.resolution_m > 0.0:
            x = self.resolution_m * np.round(x / self.resolution_m)
        m[:, self.x_index] = x / P[rows, layout.P_XTDC]
        if self.i_index is not None:
            i = S[rows, layout.S_I] + self.offset_a
            if self.noise_a > 0.0:
                i = i + self.noise_a * np.array([rngs[r].standard_normal() for r in indices])
            m[:, self.i_index] = i / P[rows, layout.P_IMAX]
        return m

    def reset_rows(self, rows: np.ndarray, m: np.ndarray, obs: np.ndarray) -> None:
        """After a reset: fill the rows' pipelines with their first measurement."""
        rows, _ = _basic(rows)
        self.pipe[rows] = m[:, None, :]
        self.last_command[rows] = 0.0
        self._emit(rows, obs)

    def step_rows(self, rows: np.ndarray, m: np.ndarray, commands: np.ndarray,
                  obs: np.ndarray) -> None:
        """After a step: push the rows' new measurements, write what the controller sees."""
        rows, _ = _basic(rows)
        if self.delay:
            self.pipe[rows, :-1] = self.pipe[rows, 1:]
        self.pipe[rows, -1] = m
        self.last_command[rows] = commands
        self._emit(rows, obs)

    def _emit(self, rows: np.ndarray, obs: np.ndarray) -> None:
        obs[rows, :self.m] = self.pipe[rows, 0]
        if self.rig:
            obs[rows, self.command_index] = self.last_command[rows]

    def copy_row(self, dst: int, src: "Sensors", src_row: int = 0) -> None:
        """Row dst takes the pipeline and last command of another model's row (the batched
        env's resets run on a single-env template)."""
        self.pipe[dst] = src.pipe[src_row]
        self.last_command[dst] = src.last_command[src_row]


def _basic(rows: np.ndarray) -> tuple[np.ndarray | slice, Sequence[int]]:
    """(what to index with, the row numbers): one row as a slice, so that the single env's
    sensing indexes views instead of copying through an index array (numpy's per-call cost on
    1-row arrays was most of its step)."""
    if len(rows) == 1:
        r = int(rows[0])
        return slice(r, r + 1), (r,)
    return rows, rows
