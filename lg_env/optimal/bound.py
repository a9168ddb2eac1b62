"""A lower bound T_lb on the time to start: no admissible controller starts the plant sooner.

    python -m lg_env.optimal.bound --report          # T_opt / T_lb per scenario of the shipped file

**The energy function.** Let the trapped gas of a closed cylinder (mass m, volume V, the
plant's per-mass polytropic law p = p_a (rho / rho_a)^k) carry the exergy

    X(m, V) = int_{rho_a}^{rho} (p(r) - p_a) / r^2 dr * m  >= 0,   rho = m / V,

zero for ambient gas; at fixed mass dX/dV = -(p - p_a), so X is the potential of the gas force
(with ambient pressure on the pistons' backs); X is convex in V, and above ambient density it
grows with m. With E~ = 1/2 M v^2 + X_1 + X_2 + U_cog, along every trajectory of the plant:

* the motor adds at most F_mot(x) |v|. F_mot(x) is the largest force the phase currents can
  give at x: six-step, any currents within the limit (the hexagon |i_j| <= I_max, sum zero,
  vertices the permutations of (I, -I, 0)): I_max max over phase pairs of (k_p(x) - k_n(x));
  square wave, currents that stay among the set-point patterns (the regulated law moves each
  phase toward w_j i* exponentially, a convex combination of where it was and a pattern):
  I_max max over patterns of |sum_j w_j k_j(x)| = 1.5 I_max max_j |k_j(x)|. Both ripple
  between cos 30 deg and 1 of ``peak_force_n`` (tests/test_bound.py checks the motor's work
  against it step by step on replayed starts). No back-EMF, lag or current rise is counted;
* friction removes at least F_c |v|: sliding, F_fric v = -F_c |v| - c_v v^2 (dynamics.py: the
  slip direction is the sign of v); stuck, v = 0. Stiction only acts at rest;
* blow-by only removes X: outflow (p > p_a) takes dX = (w + (p - p_a)/rho) dm < 0 and inflow
  (p < p_a) dX <= 0 as well, since w(rho) <= (p_a - p)/rho below ambient;
* a port closing traps ambient gas (X stays 0); an opening on non-ambient gas drops X to 0.

So E~(t) <= E~(0) + int (F_mot(x) - F_c) |dx| over the path so far, E~(0) = U_cog(x0) (both
charges ambient at reset). This is (1): the energy grows with the distance travelled, at most
by the motor's force less the friction, not by the motor's force alone.

**Charges (the leak allowance, the one assumption).** A charge is trapped at ambient density,
at the port (m_port = rho_a V(x_port): a fresh charge) or at reset (rho_a V_s(x0), for a
cylinder closed at reset), and only leaks from then on; inflow happens only below ambient
density, so no charge ever holds more than m_port. We assume each loses at most
``leak_allowance`` (default 30 %) before success: m >= m_low = (1 - a) x its trapped mass.
Measured over the whole closed life of every charge (tests/test_optimal.py), the oracle's,
energy shaping's and the slow 350 N bang-bang's starts lose at most 15-20 %; a controller
holding the translator half-compressed for a long time could lose more, and for it the bound is
not proven. ``leak_allowance = 1`` drops the assumption (m_low = 0). Whether a cylinder holds a
fresh charge follows from the path: cylinder 1 (+x) is open for x <= x_port and closed above,
so its charge is fresh once the path has visited x <= x_port; cylinder 2 likewise for
x >= -x_port. Success needs both compressed cylinders on fresh charges (lg_env/envs/task.py).

* floor, while moving: X_s >= X+(m_low, V_s(x)) (X+ = X at or above ambient density, else 0),
  so E~ - 1/2 M v^2 >= Phi(x) = U_cog(x) + sum over closed cylinders of X+; X+ is convex in x
  (zero up to the density where the floor charge reaches ambient, with zero slope there);
* ceiling, at rest: at a turning point v = 0, so E~ = X_1 + X_2 + U_cog <= Phi^(x) = U_cog(x) +
  sum over closed cylinders of max(X(m_low, V), X(m_port, V)) (X convex in m): whatever the
  path gained before, a turning point keeps at most what the springs can hold there.

**Speed and stopping.** At every point of the path, with e(x) the bound (1) so far:
(G) 1/2 M v^2 <= e(x) - Phi(x); (D) after a turning point r (v = 0), 1/2 M v^2 <= int_r^x g+,
g = F_mot - F_c + the cogging force and the gas forces along the motion at their most (the
expanding cylinder on m_port, the compressing one on its floor m_low); and a turning point
reached moving up (down) needs a force that can stop the motion there: F_mot + F_c + the
gas and cogging forces against the motion at their most must be positive somewhere in its cell
(near a head the spring's push exceeds anything the motor and friction can hold).

**Power (current and voltage drive).** The motor's work is paid from the bus: W(t) <= P_cap t
(``power_cap_w``: V I_max - 1.5 R I_max^2 while 2 V / (3 R) >= 2 I_max, else V^2 / (6 R); the
legs that draw power carry at most I_max each, every leg voltage lies between the rails, the
copper loss is at least 3 R a^2 / 8 for a total current a). A turning point or success at x
needs W_mot >= (Phi(x) - E~(0)) F_max / (F_max - F_c) (the work less the friction it costs), so
it comes no sooner than that over P_cap. The ideal force drive has no bus: P_cap = inf.

**The search (the bound).** Nodes x_0 < ... < x_N on [-hi, hi] (every turning point before
success lies within the window's upper edge: a turning point beyond it is an over-compression),
0.25 mm apart mid-stroke and 0.1 mm beyond 28 mm, with the ports and the window's edges as nodes.
Read a trajectory as the node visits it makes. Between two visits of different nodes it crosses
a cell; a maximal stretch that stays within the two cells around one node is a wiggle. A walk
is a run of crossings in one direction; it ends where the path next turns, in the cell beyond
the last node (the turning-point cell). The search follows walks and wiggles with an upper
bound on the energy and a lower bound on the time:

* a cell crossed in a walk takes at least int dx / v over it with v from (G) and (D), each
  bounded by a line over the cell (the energy at the cell's far end, the tangent of Phi at the
  cell's middle less the cogging curvature, (D) growing at the cell's largest g+), in closed
  form: sqrt(2 M) h / (sqrt(k_0) + sqrt(k_1)); the larger of the two bounds counts. It earns at
  most (max of F_mot over the cell - F_c) h of energy;
* every pass of a wiggle starts or ends at rest within two cells, so its speed is at most
  v_h = sqrt(2 g^ 2h / M) (g^ the largest accelerating or braking force nearby) and its energy
  gain at most kappa = (F_max - F_c) v_h per second: the search buys energy at kappa
  (the first bucket of a wiggle free, so that rounding never costs it), and a wiggle may end in
  the neighbouring cell (its last turning point there, where a stop is possible);
* a turning point needs Phi(x) <= e in its cell (with the partial cell's energy), caps the
  energy at Phi^, and comes no sooner than the power allows; a wiggle or turning point in a
  port's cell may or may not have opened it (both are followed);
* success: a turning point in the window on a fresh charge, then a walk into the window on the
  other side (its partial cell's energy counted).

States (fresh flags, direction, turning-point cell, energy bucket of 0.2 J rounded up, wiggle
begun) are settled in order of time (Dijkstra); a state is dropped when one with at least its
energy was settled no later. Energies are rounded up, times down, partial cells cost no time:
the search's shortest success is a lower bound on every admissible start's. T_lb is the larger
of it and the free-mass bound (kept as ``free_mass_t_lb_s``: D(t) <= D_free(t) at F_max from the
cogging well, then the covering of the window-to-window stroke at the energy by then), so it is
never below the free-mass bound; ``search_t_lb_s`` is the search alone.

**Where it is still loose.** The leak allowance is the largest term: the floor at 30 % less
mass holds about half the energy the unleaked spring holds at the window, so the search may
reach the window one stroke early (``python -m lg_env.optimal.bound --report --leak-allowance
0.1`` shows what a tighter assumption would give). The motor is taken at F_mot(x) everywhere
(no current rise, no back-EMF, no braking needed at the turning points), the speed bounds
use the floor (G) and the unleaked spring (D), the approach to a turning point is not bounded
by the braking available, and wiggles buy energy at kappa (a fraction of what the motor less
friction gains over a stroke at speed, so the search rarely uses them). The first call compiles
the search (numba, cached on disk afterwards).
"""


