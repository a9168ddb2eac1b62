"""A lower bound T_lb on the time to start: no admissible controller starts the plant sooner.

**The energy function.** Let the trapped gas of a closed cylinder (mass m, volume V, the
plant's per-mass polytropic law p = p_a (rho / rho_a)^k) carry the exergy

    X(m, V) = int_{rho_a}^{rho} (p(r) - p_a) / r^2 dr * m  >= 0,   rho = m / V,

zero for ambient gas; at fixed mass dX/dV = -(p - p_a), so X is the potential of the gas force
(with ambient pressure on the pistons' backs). With E~ = 1/2 M v^2 + X_1 + X_2 + U_cog:

* the motor adds at most F_max |v| (F_max = current limit x the largest force per ampere
  anywhere in the commutation cycle: no back-EMF, lag or ripple counted; ``peak_force_n``,
  checked against the plant's motor model in tests/test_optimal.py);
* friction (Coulomb, viscous; stiction only acts at rest) only removes energy;
* blow-by only removes X: outflow (p > p_a) takes dX = (w + (p - p_a)/rho) dm < 0 and inflow
  (p < p_a) dX <= 0 as well, since w(rho) <= (p_a - p)/rho below ambient;
* a port closing traps ambient gas (X stays 0); an opening on non-ambient gas drops X to 0.

So for every controller, at every time t, with D(t) the distance travelled so far:

    (1)   1/2 M v^2 + X_1 + X_2 + U_cog(x)  <=  E~(0) + W(t),     E~(0) = U_cog(x0),

where W(t) <= F_max D(t) is the motor's work so far.

**The bus's power (current and voltage drive).** The motor's work is also paid from the bus:
W(t) = E_bus(t) - R int sum_j i_j^2 dt - L/2 sum_j i_j^2 (drive.py; the phases start at zero
current), so W(t) <= int (p_bus - R sum_j i_j^2) dt. Every leg voltage lies between the rails,
|u_j| <= V/2, so p_bus = sum_j u_j i_j <= V/2 sum_{j in S} |i_j| over the legs S that draw power
(u_j i_j > 0; a diode-clamped leg returns it, a floating one carries none). The premise: those
legs carry at most I_max each, so a = sum_{j in S} |i_j| <= 2 I_max (the three currents sum to
zero); with the feed-forward regulator the env uses, every regulated phase stays within I_max
(drive.py), and a voltage drive trips at it (tests/test_optimal.py checks the integral on
episodes at 60 and 150 V). With sum_j i_j^2 >= 3 a^2 / 8 (the least for a given a, with sum
zero), p_bus - R sum_j i_j^2 <= max over 0 <= a <= 2 I_max of V a / 2 - 3 R a^2 / 8 = P_cap
(``power_cap_w``: V I_max - 1.5 R I_max^2 while 2 V / (3 R) >= 2 I_max, else V^2 / (6 R)). So

    (1')  W(t) <= min(F_max D(t), P_cap t).

At 150 V it does not bind within the nominal bound (P_cap = 4.2 kW), at 60 V it does (1.2 kW);
the back-EMF itself is still not counted (a voltage relaxation of the commutation would be).
The ideal force drive (``drive="force"``) has no bus: P_cap = inf.

**The leak allowance (the one assumption).** Blow-by softens a spring while it is compressed,
so it lowers X at a given position: X_s >= X+(m_low, V_s(x)) needs a floor m_low on the
trapped mass. Every charge is trapped at ambient density (at the port, or at reset) and only
loses gas from then on; we assume it loses at most ``leak_allowance`` (default 30 %) of it
before success. Measured over the whole closed life of every charge (tests/test_optimal.py),
the oracle's, energy shaping's and the slow 300 N bang-bang's starts lose at most 15-20 %; a
controller holding the translator half-compressed for a long time could lose more, and for it
the bound is not proven. ``leak_allowance = 1`` drops the assumption: m_low = 0, so the gas
part of the floor vanishes (X >= 0 always) and Phi = U_cog, a bound for every controller, at
the price of a lower T_lb (17-20 % lower on evaluate.py's default episodes: README). With
m_low, Phi(x) = U_cog(x) + sum over closed cylinders of X+(m_low, V_s(x)) (X+ = X where
m_low / V >= rho_a, else 0; X >= 0 always) is a floor of the potential part.

**The bound.** Success needs a turning point A with |A| >= the window's lower edge lo (v = 0
there), then travel over the whole segment from A to B = -sign(A) lo. From (1):

(a) reaching A at rest needs Phi(A) <= E~(0) + F_max D, so D(t_A) >= D_req(A) = (Phi(A) -
    E~(0)) / F_max; and |v| <= sqrt(2 (E~(0) - Phi_min + F_max D) / M) everywhere, so D grows
    at most like a free mass pushed by F_max: D(t) <= D_free(t), hence t_A >= t_free(D_req(A));
    by (1') also t_A >= (Phi(A) - E~(0)) / P_cap;
(b) on the way from A to B, at any time up to T, |v| <= sqrt(2 (E(T) - Phi(x)) / M) with
    E(T) = E~(0) + min(F_max D_free(T), P_cap T), so covering [B, A] takes at least
    tau(T, A) = int_B^A dx / sqrt(2 (E(T) - Phi(x)) / M).

A start at time T therefore needs T >= t_free(D_req(A)) + tau(T, A) for some A in the window
(either side); the right-hand side falls with T, and T_lb is the smallest T that satisfies it
(bisection), minimised over A. The upper window edge only enters as "A <= hi". The bound is
loose (a free mass gathers energy faster than a spring-mass can), and it is a bound: no
dynamics beyond (1) is assumed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lg_env.config import PlantConfig

DEFAULT_LEAK_ALLOWANCE = 0.30
GRID_M = 2e-5               # quadrature step of tau, m (the integrand is bounded: see _tau)


def peak_force_n(config: PlantConfig, commutation: str) -> float:
    """Largest motor force the drive can give anywhere in the commutation cycle, N.

    Six-step (120-degree) commutation peaks at the rated force constant; 180-degree square
    wave at 1.5 / sqrt(3) of it per ampere of phase current (lg_env.plant.commutation). A new
    drive model must keep this true or change it here; tests/test_optimal.py checks it.
    """
    si = config.si
    factor = {"six_step": 1.0, "square_wave": 1.5 / math.sqrt(3.0)}.get(commutation)
    if factor is None:
        raise ValueError(f"commutation must be 'six_step' or 'square_wave', got {commutation!r}")
    return si["current_limit"] * si["force_constant"] * factor


def power_cap_w(config: PlantConfig, drive: str = "current") -> float:
    """P_cap, W: the most the bus can deliver to the motor at any instant beyond the copper
    loss, max over 0 <= a <= 2 I_max of V a / 2 - 3 R a^2 / 8 (module docstring); inf for the
    ideal force drive, which has no bus."""
    if drive not in ("current", "voltage", "force"):
        raise ValueError(f"drive must be 'current', 'voltage' or 'force', got {drive!r}")
    if drive == "force":
        return math.inf
    si = config.si
    v, r, i_max = si["bus_voltage"], si["phase_resistance"], si["current_limit"]
    a = min(2.0 * i_max, 2.0 * v / (3.0 * r))       # the vertex, or the current limit
    return 0.5 * v * a - 0.375 * r * a * a


@dataclass(frozen=True)
class RelaxedPlant:
    """The numbers the bound needs, SI, from the episode's (possibly randomised) plant."""

    mass: float
    area: float
    x_tdc: float
    clearance: float
    x_port: float        # cylinder s (+1: the +x side) is closed for s x > x_port
    p_a: float
    rho_a: float
    k: float
    cog_peak: float
    cog_period: float
    f_max: float

    @classmethod
    def from_config(cls, config: PlantConfig, commutation: str) -> "RelaxedPlant":
        si = config.si
        return cls(mass=si["translator_mass"], area=math.pi / 4.0 * si["bore"] ** 2,
                   x_tdc=si["tdc_amplitude"], clearance=si["clearance_length"],
                   x_port=si["exhaust_port_from_bdc"] - si["tdc_amplitude"],
                   p_a=si["ambient_pressure"],
                   rho_a=si["ambient_pressure"] / (si["gas_constant"] * si["ambient_temperature"]),
                   k=si["polytropic_index"], cog_peak=si["cogging_peak"],
                   cog_period=si["cogging_period"], f_max=peak_force_n(config, commutation))

    def volume(self, x, s: float):
        return self.area * (self.x_tdc + self.clearance - s * np.asarray(x))

    def exergy(self, m: float, vol):
        """X(m, V) = m w(m / V), J; 0 for ambient density."""
        vol = np.asarray(vol, dtype=float)
        p = self.p_a * (m / (self.rho_a * vol)) ** self.k
        u = p * vol / (self.k - 1.0) + self.p_a * vol
        return u - self.k / (self.k - 1.0) * self.p_a * m / self.rho_a

    def cogging_energy(self, x):
        lam = self.cog_period
        return -self.cog_peak * lam / (2.0 * math.pi) * np.cos(2.0 * math.pi * np.asarray(x) / lam)

    def force_bound(self, x, m_low: tuple[float, float]):
        """An upper bound of |dPhi/dx| at x: cogging peak plus both gas forces, N (pressure is
        monotone in x, so the larger end of an interval bounds it inside)."""
        x = np.asarray(x, dtype=float)
        f = np.full(x.shape, self.cog_peak)
        for s, m in zip((1.0, -1.0), m_low):
            closed = s * x > self.x_port
            p = self.p_a * (m / (self.rho_a * self.volume(x, s))) ** self.k
            f = f + np.where(closed, self.area * np.abs(p - self.p_a), 0.0)
        return f

    def potential_floor(self, x, m_low: tuple[float, float]):
        """Phi(x): cogging plus X+(m_low, V) of each closed cylinder, J."""
        x = np.asarray(x, dtype=float)
        phi = self.cogging_energy(x)
        for s, m in zip((1.0, -1.0), m_low):
            vol = self.volume(x, s)
            closed = s * x > self.x_port
            dense = m / vol >= self.rho_a
            phi = phi + np.where(closed & dense, self.exergy(m, np.where(dense, vol, 1.0)), 0.0)
        return phi


