"""Rectangular commutation of the three-phase linear motor (paper sec. III-C).

The phases' back-EMF constants are sinusoidal in the electrical angle theta = pi x / tau_p
(tau_p = pole pitch), 120 degrees apart, amplitude K_ph. The encoder gives x, and the drive
energizes the phases open-loop by 60-degree sector, so a positive current always pushes toward +x.
The force per ampere of the equivalent current i (= peak phase current) is then

  six-step (120 deg, two phases, i and -i):
      k(x) = sqrt(3) K_ph cos(u),  u = ((theta - 30 deg) mod 60 deg) - 30 deg
  square wave (180 deg, three phases, i and -i/2, -i/2):
      k(x) = 1.5 K_ph cos(u),      u = (theta mod 60 deg) - 30 deg

with K_ph fixed by the paper's 24.2 N/A at the six-step peak: sqrt(3) K_ph = K_f. Both ripple
between cos(30 deg) = 0.866 and 1 of their peak; square wave gives 0.866 of six-step's force per
ampere of peak phase current. By power balance the back-EMF of the equivalent circuit is k(x) v,
with R_eq = 2R, L_eq = 2L (six-step: two phases in series) or 1.5R, 1.5L (square wave: one phase
in series with two in parallel). Sector boundaries are the commutation events.
"""

from __future__ import annotations

import math

from numba import njit

from lg_env.plant import layout as L

SECTOR = math.pi / 3.0


@njit(cache=True, error_model="numpy", inline="always")
def sector_offset(comm: int) -> float:
    """Electrical angle of the first sector boundary, rad."""
    return SECTOR / 2.0 if comm == L.COMM_SIX_STEP else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def force_constant(x: float, P) -> float:
    """Force per ampere of equivalent current at position x, N/A (= back-EMF constant, V s/m)."""
    comm = int(P[L.P_COMM])
    theta = math.pi * x / P[L.P_POLE] - sector_offset(comm)
    u = theta - SECTOR * math.floor(theta / SECTOR) - SECTOR / 2.0
    peak = P[L.P_KF] if comm == L.COMM_SIX_STEP else P[L.P_KF] * (1.5 / math.sqrt(3.0))
    return peak * math.cos(u)


@njit(cache=True, error_model="numpy", inline="always")
def sector_index(x: float, P) -> float:
    comm = int(P[L.P_COMM])
    return math.floor((math.pi * x / P[L.P_POLE] - sector_offset(comm)) / SECTOR)


@njit(cache=True, error_model="numpy", inline="always")
def sector_boundary(index: float, P) -> float:
    """Position of the lower boundary of a sector, m."""
    comm = int(P[L.P_COMM])
    return (index * SECTOR + sector_offset(comm)) * P[L.P_POLE] / math.pi


@njit(cache=True, error_model="numpy", inline="always")
def equivalent_circuit(P):
    """(R_eq ohm, L_eq H) of the conducting phases."""
    if int(P[L.P_COMM]) == L.COMM_SIX_STEP:
        return 2.0 * P[L.P_R], 2.0 * P[L.P_L]
    return 1.5 * P[L.P_R], 1.5 * P[L.P_L]
