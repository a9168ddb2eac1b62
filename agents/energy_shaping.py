"""Energy-shaping starter: pump, then meter each stroke's energy onto the TDC window.

What an engine-control engineer would write with the plant's data sheet. Every control period:

1. Read x, v, i and both cylinder pressures from the observation; infer the trapped gas masses
   (polytropic law) and evaluate the stroke's energy balance (:mod:`freepistonstart.agents.stroke_model`).
2. Ask the balance which constant current u* along the motion puts the *next* turning point on
   the aim point x* (the centre of the TDC window, 34.75 mm). The balance is linear in the
   current: one closed-form evaluation, no search.
3. Push-then-meter (time-optimal in spirit: speed early makes the stroke short): push at full
   current while u* >= -(1 - reserve) I_max, i.e. while the aim could still be reached by braking
   with a share (1 - reserve) of the full current; from then on, for the rest of the stroke,
   apply u* clipped to +-I_max. The reserve (default 0.7, chosen on tuning seeds apart from
   evaluate.py's: 0.4-0.6 over-compress some off-nominal plants) is the authority kept for what
   the model gets wrong. Re-planning every period closes the loop on blow-by, the 0.5 ms current
   lag, one period of delay and a randomised plant. ``push_first=False`` meters with u* all
   the way (no push phase): 1-3 ms slower, 9-10 % less bus energy (docs/guide/starters.md,
   ablations).
4. Identify online what the data sheet knows worst: the translator mass and the Coulomb friction
   (least squares on Newton's law between observations, :mod:`freepistonstart.agents.identification`), used from
   the first turning point on; the gas springs' clearance and polytropic index (least squares
   on log p against log V over each compression that reached 4 bar), used from the first such
   compression on; and move x* by half of each metered stroke's miss (one aim for both
   sides), for the model's remaining bias (blow-by during the stroke).
5. Current lag at the reversal: the gas spring turns the translator within a few ms, and the
   current loop (time constant tau_i) needs tau_i ln 20 = 1.5 ms to swing from +I to 90 % of
   -I; a command also holds for a whole control period dt. When the estimated time to the
   turning point (|v| / deceleration) is below lead = dt + tau_i ln 20, the starter already
   commands the current planned for the next stroke, from the predicted turning point at rest.

6. The drive's force at speed: the stroke model plans with the drive's force map (mean force at
   constant speed per set point, lg_env.paper.force_speed.force_map, computed once per plant data
   and commutation), so a push at 5 m/s is credited with the half of its force it really gives.
   ``drive_map=False`` plans with the ideal current source (docs/guide/starters.md, ablations).

7. The first push. From a rest position off the centre (the cogging rest positions at +-10 mm)
   the start can begin toward the farther head (a longer first push) or the nearer one (into
   the gas trapped at reset, a soft spring). Which starts sooner depends on the plant and the
   drive: farther on the paper's plant with six-step commutation (10-13 ms), nearer with
   square-wave commutation (5-7 ms; research/first_direction.py). ``first_push=
   "planned"`` (the default) decides once, at construction, by simulating
   both on the data-sheet plant with this drive from start positions spread like the env's
   (+-0.5 mm about the rest position), as an engineer would before the first run, and takes
   the one sooner on average; ties go to the farther head. ``"farther"`` always takes the
   farther head (the ablation ``energy_shaping_farther_first``).

Uses: the observation only (x, v, i, p1, p2, last turning point); the nominal ``PlantConfig``
(mass and friction as first guesses, geometry, cogging, force constant, pole pitch, current
limit, current-loop time constant); the drive's commutation and control period (settings the
engineer chose). It never reads the info dict.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from freepistonstart.agents.base import ObservationDecoder, current_action
from freepistonstart.agents.identification import GasSpringEstimator, MassFrictionEstimator
from freepistonstart.agents.stroke_model import StrokeModel
from lg_env.config import PlantConfig, load_plant_config
from lg_env.paper.force_speed import force_map
from lg_env.plant.cylinder import motion_direction, moving_towards_head

_FORCE_MAPS: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def drive_force_map(config: PlantConfig, commutation: str):
    """The drive's force map for this plant data and commutation (computed once, ~0.5 s)."""
    key = (tuple(sorted(config.values.items())), commutation)
    if key not in _FORCE_MAPS:
        _FORCE_MAPS[key] = force_map(config, commutation)
    return _FORCE_MAPS[key]


FIRST_PUSH = ("planned", "farther", "nearer")
OFF_CENTRE_M = 2e-3          # a rest position farther from the centre has a nearer head
_PLANS: dict[tuple, bool] = {}


PLAN_OFFSETS_MM = (-0.5, -0.25, 0.0, 0.25, 0.5)   # the env's start offsets about a rest position


