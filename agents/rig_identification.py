"""Identifying the plant from what the rig measures: encoder position and phase current.

A rig has no pressure sensors, so the gas springs, the translator mass, the friction and the
cogging have to come out of Newton's law itself. For every sample n (the middle of three
successive encoder samples x_(n-1), x_n, x_(n+1), all delayed alike, so the delay costs time
but no consistency):

    a_n = (x_(n+1) - 2 x_n + x_(n-1)) / dt^2            the second difference
    M a_n + F_c sgn(v_n) + C <sin(2 pi x / P)>_n + A p_1 - A p_2 = <k_f(x) i>_n

where <.>_n is the average with the second difference's own weight, the triangle over the two
periods about sample n, on the parabola through the three samples (nine points), k_f(x) the rectangular
commutation's force per ampere, i the measured current, P the cogging period, and the
cylinder pressures follow the polytropic law with the charge each cylinder trapped:

    p_j = p_a beta_e (V_j(x_ref,e) / V_j(x))^k    while cylinder j is closed (closure e)
    V_j(x) = A (x_tdc + c - s_j x)                 s_1 = +1, s_2 = -1

x_ref,e is the start position for the charge trapped at reset (ambient then: beta = 1) and the
data sheet's port for a charge trapped at a port closing; beta_e (about 1) then absorbs where the
port really closes and what blow-by took. For a given clearance c and index k the equation is
linear in theta = (M, F_c, C, beta_1, ..., beta_E): ridge least squares toward the data sheet
(priors below), and (c, k) minimise the residual over a grid refined twice about its best
point. The fit runs at every turning point over the episode so far.

Between fits the charge of a closure under way is re-estimated every sample from its own
residual, a scalar least squares toward its prediction (the mean of the last two port charges),
so that a starter sees the present compression's spring as it builds up, as a pressure sensor
would show it.

Through the sensors: a 5 um encoder at 1 ms quantises a_n to about 3.5 m/s^2 (std), ~16 N on the
translator; current noise of 0.2 A is 5 N; a 0.1 A offset biases the friction by ~2 N. Samples
within ``port_uncertainty_m`` of the data-sheet port are not used (which cylinders are closed is
not known there), nor samples near a turning point (|v| < 0.05 m/s or a sign change: the
friction's sign is not known).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from freepistonstart.agents.stroke_model import StrokeModel
from lg_env.plant.cylinder import cylinder_closed, gas_column, gas_volume, motion_direction

# Prior standard deviations (estimates: a data sheet's plausible error) and the force noise
# they are weighed against. Their ratios set the ridge weights.
FORCE_NOISE_N = 50.0
PRIOR_STD = {"mass": 0.2, "friction": 0.5, "cogging": 0.35}   # relative to the data sheet
CHARGE_STD = 0.3                                                # beta, dimensionless
MIN_CHARGE = 0.05                # beta's floor: a closed cylinder holds some of its charge
CLEARANCE_STD_M, INDEX_STD = 2e-3, 0.06
INDEX_RANGE = (1.20, 1.45)       # air in a small cylinder: heat loss .. near-adiabatic
MIN_SPEED_M_S = 0.05
# The fitted gas springs replace the data sheet's only when they lower the cost by this many
# squared residual spreads: chi-square, 2 degrees of freedom (clearance, index), 95 %.
GAS_EVIDENCE = 6.0
MAX_SPRING_CHANGE = 2.0     # of a closed cylinder's pressure across a sample's window
# The second difference is the acceleration weighted by the triangle (1 - |tau|) over
# tau in [-1, 1] periods about the middle sample. The forces are averaged with the same weight
# at nine points of the parabola through the three samples: near a turning point the gas force
# changes by tens of per cent within a period, where a three-point average is off by ~1 kN.
_TAU = np.linspace(-1.0, 1.0, 9)
_WEIGHT = (1.0 - np.abs(_TAU)) / np.sum(1.0 - np.abs(_TAU))


def _positions(x3: np.ndarray) -> np.ndarray:
    """(rows, 9): the parabola through each row's three samples at the quadrature points."""
    x0, x1, x2 = x3[:, 0:1], x3[:, 1:2], x3[:, 2:3]
    return x1 + 0.5 * (x2 - x0) * _TAU + 0.5 * (x2 - 2.0 * x1 + x0) * _TAU ** 2


