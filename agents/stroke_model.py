"""An engineer's energy balance of one stroke: where will the translator turn?

The energy-shaping starter's internal model, written from the plant's data sheet (its
``PlantConfig``), independent of the simulator's code but for the cylinders' geometry and port
timing, whose rules it shares (lg_env/plant/cylinder.py): leak-free gas springs, the commutated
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
on what is left of the bus (lg_env/paper/force_speed.py, docs/plant/index.md). With a force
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

Compiled: the balance is evaluated tens of times per control period (the fixed point, its
segments, the turning-point march), so its equations are numba functions of one parameter
vector (``p``, indices below) that :class:`StrokeModel` reads and writes as attributes. They
perform the plain-Python equations' operations in the same order, and give the same bits:
checked action for action on every energy-shaping and rig bang-bang episode of the default
evaluate.py run (freepistonstart/maintainer/starter_code_change.py). current_to_turn_at, 6,426 calls in
three 60 V episodes under cProfile: 0.06 s against 2.2 s in plain Python.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from lg_env.config import PlantConfig
from lg_env.plant.cylinder import cylinder_closed, gas_volume, motion_direction

_SECTOR = math.pi / 3.0   # one commutation sector, 60 electrical degrees
# commutation -> (force-constant peak relative to the rated 24.2 N/A, angle of the first sector
# boundary): square wave (180 degrees) gives 1.5 / sqrt(3) of six-step's force per ampere.
_COMMUTATION = {"six_step": (1.0, _SECTOR / 2.0), "square_wave": (1.5 / math.sqrt(3.0), 0.0)}

# The model's numbers, one vector p that the compiled functions read (SI units): the first 16
# are StrokeModel's attributes of the same (lower-case) names, the last three describe the
# force map (present, and its smallest negative and positive set-point fractions).
(MASS, AREA, X_TDC, CLEARANCE, X_HEAD, X_PORT, K, P_A, RHO_A, FRICTION, COG_PEAK, COG_PERIOD,
 SECTOR_OFFSET, K_PEAK, POLE_PITCH, I_MAX, HAS_MAP, MAP_NEG, MAP_POS) = range(19)
N_P = 19


# --- the pieces of the energy (compiled; p as above, side = +1 for cylinder 1, -1 for 2) -------
# Python's max(a, b) and min(a, b) keep the first argument on a tie (signed zeros included):
# written out so that the compiled balance gives the bits the plain-Python one gave.
@njit(cache=True, inline="always")
def _max(a, b):
    return b if b > a else a


@njit(cache=True, inline="always")
def _min(a, b):
    return b if b < a else a


@njit(cache=True)
def volume(p, x, side):
    """Gas volume of cylinder ``side`` at position x, m^3."""
    return gas_volume(x, side, p[X_TDC], p[CLEARANCE], p[AREA])


@njit(cache=True)
def is_closed(p, x, side):
    return cylinder_closed(x, side, p[X_PORT])


@njit(cache=True)
def trapped_mass(p, x, side, pressure_pa):
    """Gas mass in a cylinder, kg: from its pressure if closed, else what it will trap."""
    if is_closed(p, x, side):
        return p[RHO_A] * (pressure_pa / p[P_A]) ** (1.0 / p[K]) * volume(p, x, side)
    return p[RHO_A] * volume(p, side * p[X_PORT], side)


@njit(cache=True)
def pressure(p, m, x, side):
    """Pressure of a cylinder holding m at position x, Pa: polytropic if closed, else p_a."""
    if not is_closed(p, x, side):
        return p[P_A]
    return p[P_A] * (m / (p[RHO_A] * volume(p, x, side))) ** p[K]


@njit(cache=True)
def gas_energy(p, m, x, side):
    """U = p V / (k - 1) + p_a V of a closed cylinder holding m at position x, J."""
    vol = volume(p, x, side)
    pr = p[P_A] * (m / (p[RHO_A] * vol)) ** p[K]
    return pr * vol / (p[K] - 1.0) + p[P_A] * vol


@njit(cache=True)
def _sector_angle(p, x):
    """(sector count n, angle u in [-30, 30) deg within the sector) at position x."""
    theta = math.pi * x / p[POLE_PITCH] - p[SECTOR_OFFSET]
    n = math.floor(theta / _SECTOR)
    return n, theta - n * _SECTOR - _SECTOR / 2.0


@njit(cache=True)
def force_constant(p, x):
    """Force per ampere at x under rectangular commutation, k(x) = k_peak cos(u), N/A."""
    return p[K_PEAK] * math.cos(_sector_angle(p, x)[1])


@njit(cache=True)
def _work_antiderivative(p, x):
    n, u = _sector_angle(p, x)
    return n + math.sin(u) + 0.5


@njit(cache=True)
def motor_work_per_ampere(p, x0, x):
    """Integral of k over the travel x0 -> x, J/A (>= 0 for a push along the travel).

    Over a whole sector the integral of cos(u) du is 2 sin(30 deg) = 1, so
    G(x) = n + sin(u) + 1/2 is an antiderivative in the electrical angle.
    """
    return (abs(_work_antiderivative(p, x) - _work_antiderivative(p, x0)) * p[K_PEAK]
            * p[POLE_PITCH] / math.pi)


@njit(cache=True)
def cogging_energy(p, x):
    lam = p[COG_PERIOD]
    return -p[COG_PEAK] * lam / (2.0 * math.pi) * math.cos(2.0 * math.pi * x / lam)


@njit(cache=True)
def _gas_work_stored(p, m, x0, x, side, closed_now):
    """Energy taken up by one cylinder's gas between x0 and x (same stroke), J."""
    xp = side * p[X_PORT]            # the cylinder is closed beyond xp (in side's direction)
    start, end = x0, x
    if not closed_now:
        if not is_closed(p, x, side):    # stays open over the whole travel
            return 0.0
        start = xp                   # closes on ambient gas at its port on the way
    elif not is_closed(p, x, side):      # opens on the way: works only up to its port
        end = xp
    return gas_energy(p, m, end, side) - gas_energy(p, m, start, side)


