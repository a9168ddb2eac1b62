"""The drive: a PWM-averaged three-phase bridge on a DC bus, per-phase currents, a current regulator.

Phases j = a, b, c of a wye winding (resistance R, inductance L per phase, balanced sinusoidal
back-EMF e_j = k_j(x) v, see commutation.py) are fed by three bridge legs whose voltages u_j are
averaged over a PWM period and measured from the bus mid-point (rails at +-V_bus / 2):

    L di_j/dt = u_j - u_N - R i_j - e_j,        i_a + i_b + i_c = 0,     F_mot = sum_j k_j i_j

A switched leg applies the voltage its regulator asks for, clipped to the rails. An off leg
(six-step: the sector's third leg) has both transistors off, and its phase is in one of three
states (layout S_OFF):

    clamped low   i_f > 0 flows on through the lower diode:  u_f = -V_bus / 2
    clamped high  i_f < 0 flows on through the upper diode:  u_f = +V_bus / 2
    floating      i_f = 0; its terminal follows u_N + e_f while that lies between the rails

A leg turned off at a sector boundary is clamped by the sign of its current until the current
reaches zero (the commutation interval), then floats. A floating terminal that reaches a rail
starts its diode conducting (rectification of the back-EMF into the bus). Neutral point:
    all three conducting:  u_N = (u_a + u_b + u_c) / 3                       (sum_j e_j = 0)
    f floating:            u_N = (u_p + u_n - e_p - e_n) / 2,  di_f/dt = 0
Bus power p = sum_j u_j i_j, so that exactly
    bus energy = motor work + R int sum_j i_j^2 dt + L/2 sum_j i_j^2   (+ the initial one).

Current regulator (current drive), for each switched leg, i_j* = w_j i*, |i*| <= I_max, with
K_p = L / tau_i and K_i = R / tau_i:

    FF = 1 (the default): P with model feed-forward, no integrator
        v_j* = e_j + R i_j* + K_p (i_j* - i_j)
    FF = 0: the plain PI, internal-model tuned, with conditional-integration anti-windup
        v_j* = K_p (i_j* - i_j) + w_j z,
        dz/dt = K_i sum_j w_j (i_j* - i_j) / sum_j w_j^2   (0 while any leg is clipped)

Both give a first-order response of time constant tau_i to a set-point step from rest (the PI's
zero cancels the winding's pole R / L: C(s) G(s) = 1 / (tau_i s)). The default feeds forward
the back-EMF, from the drive's own encoder position and speed, and the resistive drop: exact for
this plant, so each regulated phase follows its set point with time constant tau_i, never
overshoots it (|i_j| <= I_max for every regulated phase), and holds it up to the speed where the
bus runs out; this is a lab drive under a real-time controller, modelled phase by phase. An
integrator on top of exact feed-forward would only wind up in every commutation transient
(measured: 35.0 A peaks at 3 m/s with the PI plus feed-forward). FF = 0 is the drive without a
motor model: its integrator must carry R i* + e, so it lags at speed (one integrator serves the
whole pattern, so an incoming phase gets its share at once). The phase voltages are turned into leg voltages knowing which leg is off:

    all three switched (square wave):   u_j = v_j* - (max_k v_k* + min_k v_k*) / 2
    off leg floating:                   u_p = -u_n = (v_p* - v_n*) / 2      (centred PWM)
    off leg clamped at u_f:             u_p = 2 v_p* + v_n* + u_f,  u_n = v_p* + 2 v_n* + u_f
                                        (so that u_j - u_N = v_j* for both); if one leg clips,
                                        the other is set to hold its own phase voltage; if
                                        both would, the two hold rules are blended by how far
                                        each leg is beyond its rail (w = a / (a + b)), so that
                                        the leg voltages stay continuous where the second leg
                                        reaches its rail. Plain clipping of both there would
                                        jump by up to the whole bus inside an RK4 step, and
                                        the energy balance would converge as h^2 only.

Every leg voltage is clipped to the rails. When the back-EMF exceeds what the bus can drive, the
clipped legs let the current collapse and, past the bus, reverse through the bridge's diodes:
the translator is braked and energy returns to the bus, as in a real bridge.

Voltage drive: u_j = d (V_bus / 2) sign(w_j) on the switched legs (the agent is the current
loop); when any phase reaches I_max the drive trips and, from then on, is modelled as the
regulator driving every phase current to zero.
"""

from __future__ import annotations

from numba import njit

from lg_env.plant import layout
from lg_env.plant.commutation import pattern, pattern_norm, phase_constants


@njit(cache=True, error_model="numpy", inline="always")
def _clip(u: float, rail: float) -> float:
    return min(max(u, -rail), rail)


