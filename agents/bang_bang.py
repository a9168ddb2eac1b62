"""Bang-bang starter: the paper's strategy (Zulkifli et al. 2008, sec. III and V, Fig. 13).

A fixed current magnitude, always in the direction of motion; the drive commutates it open-loop
by encoder position (rectangular commutation). Direction comes from a velocity zero-crossing
detector sampled every control period:

    d = sign(v)                 while the translator moves,
    d = -d_last                 once when it stops (v == 0): push the other way,

and d is held while it stays stopped (flipping every period would chatter against stiction).
From rest the first push is toward +x.

Stop rules (``stop_rule``; the paper's simulation pumps forever, which over-compresses at the
higher currents). Both compare the last turning point with the TDC window's lower edge, one
comparison per turning point, no model:

  "none"   the paper's strategy as published: pump on every stroke.
  "coast"  current 0 while the last turning point reached the window's lower edge, full again
           once a later one falls short. The first rule one would try; on this plant it never
           starts: one unpowered stroke loses far more amplitude (friction and blow-by) than the
           1.5 mm window is wide, so two consecutive turning points never both land inside.
  "halve"  half the current instead of none while the last turning point reached the window,
           full again once a later one falls short. The simplest rule that lets the full 34 A
           start the engine on this plant (docs/guide/starters.md has the numbers).

Uses: the observation only (v and the last turning point); the nominal ``PlantConfig`` for the
force constant and the current limit (to turn a force in N into a current). Never the info dict.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from freepistonstart.agents.base import ObservationDecoder, current_action
from lg_env.config import PlantConfig, load_plant_config
from lg_env.plant.cylinder import motion_direction


# Stop rule -> share of the current kept once a turning point reached the window (None: no rule).
STOP_RULES: dict[str, float | None] = {"none": None, "coast": 0.0, "halve": 0.5}


class BangBangStarter:
    """Fixed current along the motion, with an optional stop rule at the window's lower edge."""

    def __init__(self, config: PlantConfig | None = None, *, current_a: float | None = None,
                 force_n: float | None = None, stop_rule: str = "none",
                 window_mm: tuple[float, float] = (34.0, 35.5), name: str | None = None) -> None:
        self.config = config if config is not None else load_plant_config()
        si = self.config.si
        self.i_max = si["current_limit"]
        if (current_a is None) == (force_n is None):
            raise ValueError("give exactly one of current_a (A) or force_n (N, converted with "
                             "the force constant)")
        if force_n is not None:
            current_a = force_n / si["force_constant"]
        if not 0.0 < current_a <= self.i_max:
            raise ValueError(f"bang-bang current {current_a:.3g} A must be in (0, {self.i_max:g}] A "
                             "(the current limit)")
        if stop_rule not in STOP_RULES:
            raise ValueError(f"stop_rule must be one of {sorted(STOP_RULES)}, got {stop_rule!r}")
        self.current_a = float(current_a)
        self.stop_rule = stop_rule
        self._backoff = STOP_RULES[stop_rule]
        self.window_low_m = window_mm[0] * 1e-3
        self.decode = ObservationDecoder(self.config)
        self.name = name or f"bang_bang_{self.current_a:.1f}A"
        self.reset()

    def reset(self) -> None:
        self._direction = 1.0        # first push toward +x
        self._moving = False

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        r = self.decode(obs)
        moving = motion_direction(r.v_m_s, 0.0)
        if moving != 0.0:
            self._direction = moving
            self._moving = True
        elif self._moving:           # it just stopped: push the other way, once
            self._direction = -self._direction
            self._moving = False
        current = self.current_a
        if self._backoff is not None and abs(r.last_turning_point_m) >= self.window_low_m:
            current *= self._backoff
        return current_action(self._direction * current, self.i_max)
