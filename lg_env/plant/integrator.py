"""Fixed-step RK4 with event location: the compiled core that advances the plant.

Each substep of length h is integrated with classical RK4 (4th order: accurate near TDC where the
gas spring is stiffest). Discontinuities are not stepped over: if a candidate step crosses an
event, the step is redone up to the event (located by cubic Hermite interpolation of x, or
linear interpolation of v / i / force), the event is applied, and the rest of the substep
follows. Events:

  port        a piston covers (traps ambient gas at exactly V(x_port)) or uncovers its port
  reversal    v reaches 0: a turning point; stick if |F_ext| <= F_s, else slide the other way
  unstick     while stuck, |F_ext| exceeds F_s: slide in its direction
  head        |x| reaches the cylinder head: head strike (the simulation stops there, at
              the instant of the strike: what follows a crash is not modelled)
  trip        voltage drive only: a phase current reaches I_max, the bridge turns off
  sector      commutation sector boundary: the legs switch over; the leg turned off is clamped
              by its diode in the direction of its current (drive.py)
  zero        a clamped off leg's current reaches zero: the diode stops conducting, it floats
              (or the opposite diode takes over if the terminal is beyond the other rail)
  diode       a floating off leg's terminal voltage reaches a rail: its diode starts conducting

Each substep is split into P_NSPLIT equal RK4 steps, so that h (1/tau_i + R/L) stays below
STIFF_HL for every parameter set the config accepts (1 step for the shipped plant). Where no
leg clips, the phase currents and the electrical integrals are not RK4's but the regulated
law's exact solution (``_rk4``). The drive's energy balance is checked at the end of every
substep (``balance_holds``); a substep that misses it is redone with 2, 4, ... times the steps
(``substep``; on the shipped plant only where legs clip through fast set-point changes).

``advance`` runs one environment, ``advance_batch`` many (one row of S and P each) in one call,
with the same code, so both give identical numbers. ``advance`` hands S and P down as borrowed
views (``borrowed.py``: same memory, no reference counting, which cost a fifth of the time).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from lg_env.plant import layout
from lg_env.plant.borrowed import borrowed
from lg_env.plant.commutation import (pattern, pattern_norm, phase_constants, sector_boundary,
                                      sector_index)
from lg_env.plant.cylinder import cylinder_closed, moving_towards_head
from lg_env.plant.dynamics import derivatives, external_force
from lg_env.plant.gas_spring import volume
from lg_env.plant.observables import pressures

(EV_NONE, EV_PORT1, EV_PORT2, EV_HEAD, EV_REVERSAL, EV_UNSTICK, EV_TRIP, EV_SECTOR, EV_STALL,
 EV_ZERO, EV_DIODE) = range(11)
_SNAP = 1e-13              # m: puts a snapped position on the intended side of a port/boundary
_N_Y = 12                  # integrated quantities, see derivatives()


@njit(cache=True, error_model="numpy", inline="always")
def _regulated_law(S, P, command: float):
    """(lambda, i_set, applies): with the back-EMF feed-forward and no leg clipped, every phase
    follows di_j/dt = lambda (w_j i_set - i_j), lambda = (K_p + R) / L = 1/tau_i + R/L, exactly
    (drive.py; the off leg too: w_f = 0). Applies to the current drive and to a tripped voltage
    drive (i_set = 0), not to the plain PI (FF = 0) nor to the ideal force source."""
    mode = int(P[layout.P_MODE])
    tripped = S[layout.S_TRIPPED] > 0.5
    if P[layout.P_FF] != 1.0 or mode == layout.DRIVE_FORCE or (
            mode == layout.DRIVE_VOLTAGE and not tripped):
        return 0.0, 0.0, False
    imax = P[layout.P_IMAX]
    i_set = 0.0 if tripped else min(max(command, -imax), imax)
    return (P[layout.P_KP] + P[layout.P_R]) / P[layout.P_L], i_set, True


@njit(cache=True, error_model="numpy", inline="always")
def _follows_law(d, ia, ib, ic, wa, wb, wc, lam, i_set) -> bool:
    """Whether the derivatives d at currents (ia, ib, ic) are the regulated law's (no leg
    clipped): to 1e-9 of the law's scale (clipping moves them by far more)."""
    tol = 1e-9 * lam * (abs(i_set) + _max_abs_current(ia, ib, ic) + 1e-3)
    return (abs(d[4] - lam * (wa * i_set - ia)) <= tol and abs(d[5] - lam * (wb * i_set - ib))
            <= tol and abs(d[6] - lam * (wc * i_set - ic)) <= tol)