@njit(cache=True, error_model="numpy")
def phase_electrics(x: float, v: float, ia: float, ib: float, ic: float, z: float,
                    command: float, sector: float, off_state: float, tripped: bool, P):
    """Everything the drive does at one instant.

    Returns (force N, dia, dib, dic A/s, dz V/s, bus power W, sum_j i_j^2 A^2, motor power W,
    floating off leg's terminal voltage minus its rail reach V (> 0: beyond a rail; 0 if not
    floating), i along the pattern A).
    """
    ka, kb, kc = phase_constants(x, P)
    ea, eb, ec = ka * v, kb * v, kc * v
    wa, wb, wc, off = pattern(sector, P)
    rail = 0.5 * P[layout.P_VBUS]
    r, ind = P[layout.P_R], P[layout.P_L]
    norm = pattern_norm(int(P[layout.P_COMM]))
    i_pattern = (wa * ia + wb * ib + wc * ic) / norm
    clipped = False
    dz = 0.0
    if int(P[layout.P_MODE]) == layout.DRIVE_VOLTAGE and not tripped:
        d = min(max(command, -1.0), 1.0) * rail
        ua = d * (1.0 if wa > 0.0 else -1.0)
        ub = d * (1.0 if wb > 0.0 else -1.0)
        uc = d * (1.0 if wc > 0.0 else -1.0)
    else:
        imax = P[layout.P_IMAX]
        i_set = 0.0 if tripped else min(max(command, -imax), imax)
        ff, kp = P[layout.P_FF], P[layout.P_KP]
        va = ff * (ea + r * wa * i_set) + kp * (wa * i_set - ia) + wa * z
        vb = ff * (eb + r * wb * i_set) + kp * (wb * i_set - ib) + wb * z
        vc = ff * (ec + r * wc * i_set) + kp * (wc * i_set - ic) + wc * z
        floating, uf = off_state == 0.0, off_state * rail
        if off == 0:
            ub, uc, clipped = _legs(vb, vc, uf, floating, rail)
            ua = 0.0
        elif off == 1:
            ua, uc, clipped = _legs(va, vc, uf, floating, rail)
            ub = 0.0
        elif off == 2:
            ua, ub, clipped = _legs(va, vb, uf, floating, rail)
            uc = 0.0
        else:
            # Only the differences of the leg voltages drive currents: centre their span
            # between the rails (min-max common-mode injection) before clipping.
            cm = 0.5 * (max(va, max(vb, vc)) + min(va, min(vb, vc)))
            ua, ub, uc = _clip(va - cm, rail), _clip(vb - cm, rail), _clip(vc - cm, rail)
            clipped = ua != va - cm or ub != vb - cm or uc != vc - cm
        if ff == 0.0 and not clipped and not tripped:     # the PI's integral (see above)
            dz = P[layout.P_KI] * (i_set - i_pattern)
    # Off leg: its voltage follows its diode state (the value set above is for switched legs).
    beyond = 0.0
    if off >= 0 and off_state != 0.0:
        if off == 0:
            ua = off_state * rail
        elif off == 1:
            ub = off_state * rail
        else:
            uc = off_state * rail
    if off >= 0 and off_state == 0.0:
        # f floating: the two others in series, i_f stays 0.
        if off == 0:
            un = 0.5 * (ub + uc - eb - ec)
            dib = (ub - un - r * ib - eb) / ind
            dia, dic = 0.0, -dib
            ua = un + ea
        elif off == 1:
            un = 0.5 * (ua + uc - ea - ec)
            dia = (ua - un - r * ia - ea) / ind
            dib, dic = 0.0, -dia
            ub = un + eb
        else:
            un = 0.5 * (ua + ub - ea - eb)
            dia = (ua - un - r * ia - ea) / ind
            dib, dic = -dia, 0.0
            uc = un + ec
        u_f = ua if off == 0 else (ub if off == 1 else uc)
        beyond = abs(u_f) - rail
    else:
        un = (ua + ub + uc) / 3.0
        dia = (ua - un - r * ia - ea) / ind
        dib = (ub - un - r * ib - eb) / ind
        dic = -dia - dib                   # = (uc - un - r ic - ec) / L when sum_j i_j = 0
    force = ka * ia + kb * ib + kc * ic
    p_bus = ua * ia + ub * ib + uc * ic
    return (force, dia, dib, dic, dz, p_bus, ia * ia + ib * ib + ic * ic, force * v, beyond,
            i_pattern)


@njit(cache=True, error_model="numpy")
def _legs_for_clamped(vp: float, vn: float, uf: float, rail: float):
    """Leg voltages (u_p, u_n, clipped) giving phase voltages vp, vn with the third leg at uf."""
    up = 2.0 * vp + vn + uf
    un_ = vp + 2.0 * vn + uf
    cp, cn = _clip(up, rail), _clip(un_, rail)
    p_out, n_out = cp != up, cn != un_
    if p_out and not n_out:
        cn = _clip(1.5 * vn + 0.5 * (cp + uf), rail)      # hold phase n's voltage
    elif n_out and not p_out:
        cp = _clip(1.5 * vp + 0.5 * (cn + uf), rail)
    elif p_out and n_out:
        # Both beyond a rail: blend the two hold rules by how far each leg is beyond its rail,
        # so that the voltages stay continuous where the second leg reaches its rail (plain
        # clipping, as before, wherever both rules clip to the rails anyway).
        a, b = abs(up) - rail, abs(un_) - rail
        w = a / (a + b)
        hold_n = _clip(1.5 * vn + 0.5 * (cp + uf), rail)  # p at its rail, n held
        hold_p = _clip(1.5 * vp + 0.5 * (cn + uf), rail)  # n at its rail, p held
        cp, cn = cp + (1.0 - w) * (hold_p - cp), cn + w * (hold_n - cn)
    return cp, cn, p_out or n_out


@njit(cache=True, error_model="numpy")
def _legs(vp: float, vn: float, uf: float, floating: bool, rail: float):
    """(u_p, u_n, clipped) of the two switched legs of a six-step sector."""
    if floating:
        u = 0.5 * (vp - vn)
        c = _clip(u, rail)
        return c, -c, c != u
    return _legs_for_clamped(vp, vn, uf, rail)
