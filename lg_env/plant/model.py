"""Plant: a Python handle on one free-piston engine-generator (no Gymnasium here).

    plant = Plant(load_plant_config())   # the shipped paper calibration, current drive, six-step
    plant.reset(x0_mm=0.0)
    plant.step(34.0, 1e-3)               # 34 A set point for 1 ms
    plant.position_mm, plant.pressures_bar

Commands are in SI: ampere (current drive), duty in [-1, 1] (voltage drive), newton (force).
The config is an ``lg_env.config.PlantConfig``; plant/ only calls its ``pack()`` and reads it
(it imports nothing above itself: the config layer depends on the plant's layout, not back).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from lg_env.plant import layout
from lg_env.plant.integrator import advance, reset_state
from lg_env.plant.observables import mechanical_energy, pressures

if TYPE_CHECKING:                 # annotations only
    from lg_env.config import PlantConfig


def substeps_for(duration_s: float, P: np.ndarray) -> int:
    """Number of integrator substeps in duration_s (must be a whole multiple of the substep)."""
    h = float(P[layout.P_H])
    n = int(round(duration_s / h))
    if n < 1 or abs(n * h - duration_s) > 1e-9 * max(duration_s, h):
        raise ValueError(
            f"duration {duration_s * 1e3:g} ms must be a positive whole multiple of the "
            f"integrator substep ({h * 1e6:g} us); change the control period or 'substep'")
    return n


def pack(config: "PlantConfig", drive: str = "current", commutation: str = "six_step",
         feed_forward: bool = True) -> np.ndarray:
    """Packed parameter array with the drive mode, commutation and regulator feed-forward set."""
    if drive not in layout.DRIVE_NAMES:
        raise ValueError(f"drive must be one of {sorted(layout.DRIVE_NAMES)}, got {drive!r}")
    if commutation not in layout.COMM_NAMES:
        raise ValueError(f"commutation must be one of {sorted(layout.COMM_NAMES)}, "
                         f"got {commutation!r}")
    P = config.pack()
    P[layout.P_MODE] = layout.DRIVE_NAMES[drive]
    P[layout.P_COMM] = layout.COMM_NAMES[commutation]
    P[layout.P_FF] = 1.0 if feed_forward else 0.0
    return P


@dataclass
class Plant:
    """One plant: parameters ``P`` and state ``S`` (layout in :mod:`lg_env.plant.layout`)."""

    config: "PlantConfig"
    drive: str = "current"
    commutation: str = "six_step"
    feed_forward: bool = True

    def __init__(self, config: "PlantConfig", drive: str = "current",
                 commutation: str = "six_step", feed_forward: bool = True) -> None:
        self.config = config
        self.drive = drive
        self.commutation = commutation
        self.feed_forward = feed_forward
        self.P = pack(self.config, drive, commutation, feed_forward)
        self.S = np.zeros(layout.N_STATE)
        self.reset(0.0)

    def reset(self, x0_mm: float = 0.0) -> None:
        reset_state(self.S, self.P, x0_mm * 1e-3)

    def step(self, command: float, duration_s: float) -> None:
        advance(self.S, self.P, float(command), substeps_for(duration_s, self.P))

    # --- readings, engineers' units ----------------------------------------------------------
    @property
    def time_s(self) -> float:
        return float(self.S[layout.S_T])

    @property
    def position_mm(self) -> float:
        return float(self.S[layout.S_X] * 1e3)

    @property
    def velocity_m_s(self) -> float:
        return float(self.S[layout.S_V])

    @property
    def current_a(self) -> float:
        """Current along the sector's set-point pattern (= the set point in steady state), A."""
        return float(self.S[layout.S_I])

    @property
    def phase_currents_a(self) -> tuple[float, float, float]:
        return float(self.S[layout.S_IA]), float(self.S[layout.S_IB]), float(self.S[layout.S_IC])

    @property
    def pressures_bar(self) -> tuple[float, float]:
        p1, p2 = pressures(self.S, self.P)
        return p1 * 1e-5, p2 * 1e-5

    @property
    def energy_j(self) -> float:
        """Mechanical energy: kinetic + gas springs + cogging (arbitrary offset), J."""
        return float(mechanical_energy(self.S, self.P))

    @property
    def head_strike(self) -> bool:
        return bool(self.S[layout.S_HEAD] > 0.5)

    @property
    def tripped(self) -> bool:
        return bool(self.S[layout.S_TRIPPED] > 0.5)

    @property
    def turning_points_mm(self) -> tuple[float, float, int]:
        """(previous, last, count) of the turning points; NaN where there is none yet."""
        return (float(self.S[layout.S_TP_PREV] * 1e3), float(self.S[layout.S_TP_LAST] * 1e3),
                int(self.S[layout.S_TP_COUNT]))
