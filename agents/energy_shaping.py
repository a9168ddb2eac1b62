"""Energy-shaping starter: pump at full current, then meter each stroke onto the TDC window.

What an engine-control engineer would write with the plant's data sheet. Every control period:

1. Read x, v and both cylinder pressures from the observation; infer the trapped gas masses
   (polytropic law, :mod:`agents.stroke_model`).
2. Ask the stroke model which constant current along the motion puts the *next* turning point at
   the aim point x* (default: the centre of the TDC window, 34.75 mm). The energy balance is linear
   in the current, so this is one closed-form evaluation, no search.
3. Clip it to +-I_max: far from the target this is full current (pumping); once the remaining
   stroke can reach x* the current is metered, and negative (braking) if the translator carries
   too much energy. Re-planning every period closes the loop on what the model leaves out
   (blow-by during the rest of the stroke, force ripple, the 0.5 ms current lag, a randomised
   plant). A landing-error integrator moves x* by half of each metered stroke's miss (one aim
   for both sides: the plant is symmetric), for the bias of the model: blow-by, and on a
   randomised plant chiefly the translator mass (the kinetic energy 1/2 M v^2 scales with it).
4. Current lag at the reversal: the gas spring turns the translator within a few ms, and the
   current loop (time constant tau_i) needs tau_i ln 20 = 1.5 ms to swing the current from +I
   to 90 % of -I; a command also holds for a whole control period dt. So when the estimated
   time to the turning point (|v| / deceleration) is shorter than lead = dt + tau_i ln 20, the
   starter already commands the current planned for the next stroke, from the predicted turning
   point at rest. (On the nominal plant this gains 2 ms of a 78 ms start: the translator is
   slow near the turning point, so the force there does little work either way.)

Uses: the observation only (x, v, p1, p2, last turning point); the nominal ``PlantConfig``
(read at construction: mass, geometry, friction, cogging, force constant, current limit, current
loop time constant); the drive's commutation and the control period (settings of the drive, known
to the engineer). It never reads the info dict.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents.base import ObservationDecoder, current_action
from agents.stroke_model import StrokeModel
from lg_env.config import PlantConfig, load_plant_config


class EnergyShapingStarter:
    """Receding-horizon energy metering onto the TDC window (see the module docstring)."""

    def __init__(self, config: PlantConfig | None = None, *, commutation: str = "six_step",
                 control_period_s: float = 1e-3, window_mm: tuple[float, float] = (34.0, 35.5),
                 aim_fraction: float = 0.5, landing_gain: float = 0.5,
                 lag_compensation: bool = True, lead_s: float | None = None,
                 name: str = "energy_shaping") -> None:
        if not 0.0 <= aim_fraction <= 1.0:
            raise ValueError(f"aim_fraction must be in [0, 1] (0 = window's lower edge), "
                             f"got {aim_fraction}")
        if not 0.0 <= landing_gain <= 1.0:
            raise ValueError(f"landing_gain must be in [0, 1], got {landing_gain}")
        if lead_s is not None and not 0.0 <= lead_s <= 0.02:
            raise ValueError(f"lead_s must be in [0, 0.02] s, got {lead_s}")
        if not 0.0 < control_period_s <= 0.02:
            raise ValueError(f"control_period_s must be in (0, 0.02] s, got {control_period_s}")
        lo, hi = (w * 1e-3 for w in window_mm)
        if not 0.0 < lo < hi:
            raise ValueError(f"window_mm must be (low, high) with 0 < low < high, got {window_mm}")
        self.name = name
        self.config = config if config is not None else load_plant_config()
        self.model = StrokeModel(self.config, commutation)
        self.decode = ObservationDecoder(self.config)
        si = self.config.si
        self.i_max = si["current_limit"]
        if lead_s is None:
            lead_s = control_period_s + si["current_loop_time_constant"] * math.log(20.0)
        self.lead_s = lead_s
        self.aim_m = lo + aim_fraction * (hi - lo)
        self.window_m = (lo, hi)
        self.landing_gain = landing_gain
        self.lag_compensation = lag_compensation
        self.reset()

    def reset(self) -> None:
        self._direction = 0           # +1 / -1 once the translator has moved
        self._last_tp = 0.0           # last turning point seen in the observation, m
        self._aim = self.aim_m                   # aim point |x*|, m (moved by landing errors)
        self._metering = {+1: False, -1: False}  # was the last plan toward that side < I_max?

    # --- one control period --------------------------------------------------------------------
    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        r = self.decode(obs)
        x, v = r.x_m, r.v_m_s
        self._learn_from_landing(r.last_turning_point_m)
        m = self.model
        m1 = m.trapped_mass(x, +1, r.p1_pa)
        m2 = m.trapped_mass(x, -1, r.p2_pa)

        if v != 0.0:
            d = 1 if v > 0.0 else -1
        elif self._direction == 0:
            d = -1 if x > 0.0 else 1      # at rest: toward the farther head (longer first push)
        else:
            d = -self._direction          # stopped: the stroke back
        self._direction = d

        i_cmd = self._current_for_stroke(x, v, m1, m2, d)
        if self.lag_compensation and v != 0.0:
            a = m.acceleration(x, v, m1, m2, d * i_cmd)
            decelerating = a * d < 0.0
            if decelerating and abs(v) / abs(a) < self.lead_s:
                # The turning point comes before the current could follow: plan the way back.
                x_tp = m.turning_point(x, v, m1, m2, d, i_cmd)
                return current_action(-d * self._current_for_stroke(x_tp, 0.0, m1, m2, -d),
                                      self.i_max)
        return current_action(d * i_cmd, self.i_max)

    def _current_for_stroke(self, x: float, v: float, m1: float, m2: float, d: int) -> float:
        """Current along direction d (A, clipped) that lands the next turning point on the aim."""
        aim = self._aim
        if d * x >= aim:                  # already past the aim point: take energy out
            self._metering[d] = True
            return -self.i_max
        i = self.model.current_to_turn_at(x, v, m1, m2, d * aim)
        self._metering[d] = i < self.i_max
        return min(max(i, -self.i_max), self.i_max)

    def _learn_from_landing(self, tp: float) -> None:
        """After a new turning point, move the aim point by a share of the miss."""
        if tp == self._last_tp:
            return
        self._last_tp = tp
        side = 1 if tp > 0.0 else -1
        lo, hi = self.window_m
        # Only metered strokes say something about the model's bias; a stroke that fell short
        # at full current lacked authority, not accuracy.
        if self._metering[side] and lo - 2e-3 <= abs(tp) <= hi + 2e-3:
            miss = abs(tp) - self.aim_m
            self._aim = min(max(self._aim - self.landing_gain * miss, lo), hi)