@njit(cache=True, error_model="numpy")
def _rk4(S, P, command: float, h: float):
    """One RK4 step from S; returns the candidate (x, v, m1, m2, ia, ib, ic, z, e_bus, i2,
    w_fric, w_mot).

    Where the regulated law holds (``_regulated_law``) at all four stages, the phase currents
    are not integrated but taken from its exact solution, i_j(t) = w_j i_set + (i_j(0) -
    w_j i_set) exp(-lambda t), at each stage and at the end, and so are the electrical
    integrals, in closed form (the motor work, which involves the motion, by RK4 as the
    mechanics). RK4's own current update is 4th-order only, and its error at h lambda = 0.45
    carried most of the energy balance's miss (docs/guide/limitations.md). Where a stage finds a
    leg clipped (or a diode, or the plain PI), the step is taken again as plain RK4.
    """
    y0 = (S[layout.S_X], S[layout.S_V], S[layout.S_M1], S[layout.S_M2], S[layout.S_IA],
          S[layout.S_IB], S[layout.S_IC], S[layout.S_Z], S[layout.S_EBUS], S[layout.S_I2],
          S[layout.S_WFRIC], S[layout.S_WMOT])
    st, d, tr = S[layout.S_STUCK] > 0.5, S[layout.S_DIR], S[layout.S_TRIPPED] > 0.5
    sec, off = S[layout.S_SECTOR], S[layout.S_OFF]
    c1 = cylinder_closed(y0[0], 1.0, P[layout.P_XPORT])
    c2 = cylinder_closed(y0[0], -1.0, P[layout.P_XPORT])
    a = derivatives(y0[0], y0[1], y0[2], y0[3], y0[4], y0[5], y0[6], y0[7], command, c1, c2,
                    st, d, tr, sec, off, P)
    hh = 0.5 * h
    lam, i_set, exact = _regulated_law(S, P, command)
    wa, wb, wc, _ = pattern(sec, P)
    exact = exact and _follows_law(a, y0[4], y0[5], y0[6], wa, wb, wc, lam, i_set)
    f_half = np.exp(-lam * hh) if exact else 1.0
    ja, jb, jc = wa * i_set, wb * i_set, wc * i_set
    # the exact currents at the midpoint and the end (each phase on its own: they sum to zero
    # to rounding, and a floating phase stays at exactly 0)
    ha, hb, hc = (ja + (y0[4] - ja) * f_half, jb + (y0[5] - jb) * f_half,
                  jc + (y0[6] - jc) * f_half)
    f_full = f_half * f_half
    ea, eb, ec = (ja + (y0[4] - ja) * f_full, jb + (y0[5] - jb) * f_full,
                  jc + (y0[6] - jc) * f_full)
    for _ in range(2):              # exact currents first where they apply, else plain RK4
        b = derivatives(y0[0] + hh * a[0], y0[1] + hh * a[1], y0[2] + hh * a[2],
                        y0[3] + hh * a[3], ha if exact else y0[4] + hh * a[4],
                        hb if exact else y0[5] + hh * a[5], hc if exact else y0[6] + hh * a[6],
                        y0[7] + hh * a[7], command, c1, c2, st, d, tr, sec, off, P)
        c = derivatives(y0[0] + hh * b[0], y0[1] + hh * b[1], y0[2] + hh * b[2],
                        y0[3] + hh * b[3], ha if exact else y0[4] + hh * b[4],
                        hb if exact else y0[5] + hh * b[5], hc if exact else y0[6] + hh * b[6],
                        y0[7] + hh * b[7], command, c1, c2, st, d, tr, sec, off, P)
        e = derivatives(y0[0] + h * c[0], y0[1] + h * c[1], y0[2] + h * c[2],
                        y0[3] + h * c[3], ea if exact else y0[4] + h * c[4],
                        eb if exact else y0[5] + h * c[5], ec if exact else y0[6] + h * c[6],
                        y0[7] + h * c[7], command, c1, c2, st, d, tr, sec, off, P)
        if not exact or (_follows_law(b, ha, hb, hc, wa, wb, wc, lam, i_set)
                         and _follows_law(c, ha, hb, hc, wa, wb, wc, lam, i_set)
                         and _follows_law(e, ea, eb, ec, wa, wb, wc, lam, i_set)):
            break
        exact = False
    w = h / 6.0
    if exact:
        # int sum_j i_j^2 dt over the exact currents, and the bus energy from p = sum_j u_j i_j
        # = d/dt (L/2 sum_j i_j^2) + R sum_j i_j^2 + F_mot v (drive.py)
        g1, g2 = -np.expm1(-lam * h) / lam, -np.expm1(-2.0 * lam * h) / (2.0 * lam)
        qa, qb, qc = y0[4] - ja, y0[5] - jb, y0[6] - jc
        d_i2 = ((ja * ja + jb * jb + jc * jc) * h + 2.0 * (ja * qa + jb * qb + jc * qc) * g1
                + (qa * qa + qb * qb + qc * qc) * g2)
        d_mag = 0.5 * P[layout.P_L] * ((ea * ea + eb * eb + ec * ec)
                                       - (y0[4] * y0[4] + y0[5] * y0[5] + y0[6] * y0[6]))
        d_wmot = w * (a[11] + 2 * b[11] + 2 * c[11] + e[11])
        i1a, i1b, i1c = ea, eb, ec
        e_bus, i2 = y0[8] + d_mag + P[layout.P_R] * d_i2 + d_wmot, y0[9] + d_i2
    else:
        i1a = y0[4] + w * (a[4] + 2 * b[4] + 2 * c[4] + e[4])
        i1b = y0[5] + w * (a[5] + 2 * b[5] + 2 * c[5] + e[5])
        i1c = y0[6] + w * (a[6] + 2 * b[6] + 2 * c[6] + e[6])
        e_bus = y0[8] + w * (a[8] + 2 * b[8] + 2 * c[8] + e[8])
        i2 = y0[9] + w * (a[9] + 2 * b[9] + 2 * c[9] + e[9])
    return (y0[0] + w * (a[0] + 2 * b[0] + 2 * c[0] + e[0]),
            y0[1] + w * (a[1] + 2 * b[1] + 2 * c[1] + e[1]),
            y0[2] + w * (a[2] + 2 * b[2] + 2 * c[2] + e[2]),
            y0[3] + w * (a[3] + 2 * b[3] + 2 * c[3] + e[3]),
            i1a, i1b, i1c,
            y0[7] + w * (a[7] + 2 * b[7] + 2 * c[7] + e[7]),
            e_bus, i2,
            y0[10] + w * (a[10] + 2 * b[10] + 2 * c[10] + e[10]),
            y0[11] + w * (a[11] + 2 * b[11] + 2 * c[11] + e[11]))


