"""Gas springs: the two engine cylinders before combustion (paper sec. IV-A, eqs. 1-3, Fig. 9).

Cylinder 1 sits on the +x side, cylinder 2 on the -x side; x = 0 is mid-stroke and the nominal
TDCs are at +-x_tdc. With clearance length c (clearance volume / piston area) the volumes are

    V1(x) = A (x_tdc + c - x),        V2(x) = A (x_tdc + c + x).

While its exhaust port is uncovered a cylinder is open to the atmosphere (p = p_a). Once the
piston covers the port it traps a gas mass m and behaves as a polytropic spring (paper eq. 1,
p V^k = const), written per unit mass so that blow-by can change m:

    p = p_a (rho / rho_a)^k,          rho = m / V.

Blow-by past the rings is 1-D isentropic orifice flow through an effective area Cd*A_leak
(out of the cylinder when p > p_a, into it when p < p_a):

    mdot = Cd A_leak sqrt(p_up rho_up) psi(p_down / p_up),
    psi(r) = sqrt(2g/(g-1) (r^(2/g) - r^((g+1)/g)))  (subsonic),  psi_choked below r_crit.

The slower the piston, the longer the leak acts per stroke: the spring softens at low speed, as
the paper stresses (sec. III-A). Since leaked gas leaves at the cylinder's own state and inflow
comes from the reference (ambient) state, the per-mass polytropic law stays consistent.
"""

from __future__ import annotations

import math

from numba import njit

from lg_env.plant import layout
from lg_env.plant.cylinder import gas_volume


@njit(cache=True, error_model="numpy", inline="always")
def volume(x: float, side: float, P) -> float:
    """Cylinder volume, m^3; side = +1 for cylinder 1 (+x), -1 for cylinder 2 (the rule of
    cylinder.py on the packed parameters)."""
    return gas_volume(x, side, P[layout.P_XTDC], P[layout.P_CLEAR], P[layout.P_AREA])


@njit(cache=True, error_model="numpy", inline="always")
def pressure_and_leak(m: float, vol: float, P):
    """(pressure Pa, dm/dt kg/s) of a closed cylinder holding gas mass m in volume vol."""
    rho = m / vol
    pa = P[layout.P_PA]
    rho_a = P[layout.P_RHO_A]
    lr = math.log(rho / rho_a)
    p = pa * math.exp(P[layout.P_K] * lr)
    cda = P[layout.P_CDA]
    if cda == 0.0 or p == pa:
        return p, 0.0
    g = P[layout.P_GAMMA]
    # r = p_down / p_up < 1 in either direction; log r = -|k lr|.
    lpr = -abs(P[layout.P_K] * lr)
    if lpr <= P[layout.P_LOG_PR_CRIT]:
        psi = P[layout.P_PSI_CHOKED]
    else:
        # r^(2/g) - r^((g+1)/g) = q^2 - r q with q = r^(1/g): one exp instead of two.
        r = pa / p if p > pa else p / pa
        q = math.exp(lpr / g)
        psi = math.sqrt(max(2.0 * g / (g - 1.0) * (q * q - r * q), 0.0))
    if p > pa:
        return p, -cda * math.sqrt(p * rho) * psi
    return p, cda * math.sqrt(pa * rho_a) * psi


@njit(cache=True, error_model="numpy")
def pressure(m: float, vol: float, P) -> float:
    """Pressure of a closed cylinder, Pa (no leak computation)."""
    return P[layout.P_PA] * math.exp(P[layout.P_K] * math.log(m / vol / P[layout.P_RHO_A]))


@njit(cache=True, error_model="numpy")
def potential_energy(m: float, vol: float, vol_port: float, closed: bool, P) -> float:
    """Energy stored in one gas spring, with ambient pressure on the piston's back, J.

    For p V^k = C the work done on the gas plus against the ambient back pressure is
    U = p V / (k - 1) + p_a V, so dU/dV = -(p - p_a): the force on the piston is -dU/dx.
    An open cylinder exerts no net force, so its U is the constant U(p_a, V_port): U is
    continuous when the port closes on ambient gas. (An opening on gas that is not at p_a
    releases or takes energy: blow-down, which this energy does not count.) Constant offsets
    cancel in energy differences.
    """
    pa = P[layout.P_PA]
    if not closed:
        return pa * vol_port / (P[layout.P_K] - 1.0) + pa * vol_port
    p = pressure(m, vol, P)
    return p * vol / (P[layout.P_K] - 1.0) + pa * vol