# --- the balance -----------------------------------------------------------------------------
@njit(cache=True)
def _balance_terms(p, x0, v0, m1, m2, x):
    """The current-independent parts of K(x): 1/2 M v0^2, W(x0, x), the friction loss, the
    cogging and the two gas springs' energy changes, J (and J/A for W)."""
    return (0.5 * p[MASS] * v0 * v0, motor_work_per_ampere(p, x0, x),
            p[FRICTION] * abs(x - x0), cogging_energy(p, x) - cogging_energy(p, x0),
            _gas_work_stored(p, m1, x0, x, 1, is_closed(p, x0, 1)),
            _gas_work_stored(p, m2, x0, x, -1, is_closed(p, x0, -1)))


@njit(cache=True)
def _kinetic_energy(terms, current_a):
    """K from its parts at a current (always summed in this order)."""
    kinetic, per_ampere, friction, cogging, gas1, gas2 = terms
    k = kinetic + current_a * per_ampere
    k -= friction
    k -= cogging
    k -= gas1
    k -= gas2
    return k


@njit(cache=True)
def kinetic_energy_left(p, x0, v0, m1, m2, x, current_a):
    """K(x) for a stroke from (x0, v0) to x with current_a along the motion, J."""
    return _kinetic_energy(_balance_terms(p, x0, v0, m1, m2, x), current_a)


@njit(cache=True)
def _bracket(grid, value):
    """(j, weight) of value between grid[j] and grid[j + 1], clamped to the grid's ends."""
    value = _min(_max(value, grid[0]), grid[-1])
    j = min(max(np.searchsorted(grid, value, side="right") - 1, 0), grid.size - 2)
    return j, (value - grid[j]) / (grid[j + 1] - grid[j])


