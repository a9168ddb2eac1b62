"""Prescribed-motion ("cranked") gas springs and the required starting force (paper sec. IV-V).

The paper validates its blow-by model by cranking the translator through a prescribed motion
(Fig. 9, 440 cycles/min) and computes the force needed to push it from one end to the other in a
single stroke at four speeds (Fig. 12, eq. 10). Here the motion x(t) is given, so only the two
trapped gas masses are integrated, with the plant's own gas-spring laws
(:mod:`lg_env.plant.gas_spring`) and port timing (:func:`lg_env.plant.dynamics.gas_state`):

    cylinder s (s = +1: cylinder 1 on +x, s = -1: cylinder 2) is closed while s x > x_port,
    V_s(x) = A (x_tdc + c - s x),
    closed:  dm_s/dt = mdot_leak(m_s, V_s(x(t)))      (orifice blow-by),  p_s = p_a (m_s / (rho_a V_s))^k
    open:    m_s = rho_a V_s(x),  p_s = p_a;  on closing the cylinder traps rho_a V_s(x_port).

The masses are integrated with classical RK4 between samples of x (x linear in between; with the
default 20 us spacing the midpoint error is ~1e-8 of the clearance length), and a port crossing
splits the step at the crossing.

Required single-stroke starting force (paper eq. 10), in this package's sign convention (force
toward +x positive, gas force F_gas = A (p2 - p1), cogging F_cog(x) toward +x):

    F_req(t) = M a - A (p2 - p1) - F_cog(x) + F_c sgn(v) + c_v v

i.e. the motor force that makes the translator follow x(t) exactly (the friction sign is the
stroke direction, also at the rest points at the ends). Profiles are the paper's: a sinusoid
x = -X cos(2 pi f t) for continuous cranking, and its half period (a stroke from TDC2 to TDC1 in
1 / (2 f), from rest to rest) for the single-stroke force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from lg_env.plant import layout
from lg_env.plant.cogging import cogging_force
from lg_env.plant.cylinder import cylinder_closed
from lg_env.plant.gas_spring import pressure, pressure_and_leak, volume

DEFAULT_DT = 20e-6     # s, sample spacing of the prescribed motion


@dataclass(frozen=True)
class Profile:
    """A prescribed motion sampled uniformly: t (s), x (m), v (m/s), a (m/s^2)."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


def sinusoid(amplitude_m: float, cycles_per_min: float, n_cycles: float,
             dt: float = DEFAULT_DT) -> Profile:
    """Continuous cranking x = -X cos(2 pi f t), starting at TDC2 (x = -X), f = cpm / 60."""
    if not (amplitude_m > 0.0 and cycles_per_min > 0.0 and n_cycles > 0.0 and dt > 0.0):
        raise ValueError("sinusoid needs amplitude_m, cycles_per_min, n_cycles and dt all > 0, got "
                         f"{amplitude_m}, {cycles_per_min}, {n_cycles}, {dt}")
    w = 2.0 * math.pi * cycles_per_min / 60.0
    duration = n_cycles * 2.0 * math.pi / w
    n = int(math.ceil(duration / dt - 1e-9)) + 1
    t = np.linspace(0.0, duration, n)          # spacing <= dt, ending exactly on the duration
    return Profile(t, -amplitude_m * np.cos(w * t), amplitude_m * w * np.sin(w * t),
                   amplitude_m * w * w * np.cos(w * t))


def single_stroke(amplitude_m: float, cycles_per_min: float, dt: float = DEFAULT_DT) -> Profile:
    """One stroke TDC2 -> TDC1 (x from -X to +X) as half a sinusoid of f = cpm / 60, rest to rest.

    This is the paper's Fig. 12 profile: e.g. 240 cycles/min is a 0.125-s stroke.
    """
    return sinusoid(amplitude_m, cycles_per_min, 0.5, dt)


@njit(cache=True, error_model="numpy", inline="always")
def _rk4_mass(m: float, xa: float, xb: float, h: float, side: float, P) -> float:
    """RK4 for dm/dt = mdot_leak(m, V(x(t))) over h, with x linear from xa to xb."""
    xm = 0.5 * (xa + xb)
    _, k1 = pressure_and_leak(m, volume(xa, side, P), P)
    _, k2 = pressure_and_leak(m + 0.5 * h * k1, volume(xm, side, P), P)
    _, k3 = pressure_and_leak(m + 0.5 * h * k2, volume(xm, side, P), P)
    _, k4 = pressure_and_leak(m + h * k3, volume(xb, side, P), P)
    return m + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@njit(cache=True, error_model="numpy", inline="always")
def _step_mass(m: float, xa: float, xb: float, dt: float, side: float, P) -> float:
    """Trapped mass of one cylinder after the motion xa -> xb in dt (port events included)."""
    ca = cylinder_closed(xa, side, P[layout.P_XPORT])
    cb = cylinder_closed(xb, side, P[layout.P_XPORT])
    if not cb:                       # open at the end (stayed open, or opened: blow-down)
        return P[layout.P_RHO_A] * volume(xb, side, P)
    if ca:                           # closed throughout
        return _rk4_mass(m, xa, xb, dt, side, P)
    # closes inside the step: trap ambient gas at the port, then leak for the rest of the step
    xp = side * P[layout.P_XPORT]
    s = (xp - xa) / (xb - xa)
    m0 = P[layout.P_RHO_A] * volume(xp, side, P)
    return _rk4_mass(m0, xp, xb, (1.0 - s) * dt, side, P)