def plan_first_push(config: PlantConfig, **options: Any) -> bool:
    """True if energy shaping with these options starts the data-sheet plant (``config``, the
    drive's commutation and control period) sooner on average pushing toward the nearer head
    first, over start positions spread like the env's (the rest position one cogging period
    off the centre, +-0.5 mm): a single position can sit where one more stroke is needed, which
    its neighbours do not (computed once per plant data and options). The plant is simulated
    by the environment itself: the model is the data sheet, nothing of the real plant."""
    values = config.values
    if values["cogging_period"] + 0.5 > values["tdc_amplitude"] / 2:
        return False             # every start is at the centre (the env's starting state)
    key = (tuple(sorted(values.items())), tuple(sorted(options.items())))
    if key not in _PLANS:
        import gymnasium as gym

        import lg_env  # noqa: F401  (registers the environment)
        env = gym.make("FreePistonStart-v0", plant=config.values,
                       commutation=options["commutation"],
                       control_period_ms=options["control_period_s"] * 1e3,
                       tdc_window_mm=tuple(options["window_mm"]))
        times = []
        for first in ("farther", "nearer"):
            starter = EnergyShapingStarter(config, first_push=first, **options)
            total = 0.0
            for offset in PLAN_OFFSETS_MM:
                starter.reset()
                obs, info = env.reset(seed=0, options={
                    "x0_mm": values["cogging_period"] + offset})
                while True:
                    obs, _, terminated, truncated, info = env.step(starter.act(obs, info))
                    if terminated or truncated:
                        break
                total += info["sim_time_s"] if info["is_success"] else math.inf
            times.append(total)
        _PLANS[key] = times[1] < times[0]
    return _PLANS[key]