from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from lg_env.config import PlantConfig
from lg_env.plant.cylinder import cylinder_closed, gas_volume
from lg_env.tools import atomic_files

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
        return gas_volume(x, s, self.x_tdc, self.clearance, self.area)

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
            closed = cylinder_closed(x, s, self.x_port)
            p = self.p_a * (m / (self.rho_a * self.volume(x, s))) ** self.k
            f = f + np.where(closed, self.area * np.abs(p - self.p_a), 0.0)
        return f

    def potential_floor(self, x, m_low: tuple[float, float]):
        """Phi(x): cogging plus X+(m_low, V) of each closed cylinder, J."""
        x = np.asarray(x, dtype=float)
        phi = self.cogging_energy(x)
        for s, m in zip((1.0, -1.0), m_low):
            vol = self.volume(x, s)
            closed = cylinder_closed(x, s, self.x_port)
            dense = m / vol >= self.rho_a
            phi = phi + np.where(closed & dense, self.exergy(m, np.where(dense, vol, 1.0)), 0.0)
        return phi




@dataclass(frozen=True)
class LowerBound:
    t_lb_s: float              # inf if even the relaxation cannot start
    turning_point_mm: float    # the last-but-one turning point of the minimising start (signed)
    f_max_n: float
    leak_allowance: float
    power_cap_w: float = math.inf
    search_t_lb_s: float = math.inf     # the turning-point search alone (module docstring)
    free_mass_t_lb_s: float = 0.0       # the free-mass bound alone


def _free_time(e0: float, distance: float, f: float, mass: float) -> float:
    """Time for a free mass with kinetic energy e0 to cover distance under force f, s."""
    return (math.sqrt(e0 + f * distance) - math.sqrt(e0)) * math.sqrt(2.0 * mass) / f


def _free_distance(e0: float, t: float, f: float, mass: float) -> float:
    """Distance a free mass with kinetic energy e0 covers in time t under force f, m."""
    return ((math.sqrt(e0) + f * t / math.sqrt(2.0 * mass)) ** 2 - e0) / f


def _check_leak(leak_allowance: float) -> None:
    if not 0.0 <= leak_allowance <= 1.0:
        raise ValueError(f"leak_allowance must be in [0, 1] (1: no assumption on blow-by), "
                         f"got {leak_allowance}")


