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
  trip        voltage drive only: |i| reaches I_max, the bridge turns off
  sector      commutation sector boundary (a kink in k(x); resolved for accuracy)

``advance`` runs one environment, ``advance_batch`` many (one row of S and P each) in one call,
with the same code, so both give identical numbers.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from lg_env.plant import layout as L
from lg_env.plant.cogging import cogging_energy
from lg_env.plant.commutation import sector_boundary, sector_index
from lg_env.plant.dynamics import derivatives, external_force
from lg_env.plant.gas_spring import potential_energy, pressure, volume

EV_NONE, EV_PORT1, EV_PORT2, EV_HEAD, EV_REVERSAL, EV_UNSTICK, EV_TRIP, EV_SECTOR, EV_STALL = range(9)
_MIN_EVENT_DT = 1e-9       # s: a kink closer than this to the step start is not worth a split
_SNAP = 1e-13              # m: puts a snapped position on the intended side of a port


@njit(cache=True, error_model="numpy", inline="always")
def _rk4(S, P, command: float, h: float):
    """One RK4 step from S; returns the candidate (x, v, m1, m2, i, e_bus, i2, w_fric)."""
    x, v, m1, m2, i = S[L.S_X], S[L.S_V], S[L.S_M1], S[L.S_M2], S[L.S_I]
    st, d, tr = S[L.S_STUCK] > 0.5, S[L.S_DIR], S[L.S_TRIPPED] > 0.5
    c1, c2 = x > P[L.P_XPORT], x < -P[L.P_XPORT]
    a = derivatives(x, v, m1, m2, i, command, c1, c2, st, d, tr, P)
    hh = 0.5 * h
    b = derivatives(x + hh * a[0], v + hh * a[1], m1 + hh * a[2], m2 + hh * a[3], i + hh * a[4],
                    command, c1, c2, st, d, tr, P)
    c = derivatives(x + hh * b[0], v + hh * b[1], m1 + hh * b[2], m2 + hh * b[3], i + hh * b[4],
                    command, c1, c2, st, d, tr, P)
    e = derivatives(x + h * c[0], v + h * c[1], m1 + h * c[2], m2 + h * c[3], i + h * c[4],
                    command, c1, c2, st, d, tr, P)
    w = h / 6.0
    return (x + w * (a[0] + 2 * b[0] + 2 * c[0] + e[0]),
            v + w * (a[1] + 2 * b[1] + 2 * c[1] + e[1]),
            m1 + w * (a[2] + 2 * b[2] + 2 * c[2] + e[2]),
            m2 + w * (a[3] + 2 * b[3] + 2 * c[3] + e[3]),
            i + w * (a[4] + 2 * b[4] + 2 * c[4] + e[4]),
            S[L.S_EBUS] + w * (a[5] + 2 * b[5] + 2 * c[5] + e[5]),
            S[L.S_I2] + w * (a[6] + 2 * b[6] + 2 * c[6] + e[6]),
            S[L.S_WFRIC] + w * (a[7] + 2 * b[7] + 2 * c[7] + e[7]))


@njit(cache=True, error_model="numpy", inline="always")
def _hermite_x(x0, v0, x1, v1, h, s):
    """Position at fraction s of the step on the cubic Hermite through both ends."""
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * x0 + (s3 - 2 * s2 + s) * h * v0
            + (-2 * s3 + 3 * s2) * x1 + (s3 - s2) * h * v1)