@njit(cache=True, error_model="numpy", inline="always")
def _hermite_x(x0, v0, x1, v1, h, s):
    """Position at fraction s of the step on the cubic Hermite through both ends."""
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * x0 + (s3 - 2 * s2 + s) * h * v0
            + (-2 * s3 + 3 * s2) * x1 + (s3 - s2) * h * v1)


@njit(cache=True, error_model="numpy")
def _crossing(x0, v0, x1, v1, h, s_end, x_end, target, sgn):
    """Fraction in [0, s_end] where x first crosses target, or 2 if it does not before s_end.

    The sides are sgn (x - target) > 0 and <= 0 (sgn = -1 for a level whose "inside" is below
    it, e.g. cylinder 2's port), so that a state snapped exactly onto the level is on the side
    the event meant.

    Up to s_end (the turning point, if the step has one; else 1, with x_end = x1) the motion is
    monotonic, so a sign change of x - target between the ends is the one crossing. Beyond a
    turning point x can come back across the target; looking only up to it finds the first
    crossing, never a later one, and never a crossing at s = 0 of the level a state was just
    snapped off (which would repeat the event forever and stall simulated time). The root
    is found by Newton on the cubic Hermite from the linear guess, kept inside [0, s_end].
    """
    if (sgn * (x0 - target) > 0.0) == (sgn * (x_end - target) > 0.0):
        return 2.0
    s = min(max(s_end * (target - x0) / (x_end - x0), 0.0), s_end)
    for _ in range(4):
        s2 = s * s
        xs = _hermite_x(x0, v0, x1, v1, h, s)
        dxs = ((6 * s2 - 6 * s) * x0 + (3 * s2 - 4 * s + 1) * h * v0
               + (-6 * s2 + 6 * s) * x1 + (3 * s2 - 2 * s) * h * v1)
        if dxs == 0.0:
            break
        s = min(max(s - (xs - target) / dxs, 0.0), s_end)
    return s


@njit(cache=True, error_model="numpy", inline="always")
def _phase_emf(j: int, x: float, v: float, P) -> float:
    ka, kb, kc = phase_constants(x, P)
    k = ka if j == 0 else (kb if j == 1 else kc)
    return k * v