@dataclass(frozen=True)
class LowerBound:
    t_lb_s: float              # inf if even the relaxation cannot start
    turning_point_mm: float    # the A of the minimising side (signed)
    f_max_n: float
    leak_allowance: float
    power_cap_w: float = math.inf


def _free_time(e0: float, distance: float, f: float, mass: float) -> float:
    """Time for a free mass with kinetic energy e0 to cover distance under force f, s."""
    return (math.sqrt(e0 + f * distance) - math.sqrt(e0)) * math.sqrt(2.0 * mass) / f


def _free_distance(e0: float, t: float, f: float, mass: float) -> float:
    """Distance a free mass with kinetic energy e0 covers in time t under force f, m."""
    return ((math.sqrt(e0) + f * t / math.sqrt(2.0 * mass)) ** 2 - e0) / f


def lower_bound(config: PlantConfig, commutation: str, x0_m: float,
                window_m: tuple[float, float], *,
                leak_allowance: float = DEFAULT_LEAK_ALLOWANCE,
                drive: str = "current") -> LowerBound:
    """T_lb for a start from rest at x0 (module docstring), s."""
    if not 0.0 <= leak_allowance <= 1.0:
        raise ValueError(f"leak_allowance must be in [0, 1] (1: no assumption on blow-by), "
                         f"got {leak_allowance}")
    p_cap = power_cap_w(config, drive)
    rp = RelaxedPlant.from_config(config, commutation)
    lo, hi = window_m
    f, mass = rp.f_max, rp.mass
    # Charges: a port charge fills V(port) at ambient density; a reset charge V(x0). The floor
    # takes the lighter of the two, less the allowance.
    m_port = rp.rho_a * float(rp.volume(rp.x_port, 1.0))
    m_low = tuple((1.0 - leak_allowance) * min(m_port, rp.rho_a * float(rp.volume(x0_m, s)))
                  for s in (1.0, -1.0))
    e_start = float(rp.cogging_energy(x0_m))
    x = np.arange(-hi, hi + GRID_M / 2, GRID_M)
    phi = rp.potential_floor(x, m_low)
    phi_min = float(phi.min())
    slope = rp.force_bound(x, m_low)
    e0_kin = max(e_start - phi_min, 0.0)     # the free mass's head start (cogging well depth)

    best = (math.inf, 0.0)
    for side in (1.0, -1.0):
        a_cells = (side * x >= lo)
        if not a_cells.any():
            continue
        # the lowest potential at a turning point in the window on this side
        k = int(np.argmin(np.where(a_cells, phi, np.inf)))
        a_pos, phi_a = float(x[k]), float(phi[k])
        t_a = max(_free_time(e0_kin, max(phi_a - e_start, 0.0) / f, f, mass),
                  max(phi_a - e_start, 0.0) / p_cap)
        seg = (side * x <= side * a_pos) & (side * x >= -lo)
        phi_seg = phi[seg]
        slack = GRID_M * slope[seg]            # |dPhi/dx| allowance over one interval, J
        slack = np.maximum(slack[:-1], slack[1:])

        def tau(t_total: float) -> float:
            e_end = e_start + min(f * _free_distance(e0_kin, t_total, f, mass),
                                  p_cap * t_total)
            room = e_end - phi_seg
            if np.any(room <= 0.0):
                return math.inf
            # each interval takes at least its length over the largest speed anywhere in it:
            # the room at its ends plus the slope allowance (a bound, not a quadrature)
            room_hi = np.maximum(room[:-1], room[1:]) + slack
            return float(np.sum(GRID_M / np.sqrt(2.0 * room_hi / mass)))

        # smallest T with T >= t_a + tau(T): bisection on the decreasing right-hand side
        t_lo, t_hi = t_a, max(2.0 * t_a, 1e-3)
        while t_hi < t_a + tau(t_hi):
            t_hi *= 2.0
            if t_hi > 1e3:
                break
        for _ in range(60):
            mid = 0.5 * (t_lo + t_hi)
            if mid >= t_a + tau(mid):
                t_hi = mid
            else:
                t_lo = mid
        if t_hi < best[0]:
            best = (t_hi, a_pos)
    return LowerBound(float(best[0]), best[1] * 1e3, f, leak_allowance, p_cap)
