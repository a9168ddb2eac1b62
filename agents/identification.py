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
from numba import njit

from lg_env.plant.cylinder import gas_column, motion_direction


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
        s = motion_direction(v_m_s, 0.0)              # v != 0 here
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
        if self.samples < min_samples or _condition_number(self._aa, self._as, self._ss) > 1e12:
            return m0, f0
        m, f = _solve_2x2(self._aa, self._as, self._as, self._ss, self._ab, self._sb)
        # A sanity box: outside it the data are not what the model thinks they are.
        if not (0.5 * m0 <= m <= 2.0 * m0) or not (0.0 <= f <= 3.0 * f0 + 100.0):
            return m0, f0
        return m, f


# The 2 x 2 normal equations solved on plain floats, every control period (numpy.linalg's
# per-call cost on a 2 x 2 was most of this estimator's time).
def _condition_number(a: float, b: float, d: float) -> float:
    """2-norm condition number of the symmetric positive semi-definite [[a, b], [b, d]]: the
    ratio of its eigenvalues (its singular values); inf if singular."""
    mean, radius = 0.5 * (a + d), math.hypot(0.5 * (a - d), b)
    low = mean - radius
    return (mean + radius) / low if low > 0.0 else math.inf


def _solve_2x2(a00: float, a01: float, a10: float, a11: float, b0: float, b1: float
               ) -> tuple[float, float]:
    """[[a00, a01], [a10, a11]] x = b by LU with partial pivoting, as LAPACK's dgesv computes it
    (the pivot's reciprocal scales the column): the bits numpy.linalg.solve gives (checked on
    2e5 random normal equations of this estimator's scale)."""
    if abs(a10) > abs(a00):
        a00, a01, a10, a11, b0, b1 = a10, a11, a00, a01, b1, b0
    lower = a10 * (1.0 / a00)
    x1 = (b1 - lower * b0) / (a11 - lower * a01)
    return (b0 - a01 * x1) / a00, x1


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

    def _fit(self) -> tuple[float, float]:
        sides = np.array([side for side, _, _ in self._done], dtype=np.float64)
        ends = np.cumsum([xs.size for _, xs, _ in self._done])
        xs = np.concatenate([xs for _, xs, _ in self._done])
        yc = np.concatenate([yc for _, _, yc in self._done])
        lo, hi = self.c_range
        c, k = _golden_section_fit(sides, ends, xs, yc, self.x_tdc, lo, hi, self.nominal[1])
        if not (self.k_range[0] <= k <= self.k_range[1]) or not (lo < c < hi):
            return self.nominal                    # the data are not what the model thinks
        return c, k


# The fit, compiled: 81 evaluations of the residual per compression seen, on arrays of a few
# tens of samples, where numpy's per-call cost was most of the starter's time. Its sums are
# numpy's: pairwise summation (_pairwise_sum) and BLAS's dot (np.dot), so that it gives the
# bits the numpy version gave (checked action for action on every energy-shaping episode of
# the default evaluate.py run: freepistonstart/maintainer/starter_code_change.py).
@njit(cache=True)
def _pairwise_sum(a, lo, n):
    """numpy's pairwise summation of a[lo:lo + n] (what np.add.reduce does on a contiguous
    float64 array: eight partial sums in blocks of up to 128, halves above)."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        while i < n - n % 8:
            r0 += a[lo + i]
            r1 += a[lo + i + 1]
            r2 += a[lo + i + 2]
            r3 += a[lo + i + 3]
            r4 += a[lo + i + 4]
            r5 += a[lo + i + 5]
            r6 += a[lo + i + 6]
            r7 += a[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise_sum(a, lo, n2) + _pairwise_sum(a, lo + n2, n - n2)


@njit(cache=True)
def _residual(sides, ends, xs, yc, x_tdc, c, k_nominal):
    """(sum of squared residuals, k) of the fit with clearance c: compression j holds samples
    ends[j-1]:ends[j] of xs (position) and yc (centred log p), in cylinder sides[j]."""
    zc = np.empty(xs.size)
    num = den = 0.0
    start = 0
    for j in range(ends.size):
        n = ends[j] - start
        for i in range(start, ends[j]):
            zc[i] = math.log(gas_column(xs[i], sides[j], x_tdc, c))
        mean = _pairwise_sum(zc, start, n) / n
        for i in range(start, ends[j]):
            zc[i] -= mean
        num += np.dot(zc[start:ends[j]], yc[start:ends[j]])
        den += np.dot(zc[start:ends[j]], zc[start:ends[j]])
        start = ends[j]
    k = -num / den if den > 0.0 else k_nominal
    squares = np.empty(xs.size)
    for i in range(xs.size):
        r = yc[i] + k * zc[i]
        squares[i] = r * r
    ssr, start = 0.0, 0
    for j in range(ends.size):
        ssr += _pairwise_sum(squares, start, ends[j] - start)
        start = ends[j]
    return ssr, k


@njit(cache=True)
def _golden_section_fit(sides, ends, xs, yc, x_tdc, lo, hi, k_nominal):
    """(clearance, k) minimising the residual over clearances [lo, hi]."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    for _ in range(40):                        # golden section to ~1e-9 of the range
        c1, c2 = b - g * (b - a), a + g * (b - a)
        if (_residual(sides, ends, xs, yc, x_tdc, c1, k_nominal)[0]
                < _residual(sides, ends, xs, yc, x_tdc, c2, k_nominal)[0]):
            b = c2
        else:
            a = c1
    c = 0.5 * (a + b)
    return c, _residual(sides, ends, xs, yc, x_tdc, c, k_nominal)[1]


def warm() -> None:
    """Compile (or load from numba's cache) the fit: before workers fan out."""
    xs = np.array([0.030, 0.032, 0.034, 0.030, 0.032])
    _golden_section_fit(np.array([1.0, -1.0]), np.array([3, 5]), xs, np.zeros(5), 0.034,
                        0.003, 0.014, 1.38)