@njit(cache=True, error_model="numpy", inline="always")
def _max_abs_current(ia: float, ib: float, ic: float) -> float:
    return max(abs(ia), max(abs(ib), abs(ic)))


@njit(cache=True, error_model="numpy")
def _first_event(S, P, command, h, y, allow_unstick):
    """(fraction, kind) of the earliest event in the candidate step y, or (1, EV_NONE)."""
    x0, v0 = S[layout.S_X], S[layout.S_V]
    x1, v1 = y[0], y[1]
    best, kind = 2.0, EV_NONE
    stuck = S[layout.S_STUCK] > 0.5
    prescribed = P[layout.P_PRESCRIBED] > 0.5
    # A turning point first: position events are looked for only up to it.
    s_end, x_end = 1.0, x1
    if not stuck and not prescribed:
        d = S[layout.S_DIR]
        if v0 * d > 0.0 and v1 * d <= 0.0:
            best, kind = v0 / (v0 - v1), EV_REVERSAL
            s_end, x_end = best, _hermite_x(x0, v0, x1, v1, h, best)
        elif v0 * d <= 0.0 and v1 * d < 0.0:
            return 0.0, EV_STALL      # started from rest, forces fell back below friction
    if not prescribed:
        xp = P[layout.P_XPORT]
        s = _crossing(x0, v0, x1, v1, h, s_end, x_end, xp, 1.0)
        if s < best:
            best, kind = s, EV_PORT1
        s = _crossing(x0, v0, x1, v1, h, s_end, x_end, -xp, -1.0)
        if s < best:
            best, kind = s, EV_PORT2
        xh = P[layout.P_XHEAD]
        if abs(x0) < xh <= abs(x_end):
            side = 1.0 if x_end > 0.0 else -1.0
            # min: a step ending exactly on the head strikes it at its end
            s = min(_crossing(x0, v0, x1, v1, h, s_end, x_end, side * xh, side), s_end)
            if s < best:
                best, kind = s, EV_HEAD
    tr = S[layout.S_TRIPPED] > 0.5
    if stuck and allow_unstick:
        g1 = abs(external_force(x0, 0.0, y[2], y[3], y[4], y[5], y[6], y[7], command,
                                S[layout.S_SECTOR], S[layout.S_OFF], tr, P)) - P[layout.P_BREAKAWAY]
        if g1 > 0.0:     # only now is the force at the step start needed, to locate the break
            g0 = abs(external_force(
                x0, 0.0, S[layout.S_M1], S[layout.S_M2], S[layout.S_IA], S[layout.S_IB],
                S[layout.S_IC], S[layout.S_Z], command, S[layout.S_SECTOR], S[layout.S_OFF],
                tr, P)) - P[layout.P_BREAKAWAY]
            s = g0 / (g0 - g1) if g0 < 0.0 else 0.0
            if s < best:
                best, kind = s, EV_UNSTICK
    mode = int(P[layout.P_MODE])
    if mode == layout.DRIVE_FORCE:
        return min(best, 1.0), kind
    if _trips(S, P, y):
        s = _trip_guess(S, P, y)
        if s < best:
            best, kind = s, EV_TRIP
    if not stuck:
        # The next sector boundary in the direction of motion (one at a time: a substep that
        # spans several is split at each in turn).
        d = S[layout.S_DIR]
        sec = S[layout.S_SECTOR]
        xb = sector_boundary(sec + 1.0 if d > 0.0 else sec, P)
        s = _crossing(x0, v0, x1, v1, h, s_end, x_end, xb, d)
        if s < best:
            best, kind = s, EV_SECTOR
    off = int(pattern(S[layout.S_SECTOR], P)[3])
    if off >= 0:
        state = S[layout.S_OFF]
        if state != 0.0:
            # clamped: its current (sign -state) must not pass through zero
            j0, j1 = S[layout.S_IA + off], y[4 + off]
            if j1 * state >= 0.0:
                s = j0 / (j0 - j1) if j0 != j1 else 0.0
                if s < best:
                    best, kind = s, EV_ZERO
        elif 1.5 * P[layout.P_KPH] * max(abs(v0), abs(v1)) > 0.5 * P[layout.P_VBUS]:
            # floating at u_f = 1.5 e_f (centred PWM): can it reach a rail in this step?
            rail = 0.5 * P[layout.P_VBUS]
            b0 = abs(1.5 * _phase_emf(off, x0, v0, P)) - rail
            b1 = abs(1.5 * _phase_emf(off, x1, v1, P)) - rail
            if b1 > 0.0:
                s = -b0 / (b1 - b0) if b0 < 0.0 else 0.0
                if s < best:
                    best, kind = s, EV_DIODE
    return min(best, 1.0), kind