class EnergyShapingStarter:
    """Receding-horizon energy metering onto the TDC window (see the module docstring)."""

    def __init__(self, config: PlantConfig | None = None, *, commutation: str = "six_step",
                 control_period_s: float = 1e-3, window_mm: tuple[float, float] = (34.0, 35.5),
                 aim_fraction: float = 0.5, landing_gain: float = 0.5,
                 push_first: bool = True, brake_reserve: float = 0.7,
                 identify: bool = True, lag_compensation: bool = True,
                 lead_s: float | None = None, drive_map: bool = True,
                 identify_gas: bool = True, first_push: str = "planned",
                 name: str = "energy_shaping") -> None:
        for field, value in (("aim_fraction", aim_fraction), ("landing_gain", landing_gain),
                             ("brake_reserve", brake_reserve)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{field} must be in [0, 1], got {value}")
        if not 0.0 < control_period_s <= 0.02:
            raise ValueError(f"control_period_s must be in (0, 0.02] s, got {control_period_s}")
        if lead_s is not None and not 0.0 <= lead_s <= 0.02:
            raise ValueError(f"lead_s must be in [0, 0.02] s, got {lead_s}")
        if first_push not in FIRST_PUSH:
            raise ValueError(f"first_push must be one of {', '.join(FIRST_PUSH)}, "
                             f"got {first_push!r}")
        lo, hi = (w * 1e-3 for w in window_mm)
        if not 0.0 < lo < hi:
            raise ValueError(f"window_mm must be (low, high) with 0 < low < high, got {window_mm}")
        self.name = name
        self.config = config if config is not None else load_plant_config()
        self.model = StrokeModel(self.config, commutation,
                                 drive_force_map(self.config, commutation) if drive_map else None)
        self.decode = ObservationDecoder(self.config)
        si = self.config.si
        self.i_max = si["current_limit"]
        if lead_s is None:
            lead_s = control_period_s + si["current_loop_time_constant"] * math.log(20.0)
        self.lead_s = lead_s
        self.aim_m = lo + aim_fraction * (hi - lo)
        self.window_m = (lo, hi)
        self.landing_gain = landing_gain
        self.push_first, self.brake_reserve = push_first, brake_reserve
        self.lag_compensation = lag_compensation
        self.nominal = (si["translator_mass"], si["coulomb_friction"])
        self.estimator = (MassFrictionEstimator(*self.nominal, control_period_s)
                          if identify else None)
        self.nominal_gas = (self.model.clearance, self.model.k)
        ranges = self.config.ranges()
        c_lo, c_hi = (v * 1e-3 for v in ranges["clearance_length"])
        self.gas_estimator = (GasSpringEstimator(
            self.model.clearance, self.model.k, self.model.x_tdc, self.model.p_a,
            (max(c_lo, 0.5 * self.model.clearance), min(c_hi, 2.0 * self.model.clearance)),
            tuple(ranges["polytropic_index"])) if identify_gas else None)
        self.nearer_first = first_push == "nearer"
        if first_push == "planned":
            self.nearer_first = plan_first_push(self.config, commutation=commutation,
                                                control_period_s=control_period_s,
                                                window_mm=window_mm, aim_fraction=aim_fraction,
                                                landing_gain=landing_gain, push_first=push_first,
                                                brake_reserve=brake_reserve, identify=identify,
                                                lag_compensation=lag_compensation,
                                                lead_s=lead_s, drive_map=drive_map,
                                                identify_gas=identify_gas)
        self.reset()

    def reset(self) -> None:
        self._direction = 0           # +1 / -1 once the translator has moved
        self._last_tp = 0.0           # last turning point seen in the observation, m
        self._aim = self.aim_m        # aim point |x*|, m (moved by landing errors)
        self._metering = {+1: False, -1: False}   # was the last plan toward that side < I_max?
        self._metering_stroke = None  # (direction, turning point it started from) once metering
        self.model.mass, self.model.friction = self.nominal
        self.model.clearance, self.model.k = self.nominal_gas
        if self.estimator is not None:
            self.estimator.reset()
        if self.gas_estimator is not None:
            self.gas_estimator.reset()

    # --- what the model predicts (read by agents/stroke_features.py) -----------------------------
    @property
    def aim_point_m(self) -> float:
        """The present aim |x*| (m): the window's centre moved by the metered strokes' misses."""
        return self._aim

    @property
    def direction(self) -> int:
        """The direction (+1 / -1) of the present stroke after ``act(obs)``: the motion's, or at
        rest the first push's (0 before the first act)."""
        return self._direction

    def predicted_turning_points(self, obs: np.ndarray) -> tuple[float, float, float]:
        """Where the fitted stroke model turns the present stroke, as the distance from the
        centre along its direction (m): coasting, at full current along the motion, and at full
        current against it. Call it after ``act(obs)``: the fits and the direction are then
        this period's."""
        r = self.decode(obs)
        x, v, m = r.x_m, r.v_m_s, self.model
        m1, m2 = m.trapped_mass(x, +1, r.p1_pa), m.trapped_mass(x, -1, r.p2_pa)
        d = self._direction if self._direction != 0 else (1 if x <= 0.0 else -1)
        coast, push, brake = (d * m.turning_point(x, v, m1, m2, d, i)
                              for i in (0.0, self.i_max, -self.i_max))
        return coast, push, brake

    # --- one control period --------------------------------------------------------------------
    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        r = self.decode(obs)
        x, v = r.x_m, r.v_m_s
        m = self.model
        if self.gas_estimator is not None:
            for side, p in ((+1, r.p1_pa), (-1, r.p2_pa)):
                self.gas_estimator.add(x, p, side,
                                       m.is_closed(x, side) and moving_towards_head(v, side))
            m.clearance, m.k = self.gas_estimator.estimate()
        m1 = m.trapped_mass(x, +1, r.p1_pa)
        m2 = m.trapped_mass(x, -1, r.p2_pa)
        self._learn_from_landing(r.last_turning_point_m)
        if self.estimator is not None:
            self.estimator.add(m.force_without_friction(x, m1, m2, r.current_a), v)
            if r.last_turning_point_m != 0.0:   # one stroke of data: use the estimates
                m.mass, m.friction = self.estimator.estimate()

        d = int(motion_direction(v, 0))   # 0 at rest
        if d == 0 and self._direction == 0:
            d = -1 if x > 0.0 else 1      # at rest: toward the farther head (longer first push)
            if self.nearer_first and abs(x) > OFF_CENTRE_M:
                d = -d                    # ... or the nearer one, where the plan says so (7.)
        elif d == 0:
            d = -self._direction          # stopped: the stroke back
        self._direction = d

        i_cmd = self._current_for_stroke(x, v, m1, m2, d)
        if self.lag_compensation and v != 0.0:
            a = m.acceleration(x, v, m1, m2, d * i_cmd)
            if a * d < 0.0 and abs(v) / abs(a) < self.lead_s:
                # The turning point comes before the current could follow: plan the way back.
                x_tp = m.turning_point(x, v, m1, m2, d, i_cmd)
                i_cmd = -self._current_for_stroke(x_tp, 0.0, m1, m2, -d, latch=False)
        return current_action(d * i_cmd, self.i_max)

    def _current_for_stroke(self, x: float, v: float, m1: float, m2: float, d: int,
                            latch: bool = True) -> float:
        """Current along direction d (A, clipped) for a turning point on the aim."""
        aim = self._aim
        if d * x >= aim:                  # already past the aim point: take energy out
            self._metering[d] = True
            return -self.i_max
        i = self.model.current_to_turn_at(x, v, m1, m2, d * aim)
        self._metering[d] = i < self.i_max
        stroke = (d, self._last_tp)
        if self.push_first and self._metering_stroke != stroke:
            if i > -(1.0 - self.brake_reserve) * self.i_max:
                return self.i_max         # braking could still land it: keep the speed up
            if latch:
                self._metering_stroke = stroke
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