@njit(cache=True, error_model="numpy", inline="always")
def _crossing(x0, v0, x1, v1, h, s_end, x_end, target, sgn):
    """Fraction in [0, s_end] where x first crosses target, or 2 if it does not before s_end.

    The sides are sgn (x - target) > 0 and <= 0 (sgn = -1 for a level whose "inside" is below
    it, e.g. cylinder 2's port), so that a state snapped exactly onto the level is on the side
    the event meant.

    Up to s_end (the turning point, if the step has one; else 1, with x_end = x1) the motion is
    monotonic, so a sign change of x - target between the ends is the one crossing. Beyond a
    turning point x can come back across the target; looking only up to it finds the first
    crossing, never a later one, and never a crossing at s = 0 of the level a state was just
    snapped off (which would repeat the event forever: the stall found by the bench). The root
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
def _first_event(S, P, command, h, x1, v1, m1, m2, i1, allow_unstick):
    """(fraction, kind) of the earliest event in the candidate step, or (1, EV_NONE)."""
    x0, v0 = S[L.S_X], S[L.S_V]
    best, kind = 2.0, EV_NONE
    stuck = S[L.S_STUCK] > 0.5
    # A turning point first: position events are looked for only up to it.
    s_end, x_end = 1.0, x1
    if not stuck:
        d = S[L.S_DIR]
        if v0 * d > 0.0 and v1 * d <= 0.0:
            best, kind = v0 / (v0 - v1), EV_REVERSAL
            s_end, x_end = best, _hermite_x(x0, v0, x1, v1, h, best)
        elif v0 * d <= 0.0 and v1 * d < 0.0:
            return 0.0, EV_STALL      # started from rest, forces fell back below friction
    xp = P[L.P_XPORT]
    s = _crossing(x0, v0, x1, v1, h, s_end, x_end, xp, 1.0)
    if s < best:
        best, kind = s, EV_PORT1
    s = _crossing(x0, v0, x1, v1, h, s_end, x_end, -xp, -1.0)
    if s < best:
        best, kind = s, EV_PORT2
    xh = P[L.P_XHEAD]
    if abs(x0) < xh <= abs(x_end):
        side = 1.0 if x_end > 0.0 else -1.0
        # min: a step ending exactly on the head strikes it at its end
        s = min(_crossing(x0, v0, x1, v1, h, s_end, x_end, side * xh, side), s_end)
        if s < best:
            best, kind = s, EV_HEAD
    if stuck and allow_unstick:
        tr = S[L.S_TRIPPED] > 0.5
        g1 = abs(external_force(x0, 0.0, m1, m2, i1, command, tr, P)) - P[L.P_FS]
        if g1 > 0.0:     # only now is the force at the step start needed, to locate the break
            g0 = abs(external_force(x0, 0.0, S[L.S_M1], S[L.S_M2], S[L.S_I], command, tr,
                                    P)) - P[L.P_FS]
            s = g0 / (g0 - g1) if g0 < 0.0 else 0.0
            if s < best:
                best, kind = s, EV_UNSTICK
    mode = int(P[L.P_MODE])
    if mode == L.DRIVE_VOLTAGE and S[L.S_TRIPPED] < 0.5:
        i0, imax = abs(S[L.S_I]), P[L.P_IMAX]
        if abs(i1) >= imax:
            s = (imax - i0) / (abs(i1) - i0) if abs(i1) > i0 else 0.0
            if s < best:
                best, kind = s, EV_TRIP
    if mode != L.DRIVE_FORCE and not stuck:
        k0, k1 = sector_index(x0, P), sector_index(x_end, P)
        if k0 != k1:
            xb = sector_boundary(max(k0, k1), P)
            s = _crossing(x0, v0, x1, v1, h, s_end, x_end, xb, 1.0)
            if s * h > _MIN_EVENT_DT and s < best:
                best, kind = s, EV_SECTOR
    return min(best, 1.0), kind


@njit(cache=True, error_model="numpy", inline="always")
def _commit(S, P, command, y, h):
    S[L.S_X], S[L.S_V], S[L.S_M1], S[L.S_M2] = y[0], y[1], y[2], y[3]
    S[L.S_EBUS], S[L.S_I2], S[L.S_WFRIC] = y[5], y[6], y[7]
    S[L.S_I] = command / P[L.P_KF] if int(P[L.P_MODE]) == L.DRIVE_FORCE else y[4]
    S[L.S_T] += h


@njit(cache=True, error_model="numpy", inline="always")
def _sync_open_cylinders(S, P):
    """An open cylinder holds ambient gas filling its volume (keeps the state meaningful)."""
    x = S[L.S_X]
    if not x > P[L.P_XPORT]:
        S[L.S_M1] = P[L.P_RHO_A] * volume(x, 1.0, P)
    if not x < -P[L.P_XPORT]:
        S[L.S_M2] = P[L.P_RHO_A] * volume(x, -1.0, P)


@njit(cache=True, error_model="numpy")
def pressures(S, P):
    """(p1, p2) of the state, Pa."""
    x = S[L.S_X]
    p1 = pressure(S[L.S_M1], volume(x, 1.0, P), P) if x > P[L.P_XPORT] else P[L.P_PA]
    p2 = pressure(S[L.S_M2], volume(x, -1.0, P), P) if x < -P[L.P_XPORT] else P[L.P_PA]
    return p1, p2


@njit(cache=True, error_model="numpy", inline="always")
def _track_pressure_peaks(S, P):
    """Pressure peaks need checking only at turning points and interval ends: between them a
    closed cylinder's pressure is monotonic in x (blow-by is slow against a stroke)."""
    p1, p2 = pressures(S, P)
    S[L.S_PEAK_P1] = max(S[L.S_PEAK_P1], p1)
    S[L.S_PEAK_P2] = max(S[L.S_PEAK_P2], p2)
    return p1, p2