def free_mass_lower_bound(config: PlantConfig, commutation: str, x0_m: float,
                          window_m: tuple[float, float], *,
                          leak_allowance: float = DEFAULT_LEAK_ALLOWANCE,
                          drive: str = "current") -> LowerBound:
    """The free-mass bound, s: a turning point A in the window reached no sooner than a free
    mass pushed by F_max gathers Phi(A) - E~(0), then the stroke to the other side at the
    energy a free mass has by then. Weaker than the search; kept for comparison and because
    it is the one that counts the bus's power along the way."""
    _check_leak(leak_allowance)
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
    return LowerBound(float(best[0]), best[1] * 1e3, f, leak_allowance, p_cap,
                      free_mass_t_lb_s=float(best[0]))


# --- the turning-point search -------------------------------------------------------------------
H_MID_M = 0.25e-3           # node spacing mid-stroke, m
H_OUT_M = 0.1e-3            # node spacing beyond X_OUT_M, where the springs are stiff, m
X_OUT_M = 28e-3
ENERGY_STEP_J = 0.2         # energy bucket of the search (energies rounded up to it)
INF = math.inf


def _nodes(lo: float, hi: float, specials: list[float]) -> np.ndarray:
    """Nodes on [-hi, hi]: the special positions, and regular ones no closer to a special than
    a third of the local spacing (a tiny cell would let short walks cost next to no time)."""
    x_out = min(X_OUT_M, hi)
    n_out = max(1, int(math.ceil((hi - x_out) / H_OUT_M)))
    n_mid = max(1, int(math.ceil(2.0 * x_out / H_MID_M)))
    reg = np.unique(np.concatenate([np.linspace(-hi, -x_out, n_out + 1),
                                    np.linspace(-x_out, x_out, n_mid + 1),
                                    np.linspace(x_out, hi, n_out + 1)]))
    sp = np.unique(np.array([s for s in specials if -hi < s < hi] + [-hi, hi]))
    spacing = np.where(np.abs(reg) >= x_out, H_OUT_M, H_MID_M)
    far = np.min(np.abs(reg[:, None] - sp[None, :]), axis=1) >= spacing / 3.0
    return np.unique(np.concatenate([reg[far], sp]))


def _max_sinusoid(amp: float, w: float, phase: float, a: float, b: float) -> float:
    """max over x in [a, b] of amp sin(w x + phase), exact (the ends and the crests inside)."""
    lo, hi = w * a + phase, w * b + phase
    best = max(amp * math.sin(lo), amp * math.sin(hi))
    crest = math.pi / 2.0 if amp >= 0.0 else -math.pi / 2.0
    n = math.ceil((lo - crest) / (2.0 * math.pi))
    if crest + 2.0 * math.pi * n <= hi:
        best = abs(amp)
    return best


def _motor_peak_phases(commutation: str) -> list[float]:
    """Phases phi of the functions cos(theta + phi) whose largest value, times the peak force,
    is F_mot at electrical angle theta = pi x / tau_p (module docstring)."""
    # phase constants k_j = K cos(theta + 30 deg - j 120 deg) (lg_env/plant/commutation.py)
    base = [math.pi / 6.0 - j * 2.0 * math.pi / 3.0 for j in range(3)]
    if commutation == "six_step":
        # k_p - k_n = sqrt(3) K cos(theta + (base_p + base_n) / 2 + pi/2 sign...): from the sum
        # formula cos A - cos B = -2 sin((A+B)/2) sin((A-B)/2), a cosine of amplitude sqrt(3) K
        out = []
        for p in range(3):
            for q in range(3):
                if p != q:
                    s = math.sin((base[p] - base[q]) / 2.0)      # +-sqrt(3)/2
                    out.append((base[p] + base[q]) / 2.0 + (math.pi / 2.0 if s > 0 else
                                                              -math.pi / 2.0))
        return out
    return [ph + k * math.pi for ph in base for k in (0, 1)]     # +-1.5 K cos(theta + base_j)


def _motor_peak_cells(config: PlantConfig, commutation: str, xl: np.ndarray,
                      xr: np.ndarray) -> np.ndarray:
    """The largest F_mot(x) over each cell [xl, xr], N (exact: the cosines' crests inside)."""
    f_pk = peak_force_n(config, commutation)
    w = math.pi / config.si["pole_pitch"]
    phases = _motor_peak_phases(commutation)
    out = np.empty(len(xl))
    for c, (a, b) in enumerate(zip(xl, xr)):
        out[c] = f_pk * max(_max_sinusoid(1.0, w, ph + math.pi / 2.0, a, b) for ph in phases)
    return np.minimum(out, f_pk)


@dataclass
class _Relaxation:
    """The per-cell numbers of the search (module docstring), SI."""

    x: np.ndarray            # nodes
    h: np.ndarray            # cell widths
    credit: np.ndarray       # the most (F_mot - F_c) h a crossing of the cell earns, J
    c_up: np.ndarray         # sum of credit below each node (energy moving up: eps + c_up)
    c_dn: np.ndarray         # sum above each node (moving down)
    phi_l: np.ndarray        # [flags, cell]: a line below Phi over the cell, at its left end
    phi_r: np.ndarray        # ... and at its right end
    phi_min: np.ndarray      # [flags, cell]: a lower bound of Phi over the cell
    cap: np.ndarray          # [flags, cell]: Phi^, the most a turning point there holds, J
    g_pos: np.ndarray        # [dir, cell]: the largest g+ over the cell (0 up, 1 down), N
    stop_up: np.ndarray      # [cell]: a turning point reached moving down is possible
    stop_down: np.ndarray    # [cell]: ... reached moving up
    kappa: float             # W: the most a wiggle gains per second
    mass: float
    e0: float
    x0_node: bool
    n0: int                  # the node x0, or the cell that holds it
    x_port: float
    flags0: int
    f_max: float
    f_c: float