@njit(cache=True, error_model="numpy", inline="always")
def _trips(S, P, y) -> bool:
    """Voltage drive, not yet tripped, and a phase current at I_max by the candidate's end."""
    return (int(P[layout.P_MODE]) == layout.DRIVE_VOLTAGE and S[layout.S_TRIPPED] < 0.5
            and _max_abs_current(y[4], y[5], y[6]) >= P[layout.P_IMAX])


@njit(cache=True, error_model="numpy", inline="always")
def _trip_guess(S, P, y) -> float:
    """The trip's fraction of the candidate step, linear in the largest phase current (0 if the
    step starts at or above I_max)."""
    i0 = _max_abs_current(S[layout.S_IA], S[layout.S_IB], S[layout.S_IC])
    i1 = _max_abs_current(y[4], y[5], y[6])
    return max((P[layout.P_IMAX] - i0) / (i1 - i0), 0.0) if i1 > i0 else 0.0


@njit(cache=True, error_model="numpy")
def _refined_trip(S, P, command: float, h: float, s: float, y) -> float:
    """The trip's fraction of h, to 1e-9 A (_refine_current on the phase largest at the end)."""
    j = 0 if abs(y[4]) >= max(abs(y[5]), abs(y[6])) else (1 if abs(y[5]) >= abs(y[6]) else 2)
    level = P[layout.P_IMAX] if y[4 + j] > 0.0 else -P[layout.P_IMAX]
    if abs(S[layout.S_IA + j]) < P[layout.P_IMAX]:
        return _refine_current(S, P, command, h, s, y, j, level)
    return s


@njit(cache=True, error_model="numpy", inline="always")
def _pattern_current(S, P) -> float:
    """The current along the sector's set-point pattern (what the observation shows), A."""
    wa, wb, wc, _ = pattern(S[layout.S_SECTOR], P)
    return ((wa * S[layout.S_IA] + wb * S[layout.S_IB] + wc * S[layout.S_IC])
            / pattern_norm(int(P[layout.P_COMM])))


@njit(cache=True, error_model="numpy")
def _commit(S, P, command, y, h):
    S[layout.S_X], S[layout.S_V], S[layout.S_M1], S[layout.S_M2] = y[0], y[1], y[2], y[3]
    S[layout.S_IA], S[layout.S_IB], S[layout.S_IC], S[layout.S_Z] = y[4], y[5], y[6], y[7]
    S[layout.S_EBUS], S[layout.S_I2], S[layout.S_WFRIC], S[layout.S_WMOT] = y[8], y[9], y[10], y[11]
    if int(P[layout.P_MODE]) == layout.DRIVE_FORCE:
        S[layout.S_I] = command / P[layout.P_FORCE_CONST]
        S[layout.S_PEAK_I] = max(S[layout.S_PEAK_I], abs(S[layout.S_I]))
    else:
        S[layout.S_I] = _pattern_current(S, P)
        S[layout.S_PEAK_I] = max(S[layout.S_PEAK_I], _max_abs_current(y[4], y[5], y[6]))
    S[layout.S_T] += h


@njit(cache=True, error_model="numpy", inline="always")
def _sync_open_cylinders(S, P):
    """An open cylinder holds ambient gas filling its volume (keeps the state meaningful)."""
    if P[layout.P_PRESCRIBED] > 0.5:
        return
    x = S[layout.S_X]
    if not cylinder_closed(x, 1.0, P[layout.P_XPORT]):
        S[layout.S_M1] = P[layout.P_RHO_A] * volume(x, 1.0, P)
    if not cylinder_closed(x, -1.0, P[layout.P_XPORT]):
        S[layout.S_M2] = P[layout.P_RHO_A] * volume(x, -1.0, P)


@njit(cache=True, error_model="numpy", inline="always")
def _track_pressure_peaks(S, P):
    """Pressure peaks need checking only at turning points and interval ends: between them a
    closed cylinder's pressure is monotonic in x (blow-by is slow against a stroke)."""
    p1, p2 = pressures(S, P)
    S[layout.S_PEAK_P1] = max(S[layout.S_PEAK_P1], p1)
    S[layout.S_PEAK_P2] = max(S[layout.S_PEAK_P2], p2)
    return p1, p2