@njit(cache=True, error_model="numpy", inline="always")
def _settle(S, P, command):
    """At v = 0: stick if stiction can hold the translator, else slide along F_ext."""
    S[L.S_V] = 0.0
    f = external_force(S[L.S_X], 0.0, S[L.S_M1], S[L.S_M2], S[L.S_I], command,
                       S[L.S_TRIPPED] > 0.5, P)
    if abs(f) <= P[L.P_FS]:
        S[L.S_STUCK] = 1.0
    else:
        S[L.S_STUCK] = 0.0
        S[L.S_DIR] = 1.0 if f > 0.0 else -1.0


@njit(cache=True, error_model="numpy", inline="always")
def _apply_event(S, P, command, kind):
    x, xp = S[L.S_X], P[L.P_XPORT]
    if kind == EV_PORT1:
        if S[L.S_V] > 0.0:       # piston 1 covers its port: trap ambient gas
            S[L.S_X] = xp + _SNAP
            S[L.S_M1] = P[L.P_RHO_A] * volume(xp, 1.0, P)
        else:
            S[L.S_X] = xp
    elif kind == EV_PORT2:
        if S[L.S_V] < 0.0:
            S[L.S_X] = -xp - _SNAP
            S[L.S_M2] = P[L.P_RHO_A] * volume(-xp, -1.0, P)
        else:
            S[L.S_X] = -xp
    elif kind == EV_HEAD:
        xh = P[L.P_XHEAD]
        S[L.S_X] = xh if x > 0.0 else -xh
        S[L.S_V] = 0.0
        S[L.S_HEAD] = 1.0
        S[L.S_STUCK] = 1.0
    elif kind == EV_REVERSAL:
        _track_pressure_peaks(S, P)
        S[L.S_TP_PREV] = S[L.S_TP_LAST]
        S[L.S_TP_LAST] = x
        S[L.S_TP_COUNT] += 1.0
        _settle(S, P, command)
    elif kind == EV_STALL:
        S[L.S_V] = 0.0
        S[L.S_STUCK] = 1.0
    elif kind == EV_UNSTICK:
        _settle(S, P, command)
    elif kind == EV_TRIP:
        S[L.S_TRIPPED] = 1.0
        S[L.S_I] = P[L.P_IMAX] if S[L.S_I] > 0.0 else -P[L.P_IMAX]