def _relaxation(config: PlantConfig, commutation: str, x0: float, window: tuple[float, float],
                leak_allowance: float) -> _Relaxation:
    rp = RelaxedPlant.from_config(config, commutation)
    si = config.si
    lo, hi = window
    mass, area, p_a, rho_a, k = rp.mass, rp.area, rp.p_a, rp.rho_a, rp.k
    xp = rp.x_port
    f_c, c_v = si["coulomb_friction"], si["viscous_friction"]
    specials = [xp, -xp, lo, -lo]
    spacing = H_OUT_M if abs(x0) >= X_OUT_M else H_MID_M
    # x0 is a node unless a special one lies too close (then it is at rest inside a cell)
    x0_node = min(abs(x0 - s) for s in specials + [-hi, hi]) >= spacing / 3.0
    x = _nodes(lo, hi, specials + ([x0] if x0_node else []))
    n0 = int(np.argmin(np.abs(x - x0))) if x0_node else int(np.searchsorted(x, x0) - 1)
    xl, xr = x[:-1], x[1:]
    h = xr - xl
    mid = 0.5 * (xl + xr)
    n_c = len(h)
    m_port = rho_a * float(rp.volume(xp, 1.0))
    m_reset = [rho_a * float(rp.volume(x0, s)) if cylinder_closed(x0, s, xp) else m_port
               for s in (1.0, -1.0)]
    keep = 1.0 - leak_allowance

    def floors(flags: int) -> list[float]:
        return [keep * (m_port if (flags >> j) & 1 else m_reset[j]) for j in range(2)]

    m_lightest = [keep * min(m_port, m_reset[j]) for j in range(2)]

    def pressure(m: float, vol: float) -> float:
        return p_a * (m / (rho_a * vol)) ** k

    def closed_part(s: float, a: float, b: float) -> tuple[float, float] | None:
        ca, cb = (max(a, xp), b) if s > 0 else (a, min(b, -xp))
        return (ca, cb) if ca <= cb else None

    def gas_push_max(s: float, m: float, sign: float, a: float, b: float) -> float:
        """max over [a, b] of sign A (p - p_a) of cylinder s on mass m (0 where it is open):
        the pressure is monotone in x on the closed part, so its ends bound it."""
        part = closed_part(s, a, b)
        vals = [] if (cylinder_closed(a, s, xp) and cylinder_closed(b, s, xp)) else [0.0]
        if part is not None:
            vals += [sign * area * (pressure(m, float(rp.volume(v, s))) - p_a) for v in part]
        return max(vals) if vals else 0.0

    fmot = _motor_peak_cells(config, commutation, xl, xr)
    credit = (fmot - f_c) * h
    c_up = np.concatenate([[0.0], np.cumsum(credit)])
    c_dn = np.concatenate([np.cumsum(credit[::-1])[::-1], [0.0]])
    k_cog = 2.0 * math.pi / rp.cog_period
    u_pk = rp.cog_peak / k_cog
    curv = rp.cog_peak * k_cog
    phi_l = np.zeros((4, n_c))
    phi_r = np.zeros((4, n_c))
    cap = np.zeros((4, n_c))
    for flags in range(4):
        ml = floors(flags)
        val = np.asarray(rp.potential_floor(mid, tuple(ml)), dtype=float)
        slope = rp.cog_peak * np.sin(k_cog * mid)              # dU_cog/dx
        for j, s in enumerate((1.0, -1.0)):
            vol = rp.volume(mid, s)
            dense = cylinder_closed(mid, s, xp) & (ml[j] / vol >= rho_a)
            slope = slope + np.where(dense, s * area * (p_a * (ml[j] / (rho_a * vol)) ** k
                                                         - p_a), 0.0)
        # the tangent at the middle: below the convex gas part; below U_cog less its curvature
        phi_l[flags] = val + slope * (xl - mid) - curv * h * h / 8.0
        phi_r[flags] = val + slope * (xr - mid) - curv * h * h / 8.0
        for c in range(n_c):
            top = _max_sinusoid(-u_pk, k_cog, math.pi / 2.0, xl[c], xr[c])   # -u cos(k x)
            for j, s in enumerate((1.0, -1.0)):
                part = closed_part(s, xl[c], xr[c])
                if part is not None:                 # X is convex in V: the ends bound it
                    top += max(float(rp.exergy(m, float(rp.volume(v, s))))
                               for v in part for m in (ml[j], m_port))
            cap[flags, c] = top
    phi_min = np.minimum(phi_l, phi_r)
    g = np.zeros((2, n_c))
    brake = np.zeros((2, n_c))
    for c in range(n_c):
        a, b = xl[c], xr[c]
        for d, direction in enumerate((1.0, -1.0)):
            # moving up, cylinder 2 (s = -1) expands and cylinder 1 is compressed
            exp_s, comp_s = (-1.0, 1.0) if direction > 0 else (1.0, -1.0)
            j_exp, j_comp = (1, 0) if direction > 0 else (0, 1)
            cog_along = _max_sinusoid(-direction * rp.cog_peak, k_cog, 0.0, a, b)
            push = (gas_push_max(exp_s, m_port, 1.0, a, b)
                    + gas_push_max(comp_s, m_lightest[j_comp], -1.0, a, b))
            g[d, c] = fmot[c] - f_c + cog_along + push
            cog_against = _max_sinusoid(direction * rp.cog_peak, k_cog, 0.0, a, b)
            resist = (gas_push_max(comp_s, m_port, 1.0, a, b)
                      + gas_push_max(exp_s, m_lightest[j_exp], -1.0, a, b))
            brake[d, c] = fmot[c] + f_c + cog_against + resist
    # a stop while moving down needs an upward force: the braking of downward motion, > 0
    stop_up = (brake[1] > 0.0) | (c_v > 0.0)
    stop_down = (brake[0] > 0.0) | (c_v > 0.0)
    g_hat = np.maximum(np.maximum(g, 0.0).max(axis=0), np.maximum(brake, 0.0).max(axis=0))
    v_h = 0.0
    for c in range(n_c):
        gc = max(g_hat[c], g_hat[c - 1] if c > 0 else 0.0)
        two = h[c] + (h[c - 1] if c > 0 else 0.0)
        # 1/2 M v^2 <= (g^ + c_v v) 2h on a pass of at most two cells from or to rest
        v_h = max(v_h, (c_v * two + math.sqrt((c_v * two) ** 2 + 2.0 * mass * gc * two)) / mass)
    flags0 = ((1 if not cylinder_closed(x0, 1.0, xp) else 0)
              | (2 if not cylinder_closed(x0, -1.0, xp) else 0))
    return _Relaxation(x=x, h=h, credit=credit, c_up=c_up, c_dn=c_dn, phi_l=phi_l,
                       phi_r=phi_r, phi_min=phi_min, cap=cap, g_pos=np.maximum(g, 0.0),
                       stop_up=stop_up, stop_down=stop_down,
                       kappa=max((rp.f_max - f_c) * v_h, 1e-9), mass=mass,
                       e0=float(rp.cogging_energy(x0)), x0_node=x0_node, n0=n0, x_port=xp,
                       flags0=flags0,
                       f_max=rp.f_max, f_c=f_c)