@njit(cache=True)
def force_ratio(p, fractions, speeds, table, fraction, speed):
    """eta(set point / limit, speed): bilinear in the speed and the signed set point, clamped to
    the map's edges (set points smaller than the map's smallest take its smallest row)."""
    f = _min(fraction, p[MAP_NEG]) if fraction < 0.0 else _max(fraction, p[MAP_POS])
    a, wa = _bracket(fractions, f)
    b, wb = _bracket(speeds, abs(speed))
    lo = table[a, b] + wb * (table[a, b + 1] - table[a, b])
    hi = table[a + 1, b] + wb * (table[a + 1, b + 1] - table[a + 1, b])
    return lo + wa * (hi - lo)


@njit(cache=True)
def _segments(p, x0, v0, m1, m2, x):
    """(work per ampere J/A, the parts of K at the middle) of 2-8 segments of the travel
    x0 -> x: what the motor's work needs that does not depend on the current."""
    n = min(8, max(2, math.ceil(abs(x - x0) / 6e-3)))
    # The segment edges as numpy.linspace(x0, x, n + 1) computes them.
    step, delta = (x - x0) / n, x - x0
    edges = np.empty(n + 1)
    for j in range(n + 1):
        edges[j] = (j * step if step != 0.0 else j / n * delta) + x0
    edges[n] = x
    works, terms = np.empty(n), np.empty((n, 6))
    for j in range(n):
        works[j] = motor_work_per_ampere(p, edges[j], edges[j + 1])
        terms[j, :] = _balance_terms(p, x0, v0, m1, m2, 0.5 * (edges[j] + edges[j + 1]))
    return works, terms


@njit(cache=True)
def _mapped_work(p, fractions, speeds, table, works, terms, current_a):
    """u sum_s W_s eta(u / I_max, v_s), v_s from the balance at this current with the ideal
    source."""
    f = current_a / p[I_MAX]
    total = 0.0
    for j in range(works.size):
        t = terms[j]
        k = _kinetic_energy((t[0], t[1], t[2], t[3], t[4], t[5]), current_a)
        total += works[j] * force_ratio(p, fractions, speeds, table, f,
                                        math.sqrt(2.0 * _max(k, 0.0) / p[MASS]))
    return current_a * total


@njit(cache=True)
def motor_work(p, fractions, speeds, table, x0, v0, m1, m2, x, current_a):
    """Work of a constant current along the motion over x0 -> x, with the force map, J."""
    if p[HAS_MAP] == 0.0 or current_a == 0.0:
        return current_a * motor_work_per_ampere(p, x0, x)
    works, terms = _segments(p, x0, v0, m1, m2, x)
    return _mapped_work(p, fractions, speeds, table, works, terms, current_a)


@njit(cache=True)
def current_to_turn_at(p, fractions, speeds, table, x0, v0, m1, m2, x_target):
    """Constant current along the motion that makes K(x_target) = 0, A (unclipped)."""
    k0 = kinetic_energy_left(p, x0, v0, m1, m2, x_target, 0.0)
    per_ampere = _max(motor_work_per_ampere(p, x0, x_target), 1e-9)
    u = -k0 / per_ampere
    if p[HAS_MAP] != 0.0:
        # K(x*) = k0 + W(u) = 0 with W(u) = u w(u): iterate u = -k0 / w(u). The map is
        # evaluated at the clipped current (the drive never gives more than the limit).
        # The segments do not depend on u: found once (this runs every control period).
        found = False
        works, terms = np.empty(0), np.empty((0, 6))
        for _ in range(3):
            uc = _min(_max(u, -p[I_MAX]), p[I_MAX])
            if uc == 0.0:
                break
            if not found:
                works, terms = _segments(p, x0, v0, m1, m2, x_target)
                found = True
            w = _mapped_work(p, fractions, speeds, table, works, terms, uc) / uc
            u = -k0 / _max(w, 1e-3 * per_ampere)
    return u


@njit(cache=True)
def turning_point(p, x0, v0, m1, m2, direction, current_a, resolution_m):
    """Position where K reaches zero moving in ``direction`` (or the head if it never does), m."""
    lo, hi = x0, direction * p[X_HEAD]
    if kinetic_energy_left(p, x0, v0, m1, m2, hi, current_a) > 0.0:
        return hi
    # K may dip and recover in a cogging well at low energy: march, then bisect.
    step = direction * 1e-3
    x = x0
    while direction * (x + step - hi) < 0.0:
        if kinetic_energy_left(p, x0, v0, m1, m2, x + step, current_a) <= 0.0:
            hi = x + step
            break
        x += step
    lo = x
    while abs(hi - lo) > resolution_m:
        mid = 0.5 * (lo + hi)
        if kinetic_energy_left(p, x0, v0, m1, m2, mid, current_a) > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@njit(cache=True)
