"""An engineer's energy balance of one stroke: where will the translator turn?

The energy-shaping starter's internal model, written from the plant's data sheet (its
``PlantConfig``), independent of the simulator's code: leak-free gas springs, the commutated
motor, Coulomb friction, cogging. Between the present position x0 and a position x ahead (same
stroke, no turning point in between), the kinetic energy left is

    K(x) = 1/2 M v0^2 + u W(x0, x) - F_c |x - x0| - [U_cog(x) - U_cog(x0)]
           - [U_1(x) - U_1(x0)] - [U_2(x) - U_2(x0)]

with u the (constant) motor current pushing along the motion, W the integral of the force
constant k(x) over the travel (rectangular commutation: k = k_peak cos(u) within each 60-degree
sector, paper sec. III-C), and U_j the energy stored in cylinder j's gas spring (paper eq. 1,
p V^k = const, with ambient pressure on the piston's back):

    U_j = p V / (k - 1) + p_a V,   p = p_a (m / (rho_a V))^k,   so dU_j/dx = -(force of gas j).

The trapped mass m is read from the measured pressure (m = rho_a (p / p_a)^(1/k) V); a cylinder
whose port is still open will trap ambient gas at its port, and a cylinder whose port opens
during the travel stops doing work there (its remaining energy is lost in blow-down). The next
turning point is where K reaches zero. K is linear in u, so the current that puts the turning
point at a chosen x* is u = -K_0(x*) / W(x0, x*), K_0 being K at u = 0.

The drive's force at speed. Above about 3 m/s a six-step drive cannot give the force its
set point asks for: every commutation's incoming phase current builds up against the back-EMF
on what is left of the bus (lg_env/force_speed.py, README "The drive at speed"). With a force
map (``force_map``: mean force at constant speed over the standstill force, per set point and
speed, as a drive test bench measures it), the motor's work becomes

    W = u sum_s W_s(x0, x) eta(u / I_max, v_s)

over segments s of the travel, v_s the speed at the segment's middle from the balance with
eta = 1 (a first guess of the speed profile; the map is smooth in v), and the current that
lands on x* is found by a fixed-point iteration on u. Braking loses little at speed (the
back-EMF helps the current build up), pushing loses most: 34 A at 5 m/s gives 47 % of its
standstill force. The turning-point search (used close to a reversal, where the speed is low)
keeps eta = 1.

What this model leaves out (blow-by during the rest of the stroke, the current loop's lag,
parameter spread) the starter corrects by feedback: it re-plans every control period.
"""

from __future__ import annotations

import bisect
import math
from typing import Callable

import numpy as np

from lg_env.config import PlantConfig

_SECTOR = math.pi / 3.0   # one commutation sector, 60 electrical degrees
# commutation -> (force-constant peak relative to the rated 24.2 N/A, angle of the first sector
# boundary): square wave (180 degrees) gives 1.5 / sqrt(3) of six-step's force per ampere.
_COMMUTATION = {"six_step": (1.0, _SECTOR / 2.0), "square_wave": (1.5 / math.sqrt(3.0), 0.0)}