@njit(cache=True, error_model="numpy")
def _cell_time(mass: float, h: float, k0: float, k1: float) -> float:
    """Least time over a cell of width h where 1/2 M v^2 <= a line from k0 to k1, s."""
    if k0 < 0.0 or k1 < 0.0:
        return INF
    s = math.sqrt(k0) + math.sqrt(k1)
    if s <= 0.0:
        return INF
    return math.sqrt(2.0 * mass) * h / s


@njit(cache=True, error_model="numpy")
def _tables(mass, h, phi_l, phi_r, c_up, c_dn, eps_lo, de, n_eps, g_pos, n0, x0_node):
    """tG[flags, dir, eps, cell]: a cell's least time by (G) for an energy offset eps (the last
    row: no energy limit); tD[dir, b, cell]: by (D) after a turning point in cell b (its run-up
    the whole cell b); tD0[dir, cell]: from rest at the node x0."""
    n_f, n_c = phi_l.shape
    t_g = np.empty((n_f, 2, n_eps, n_c))
    for f in range(n_f):
        for ie in range(n_eps - 1):
            eps = eps_lo + ie * de
            for c in range(n_c):
                e_top = eps + max(c_up[c], c_up[c + 1])
                t_g[f, 0, ie, c] = _cell_time(mass, h[c], e_top - phi_l[f, c], e_top - phi_r[f, c])
                e_top = eps + max(c_dn[c], c_dn[c + 1])
                t_g[f, 1, ie, c] = _cell_time(mass, h[c], e_top - phi_r[f, c], e_top - phi_l[f, c])
        t_g[f, :, n_eps - 1, :] = 0.0
    t_d = np.full((2, n_c, n_c), INF)
    for b in range(n_c):
        k = g_pos[0, b] * h[b]
        for c in range(b + 1, n_c):
            k1 = k + g_pos[0, c] * h[c]
            t_d[0, b, c] = _cell_time(mass, h[c], k, k1)
            k = k1
        k = g_pos[1, b] * h[b]
        for c in range(b - 1, -1, -1):
            k1 = k + g_pos[1, c] * h[c]
            t_d[1, b, c] = _cell_time(mass, h[c], k, k1)
            k = k1
    t_d0 = np.full((2, n_c), INF)
    if x0_node:
        k = 0.0
        for c in range(n0, n_c):
            k1 = k + g_pos[0, c] * h[c]
            t_d0[0, c] = _cell_time(mass, h[c], k, k1)
            k = k1
        k = 0.0
        for c in range(n0 - 1, -1, -1):
            k1 = k + g_pos[1, c] * h[c]
            t_d0[1, c] = _cell_time(mass, h[c], k, k1)
            k = k1
    return t_g, t_d, t_d0


@njit(cache=True, error_model="numpy", inline="always")
def _bucket(e, e_lo, de, n_e):
    if e == INF:
        return n_e - 1
    ie = int(math.ceil((e - e_lo) / de - 1e-9))
    return min(max(ie, 0), n_e - 1)


@njit(cache=True, error_model="numpy", inline="always")
def _dominated(done, f, a, b, ie, d):
    """A state is dropped when one with at least its energy (and, for a wiggle begun, one
    whose free first bucket reaches it) was settled: it was settled no later."""
    if d == 0:
        return done[f, a, b, 0] >= ie or done[f, a, b, 1] >= ie + 1
    return done[f, a, b, 0] >= ie or done[f, a, b, 1] >= ie


