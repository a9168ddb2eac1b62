"""Newton's law for the translator (paper sec. IV-B, eq. 8, free-body diagram Fig. 6).

    M dv/dt = A (p2 - p1) + F_cog(x) + F_mot + F_fric,          dx/dt = v

Gas forces act on both pistons (cylinder 1 pushes toward -x, cylinder 2 toward +x; the pistons'
back faces see ambient pressure). Friction is Coulomb with stiction:

  sliding:  F_fric = -F_c sgn(v) - c_v v
  stuck:    v = 0 while |F_ext| <= F_s, with F_ext = A (p2 - p1) + F_cog + F_mot.

The sign of v at the start of a step is held as the slip direction; the integrator stops the
step where v reaches zero and decides there between sticking and sliding back (no chatter, no
creep). The state derivative also integrates the bus energy, i^2 and the friction work.
"""

from __future__ import annotations

from numba import njit

from lg_env.plant import layout as L
from lg_env.plant.cogging import cogging_force
from lg_env.plant.commutation import equivalent_circuit, force_constant
from lg_env.plant.drive import terminal_voltage
from lg_env.plant.gas_spring import pressure, pressure_and_leak, volume


@njit(cache=True, error_model="numpy", inline="always")
def gas_state(x: float, m1: float, m2: float, closed1: bool, closed2: bool, P):
    """(p1, p2, dm1/dt, dm2/dt): pressures (Pa) and blow-by of both cylinders.

    Whether a port is covered is decided at the start of a step and held over it (the step is
    split at the port event), so that no RK4 stage straddles the pressure jump of an opening.
    """
    pa = P[L.P_PA]
    if closed1:
        p1, dm1 = pressure_and_leak(m1, volume(x, 1.0, P), P)
    else:
        p1, dm1 = pa, 0.0
    if closed2:
        p2, dm2 = pressure_and_leak(m2, volume(x, -1.0, P), P)
    else:
        p2, dm2 = pa, 0.0
    return p1, p2, dm1, dm2


@njit(cache=True, error_model="numpy", inline="always")
def motor(x: float, v: float, i: float, command: float, tripped: bool, P):
    """(force N, di/dt A/s, bus power W) of the linear motor and its drive."""
    if int(P[L.P_MODE]) == L.DRIVE_FORCE:
        return command, 0.0, command * v
    k = force_constant(x, P)
    r_eq, l_eq = equivalent_circuit(P)
    emf = k * v
    vt = terminal_voltage(command, i, emf, r_eq, l_eq, tripped, P)
    return k * i, (vt - r_eq * i - emf) / l_eq, vt * i


@njit(cache=True, error_model="numpy", inline="always")
def external_force(x: float, v: float, m1: float, m2: float, i: float, command: float,
                   tripped: bool, P) -> float:
    """All forces but friction, N (what stiction must hold)."""
    xp, pa = P[L.P_XPORT], P[L.P_PA]
    p1 = pressure(m1, volume(x, 1.0, P), P) if x > xp else pa
    p2 = pressure(m2, volume(x, -1.0, P), P) if x < -xp else pa
    f_mot, _, _ = motor(x, v, i, command, tripped, P)
    return P[L.P_AREA] * (p2 - p1) + cogging_force(x, P) + f_mot


@njit(cache=True, error_model="numpy", inline="always")
def derivatives(x: float, v: float, m1: float, m2: float, i: float, command: float,
                closed1: bool, closed2: bool, stuck: bool, direction: float, tripped: bool, P):
    """d/dt of (x, v, m1, m2, i, bus energy, i^2 integral, friction work)."""
    p1, p2, dm1, dm2 = gas_state(x, m1, m2, closed1, closed2, P)
    f_mot, di, p_bus = motor(x, v, i, command, tripped, P)
    i_eq = command / P[L.P_KF] if int(P[L.P_MODE]) == L.DRIVE_FORCE else i
    if stuck:
        return 0.0, 0.0, dm1, dm2, di, p_bus, i_eq * i_eq, 0.0
    f_fric = -direction * P[L.P_FC] - P[L.P_VISC] * v
    f = P[L.P_AREA] * (p2 - p1) + cogging_force(x, P) + f_mot + f_fric
    return v, f / P[L.P_MASS], dm1, dm2, di, p_bus, i_eq * i_eq, f_fric * v
