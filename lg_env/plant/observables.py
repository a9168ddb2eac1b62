"""What can be read off a plant state: pressures and the mechanical energy (no integration).

Kept apart from the integrator, which only advances the state: the environment's reward,
the rendering and the Python handle read these, and the integrator uses the pressures for its
peak tracking.
"""

from __future__ import annotations

from numba import njit

from lg_env.plant import layout
from lg_env.plant.cogging import cogging_energy
from lg_env.plant.cylinder import cylinder_closed
from lg_env.plant.gas_spring import potential_energy, pressure, volume


@njit(cache=True, error_model="numpy")
def pressures(S, P):
    """(p1, p2) of the state, Pa."""
    x = S[layout.S_X]
    closed1 = cylinder_closed(x, 1.0, P[layout.P_XPORT])
    closed2 = cylinder_closed(x, -1.0, P[layout.P_XPORT])
    p1 = pressure(S[layout.S_M1], volume(x, 1.0, P), P) if closed1 else P[layout.P_PA]
    p2 = pressure(S[layout.S_M2], volume(x, -1.0, P), P) if closed2 else P[layout.P_PA]
    return p1, p2


@njit(cache=True, error_model="numpy")
def mechanical_energy(S, P) -> float:
    """Kinetic + both gas springs + cogging, J (constant offsets arbitrary)."""
    x = S[layout.S_X]
    xp = P[layout.P_XPORT]
    e = 0.5 * P[layout.P_MASS] * S[layout.S_V] ** 2 + cogging_energy(x, P)
    e += potential_energy(S[layout.S_M1], volume(x, 1.0, P), volume(xp, 1.0, P),
                          cylinder_closed(x, 1.0, xp), P)
    e += potential_energy(S[layout.S_M2], volume(x, -1.0, P), volume(-xp, -1.0, P),
                          cylinder_closed(x, -1.0, xp), P)
    return e