@njit(cache=True, error_model="numpy", inline="always")
def _heap_push(hk, hc, hn, key, code):
    if hn == hk.shape[0]:
        k2 = np.empty(2 * hn)
        c2 = np.empty(2 * hn, dtype=np.int64)
        k2[:hn] = hk
        c2[:hn] = hc
        hk, hc = k2, c2
    i = hn
    while i > 0:
        p = (i - 1) >> 1
        if hk[p] <= key:
            break
        hk[i] = hk[p]
        hc[i] = hc[p]
        i = p
    hk[i] = key
    hc[i] = code
    return hk, hc, hn + 1


@njit(cache=True, error_model="numpy", inline="always")
def _heap_pop(hk, hc, hn):
    key0, code0 = hk[0], hc[0]
    hn -= 1
    if hn > 0:
        key, code = hk[hn], hc[hn]
        i = 0
        while True:
            left = 2 * i + 1
            if left >= hn:
                break
            m = left + 1 if (left + 1 < hn and hk[left + 1] < hk[left]) else left
            if hk[m] >= key:
                break
            hk[i] = hk[m]
            hc[i] = hc[m]
            i = m
        hk[i] = key
        hc[i] = code
    return key0, code0, hn


@njit(cache=True, error_model="numpy")
def _search(x, e0, flags0, x0_node, n0, e_lo, de, n_e, eps_lo, n_eps, c_up, c_dn, t_g, t_d,
            t_d0, phi_min, credit_pos, cap, stop_up, stop_down, xp, lo, power_coef, dwell_dt):
    """The shortest success of the search (module docstring), s, and the cell of its
    last-but-one turning point (signed index: +b for a turning point reached moving up)."""
    n_c = len(x) - 1
    T = np.full((4, 2, n_c, n_e, 2), INF)
    done = np.full((4, 2, n_c, 2), -1, dtype=np.int64)
    hk = np.empty(1 << 14)
    hc = np.empty(1 << 14, dtype=np.int64)
    hn = 0
    best = INF
    best_cell = 0
    # seeds: from rest at the node x0 either way (codes -1, -2), or at rest inside its cell
    if x0_node:
        hk, hc, hn = _heap_push(hk, hc, hn, 0.0, -1)
        hk, hc, hn = _heap_push(hk, hc, hn, 0.0, -2)
        seeds = ((0, n0), (1, n0 - 1))          # and a first wiggle just above or below it
    else:
        seeds = ((0, n0), (1, n0))
    for a, b in seeds:
        if 0 <= b < n_c:
            ie = _bucket(min(e0, cap[flags0, b]), e_lo, de, n_e)
            f = flags0
            for extra in range(2):
                if extra == 1:       # the cell's far edge is a port: it may have opened
                    if a == 0 and not cylinder_closed(x[b + 1], -1.0, xp):
                        f = flags0 | 2
                    elif a == 1 and not cylinder_closed(x[b], 1.0, xp):
                        f = flags0 | 1
                    else:
                        break
                    if f == flags0:
                        break
                if not x0_node or phi_min[f, b] <= e0 + credit_pos[b]:
                    if 0.0 < T[f, a, b, ie, 0]:
                        T[f, a, b, ie, 0] = 0.0
                        hk, hc, hn = _heap_push(hk, hc, hn, 0.0,
                                                (((f * 2 + a) * n_c + b) * n_e + ie) * 2)
    while hn > 0:
        t, code, hn = _heap_pop(hk, hc, hn)
        if t >= best:
            break
        if code < 0:                          # a walk from rest at x0
            dd = -1 - code
            f, e, s, armed, b_src, a_src = flags0, e0, n0, False, 0, 0
            row = t_d0[dd]
        else:
            d = code % 2
            r = code // 2
            ie = r % n_e
            r //= n_e
            b = r % n_c
            r //= n_c
            a = r % 2
            f = r // 2
            if t > T[f, a, b, ie, d] or _dominated(done, f, a, b, ie, d):
                continue
            done[f, a, b, d] = ie
            e = INF if ie == n_e - 1 else e_lo + ie * de
            # a wiggle buys energy at kappa, its first bucket free; never beyond the cap
            if ie + 1 <= _bucket(cap[f, b], e_lo, de, n_e):
                tt = t + (0.0 if d == 0 else dwell_dt)
                if tt < best and tt < T[f, a, b, ie + 1, 1] and not _dominated(done, f, a, b,
                                                                                 ie + 1, 1):
                    T[f, a, b, ie + 1, 1] = tt
                    hk, hc, hn = _heap_push(hk, hc, hn, tt,
                                            (((f * 2 + a) * n_c + b) * n_e + ie + 1) * 2 + 1)
            # ... and may end in the neighbouring cell across the departure node
            if a == 0:
                bb, aa = b - 1, 1
                ok = bb >= 0 and stop_up[bb]
            else:
                bb, aa = b + 1, 0
                ok = bb < n_c and stop_down[bb]
            if ok and (e == INF or phi_min[f, bb] <= e):
                ie_t = min(ie, _bucket(cap[f, bb], e_lo, de, n_e))
                tt = max(t, power_coef * (phi_min[f, bb] - e0))
                if tt < best and tt < T[f, aa, bb, ie_t, d] and not _dominated(
                        done, f, aa, bb, ie_t, d):
                    T[f, aa, bb, ie_t, d] = tt
                    hk, hc, hn = _heap_push(hk, hc, hn, tt,
                                            (((f * 2 + aa) * n_c + bb) * n_e + ie_t) * 2 + d)
            dd = 1 - a
            s = b if a == 0 else b + 1
            armed = (a == 0 and (f & 1) != 0 and x[b + 1] >= lo) or (
                a == 1 and (f & 2) != 0 and x[b] <= -lo)
            b_src, a_src = b, a
            row = t_d[dd, b]
        # the walk from node s in direction dd (0 up, 1 down)
        if e == INF:
            i_eps = n_eps - 1
            eps = 0.0
        else:
            i_eps = int(math.ceil((e - (c_up[s] if dd == 0 else c_dn[s]) - eps_lo) / de - 1e-9))
            i_eps = min(max(i_eps, 0), n_eps - 2)
            eps = eps_lo + i_eps * de
        fw = f
        tw = t
        n = s
        while True:
            c = n if dd == 0 else n - 1
            if c < 0 or c >= n_c:
                break
            tc = t_g[fw, dd, i_eps, c]
            if row[c] > tc:
                tc = row[c]
            if tc == INF:
                break
            tw += tc
            if tw >= best:
                break
            n = n + 1 if dd == 0 else n - 1
            if not cylinder_closed(x[n], 1.0, xp):
                fw |= 1
            if not cylinder_closed(x[n], -1.0, xp):
                fw |= 2
            en = INF if e == INF else eps + (c_up[n] if dd == 0 else c_dn[n])
            bt = n if dd == 0 else n - 1
            if bt < 0 or bt >= n_c:
                continue
            if (dd == 0 and not stop_down[bt]) or (dd == 1 and not stop_up[bt]):
                continue
            for extra in range(2):
                fa = fw
                if extra == 1:           # a turning point in a port's cell may open it
                    if dd == 0 and not cylinder_closed(x[bt + 1], -1.0, xp):
                        fa = fw | 2
                    elif dd == 1 and not cylinder_closed(x[bt], 1.0, xp):
                        fa = fw | 1
                    if fa == fw:
                        break
                if not (en == INF or phi_min[fa, bt] <= en + credit_pos[bt]):
                    continue
                tt = max(tw, power_coef * (phi_min[fa, bt] - e0))
                if armed and ((dd == 1 and x[bt] <= -lo) or (dd == 0 and x[bt + 1] >= lo)):
                    if tt < best:
                        best = tt
                        best_cell = b_src if a_src == 0 else -b_src - 1
                if tt >= best:
                    continue
                ie_n = _bucket(min(en, cap[fa, bt]), e_lo, de, n_e)
                if tt < T[fa, dd, bt, ie_n, 0] and not _dominated(done, fa, dd, bt, ie_n, 0):
                    T[fa, dd, bt, ie_n, 0] = tt
                    hk, hc, hn = _heap_push(hk, hc, hn, tt,
                                            (((fa * 2 + dd) * n_c + bt) * n_e + ie_n) * 2)
    return best, best_cell


