"""Magnetic cogging force (paper Fig. 8).

The paper's FEA profile is symmetric about the centre, peaks at about +-300 N and has zeros that
are stable rest positions. Its axis is unreadable in the text, so we take the fundamental of a
slot-pitch periodic cogging force, odd about x = 0 (mirror-symmetric machine):

    F_cog(x) = -F_c sin(2 pi x / lambda),       U_cog(x) = -F_c lambda / (2 pi) cos(2 pi x / lambda)

Stable rest positions (dF/dx < 0) are x = n lambda; x = (n + 1/2) lambda are unstable zeros.
"""

from __future__ import annotations

import math

from numba import njit

from lg_env.plant import layout


@njit(cache=True, error_model="numpy", inline="always")
def cogging_force(x: float, P) -> float:
    """Cogging force on the translator, N."""
    return -P[layout.P_COG] * math.sin(2.0 * math.pi * x / P[layout.P_COG_PERIOD])


@njit(cache=True, error_model="numpy")
def cogging_energy(x: float, P) -> float:
    """Cogging potential energy, J (zero mean)."""
    lam = P[layout.P_COG_PERIOD]
    return -P[layout.P_COG] * lam / (2.0 * math.pi) * math.cos(2.0 * math.pi * x / lam)


def rest_positions(P, limit: float) -> list[float]:
    """Stable cogging rest positions within |x| <= limit, m."""
    lam = float(P[layout.P_COG_PERIOD])
    n = int(limit // lam)
    return [k * lam for k in range(-n, n + 1)]