@njit(cache=True, error_model="numpy")
def _settle(S, P, command):
    """At v = 0: stick if stiction can hold the translator, else slide along F_ext."""
    S[layout.S_V] = 0.0
    f = external_force(S[layout.S_X], 0.0, S[layout.S_M1], S[layout.S_M2], S[layout.S_IA],
                       S[layout.S_IB], S[layout.S_IC], S[layout.S_Z], command,
                       S[layout.S_SECTOR], S[layout.S_OFF], S[layout.S_TRIPPED] > 0.5, P)
    if abs(f) <= P[layout.P_BREAKAWAY]:
        S[layout.S_STUCK] = 1.0
    else:
        S[layout.S_STUCK] = 0.0
        S[layout.S_DIR] = 1.0 if f > 0.0 else -1.0


@njit(cache=True, error_model="numpy")
def _float_or_clamp(S, P, off: int) -> float:
    """Off-leg state for a zero current: floating unless 1.5 e_f is beyond a rail (a diode)."""
    e = 1.5 * _phase_emf(off, S[layout.S_X], S[layout.S_V], P)
    if abs(e) > 0.5 * P[layout.P_VBUS]:
        return 1.0 if e > 0.0 else -1.0
    return 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _zero_off_current(S, off: int) -> None:
    """Set the off leg's current to exactly 0, giving the (tiny) residual of the event location
    to the other two phases so that the three still sum to zero."""
    r = S[layout.S_IA + off]
    S[layout.S_IA + off] = 0.0
    S[layout.S_IA + (off + 1) % 3] += 0.5 * r
    S[layout.S_IA + (off + 2) % 3] += 0.5 * r


@njit(cache=True, error_model="numpy")
def _enter_sector(S, P, direction: float) -> None:
    """Cross a sector boundary: the new off leg is clamped by its current's sign (or floats)."""
    sec = S[layout.S_SECTOR]
    xb = sector_boundary(sec + 1.0 if direction > 0.0 else sec, P)
    S[layout.S_X] = xb + direction * _SNAP
    S[layout.S_SECTOR] = sec + direction
    off = int(pattern(S[layout.S_SECTOR], P)[3])
    if off >= 0:
        i = S[layout.S_IA + off]
        if abs(i) > 1e-9:
            S[layout.S_OFF] = -1.0 if i > 0.0 else 1.0
        else:
            _zero_off_current(S, off)
            S[layout.S_OFF] = _float_or_clamp(S, P, off)


@njit(cache=True, error_model="numpy")
def _apply_event(S, P, command, kind):
    x, xp = S[layout.S_X], P[layout.P_XPORT]
    if kind == EV_PORT1:
        if moving_towards_head(S[layout.S_V], 1.0):   # piston 1 covers its port: trap ambient gas
            S[layout.S_X] = xp + _SNAP
            S[layout.S_M1] = P[layout.P_RHO_A] * volume(xp, 1.0, P)
            S[layout.S_FRESH1] = 1.0
        else:
            S[layout.S_X] = xp
    elif kind == EV_PORT2:
        if moving_towards_head(S[layout.S_V], -1.0):
            S[layout.S_X] = -xp - _SNAP
            S[layout.S_M2] = P[layout.P_RHO_A] * volume(-xp, -1.0, P)
            S[layout.S_FRESH2] = 1.0
        else:
            S[layout.S_X] = -xp
    elif kind == EV_HEAD:
        xh = P[layout.P_XHEAD]
        S[layout.S_X] = xh if x > 0.0 else -xh
        S[layout.S_V] = 0.0
        S[layout.S_HEAD] = 1.0
        S[layout.S_STUCK] = 1.0
    elif kind == EV_REVERSAL:
        _track_pressure_peaks(S, P)
        S[layout.S_TP_PREV] = S[layout.S_TP_LAST]
        S[layout.S_TP_LAST] = x
        S[layout.S_TP_COUNT] += 1.0
        S[layout.S_TP_PREV_FRESH] = S[layout.S_TP_LAST_FRESH]
        S[layout.S_TP_LAST_FRESH] = S[layout.S_FRESH1] if x > 0.0 else S[layout.S_FRESH2]
        _settle(S, P, command)
    elif kind == EV_STALL:
        S[layout.S_V] = 0.0
        S[layout.S_STUCK] = 1.0
    elif kind == EV_UNSTICK:
        _settle(S, P, command)
    elif kind == EV_TRIP:
        S[layout.S_TRIPPED] = 1.0
        S[layout.S_Z] = 0.0           # the bridge is off: nothing of the regulator carries over
    elif kind == EV_SECTOR:
        _enter_sector(S, P, S[layout.S_DIR])
    elif kind == EV_ZERO:
        off = int(pattern(S[layout.S_SECTOR], P)[3])
        _zero_off_current(S, off)
        state = _float_or_clamp(S, P, off)
        # The current ran to zero, so its own diode cannot be the one to conduct next.
        S[layout.S_OFF] = 0.0 if state == S[layout.S_OFF] else state
    elif kind == EV_DIODE:
        off = int(pattern(S[layout.S_SECTOR], P)[3])
        S[layout.S_OFF] = 1.0 if _phase_emf(off, S[layout.S_X], S[layout.S_V], P) > 0.0 else -1.0