def search_lower_bound(config: PlantConfig, commutation: str, x0_m: float,
                       window_m: tuple[float, float], *,
                       leak_allowance: float = DEFAULT_LEAK_ALLOWANCE,
                       drive: str = "current") -> tuple[float, float]:
    """The turning-point search's T_lb (module docstring), s, and its last-but-one turning
    point, m (the window edge of its cell)."""
    _check_leak(leak_allowance)
    lo, hi = window_m
    r = _relaxation(config, commutation, x0_m, (lo, hi), leak_allowance)
    x, x0_node, n0 = r.x, r.x0_node, r.n0
    de = ENERGY_STEP_J
    e_lo = r.e0 - 1.0
    e_hi = float(r.cap.max()) + 1.0
    n_e = int(math.ceil((e_hi - e_lo) / de)) + 2
    c_max = float(max(r.c_up.max(), r.c_dn.max()))
    eps_lo = e_lo - c_max - de
    n_eps = int(math.ceil((e_hi + c_max - eps_lo) / de)) + 3
    t_g, t_d, t_d0 = _tables(r.mass, r.h, r.phi_l, r.phi_r, r.c_up, r.c_dn, eps_lo, de, n_eps,
                             r.g_pos, n0, x0_node)
    p_cap = power_cap_w(config, drive)
    power_coef = 0.0 if not math.isfinite(p_cap) else r.f_max / ((r.f_max - r.f_c) * p_cap)
    if r.f_max <= r.f_c:
        return INF, lo
    best, cell = _search(x, r.e0, r.flags0, x0_node, n0, e_lo, de, n_e, eps_lo, n_eps, r.c_up,
                         r.c_dn, t_g, t_d, t_d0, r.phi_min, np.maximum(r.credit, 0.0), r.cap,
                         r.stop_up, r.stop_down, r.x_port, lo, power_coef, de / r.kappa)
    tp = x[cell + 1] if cell >= 0 else x[-cell - 1]
    return float(best), float(tp)


def lower_bound(config: PlantConfig, commutation: str, x0_m: float,
                window_m: tuple[float, float], *,
                leak_allowance: float = DEFAULT_LEAK_ALLOWANCE,
                drive: str = "current") -> LowerBound:
    """T_lb for a start from rest at x0 (module docstring): the larger of the turning-point
    search and the free-mass bound, s."""
    free = free_mass_lower_bound(config, commutation, x0_m, window_m,
                                 leak_allowance=leak_allowance, drive=drive)
    t_search, tp = search_lower_bound(config, commutation, x0_m, window_m,
                                      leak_allowance=leak_allowance, drive=drive)
    if t_search >= free.t_lb_s:
        return LowerBound(t_search, tp * 1e3, free.f_max_n, leak_allowance, free.power_cap_w,
                          search_t_lb_s=t_search, free_mass_t_lb_s=free.t_lb_s)
    return LowerBound(free.t_lb_s, free.turning_point_mm, free.f_max_n, leak_allowance,
                      free.power_cap_w, search_t_lb_s=t_search, free_mass_t_lb_s=free.t_lb_s)


