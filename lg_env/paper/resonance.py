"""The paper's Fig. 13 simulation: resonance under a constant force along the motion.

An ideal force source (drive="force", no motor electrics) pushes the translator from rest at
x = 0 with a constant force in its direction of motion; the amplitude grows stroke by stroke.
The calibration (lg_env.paper.calibrate) fits the translator mass and the friction to it and the
validation (lg_env.paper.reproduction) redraws the figure from it, so it lives here, apart from both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from lg_env.config import PlantConfig
from lg_env.plant import layout
from lg_env.plant.cylinder import motion_direction
from lg_env.plant.integrator import advance, reset_state
from lg_env.plant.model import pack

FULL_AMPLITUDE_MM = 34.5


@njit(cache=True)
def _run_constant_force(S, P, force, n_steps, ctl, x_out, tp_t, tp_x):
    """Constant |force| in the direction of motion, switched at v = 0 (zero-crossing detector).

    Rule: d = sgn(v) if v != 0, else -d_last once it has moved (+1 before the first move).
    Records x after every substep and each turning point (time by linear interpolation of v
    between the substep ends around the reversal). ctl = [d_last, moved] carries the switch
    state between calls. Returns (steps run, turning points recorded).
    """
    h = P[layout.P_H]
    d, moved = ctl[0], ctl[1] > 0.5
    count = S[layout.S_TP_COUNT]
    n_tp = 0
    for k in range(n_steps):
        v0, t0 = S[layout.S_V], S[layout.S_T]
        if v0 != 0.0:
            d, moved = motion_direction(v0, -1.0), True
        elif moved:
            d = -d
        advance(S, P, force * d, 1)
        x_out[k] = S[layout.S_X]
        if S[layout.S_TP_COUNT] > count:
            count = S[layout.S_TP_COUNT]
            v1 = S[layout.S_V]
            frac = v0 / (v0 - v1) if v0 != v1 else 1.0
            if n_tp < tp_t.shape[0]:
                tp_t[n_tp] = t0 + min(max(frac, 0.0), 1.0) * h
                tp_x[n_tp] = S[layout.S_TP_LAST]
                n_tp += 1
        if S[layout.S_HEAD] > 0.5:
            ctl[0], ctl[1] = d, 1.0
            return k + 1, n_tp
    ctl[0], ctl[1] = d, 1.0 if moved else 0.0
    return n_steps, n_tp


@dataclass(frozen=True)
class ResonanceRun:
    """One constant-force run from rest at x = 0 (first push toward +x). Times s, positions mm."""

    force_n: float
    t: np.ndarray
    x_mm: np.ndarray
    tp_t: np.ndarray
    tp_x_mm: np.ndarray
    head_strike: bool

    def _first_full(self) -> int | None:
        idx = np.nonzero(np.abs(self.tp_x_mm) >= FULL_AMPLITUDE_MM)[0]
        return int(idx[0]) if idx.size else None

    @property
    def reach_time_s(self) -> float:
        """Time of the first turning point at |x| >= 34.5 mm (nan if none)."""
        j = self._first_full()
        return float(self.tp_t[j]) if j is not None else math.nan

    @property
    def envelope_time_s(self) -> float:
        """When the turning-point envelope crosses 34.5 mm (linear in |x| between turning points)."""
        j = self._first_full()
        if j is None:
            return math.nan
        if j == 0:
            return float(self.tp_t[0])
        a0, a1 = abs(self.tp_x_mm[j - 1]), abs(self.tp_x_mm[j])
        return float(self.tp_t[j - 1] + (self.tp_t[j] - self.tp_t[j - 1])
                     * (FULL_AMPLITUDE_MM - a0) / (a1 - a0))

    @property
    def frequency_hz(self) -> float:
        """Cyclic frequency at 34.5 mm amplitude, interpolated between half-cycles (nan if none)."""
        if self.tp_t.size < 3:
            return math.nan
        amp = 0.5 * (np.abs(self.tp_x_mm[1:]) + np.abs(self.tp_x_mm[:-1]))
        freq = 1.0 / (2.0 * np.diff(self.tp_t))
        idx = np.nonzero(amp >= FULL_AMPLITUDE_MM)[0]
        if not idx.size or idx[0] == 0:
            return math.nan
        j = int(idx[0])
        w = (FULL_AMPLITUDE_MM - amp[j - 1]) / (amp[j] - amp[j - 1])
        return float(freq[j - 1] + w * (freq[j] - freq[j - 1]))

    @property
    def reach_amplitude_mm(self) -> float:
        """|x| of the first turning point at full amplitude (nan if none)."""
        j = self._first_full()
        return float(abs(self.tp_x_mm[j])) if j is not None else math.nan

    @property
    def max_amplitude_mm(self) -> float:
        return float(np.max(np.abs(self.x_mm))) if self.x_mm.size else 0.0

    @property
    def final_amplitude_mm(self) -> float:
        """|x| of the last turning point (the amplitude at the end of the run)."""
        return float(abs(self.tp_x_mm[-1])) if self.tp_x_mm.size else 0.0


def constant_force_run(cfg: PlantConfig, force_n: float, duration_s: float = 1.5,
                       stop_after_full: bool = False) -> ResonanceRun:
    """The paper's Fig. 13 simulation (ideal force source, drive="force") from rest at x = 0.

    ``stop_after_full`` ends the run two turning points after full amplitude (enough for the
    frequency), which is what the fit needs; the figures run the whole duration.
    """
    if not (force_n > 0.0 and duration_s > 0.0):
        raise ValueError(f"force_n and duration_s must be > 0, got {force_n}, {duration_s}")
    P = pack(cfg, drive="force")
    S = np.zeros(layout.N_STATE)
    reset_state(S, P, 0.0)
    n = int(round(duration_s / P[layout.P_H]))
    x = np.zeros(n)
    tp_t, tp_x = np.zeros(4096), np.zeros(4096)
    ctl = np.array([1.0, 0.0])
    if stop_after_full:       # run in chunks and stop once full amplitude and 2 more are seen
        done, n_tp, chunk = 0, 0, int(round(0.05 / P[layout.P_H]))
        while done < n:
            m = min(chunk, n - done)
            k, n_new = _run_constant_force(S, P, force_n, m, ctl, x[done:], tp_t[n_tp:], tp_x[n_tp:])
            done, n_tp = done + k, n_tp + n_new
            full = np.nonzero(np.abs(tp_x[:n_tp]) >= FULL_AMPLITUDE_MM * 1e-3)[0]
            if S[layout.S_HEAD] > 0.5 or (full.size and n_tp >= full[0] + 3):
                break
    else:
        done, n_tp = _run_constant_force(S, P, force_n, n, ctl, x, tp_t, tp_x)
    t = (np.arange(done) + 1) * P[layout.P_H]
    return ResonanceRun(force_n, t, x[:done] * 1e3, tp_t[:n_tp].copy(), tp_x[:n_tp] * 1e3,
                        bool(S[layout.S_HEAD] > 0.5))