@njit(cache=True, error_model="numpy")
def _refine_current(S, P, command: float, h: float, s: float, y, j: int, level: float) -> float:
    """Fraction of h where phase j's current reaches level, to 1e-9 A: regula falsi on RK4
    steps from S. The linear guess from the candidate step y can be off by ~0.01 A, which a
    zero snap would hand to the other phases, or a trip would let through above I_max."""
    s_lo, g_lo, s_hi, g_hi = 0.0, S[layout.S_IA + j] - level, 1.0, y[4 + j] - level
    for _ in range(8):
        g = _rk4(S, P, command, s * h)[4 + j] - level
        S[layout.S_RK4] += 1.0
        if abs(g) < 1e-9:
            break
        if (g > 0.0) == (g_lo > 0.0):
            s_lo, g_lo = s, g
        else:
            s_hi, g_hi = s, g
        s = s_lo - g_lo * (s_hi - s_lo) / (g_hi - g_lo)
    return s


@njit(cache=True, error_model="numpy")
def _rk4_part(S, P, command: float, h: float, allow_unstick: bool) -> bool:
    """One RK4 step of length h with event location; returns allow_unstick for the next."""
    remaining = h
    for _ in range(16):
        if S[layout.S_HEAD] > 0.5:
            break
        y = _rk4(S, P, command, remaining)
        S[layout.S_RK4] += 1.0
        s, kind = _first_event(S, P, command, remaining, y, allow_unstick)
        # A stall holds the translator for the rest of this substep (it would otherwise
        # unstick and stall again at the same instant).
        allow_unstick = allow_unstick and kind != EV_STALL
        if kind == EV_NONE:
            _commit(S, P, command, y, remaining)
            remaining = 0.0
        else:
            if kind == EV_ZERO:
                s = _refine_current(S, P, command, remaining, s, y,
                                    int(pattern(S[layout.S_SECTOR], P)[3]), 0.0)
            elif kind == EV_TRIP:
                s = _refined_trip(S, P, command, remaining, s, y)
            elif _trips(S, P, y):
                # The trip's linear guess can fall after the crossing itself; an event between
                # the two (a turning point) would then carry the current past I_max: compare
                # with the refined trip instead.
                s_trip = _refined_trip(S, P, command, remaining, _trip_guess(S, P, y), y)
                if s_trip < s:
                    s, kind = s_trip, EV_TRIP
            hs = s * remaining
            if hs > 0.0:
                _commit(S, P, command, _rk4(S, P, command, hs), hs)
                S[layout.S_RK4] += 1.0
            _apply_event(S, P, command, kind)
            remaining -= hs
        _sync_open_cylinders(S, P)
        if remaining <= 1e-15:
            break
    if remaining > 1e-15 and S[layout.S_HEAD] < 0.5:
        # More events in one step than the loop allows: finish it unsplit so that time
        # always advances, and count it (tests assert the count stays 0).
        _commit(S, P, command, _rk4(S, P, command, remaining), remaining)
        _sync_open_cylinders(S, P)
        S[layout.S_RK4] += 1.0
        S[layout.S_UNRESOLVED] += 1.0
    return allow_unstick


@njit(cache=True, error_model="numpy", inline="always")
def balance_miss(S, P) -> float:
    """Energy balance of the drive since reset, J: bus energy - (motor work + copper loss +
    magnetic energy). Zero for the exact solution."""
    magnetic = 0.5 * P[layout.P_L] * (S[layout.S_IA] ** 2 + S[layout.S_IB] ** 2
                                      + S[layout.S_IC] ** 2)
    return S[layout.S_EBUS] - (S[layout.S_WMOT] + P[layout.P_R] * S[layout.S_I2] + magnetic)


