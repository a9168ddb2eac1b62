"""Rectangular commutation of the three-phase linear motor (paper sec. III-C).

Each phase j = a, b, c of the wye winding has a sinusoidal back-EMF constant in the electrical
angle theta = pi x / tau_p (tau_p = pole pitch), 120 degrees apart:

    k_j(x) = K_ph cos(theta + 30 deg - j 120 deg),     e_j = k_j(x) v,     F_mot = sum_j k_j i_j

(the 30-degree shift puts a six-step force peak at x = 0). The drive reads x from the encoder
and energises the phases open-loop by 60-degree sector; the sector's set-point pattern w_j says
what current each phase should carry per ampere of command i* (i_j* = w_j i*):

  six-step (120 deg): the pair with the largest line constant k_p - k_n conducts,
      w_p = +1, w_n = -1, the third leg is off (w = 0);
      with i_j = w_j i:  F = sqrt(3) K_ph cos(u) i,  u = ((theta - 30 deg) mod 60 deg) - 30 deg
  square wave (180 deg): all three legs switch; the phase m with the largest |k_m| carries
      w_m = s, the others -s/2 (s = sign k_m): F = 1.5 K_ph cos(u) i,  u = (theta mod 60) - 30

with K_ph fixed by the paper's 24.2 N/A at the six-step peak: sqrt(3) K_ph = K_f. Both ripple
between cos(30 deg) = 0.866 and 1 of their peak; square wave gives 0.866 of six-step's force per
ampere. Sector boundaries are events of the integrator; the sector index is part of the state
(it changes only there), so the pattern never flickers at a boundary.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lg_env.plant import layout

SECTOR = math.pi / 3.0
_C120, _S120 = -0.5, math.sqrt(3.0) / 2.0


@njit(cache=True, error_model="numpy", inline="always")
def sector_offset(comm: int) -> float:
    """Electrical angle of the first sector boundary, rad."""
    return SECTOR / 2.0 if comm == layout.COMM_SIX_STEP else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def phase_constants(x: float, P):
    """(k_a, k_b, k_c) at position x, N/A (= V s/m): one sin and one cos for all three."""
    th = math.pi * x / P[layout.P_POLE] + math.pi / 6.0
    c, s = math.cos(th), math.sin(th)
    k = P[layout.P_KPH]
    return k * c, k * (_C120 * c + _S120 * s), k * (_C120 * c - _S120 * s)


def _pattern_table() -> np.ndarray:
    """PATTERN[comm, sector mod 6] = (w_a, w_b, w_c, off leg or -1), from the rule above."""
    table = np.zeros((2, 6, 4))
    for comm in (layout.COMM_SIX_STEP, layout.COMM_SQUARE):
        offset = SECTOR / 2.0 if comm == layout.COMM_SIX_STEP else 0.0
        for s in range(6):
            th = offset + (s + 0.5) * SECTOR + math.pi / 6.0      # sector centre, shifted
            k = np.cos(th - np.arange(3) * 2.0 * math.pi / 3.0)
            w = np.zeros(3)
            if comm == layout.COMM_SIX_STEP:
                p, n = int(np.argmax(k)), int(np.argmin(k))
                w[p], w[n] = 1.0, -1.0
                off = 3 - p - n
            else:
                m = int(np.argmax(np.abs(k)))
                w[:] = -0.5 * np.sign(k[m])
                w[m] = np.sign(k[m])
                off = -1
            table[comm, s] = (*w, off)
    return table


PATTERN = _pattern_table()


@njit(cache=True, error_model="numpy", inline="always")
def pattern(sector: float, P):
    """(w_a, w_b, w_c, off leg) of a sector; off leg -1 when all three legs switch."""
    row = PATTERN[int(P[layout.P_COMM]), int(sector - 6.0 * math.floor(sector / 6.0))]
    return row[0], row[1], row[2], int(row[3])


@njit(cache=True, error_model="numpy", inline="always")
def pattern_norm(comm: int) -> float:
    """sum_j w_j^2 of every sector's pattern (2 for six-step, 1.5 for square wave)."""
    return 2.0 if comm == layout.COMM_SIX_STEP else 1.5


@njit(cache=True, error_model="numpy", inline="always")
def sector_index(x: float, P) -> float:
    """The sector that contains x (its lower boundary at or below x)."""
    comm = int(P[layout.P_COMM])
    return math.floor((math.pi * x / P[layout.P_POLE] - sector_offset(comm)) / SECTOR)


@njit(cache=True, error_model="numpy", inline="always")
def sector_boundary(index: float, P) -> float:
    """Position of the lower boundary of a sector, m."""
    comm = int(P[layout.P_COMM])
    return (index * SECTOR + sector_offset(comm)) * P[layout.P_POLE] / math.pi


@njit(cache=True, error_model="numpy", inline="always")
def force_constant(x: float, P) -> float:
    """Force per ampere of command in steady state at x, N/A: sum_j w_j k_j of x's sector."""
    ka, kb, kc = phase_constants(x, P)
    wa, wb, wc, _ = pattern(sector_index(x, P), P)
    return wa * ka + wb * kb + wc * kc