def force_without_friction(p, x, m1, m2, current_a):
    """Gas (both cylinders) + cogging + motor force on the translator, N."""
    f = (p[AREA] * (pressure(p, m2, x, -1) - pressure(p, m1, x, 1))
         + current_a * force_constant(p, x))
    return f - p[COG_PEAK] * math.sin(2.0 * math.pi * x / p[COG_PERIOD])


@njit(cache=True)
def acceleration(p, x, v, m1, m2, current_a):
    """Present acceleration, sliding friction included, m/s^2."""
    f = force_without_friction(p, x, m1, m2, current_a)
    f -= p[FRICTION] * motion_direction(v, 0.0)      # against the motion; none at rest
    return f / p[MASS]


# --- the interface ---------------------------------------------------------------------------
class _Number:
    """A StrokeModel attribute kept in its parameter vector (read and written as a float)."""

    def __init__(self, index: int) -> None:
        self.index = index

    def __get__(self, model, owner=None):
        return self if model is None else float(model._p[self.index])

    def __set__(self, model, value: float) -> None:
        model._p[self.index] = value


class StrokeModel:
    """Energy balance of the translator between two turning points (SI units throughout)."""

    mass, area, x_tdc, clearance = _Number(MASS), _Number(AREA), _Number(X_TDC), _Number(CLEARANCE)
    x_head, x_port, k, p_a = _Number(X_HEAD), _Number(X_PORT), _Number(K), _Number(P_A)
    rho_a, friction, cog_peak = _Number(RHO_A), _Number(FRICTION), _Number(COG_PEAK)
    cog_period, sector_offset = _Number(COG_PERIOD), _Number(SECTOR_OFFSET)
    k_peak, pole_pitch, i_max = _Number(K_PEAK), _Number(POLE_PITCH), _Number(I_MAX)

    def __init__(self, config: PlantConfig, commutation: str = "six_step",
                 force_map: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> None:
        if commutation not in _COMMUTATION:
            raise ValueError(f"commutation must be one of {sorted(_COMMUTATION)}, "
                             f"got {commutation!r}")
        si = config.si
        self._p = np.zeros(N_P)
        self.i_max = si["current_limit"]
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
        if force_map is None:      # placeholders: the compiled functions take arrays either way
            self._map = (np.zeros(2), np.zeros(2), np.zeros((2, 2)))
        else:
            fractions, speeds, ratio = (np.ascontiguousarray(a, dtype=np.float64)
                                        for a in force_map)
            self._map = (fractions, speeds, ratio)
            self._p[HAS_MAP] = 1.0
            self._p[MAP_NEG] = fractions[fractions < 0.0].max()
            self._p[MAP_POS] = fractions[fractions > 0.0].min()

    @property
    def has_force_map(self) -> bool:
        return self._p[HAS_MAP] != 0.0

    def force_ratio(self, fraction: float, speed: float) -> float:
        """The force map's eta at (set point / limit, speed); 1 without a map."""
        if not self.has_force_map:
            return 1.0
        return force_ratio(self._p, *self._map, float(fraction), float(speed))

    # --- the pieces of the energy ----------------------------------------------------------
    def volume(self, x: float, side: int) -> float:
        """Gas volume of cylinder 1 (side=+1) or 2 (side=-1) at position x, m^3."""
        return volume(self._p, float(x), int(side))

    def is_closed(self, x: float, side: int) -> bool:
        return is_closed(self._p, float(x), int(side))

    def trapped_mass(self, x: float, side: int, pressure_pa: float) -> float:
        """Gas mass in a cylinder, kg: from its pressure if closed, else what it will trap."""
        return trapped_mass(self._p, float(x), int(side), float(pressure_pa))

    def pressure(self, m: float, x: float, side: int) -> float:
        """Pressure of a cylinder holding m at position x, Pa: polytropic if closed, else p_a."""
        return pressure(self._p, float(m), float(x), int(side))

    def gas_energy(self, m: float, x: float, side: int) -> float:
        """U = p V / (k - 1) + p_a V of a closed cylinder holding m at position x, J."""
        return gas_energy(self._p, float(m), float(x), int(side))

    def force_constant(self, x: float) -> float:
        """Force per ampere at x under rectangular commutation, k(x) = k_peak cos(u), N/A."""
        return force_constant(self._p, float(x))

    def motor_work_per_ampere(self, x0: float, x: float) -> float:
        """Integral of k over the travel x0 -> x, J/A (>= 0 for a push along the travel)."""
        return motor_work_per_ampere(self._p, float(x0), float(x))

    def cogging_energy(self, x: float) -> float:
        return cogging_energy(self._p, float(x))

    # --- the balance -------------------------------------------------------------------------
    def kinetic_energy_left(self, x0: float, v0: float, m1: float, m2: float, x: float,
                            current_a: float = 0.0) -> float:
        """K(x) for a stroke from (x0, v0) to x with current_a along the motion, J."""
        return kinetic_energy_left(self._p, float(x0), float(v0), float(m1), float(m2),
                                   float(x), float(current_a))

    def motor_work(self, x0: float, v0: float, m1: float, m2: float, x: float,
                   current_a: float) -> float:
        """Work of a constant current along the motion over x0 -> x, with the force map, J."""
        return motor_work(self._p, *self._map, float(x0), float(v0), float(m1), float(m2),
                          float(x), float(current_a))

    def current_to_turn_at(self, x0: float, v0: float, m1: float, m2: float,
                           x_target: float) -> float:
        """Constant current along the motion that makes K(x_target) = 0, A (unclipped)."""
        return current_to_turn_at(self._p, *self._map, float(x0), float(v0), float(m1),
                                  float(m2), float(x_target))

    def turning_point(self, x0: float, v0: float, m1: float, m2: float, direction: int,
                      current_a: float = 0.0, resolution_m: float = 1e-5) -> float:
        """Where K reaches zero moving in ``direction`` (or the head if it never does), m."""
        return turning_point(self._p, float(x0), float(v0), float(m1), float(m2),
                             int(direction), float(current_a), float(resolution_m))

    def force_without_friction(self, x: float, m1: float, m2: float, current_a: float) -> float:
        """Gas (both cylinders) + cogging + motor force on the translator, N."""
        return force_without_friction(self._p, float(x), float(m1), float(m2), float(current_a))

    def acceleration(self, x: float, v: float, m1: float, m2: float, current_a: float) -> float:
        """Present acceleration, sliding friction included, m/s^2."""
        return acceleration(self._p, float(x), float(v), float(m1), float(m2), float(current_a))


def warm() -> None:
    """Compile (or load from numba's cache) every function above that the starters and the
    observers call: before workers fan out."""
    from lg_env.config import load_plant_config
    model = StrokeModel(load_plant_config(), force_map=(
        np.array([-1.0, -0.5, 0.5, 1.0]), np.array([0.0, 6.0]), np.ones((4, 2))))
    m = model.trapped_mass(0.0, 1, model.p_a)
    model.current_to_turn_at(-0.02, 3.0, m, m, 0.034)
    model.turning_point(0.02, -1.0, m, m, -1)
    model.acceleration(0.0, 1.0, m, m, 10.0)
    model.motor_work(-0.02, 3.0, m, m, 0.03, 10.0)
    model.kinetic_energy_left(-0.02, 3.0, m, m, 0.03)
    model.force_ratio(0.5, 1.0)
    model.gas_energy(m, 0.03, 1)
    model.pressure(m, 0.03, 1)
    model.volume(0.03, 1)
    model.is_closed(0.03, 1)
    model.force_constant(0.01)
    model.motor_work_per_ampere(0.0, 0.01)
    model.cogging_energy(0.01)
