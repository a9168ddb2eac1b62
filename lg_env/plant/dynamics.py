"""Newton's law for the translator (paper sec. IV-B, eq. 8, free-body diagram Fig. 6).

    M dv/dt = A (p2 - p1) + F_cog(x) + F_mot + F_fric,          dx/dt = v

Gas forces act on both pistons (cylinder 1 pushes toward -x, cylinder 2 toward +x; the pistons'
back faces see ambient pressure). Friction is Coulomb with stiction:

  sliding:  F_fric = -F_c sgn(v) - c_v v
  stuck:    v = 0 while |F_ext| <= F_s, with F_ext = A (p2 - p1) + F_cog + F_mot.

The sign of v at the start of a step is held as the slip direction; the integrator stops the
step where v reaches zero and decides there between sticking and sliding back (no chatter, no
creep). The state derivative also integrates the phase currents and the regulator (drive.py),
the bus energy, sum_j i_j^2, the friction work and the motor work.
"""

from __future__ import annotations

from numba import njit

from lg_env.plant import layout
from lg_env.plant.cogging import cogging_force
from lg_env.plant.cylinder import cylinder_closed
from lg_env.plant.drive import phase_electrics
from lg_env.plant.gas_spring import pressure, pressure_and_leak, volume


@njit(cache=True, error_model="numpy")
def gas_state(x: float, m1: float, m2: float, closed1: bool, closed2: bool, P):
    """(p1, p2, dm1/dt, dm2/dt): pressures (Pa) and blow-by of both cylinders.

    Whether a port is covered is decided at the start of a step and held over it (the step is
    split at the port event), so that no RK4 stage straddles the pressure jump of an opening.
    """
    pa = P[layout.P_PA]
    if closed1:
        p1, dm1 = pressure_and_leak(m1, volume(x, 1.0, P), P)
    else:
        p1, dm1 = pa, 0.0
    if closed2:
        p2, dm2 = pressure_and_leak(m2, volume(x, -1.0, P), P)
    else:
        p2, dm2 = pa, 0.0
    return p1, p2, dm1, dm2


@njit(cache=True, error_model="numpy")
def motor(x: float, v: float, ia: float, ib: float, ic: float, z: float, command: float,
          sector: float, off_state: float, tripped: bool, P):
    """(force N, dia, dib, dic A/s, dz V/s, bus power W, sum i_j^2 A^2) of the motor and drive."""
    if int(P[layout.P_MODE]) == layout.DRIVE_FORCE:
        i_eq = command / P[layout.P_FORCE_CONST]       # as if two phases carried it (six-step)
        return command, 0.0, 0.0, 0.0, 0.0, command * v, 2.0 * i_eq * i_eq
    f, dia, dib, dic, dz, p_bus, i2, _, _, _ = phase_electrics(
        x, v, ia, ib, ic, z, command, sector, off_state, tripped, P)
    return f, dia, dib, dic, dz, p_bus, i2


@njit(cache=True, error_model="numpy")
def external_force(x: float, v: float, m1: float, m2: float, ia: float, ib: float, ic: float,
                   z: float, command: float, sector: float, off_state: float, tripped: bool,
                   P) -> float:
    """All forces but friction, N (what stiction must hold)."""
    xp, pa = P[layout.P_XPORT], P[layout.P_PA]
    p1 = pressure(m1, volume(x, 1.0, P), P) if cylinder_closed(x, 1.0, xp) else pa
    p2 = pressure(m2, volume(x, -1.0, P), P) if cylinder_closed(x, -1.0, xp) else pa
    f_mot = motor(x, v, ia, ib, ic, z, command, sector, off_state, tripped, P)[0]
    return P[layout.P_AREA] * (p2 - p1) + cogging_force(x, P) + f_mot


@njit(cache=True, error_model="numpy")
def derivatives(x: float, v: float, m1: float, m2: float, ia: float, ib: float, ic: float,
                z: float, command: float, closed1: bool, closed2: bool, stuck: bool,
                direction: float, tripped: bool, sector: float, off_state: float, P):
    """d/dt of (x, v, m1, m2, i_a, i_b, i_c, z, bus energy, sum i^2 integral, friction work,
    motor work)."""
    f_mot, dia, dib, dic, dz, p_bus, i2 = motor(x, v, ia, ib, ic, z, command, sector,
                                                off_state, tripped, P)
    if P[layout.P_PRESCRIBED] > 0.5:         # constant speed: the drive alone (force-speed curves)
        return v, 0.0, 0.0, 0.0, dia, dib, dic, dz, p_bus, i2, 0.0, f_mot * v
    p1, p2, dm1, dm2 = gas_state(x, m1, m2, closed1, closed2, P)
    if stuck:
        return 0.0, 0.0, dm1, dm2, dia, dib, dic, dz, p_bus, i2, 0.0, 0.0
    f_fric = -direction * P[layout.P_COULOMB] - P[layout.P_VISC] * v
    f = P[layout.P_AREA] * (p2 - p1) + cogging_force(x, P) + f_mot + f_fric
    return (v, f / P[layout.P_MASS], dm1, dm2, dia, dib, dic, dz, p_bus, i2, f_fric * v, f_mot * v)
