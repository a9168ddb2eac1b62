"""Online identification of the translator mass and the Coulomb friction from the observation.

The mass and the friction are the two least certain numbers of the data sheet (the paper's
friction was "adjusted in later stages"; the mass is an estimate), and the energy balance of a
stroke is most sensitive to them: the kinetic energy 1/2 M v^2 scales with M, the loss with F_c.
Newton's law between two observations k, k+1 of the same stroke (no turning point in between),

    M (v_k+1 - v_k) / dt + F_c sgn(v) = mean of F(x, p1, p2, i) over the interval,

with F all the forces but friction (gas from the measured pressures, cogging, motor at the
measured current), is linear in (M, F_c): least squares over every pair of observations so far
(normal equations accumulated, 2 x 2 solve). The interval mean of F is the trapezoid of its end
values. The accelerations are large against the gas springs, so a single stroke from rest
already pins M to a few per cent.
"""

from __future__ import annotations

import math

import numpy as np


class MassFrictionEstimator:
    """Least-squares (M, F_c) from (force without friction, velocity) samples at a fixed period."""

    def __init__(self, nominal_mass: float, nominal_friction: float, period_s: float) -> None:
        self.nominal = (nominal_mass, nominal_friction)
        self.period_s = period_s
        self.reset()

    def reset(self) -> None:
        # The normal equations A^T A, A^T b as plain floats (rows (a, sgn v), added every
        # control period: numpy's per-call cost on 2-vectors was most of this estimator's time).
        self._aa = self._as = self._ss = self._ab = self._sb = 0.0
        self._previous: tuple[float, float] | None = None
        self.samples = 0

    def add(self, force_n: float, v_m_s: float) -> None:
        """One observation: all forces but friction (N) and the velocity (m/s)."""
        prev = self._previous
        self._previous = (force_n, v_m_s)
        if prev is None or prev[1] * v_m_s <= 0.0:     # a turning point or rest in between
            return
        a = (v_m_s - prev[1]) / self.period_s
        s = math.copysign(1.0, v_m_s)
        force = force_n + prev[0]                       # trapezoid: 0.5 (F_k + F_k+1)
        self._aa += a * a
        self._as += a * s
        self._ss += s * s
        self._ab += a * 0.5 * force
        self._sb += s * 0.5 * force
        self.samples += 1

    def estimate(self, min_samples: int = 10) -> tuple[float, float]:
        """(M kg, F_c N); the nominal values until the data can tell them apart."""
        m0, f0 = self.nominal
        ata = np.array([[self._aa, self._as], [self._as, self._ss]])
        if self.samples < min_samples or np.linalg.cond(ata) > 1e12:
            return m0, f0
        m, f = np.linalg.solve(ata, np.array([self._ab, self._sb]))
        # A sanity box: outside it the data are not what the model thinks they are.
        if not (0.5 * m0 <= m <= 2.0 * m0) or not (0.0 <= f <= 3.0 * f0 + 100.0):
            return m0, f0
        return float(m), float(f)


class GasSpringEstimator:
    """Least-squares clearance and polytropic index from a closed cylinder's compressions.

    While a cylinder is closed and being compressed, its gas follows p V^k = const closely
    (blow-by takes a few per cent over a compression), with V = A (x_tdc + c - s x) and s = +1 for
    cylinder 1, -1 for cylinder 2. For compression j:

        log p = C_j - k log(x_tdc + c - s x)

    linear in (C_j, k) for a given clearance c; c is found by golden-section search on the
    residual, with one intercept per compression (each traps its own mass) and one k for all.
    The fitted values are *effective*: the little blow-by during a compression bends the curve
    as a lower k would, which is also what the next compression will do. Only compressed samples
    count (p above 1.3 p_a), and only compressions that reached min_peak_ratio p_a: a weak one
    cannot tell a larger clearance from a lower index.
    """

    def __init__(self, nominal_clearance_m: float, nominal_index: float, x_tdc_m: float,
                 ambient_pa: float, clearance_range_m: tuple[float, float],
                 index_range: tuple[float, float], min_samples: int = 4,
                 min_peak_ratio: float = 4.0) -> None:
        self.nominal = (nominal_clearance_m, nominal_index)
        self.min_peak_ratio = min_peak_ratio
        self.x_tdc, self.p_a = x_tdc_m, ambient_pa
        self.c_range, self.k_range = clearance_range_m, index_range
        self.min_samples = min_samples
        self.reset()

    def reset(self) -> None:
        self._current: dict[int, list[tuple[float, float]]] = {+1: [], -1: []}
        self._done: list[tuple[int, np.ndarray, np.ndarray]] = []   # (side, x, centred log p)
        self._estimate = self.nominal

    def add(self, x_m: float, pressure_pa: float, side: int, compressing: bool) -> None:
        """One observation of cylinder ``side``; a compression ends when it stops compressing."""
        if compressing and pressure_pa > 1.3 * self.p_a:
            self._current[side].append((x_m, pressure_pa))
            return
        samples = self._current[side]
        # Only compressions that reached a few bar tell clearance from index apart.
        if (len(samples) >= self.min_samples
                and max(p for _, p in samples) >= self.min_peak_ratio * self.p_a):
            xs, ps = np.array(samples).T
            logp = np.log(ps)
            self._done.append((side, xs, logp - logp.mean()))   # centred: the same for every c
            self._done = self._done[-4:]          # the latest compressions: the plant now
            self._estimate = self._fit()
        self._current[side] = []

    def estimate(self) -> tuple[float, float]:
        """(clearance m, polytropic index); the nominal values until a compression is seen."""
        return self._estimate

    def _residual(self, c: float) -> tuple[float, float]:
        """(sum of squared residuals, k) of the fit with clearance c."""
        num = den = 0.0
        parts = []
        for side, xs, yc in self._done:
            z = np.log(self.x_tdc + c - side * xs)
            zc = z - np.add.reduce(z) / z.size     # z.mean(), without its wrapper's cost
            num += float(zc @ yc)
            den += float(zc @ zc)
            parts.append((zc, yc))
        k = -num / den if den > 0.0 else self.nominal[1]
        return sum(float(((yc + k * zc) ** 2).sum()) for zc, yc in parts), k

    def _fit(self) -> tuple[float, float]:
        lo, hi = self.c_range
        g = (math.sqrt(5.0) - 1.0) / 2.0
        a, b = lo, hi
        for _ in range(40):                        # golden section to ~1e-9 of the range
            c1, c2 = b - g * (b - a), a + g * (b - a)
            if self._residual(c1)[0] < self._residual(c2)[0]:
                b = c2
            else:
                a = c1
        c = 0.5 * (a + b)
        k = self._residual(c)[1]
        if not (self.k_range[0] <= k <= self.k_range[1]) or not (lo < c < hi):
            return self.nominal                    # the data are not what the model thinks
        return c, k