@njit(cache=True, error_model="numpy")
def substep(S, P, command: float, h: float) -> None:
    """Advance S by h seconds (RK4 with event location)."""
    remaining = h
    allow_unstick = True
    for _ in range(16):
        if S[L.S_HEAD] > 0.5:
            break
        y = _rk4(S, P, command, remaining)
        S[L.S_RK4] += 1.0
        s, kind = _first_event(S, P, command, remaining, y[0], y[1], y[2], y[3], y[4],
                               allow_unstick)
        # A stall holds the translator for the rest of this substep (it would otherwise
        # unstick and stall again at the same instant).
        allow_unstick = allow_unstick and kind != EV_STALL
        if kind == EV_NONE:
            _commit(S, P, command, y, remaining)
            remaining = 0.0
        else:
            hs = s * remaining
            if hs > 0.0:
                _commit(S, P, command, _rk4(S, P, command, hs), hs)
                S[L.S_RK4] += 1.0
            _apply_event(S, P, command, kind)
            remaining -= hs
        _sync_open_cylinders(S, P)
        S[L.S_PEAK_I] = max(S[L.S_PEAK_I], abs(S[L.S_I]))
        if remaining <= 1e-15:
            break
    if remaining > 1e-15 and S[L.S_HEAD] < 0.5:
        # More events in one substep than the loop allows: finish it unsplit so that time
        # always advances, and count it (tests assert the count stays 0).
        _commit(S, P, command, _rk4(S, P, command, remaining), remaining)
        _sync_open_cylinders(S, P)
        S[L.S_RK4] += 1.0
        S[L.S_UNRESOLVED] += 1.0


@njit(cache=True, error_model="numpy")
def advance(S, P, command: float, n_substeps: int) -> None:
    """Advance one plant by n_substeps substeps at a constant command; peaks cover this call."""
    S[L.S_PEAK_I] = abs(S[L.S_I])
    S[L.S_RK4] = 0.0
    S[L.S_PEAK_P1] = 0.0
    S[L.S_PEAK_P2] = 0.0
    _track_pressure_peaks(S, P)
    h = P[L.P_H]
    for _ in range(n_substeps):
        if S[L.S_HEAD] > 0.5:      # a head strike ends the simulation: the state stays there
            break
        substep(S, P, command, h)
    S[L.S_P1], S[L.S_P2] = _track_pressure_peaks(S, P)


@njit(cache=True, error_model="numpy", parallel=False)
def advance_batch(S, P, commands, n_substeps: int) -> None:
    """advance() for every row of S (N x N_STATE) and P (N x N_PARAMS)."""
    for e in prange(S.shape[0]):
        advance(S[e], P[e], commands[e], n_substeps)


@njit(cache=True, error_model="numpy")
def reset_state(S, P, x0: float) -> None:
    """At rest at x0 with ambient gas in both cylinders (leakage has equalised), no current."""
    S[:] = 0.0
    S[L.S_X] = x0
    S[L.S_M1] = P[L.P_RHO_A] * volume(x0, 1.0, P)
    S[L.S_M2] = P[L.P_RHO_A] * volume(x0, -1.0, P)
    S[L.S_DIR] = 1.0
    S[L.S_TP_LAST] = np.nan
    S[L.S_TP_PREV] = np.nan
    _settle(S, P, 0.0)
    S[L.S_PEAK_I] = 0.0
    S[L.S_P1], S[L.S_P2] = _track_pressure_peaks(S, P)


@njit(cache=True, error_model="numpy")
def mechanical_energy(S, P) -> float:
    """Kinetic + both gas springs + cogging, J (constant offsets arbitrary)."""
    x = S[L.S_X]
    xp = P[L.P_XPORT]
    e = 0.5 * P[L.P_MASS] * S[L.S_V] ** 2 + cogging_energy(x, P)
    e += potential_energy(S[L.S_M1], volume(x, 1.0, P), volume(xp, 1.0, P), x > xp, P)
    e += potential_energy(S[L.S_M2], volume(x, -1.0, P), volume(-xp, -1.0, P), x < -xp, P)
    return e

