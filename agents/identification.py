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
        self._ata = np.zeros((2, 2))
        self._atb = np.zeros(2)
        self._previous: tuple[float, float] | None = None
        self.samples = 0

    def add(self, force_n: float, v_m_s: float) -> None:
        """One observation: all forces but friction (N) and the velocity (m/s)."""
        prev = self._previous
        self._previous = (force_n, v_m_s)
        if prev is None or prev[1] * v_m_s <= 0.0:     # a turning point or rest in between
            return
        a = (v_m_s - prev[1]) / self.period_s
        row = np.array([a, math.copysign(1.0, v_m_s)])
        self._ata += np.outer(row, row)
        self._atb += row * 0.5 * (force_n + prev[0])
        self.samples += 1

    def estimate(self, min_samples: int = 10) -> tuple[float, float]:
        """(M kg, F_c N); the nominal values until the data can tell them apart."""
        m0, f0 = self.nominal
        if self.samples < min_samples or np.linalg.cond(self._ata) > 1e12:
            return m0, f0
        m, f = np.linalg.solve(self._ata, self._atb)
        # A sanity box: outside it the data are not what the model thinks they are.
        if not (0.5 * m0 <= m <= 2.0 * m0) or not (0.0 <= f <= 3.0 * f0 + 100.0):
            return m0, f0
        return float(m), float(f)