@njit(cache=True, error_model="numpy", inline="always")
def balance_holds(S, P) -> bool:
    """The balance's miss within ENERGY_TOL of the bus energy so far (floored at 1 mJ)."""
    return abs(balance_miss(S, P)) <= layout.ENERGY_TOL * max(abs(S[layout.S_EBUS]),
                                                              layout.ENERGY_FLOOR_J)


@njit(cache=True, error_model="numpy")
def substep(S, P, command: float, h: float, S0) -> None:
    """Advance S by h seconds: P_NSPLIT RK4 steps, each with event location.

    With the electrics on, a substep that ends with the energy balance outside ENERGY_TOL is
    redone from its start (kept in the scratch row S0) with 2, 4, ... ENERGY_REFINE_MAX times
    the RK4 steps until it holds; the discarded steps stay in the S_RK4 count. Where the bus
    energy falls back (magnetic energy returned to the bus) below what the miss so far allows,
    no substep can restore the balance: each is then refined to ENERGY_REFINE_MAX (31 times the
    work), which keeps its own miss small; the cost is paid only on such plants.
    """
    n = int(P[layout.P_NSPLIT])
    checked = int(P[layout.P_MODE]) != layout.DRIVE_FORCE
    if checked:
        S0[:] = S
    k = 1
    while True:
        m = n * k
        allow_unstick = True
        for _ in range(m):
            allow_unstick = _rk4_part(S, P, command, h / m, allow_unstick)
        if not checked or k >= layout.ENERGY_REFINE_MAX or balance_holds(S, P):
            return
        rk4 = S[layout.S_RK4]
        S[:] = S0
        S[layout.S_RK4] = rk4
        k *= 2


@njit(cache=True, error_model="numpy")
def advance(S, P, command: float, n_substeps: int) -> None:
    """Advance one plant by n_substeps substeps at a constant command; peaks cover this call."""
    S, P = borrowed(S), borrowed(P)     # the hot loop below without reference counting
    begin_period(S, P)
    h = P[layout.P_H]
    S0 = np.empty_like(S)               # substep's scratch row, once per period
    for _ in range(n_substeps):
        if S[layout.S_HEAD] > 0.5:      # a head strike ends the simulation: the state stays there
            break
        substep(S, P, command, h, S0)
    end_period(S, P)


@njit(cache=True, error_model="numpy")
def begin_period(S, P) -> None:
    """Start the per-call peaks (current, pressures, RK4 count) of a control period."""
    if int(P[layout.P_MODE]) == layout.DRIVE_FORCE:
        S[layout.S_PEAK_I] = abs(S[layout.S_I])
    else:
        S[layout.S_PEAK_I] = _max_abs_current(S[layout.S_IA], S[layout.S_IB], S[layout.S_IC])
    S[layout.S_RK4] = 0.0
    S[layout.S_PEAK_P1] = 0.0
    S[layout.S_PEAK_P2] = 0.0
    _track_pressure_peaks(S, P)


@njit(cache=True, error_model="numpy")
def end_period(S, P) -> None:
    """Close a control period: the pressure peaks and the measured pressures."""
    S[layout.S_P1], S[layout.S_P2] = _track_pressure_peaks(S, P)


@njit(cache=True, error_model="numpy", parallel=False)
def advance_batch(S, P, commands, n_substeps: int) -> None:
    """advance() for every row of S (N x N_STATE) and P (N x N_PARAMS)."""
    for e in prange(S.shape[0]):
        advance(S[e], P[e], commands[e], n_substeps)


@njit(cache=True, error_model="numpy")
def reset_state(S, P, x0: float) -> None:
    """At rest at x0 with ambient gas in both cylinders (leakage has equalised), no current."""
    S[:] = 0.0
    S[layout.S_X] = x0
    S[layout.S_M1] = P[layout.P_RHO_A] * volume(x0, 1.0, P)
    S[layout.S_M2] = P[layout.P_RHO_A] * volume(x0, -1.0, P)
    S[layout.S_DIR] = 1.0
    S[layout.S_TP_LAST] = np.nan
    S[layout.S_TP_PREV] = np.nan
    S[layout.S_SECTOR] = sector_index(x0, P)
    S[layout.S_OFF] = 0.0
    _settle(S, P, 0.0)
    S[layout.S_PEAK_I] = 0.0
    S[layout.S_P1], S[layout.S_P2] = _track_pressure_peaks(S, P)