class StrokeModel:
    """Energy balance of the translator between two turning points (SI units throughout)."""

    def __init__(self, config: PlantConfig, commutation: str = "six_step",
                 force_map: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        if commutation not in _COMMUTATION:
            raise ValueError(f"commutation must be one of {sorted(_COMMUTATION)}, "
                             f"got {commutation!r}")
        si = config.si
        self.i_max = si["current_limit"]
        self._force_ratio: Callable[[float, float], float] | None = (
            None if force_map is None else _interpolator(*force_map))
        self.mass = si["translator_mass"]
        self.area = math.pi / 4.0 * si["bore"] ** 2
        self.x_tdc = si["tdc_amplitude"]
        self.clearance = si["clearance_length"]
        self.x_head = si["tdc_amplitude"] + si["head_gap"]
        # Cylinder 1 (+x side) is closed for x > x_port, cylinder 2 for x < -x_port.
        self.x_port = si["exhaust_port_from_bdc"] - si["tdc_amplitude"]
        self.k = si["polytropic_index"]
        self.p_a = si["ambient_pressure"]
        self.rho_a = si["ambient_pressure"] / (si["gas_constant"] * si["ambient_temperature"])
        self.friction = si["coulomb_friction"]
        self.cog_peak = si["cogging_peak"]
        self.cog_period = si["cogging_period"]
        gain, self.sector_offset = _COMMUTATION[commutation]
        self.k_peak = si["force_constant"] * gain
        self.pole_pitch = si["pole_pitch"]

    # --- the pieces of the energy ----------------------------------------------------------
    def volume(self, x: float, side: int) -> float:
        """Gas volume of cylinder 1 (side=+1) or 2 (side=-1) at position x, m^3."""
        return self.area * (self.x_tdc + self.clearance - side * x)

    def is_closed(self, x: float, side: int) -> bool:
        return side * x > self.x_port

    def trapped_mass(self, x: float, side: int, pressure_pa: float) -> float:
        """Gas mass in a cylinder, kg: from its pressure if closed, else what it will trap."""
        if self.is_closed(x, side):
            return self.rho_a * (pressure_pa / self.p_a) ** (1.0 / self.k) * self.volume(x, side)
        return self.rho_a * self.volume(side * self.x_port, side)

    def pressure(self, m: float, x: float, side: int) -> float:
        """Pressure of a cylinder holding m at position x, Pa: polytropic if closed, else p_a."""
        if not self.is_closed(x, side):
            return self.p_a
        return self.p_a * (m / (self.rho_a * self.volume(x, side))) ** self.k

    def gas_energy(self, m: float, x: float, side: int) -> float:
        """U = p V / (k - 1) + p_a V of a closed cylinder holding m at position x, J."""
        vol = self.volume(x, side)
        p = self.p_a * (m / (self.rho_a * vol)) ** self.k
        return p * vol / (self.k - 1.0) + self.p_a * vol

    def _sector_angle(self, x: float) -> tuple[float, float]:
        """(sector count n, angle u in [-30, 30) deg within the sector) at position x."""
        theta = math.pi * x / self.pole_pitch - self.sector_offset
        n = math.floor(theta / _SECTOR)
        return n, theta - n * _SECTOR - _SECTOR / 2.0

    def force_constant(self, x: float) -> float:
        """Force per ampere at x under rectangular commutation, k(x) = k_peak cos(u), N/A."""
        return self.k_peak * math.cos(self._sector_angle(x)[1])

    def motor_work_per_ampere(self, x0: float, x: float) -> float:
        """Integral of k over the travel x0 -> x, J/A (>= 0 for a push along the travel).

        Over a whole sector the integral of cos(u) du is 2 sin(30 deg) = 1, so
        G(x) = n + sin(u) + 1/2 is an antiderivative in the electrical angle.
        """
        def g(xx: float) -> float:
            n, u = self._sector_angle(xx)
            return n + math.sin(u) + 0.5
        return abs(g(x) - g(x0)) * self.k_peak * self.pole_pitch / math.pi

    def cogging_energy(self, x: float) -> float:
        lam = self.cog_period
        return -self.cog_peak * lam / (2.0 * math.pi) * math.cos(2.0 * math.pi * x / lam)

    def _gas_work_stored(self, m: float, x0: float, x: float, side: int, closed_now: bool) -> float:
        """Energy taken up by one cylinder's gas between x0 and x (same stroke), J."""
        xp = side * self.x_port          # the cylinder is closed beyond xp (in side's direction)
        start, end = x0, x
        if not closed_now:
            if side * x <= self.x_port:  # stays open over the whole travel
                return 0.0
            start = xp                   # closes on ambient gas at its port on the way
        elif side * x <= self.x_port:    # opens on the way: works only up to its port
            end = xp
        return self.gas_energy(m, end, side) - self.gas_energy(m, start, side)

    # --- the balance -------------------------------------------------------------------------
    def _balance_terms(self, x0: float, v0: float, m1: float, m2: float, x: float
                       ) -> tuple[float, float, float, float, float, float]:
        """The current-independent parts of K(x): 1/2 M v0^2, W(x0, x), the friction loss, the
        cogging and the two gas springs' energy changes, J (and J/A for W)."""
        return (0.5 * self.mass * v0 * v0, self.motor_work_per_ampere(x0, x),
                self.friction * abs(x - x0), self.cogging_energy(x) - self.cogging_energy(x0),
                self._gas_work_stored(m1, x0, x, +1, self.is_closed(x0, +1)),
                self._gas_work_stored(m2, x0, x, -1, self.is_closed(x0, -1)))

    @staticmethod
    def _kinetic_energy(terms: tuple[float, float, float, float, float, float],
                        current_a: float) -> float:
        """K from its parts at a current (always summed in this order: the same bits for the
        same inputs, however the parts were cached)."""
        kinetic, per_ampere, friction, cogging, gas1, gas2 = terms
        k = kinetic + current_a * per_ampere
        k -= friction
        k -= cogging
        k -= gas1
        k -= gas2
        return k

    def kinetic_energy_left(self, x0: float, v0: float, m1: float, m2: float, x: float,
                            current_a: float = 0.0) -> float:
        """K(x) for a stroke from (x0, v0) to x with current_a along the motion, J."""
        return self._kinetic_energy(self._balance_terms(x0, v0, m1, m2, x), current_a)

    def _segments(self, x0: float, v0: float, m1: float, m2: float, x: float
                  ) -> list[tuple[float, tuple[float, ...]]]:
        """(work per ampere J/A, the parts of K at the middle) of segments of the travel
        x0 -> x: what the motor's work needs that does not depend on the current."""
        n = min(8, max(2, math.ceil(abs(x - x0) / 6e-3)))
        edges = np.linspace(x0, x, n + 1).tolist()
        return [(self.motor_work_per_ampere(a, b),
                 self._balance_terms(x0, v0, m1, m2, 0.5 * (a + b)))
                for a, b in zip(edges[:-1], edges[1:])]

    def _mapped_work(self, segments: list[tuple[float, tuple[float, ...]]],
                     current_a: float) -> float:
        """u sum_s W_s eta(u / I_max, v_s), v_s from the balance at this current with the ideal
        source."""
        eta, f = self._force_ratio, current_a / self.i_max
        return current_a * sum(
            w * eta(f, math.sqrt(2.0 * max(self._kinetic_energy(terms, current_a), 0.0)
                                 / self.mass))
            for w, terms in segments)

    def motor_work(self, x0: float, v0: float, m1: float, m2: float, x: float,
                   current_a: float) -> float:
        """Work of a constant current along the motion over x0 -> x, with the force map, J."""
        if self._force_ratio is None or current_a == 0.0:
            return current_a * self.motor_work_per_ampere(x0, x)
        return self._mapped_work(self._segments(x0, v0, m1, m2, x), current_a)

    def current_to_turn_at(self, x0: float, v0: float, m1: float, m2: float,
                           x_target: float) -> float:
        """Constant current along the motion that makes K(x_target) = 0, A (unclipped)."""
        k0 = self.kinetic_energy_left(x0, v0, m1, m2, x_target, 0.0)
        per_ampere = max(self.motor_work_per_ampere(x0, x_target), 1e-9)
        u = -k0 / per_ampere
        if self._force_ratio is not None:
            # K(x*) = k0 + W(u) = 0 with W(u) = u w(u): iterate u = -k0 / w(u). The map is
            # evaluated at the clipped current (the drive never gives more than the limit).
            # The segments do not depend on u: found once (this runs every control period).
            segments = None
            for _ in range(3):
                uc = min(max(u, -self.i_max), self.i_max)
                if uc == 0.0:
                    break
                if segments is None:
                    segments = self._segments(x0, v0, m1, m2, x_target)
                w = self._mapped_work(segments, uc) / uc
                u = -k0 / max(w, 1e-3 * per_ampere)
        return u

    def turning_point(self, x0: float, v0: float, m1: float, m2: float, direction: int,
                      current_a: float = 0.0, resolution_m: float = 1e-5) -> float:
        """Position where K reaches zero moving in ``direction`` (or the head if it never does), m."""
        lo, hi = x0, direction * self.x_head
        if self.kinetic_energy_left(x0, v0, m1, m2, hi, current_a) > 0.0:
            return hi
        # K may dip and recover in a cogging well at low energy: march, then bisect.
        step = direction * 1e-3
        x = x0
        while direction * (x + step - hi) < 0.0:
            if self.kinetic_energy_left(x0, v0, m1, m2, x + step, current_a) <= 0.0:
                hi = x + step
                break
            x += step
        lo = x
        while abs(hi - lo) > resolution_m:
            mid = 0.5 * (lo + hi)
            if self.kinetic_energy_left(x0, v0, m1, m2, mid, current_a) > 0.0:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def force_without_friction(self, x: float, m1: float, m2: float, current_a: float) -> float:
        """Gas (both cylinders) + cogging + motor force on the translator, N."""
        f = self.area * (self.pressure(m2, x, -1) - self.pressure(m1, x, +1)) + current_a * self.force_constant(x)
        return f - self.cog_peak * math.sin(2.0 * math.pi * x / self.cog_period)

    def acceleration(self, x: float, v: float, m1: float, m2: float, current_a: float) -> float:
        """Present acceleration, sliding friction included, m/s^2."""
        f = self.force_without_friction(x, m1, m2, current_a)
        f -= math.copysign(self.friction, v) if v != 0.0 else 0.0
        return f / self.mass


def _interpolator(fractions: np.ndarray, speeds: np.ndarray, ratio: np.ndarray
                  ) -> Callable[[float, float], float]:
    """eta(set point / limit, speed): bilinear in the speed and the signed set point, clamped to
    the map's edges (set points smaller than the map's smallest take its smallest row). Plain
    Python on lists: called tens of thousands of times per episode batch, on scalars."""
    fr = [float(f) for f in fractions]
    sp = [float(v) for v in speeds]
    table = [[float(r) for r in row] for row in np.asarray(ratio)]
    smallest_neg = max(f for f in fr if f < 0.0)
    smallest_pos = min(f for f in fr if f > 0.0)

    def bracket(grid: list[float], value: float) -> tuple[int, float]:
        value = min(max(value, grid[0]), grid[-1])
        j = min(max(bisect.bisect_right(grid, value) - 1, 0), len(grid) - 2)
        return j, (value - grid[j]) / (grid[j + 1] - grid[j])

    last = [math.nan, 0, 0.0]     # the last set point's (f, row, weight): one per planning step

    def eta(fraction: float, speed: float) -> float:
        f = min(fraction, smallest_neg) if fraction < 0.0 else max(fraction, smallest_pos)
        if f != last[0]:
            last[:] = [f, *bracket(fr, f)]
        _, a, wa = last
        b, wb = bracket(sp, abs(speed))
        lo = table[a][b] + wb * (table[a][b + 1] - table[a][b])
        hi = table[a + 1][b] + wb * (table[a + 1][b + 1] - table[a + 1][b])
        return lo + wa * (hi - lo)
    return eta
