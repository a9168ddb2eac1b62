"""The drive: an averaged three-phase bridge on a fixed DC bus, with a current regulator.

The bridge applies an average line voltage v_t = d V_bus, |d| <= 1, to the conducting phases:

    L_eq di/dt = v_t - R_eq i - k(x) v.

Current drive: a proportional regulator with back-EMF feed-forward tracks the set point i* with
time constant tau_i while the bridge is not saturated,

    v_t = clip(k(x) v + R_eq i* + L_eq (i* - i) / tau_i, -V_bus, V_bus).

The set point is limited to |i*| <= I_max and the regulator cannot overshoot, so |i| <= I_max
while the bus can drive the machine. When the
back-EMF k v approaches V_bus the bridge saturates and the current collapses; past V_bus the
current reverses through the bridge's freewheeling diodes and brakes the translator, returning
energy to the bus, as a real bridge does.

Voltage drive: v_t = d V_bus directly (the agent is the current loop); at |i| = I_max the drive
trips and from then on turns the bridge off, modelled as the regulator driving i to zero.

Power drawn from the bus is v_t i (negative while braking).
"""

from __future__ import annotations

from numba import njit

from lg_env.plant import layout as L


@njit(cache=True, error_model="numpy", inline="always")
def terminal_voltage(command: float, i: float, emf: float, r_eq: float, l_eq: float,
                     tripped: bool, P) -> float:
    """Average bridge output voltage, V, for the current or voltage drive."""
    vbus = P[L.P_VBUS]
    if int(P[L.P_MODE]) == L.DRIVE_VOLTAGE and not tripped:
        return command * vbus
    imax = P[L.P_IMAX]
    i_set = 0.0 if tripped else min(max(command, -imax), imax)   # the set point is limited too
    vt = emf + r_eq * i_set + l_eq * (i_set - i) / P[L.P_TAU_I]
    return min(max(vt, -vbus), vbus)