def _charge_force(model: StrokeModel, xq: np.ndarray, side, x_ref, c: float,
                  k: float) -> np.ndarray:
    """Per row, s_j A p_a <(V_j(x_ref) / V_j(x))^k> over its quadrature points xq (rows, 9):
    the force of a charge beta = 1, N (side and x_ref per row, or one for all rows)."""
    side, x_ref = np.asarray(side, dtype=np.float64), np.asarray(x_ref, dtype=np.float64)
    ratio = (np.asarray(gas_column(x_ref, side, model.x_tdc, c))[..., None]
             / gas_column(xq, side[..., None], model.x_tdc, c))
    return side * model.area * model.p_a * (ratio ** k @ _WEIGHT)


PARTS = ("mechanics", "gas", "charge")


@dataclass
class PlantEstimate:
    """What the identification says now (SI); the data sheet's values before the first fit."""

    mass: float
    friction: float
    cogging_peak: float
    clearance: float
    index: float
    port_charge: float           # beta predicted for the next charge trapped at a port
    fits: int = 0


class RigIdentifier:
    """Online (M, F_c, C, c, k, charges) from delayed encoder samples and measured currents."""

    def __init__(self, model: StrokeModel, control_period_s: float,
                 port_uncertainty_m: float = 3e-3, parts: tuple[str, ...] = PARTS) -> None:
        unknown = set(parts) - set(PARTS)
        if unknown:
            raise ValueError(f"parts: unknown {sorted(unknown)}; valid: {', '.join(PARTS)}")
        self.model, self.dt, self.delta = model, control_period_s, port_uncertainty_m
        self.parts = frozenset(parts)
        m = model
        self.nominal = PlantEstimate(m.mass, m.friction, m.cog_peak, m.clearance, m.k, 1.0)
        self.c_range = (0.5 * m.clearance, 2.0 * m.clearance)
        self.reset()

    def reset(self) -> None:
        n = self.nominal
        self.estimate = PlantEstimate(n.mass, n.friction, n.cogging_peak, n.clearance, n.index,
                                      1.0)
        self._x: list[float] = []
        self._f: list[float] = []                      # k_f(x) i per sample, N
        self._rows: list[tuple] = []                   # usable samples (see _row)
        self._closure = {+1: -1, -1: -1}               # present closure per cylinder (-1 open)
        self._x_ref: list[float] = []                  # per closure: where its charge was taken
        self._side: list[int] = []
        self._port: list[bool] = []                    # trapped at a port (not at reset)
        self.beta: list[float] = []                    # per closure
        self._acc: dict[int, list[float]] = {}         # closure -> [sum g^2, sum g r] under way
        self._sign = 0                                 # of the last non-zero velocity
        self._fitted_rows = 0

    # --- the geometry -----------------------------------------------------------------------
    def _volume(self, x, side, c):
        m = self.model
        return gas_volume(np.asarray(x), side, m.x_tdc, c, m.area)

    def closed_for_sure(self, x: float, side: int) -> bool:
        return cylinder_closed(x, side, self.model.x_port + self.delta)

    def open_for_sure(self, x: float, side: int) -> bool:
        return side * x < self.model.x_port - self.delta

    # --- samples ----------------------------------------------------------------------------
    def add(self, x_m: float, current_a: float) -> None:
        """One delayed sample: encoder position (m) and measured current (A)."""
        first = not self._x
        self._x = (self._x + [x_m])[-3:]
        self._f = (self._f + [current_a])[-3:]
        for side in (+1, -1):
            self._track_closure(x_m, side, first)
        if len(self._x) < 3:
            return
        x0, x1, x2 = self._x
        v_back, v_fwd = (x1 - x0) / self.dt, (x2 - x1) / self.dt
        sign = int(motion_direction(v_fwd, 0))
        if sign != 0:
            # A turning point: refit (if the stroke brought new samples; a slow start through
            # a quantised encoder shows many sign changes).
            if sign == -self._sign and len(self._rows) >= self._fitted_rows + 5:
                self._fit()
                self._fitted_rows = len(self._rows)
            self._sign = sign
        v = 0.5 * (v_back + v_fwd)
        if v_back * v_fwd <= 0.0 or abs(v) < MIN_SPEED_M_S:
            return
        closures = []
        for side in (+1, -1):
            if self.closed_for_sure(x1, side) and self._closure[side] >= 0:
                closures.append(self._closure[side])
            elif not self.open_for_sure(x1, side):
                return                                   # near the port: open or closed?
        a = (x2 - 2.0 * x1 + x0) / (self.dt * self.dt)
        xq = _positions(np.array([self._x]))[0]
        m = self.model
        for cl in closures:
            # Deep in a compression the spring stiffens within the window faster than the
            # parabola through three samples follows (up to ~1 kN off): such samples are left out.
            vol = self._volume(xq, self._side[cl], m.clearance)
            if vol.min() <= 0.0 or (vol.max() / vol.min()) ** m.k > MAX_SPRING_CHANGE:
                return
        i0, i1, i2 = self._f                            # the current, linear between samples
        iq = np.where(_TAU < 0.0, i1 + (i1 - i0) * _TAU, i1 + (i2 - i1) * _TAU)
        kf = np.array([self.model.force_constant(float(q)) for q in xq])
        motor = float(_WEIGHT @ (iq * kf))
        cog = float(_WEIGHT @ np.sin(2.0 * math.pi * xq / self.model.cog_period))
        row = (x0, x1, x2, a, motion_direction(v, 0.0), cog, motor, tuple(closures))
        self._rows.append(row)
        self._update_charges(row)

    def _track_closure(self, x: float, side: int, first: bool) -> None:
        if self.open_for_sure(x, side):
            if self._closure[side] >= 0:
                self._acc.pop(self._closure[side], None)
            self._closure[side] = -1
            return
        if self._closure[side] < 0:
            # A new charge: ambient at the start position at reset, else taken at the port.
            self._closure[side] = len(self.beta)
            self._x_ref.append(x if first else side * self.model.x_port)
            self._side.append(side)
            self._port.append(not first)
            self.beta.append(1.0 if first else self.estimate.port_charge)
            self._acc[self._closure[side]] = [0.0, 0.0]

    # --- the charges under way --------------------------------------------------------------
    def _update_charges(self, row: tuple) -> None:
        """The closures under way, from this sample's residual (the other terms as fitted)."""
        if "charge" not in self.parts:
            return
        e = self.estimate
        x0, x1, x2, a, s, cog, motor, closures = row
        base = self._gas_columns(np.array([[x0, x1, x2]]), closures, e.clearance, e.index)[0]
        rhs = motor - self._open_term(x1, closures)
        rest = e.mass * a + e.friction * s + e.cogging_peak * cog
        for j, cl in enumerate(closures):
            if cl not in self._acc:
                continue
            others = sum(base[q] * self.beta[c2] for q, c2 in enumerate(closures) if q != j)
            g, r = base[j], rhs - rest - others
            acc = self._acc[cl]
            acc[0] += g * g
            acc[1] += g * r
            lam = (FORCE_NOISE_N / CHARGE_STD) ** 2
            prior = self.estimate.port_charge if self._port[cl] else 1.0
            # A trapped charge is positive: a coarse encoder's residual can say otherwise.
            self.beta[cl] = max((lam * prior + acc[1]) / (lam + acc[0]), MIN_CHARGE)

    # --- the fit ----------------------------------------------------------------------------
    def _gas_columns(self, xs: np.ndarray, closures, c: float, k: float) -> np.ndarray:
        """(rows, len(closures)): s_j A p_a <(V_ref / V(x))^k> of each closure, N."""
        xq = _positions(xs)
        out = np.empty((xs.shape[0], len(closures)))
        for q, cl in enumerate(closures):
            out[:, q] = _charge_force(self.model, xq, self._side[cl], self._x_ref[cl], c, k)
        return out

    def _open_term(self, x: float, closures) -> float:
        closed_sides = {self._side[c] for c in closures}
        m = self.model
        return sum(side * m.area * m.p_a for side in (+1, -1) if side not in closed_sides)

    def _fit(self) -> None:
        if len(self._rows) < 20:
            return
        n_cl, rows = len(self.beta), self._rows
        base = np.array([[r[3], r[4], r[5]] for r in rows])
        rhs = np.array([r[6] - self._open_term(r[1], r[7]) for r in rows])
        # One entry per (sample, closed cylinder): the gas columns are built in one go.
        ent = [(i, cl) for i, r in enumerate(rows) for cl in r[7]]
        e_row = np.array([i for i, _ in ent], dtype=np.int64)
        e_cl = np.array([cl for _, cl in ent], dtype=np.int64)
        side = np.array(self._side, dtype=np.float64)[e_cl]
        x_ref = np.array(self._x_ref)[e_cl]
        xq = _positions(np.array([r[:3] for r in rows])[e_row])
        m, nom = self.model, self.nominal
        theta0 = np.concatenate([[nom.mass, nom.friction, nom.cogging_peak],
                                 [1.0 if not p else self.estimate.port_charge
                                  for p in self._port]])
        std = np.concatenate([[PRIOR_STD["mass"] * nom.mass,
                               PRIOR_STD["friction"] * nom.friction + 20.0,
                               PRIOR_STD["cogging"] * nom.cogging_peak + 20.0],
                              np.full(n_cl, CHARGE_STD)])
        if "mechanics" not in self.parts:
            std[:3] = 1e-6                               # held at the data sheet
        lam = (FORCE_NOISE_N / std) ** 2
        a = np.zeros((len(rows), 3 + n_cl))
        a[:, :3] = base

        def solve(c: float, k: float) -> tuple[float, np.ndarray]:
            a[:, 3:] = 0.0
            a[e_row, 3 + e_cl] = _charge_force(m, xq, side, x_ref, c, k)
            w = a * keep[:, None]
            ata = w.T @ w + np.diag(lam)
            theta = np.linalg.solve(ata, w.T @ rhs + lam * theta0)
            resid = (a @ theta - rhs) * keep
            cost = (resid @ resid + lam @ (theta - theta0) ** 2
                    + FORCE_NOISE_N ** 2 * (((c - nom.clearance) / CLEARANCE_STD_M) ** 2
                                            + ((k - nom.index) / INDEX_STD) ** 2))
            return cost, theta

        def residuals(c: float, k: float) -> tuple[np.ndarray, float]:
            """Each sample's |residual| at (c, k), and the kept samples' robust spread, N."""
            resid = np.abs(a @ solve(c, k)[1] - rhs)
            return resid, max(1.4826 * float(np.median(resid[keep > 0])), FORCE_NOISE_N / 5.0)

        # Twice: the second time without the samples the first fit cannot explain (a current
        # step or a commutation inside a sample's window: a few hundred newtons off).
        keep = np.ones(len(rows))
        for attempt in range(2):
            if "gas" in self.parts:
                c_lo, c_hi = self.c_range
                # No clearance smaller than the travel seen beyond the nominal TDC allows.
                c_lo = max(c_lo, float(np.max(side[:, None] * xq, initial=0.0)) - m.x_tdc + 1e-4)
                if c_lo >= c_hi:
                    return
                k_lo, k_hi = INDEX_RANGE
                cs, ks = np.linspace(c_lo, c_hi, 9), np.linspace(k_lo, k_hi, 6)
                for _ in range(3):
                    cost_best, c_best, k_best = min((solve(c, k)[0], c, k)
                                                    for c in cs for k in ks)
                    dc, dk = (cs[1] - cs[0]), (ks[1] - ks[0])
                    cs = np.clip(np.linspace(c_best - dc, c_best + dc, 5), c_lo, c_hi)
                    ks = np.clip(np.linspace(k_best - dk, k_best + dk, 5), k_lo, k_hi)
                if GAS_EVIDENCE > 0.0 and c_lo <= nom.clearance <= c_hi:
                    # The data sheet's springs unless the data reject them: a likelihood-ratio
                    # test with the residual's own spread (early on, one compression cannot
                    # tell a larger clearance from a smaller charge).
                    spread = residuals(c_best, k_best)[1]
                    if solve(nom.clearance, nom.index)[0] - cost_best < GAS_EVIDENCE * spread ** 2:
                        c_best, k_best = nom.clearance, nom.index
            else:
                c_best, k_best = nom.clearance, nom.index
            if attempt == 0:
                resid, spread = residuals(c_best, k_best)
                keep = (resid < 5.0 * spread).astype(np.float64)
        _, theta = solve(c_best, k_best)
        # A sanity box, as for the full observation's estimator: outside it the data are not
        # what the model thinks they are, and the last estimate stays.
        if not (0.5 * nom.mass <= theta[0] <= 2.0 * nom.mass
                and 0.0 <= theta[1] <= 3.0 * nom.friction + 100.0
                and 0.0 <= theta[2] <= 3.0 * nom.cogging_peak + 100.0
                and np.all(theta[3:] > 0.0)):
            return
        e = self.estimate
        e.mass, e.friction, e.cogging_peak = (float(v) for v in theta[:3])
        e.clearance, e.index = float(c_best), float(k_best)
        if "charge" in self.parts:
            for cl in range(n_cl):
                if cl not in self._acc:                  # the finished closures
                    self.beta[cl] = float(theta[3 + cl])
            ports = [self.beta[cl] for cl in range(n_cl) if self._port[cl] and cl not in self._acc]
            if ports:
                e.port_charge = float(np.mean(ports[-2:]))
            self._refresh_charges()
        e.fits += 1

    def _refresh_charges(self) -> None:
        """The closures under way, re-estimated from their samples under the new fit."""
        for cl in list(self._acc):
            self._acc[cl] = [0.0, 0.0]
            self.beta[cl] = self.estimate.port_charge if self._port[cl] else 1.0
        for row in self._rows:
            if any(cl in self._acc for cl in row[7]):
                self._update_charges(row)

    # --- what a starter is given ------------------------------------------------------------
    def pressure(self, x: float, side: int) -> float:
        """The estimated pressure of cylinder ``side`` at position x, Pa."""
        m, e = self.model, self.estimate
        cl = self._closure[side]
        if cl < 0 or self.open_for_sure(x, side):
            return m.p_a
        ratio = self._volume(self._x_ref[cl], side, e.clearance) / self._volume(x, side,
                                                                                e.clearance)
        return float(m.p_a * self.beta[cl] * ratio ** e.index)

    def port_position(self) -> float:
        """The port position (m, the model's x_port) that traps the predicted port charge at
        the fitted clearance and index: beta = (V_trapped / V_port,data sheet)^k."""
        m, e = self.model, self.estimate
        v_nominal = float(self._volume(m.x_port, +1, e.clearance))
        v = v_nominal * max(e.port_charge, 1e-3) ** (1.0 / e.index)
        return m.x_tdc + e.clearance - v / m.area