# --- the report: T_opt / T_lb over the shipped oracle solutions -----------------------------------
def gap_report(scenarios: list[str] | None = None,
               leak_allowance: float = DEFAULT_LEAK_ALLOWANCE, every: int = 1,
               say=None) -> dict:
    """T_opt / T_lb per scenario of the shipped oracle solutions (lg_env/optimal/data), with
    the bound recomputed here, beside the free-mass bound's: min, median and max, and every
    episode where a bound exceeds the recorded T_opt (none, if the bound holds)."""
    import statistics

    import gymnasium as gym

    from lg_env.optimal.episode import make_episode
    from lg_env.optimal.solutions import load_file
    from lg_env.scenarios import SCENARIOS

    _check_leak(leak_allowance)
    if every < 1:
        raise ValueError(f"every must be an integer >= 1, got {every}")
    shipped = load_file()["scenarios"]
    names = list(shipped) if scenarios is None else scenarios
    out: dict = {"leak_allowance": leak_allowance, "every": every, "scenarios": {}}
    for name in names:
        if name not in shipped or name not in SCENARIOS:
            raise ValueError(f"scenario must be one of {', '.join(shipped)}, got {name!r}")
        sc = SCENARIOS[name]
        env = gym.make(sc.env_id, **sc.oracle_env_kwargs)
        rows = []
        wall = 0.0
        for k, (seed, entry) in enumerate(shipped[name].items()):
            if k % every:
                continue
            ep = make_episode(sc.env_id, int(seed), sc.oracle_env_kwargs, env=env)
            t0 = time.perf_counter()
            lb = ep.lower_bound(leak_allowance)
            wall += time.perf_counter() - t0
            rows.append({"seed": int(seed), "t_opt_s": entry.get("t_opt_s"),
                         "t_lb_s": lb.t_lb_s, "search_t_lb_s": lb.search_t_lb_s,
                         "free_mass_t_lb_s": lb.free_mass_t_lb_s})
        env.close()
        started = [r for r in rows if r["t_opt_s"]]

        def spread(key: str) -> dict | None:
            vals = [r["t_opt_s"] / r[key] for r in started if r[key] > 0.0]
            if not vals:
                return None
            return {"min": min(vals), "median": statistics.median(vals), "max": max(vals)}
        out["scenarios"][name] = {
            "env_id": sc.env_id, "episodes": len(rows), "started": len(started),
            "gap": spread("t_lb_s"), "gap_free_mass": spread("free_mass_t_lb_s"),
            "t_lb_s": {"min": min(r["t_lb_s"] for r in rows),
                       "median": statistics.median(r["t_lb_s"] for r in rows),
                       "max": max(r["t_lb_s"] for r in rows)} if rows else None,
            "violations": [r for r in started if r["t_lb_s"] > r["t_opt_s"]],
            "seconds_per_bound": wall / max(len(rows), 1), "episodes_detail": rows}
        if say:
            g, g0 = out["scenarios"][name]["gap"], out["scenarios"][name]["gap_free_mass"]
            say(f"{name}: {len(rows)} episodes, {len(started)} started; T_opt / T_lb "
                + (f"{g['min']:.2f} / {g['median']:.2f} / {g['max']:.2f} (min / median / max); "
                   f"free-mass bound {g0['min']:.2f} / {g0['median']:.2f} / {g0['max']:.2f}"
                   if g else "undefined (no start)")
                + f"; bounds above T_opt: {len(out['scenarios'][name]['violations'])}; "
                f"{out['scenarios'][name]['seconds_per_bound']:.2f} s per bound")
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse
    import json
    import sys
    from pathlib import Path

    ap = argparse.ArgumentParser(prog="python -m lg_env.optimal.bound",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--report", action="store_true",
                    help="T_opt / T_lb per scenario of the shipped oracle solutions")
    ap.add_argument("--scenarios", nargs="+", help="scenarios of the shipped file (default: all)")
    ap.add_argument("--leak-allowance", type=float, default=DEFAULT_LEAK_ALLOWANCE,
                    help="the bound's assumption (module docstring), in [0, 1]")
    ap.add_argument("--every", type=int, default=1, help="every n-th episode (default 1: all)")
    ap.add_argument("--json", type=Path, help="write the report here")
    args = ap.parse_args(argv)
    if not args.report:
        ap.error("nothing to do: give --report")
    if not 0.0 <= args.leak_allowance <= 1.0:
        ap.error(f"--leak-allowance must be in [0, 1], got {args.leak_allowance}")
    if args.every < 1:
        ap.error(f"--every must be an integer >= 1, got {args.every}")
    try:
        result = gap_report(args.scenarios, args.leak_allowance, args.every,
                            say=lambda m: print(m, flush=True))
    except ValueError as err:
        ap.error(str(err))
    if args.json:
        cmd = ["python", "-m", "lg_env.optimal.bound"] + (argv if argv is not None
                                                           else sys.argv[1:])
        atomic_files.write_text(args.json,
                                json.dumps({"command": " ".join(cmd), **result}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