@njit(cache=True, error_model="numpy")
def crank_pressures(P, x, dt, m1_0, m2_0, p1, p2):
    """Fill p1, p2 (Pa) along the sampled motion x (m, spacing dt) from masses m1_0, m2_0 (kg).

    A negative initial mass means "ambient gas at rest at x[0]" (leakage has equalised).
    """
    m1 = m1_0 if m1_0 >= 0.0 else P[layout.P_RHO_A] * volume(x[0], 1.0, P)
    m2 = m2_0 if m2_0 >= 0.0 else P[layout.P_RHO_A] * volume(x[0], -1.0, P)
    pa, xp = P[layout.P_PA], P[layout.P_XPORT]
    for k in range(x.shape[0]):
        if k > 0:
            m1 = _step_mass(m1, x[k - 1], x[k], dt, 1.0, P)
            m2 = _step_mass(m2, x[k - 1], x[k], dt, -1.0, P)
        p1[k] = pressure(m1, volume(x[k], 1.0, P), P) if cylinder_closed(x[k], 1.0, xp) else pa
        p2[k] = pressure(m2, volume(x[k], -1.0, P), P) if cylinder_closed(x[k], -1.0, xp) else pa


@njit(cache=True, error_model="numpy")
def _cogging_along(P, x, out):
    for k in range(x.shape[0]):
        out[k] = cogging_force(x[k], P)


def _packed(cfg_or_P) -> np.ndarray:
    """A PlantConfig (anything with ``pack()``: plant/ does not import the config layer above
    it) or a packed parameter array."""
    if hasattr(cfg_or_P, "pack"):
        return cfg_or_P.pack()
    P = np.asarray(cfg_or_P, dtype=np.float64)
    if P.shape != (layout.N_PARAMS,):
        raise ValueError(f"expected a PlantConfig or a packed parameter array of length "
                         f"{layout.N_PARAMS}, got shape {P.shape}")
    return P


def cranked_pressures(cfg_or_P, profile: Profile) -> tuple[np.ndarray, np.ndarray]:
    """(p1, p2) in Pa along a prescribed motion, starting at rest with ambient gas at x[0]."""
    P = _packed(cfg_or_P)
    x = np.ascontiguousarray(profile.x, dtype=np.float64)
    if x.size < 2 or not np.all(np.isfinite(x)):
        raise ValueError("the prescribed motion needs at least 2 finite samples")
    if np.max(np.abs(x)) >= P[layout.P_XHEAD]:
        raise ValueError(f"the prescribed motion reaches |x| = {np.max(np.abs(x)) * 1e3:.2f} mm, "
                         f"at or past the cylinder head ({P[layout.P_XHEAD] * 1e3:.2f} mm)")
    p1, p2 = np.empty_like(x), np.empty_like(x)
    crank_pressures(P, x, profile.dt, -1.0, -1.0, p1, p2)
    return p1, p2


def cranked_peak_pressure(cfg_or_P, cycles_per_min: float = 440.0, n_cycles: int = 2,
                          dt: float = DEFAULT_DT) -> float:
    """Peak absolute pressure (Pa) of cylinder 1 in the last cycle of full-stroke cranking.

    Cylinder 1 starts open (x = -X), so every cycle after a port opening is the steady cycle.
    """
    P = _packed(cfg_or_P)
    prof = sinusoid(P[layout.P_XTDC], cycles_per_min, n_cycles, dt)
    p1, _ = cranked_pressures(P, prof)
    last = prof.t >= prof.t[-1] - 60.0 / cycles_per_min
    return float(np.max(p1[last]))


def ideal_peak_pressure(cfg_or_P) -> float:
    """Leak-free peak (Pa): p_a (V(x_port) / V(x_tdc))^k with ambient gas trapped at the port."""
    P = _packed(cfg_or_P)
    ratio = volume(P[layout.P_XPORT], 1.0, P) / volume(P[layout.P_XTDC], 1.0, P)
    return float(P[layout.P_PA] * ratio ** P[layout.P_K])


def required_starting_force(cfg_or_P, profile: Profile) -> np.ndarray:
    """Paper eq. 10 along a stroke toward +x: F_req = M a - A (p2 - p1) - F_cog + F_c + c_v v, N."""
    P = _packed(cfg_or_P)
    if np.any(profile.v < -1e-9 * np.max(np.abs(profile.v))):
        raise ValueError("required_starting_force expects a stroke toward +x (v >= 0 throughout)")
    p1, p2 = cranked_pressures(P, profile)
    f_cog = np.empty_like(profile.x)
    _cogging_along(P, np.ascontiguousarray(profile.x, dtype=np.float64), f_cog)
    return (P[layout.P_MASS] * profile.a - P[layout.P_AREA] * (p2 - p1) - f_cog
            + P[layout.P_COULOMB] + P[layout.P_VISC] * profile.v)
