"""Encoder-only sensing: a state observer that gives a hand-designed starter its full observation.

The rig's one sure sensor is the position encoder the drive commutates with. ``EncoderObserver``
wraps a starter that needs the full observation (x, v, i, p1, p2, last turning point) and
rebuilds it every control period (dt) from the positions alone and the starter's own commands:

    v_k  = (3 x_k - 4 x_(k-1) + x_(k-2)) / (2 dt)          second-order backward difference
    i_k  = i_(k-1) + (u_(k-1) - i_(k-1)) (1 - exp(-dt / tau_i))
                                                          the current loop's first-order model,
                                                          driven by the last set point u
    p_j  = p_a (m_j / (rho_a V_j(x)))^k  while cylinder j is closed, else p_a
                                                          with the trapped mass m_j of ambient
                                                          gas: rho_a V_j(x) at the first
                                                          observation (the env starts at rest,
                                                          leakage equalised), rho_a V_j(x_port)
                                                          after each port closing; no blow-by
    turning point: when v changes sign, the vertex of the parabola through the last three x.

The current model ignores bridge saturation (the 150 V bus keeps the loop unsaturated below the
~132 V back-EMF of a start) and the pressure model ignores blow-by, which on the slow first
strokes leaves the real pressure well below the estimate; these errors are what the wrapped
starter's online identification and landing adaptation are for. The turning point is seen one
control period late at times (the velocity's sign changes after it).

``RigObserver`` does the same on the rig's observation (``observation="rig"``: encoder position
and measured current, both d control periods old, and its own last command), knowing d (the
engineer knows her measurement chain's delay). On the delayed samples it estimates as above
and uses the measured current in place of the current model. With ``predict=True`` it also
predicts d periods ahead:

    x_k  = x_(k-d) + v_(k-d) d dt + a_(k-d) (d dt)^2 / 2,   v_k = v_(k-d) + a_(k-d) d dt
                                                          a from the second difference
    i_k  = the measured i_(k-d) driven through the current loop's lag by the d set points
           u_(k-d) .. u_(k-1) sent since it was sampled
    p_j  from x_k as above; turning points from the delayed samples (seen d periods late)

The prediction is off by default because it measured worse: energy shaping on the ``rig``
scenario (randomised plants, 5 um, 0.2 A noise) started 93/100 with it and 100/100 without at a
one-period delay (63 and 86/100 at two periods); the starter is tuned on states that are
consistent with each other, and the extrapolated x, v near a turning point are not.

By default the rig observer identifies the plant from the encoder and the measured current
instead of taking the data sheet (:mod:`freepistonstart.agents.rig_identification`; ``identify``
names the parts: "mechanics" for mass, friction and cogging, "gas" for clearance and index,
"charge" for each compression's trapped charge, ``None`` for none), rebuilds the pressures from
the fit, and hands the fit to a starter with a plant model of its own (energy shaping) in place
of that starter's own identification. It also holds the motion's direction until the position
has come back ``reversal_m`` from its extreme (see ``_track``). On validation plants (base seed 7)
energy shaping behind it started 97 of 100 generalisation-rig plants against 70 with the data
sheet; the catalogue's ablations (``energy_shaping_rig_*``) measure each part on the test set.

``PositionOnly`` wraps a policy trained on the encoder-only observation so that it can run on
the full one: it passes on the first value only.

Uses: obs[0] only (x / tdc_amplitude, the first value of both the full and the encoder
observation) and its own past commands. Never the info dict.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from freepistonstart.agents.base import Starter
from freepistonstart.agents.rig_identification import PARTS, RigIdentifier
from freepistonstart.agents.stroke_model import StrokeModel
from lg_env.config import PlantConfig
from lg_env.envs import fields
from lg_env.plant.cylinder import motion_direction

_X = fields.obs_index("encoder", "position")
_RIG_X = fields.obs_index("rig", "position")
_RIG_I = fields.obs_index("rig", "current")
HELD_SPEED_M_S = 1e-3     # the speed shown while a slow motion keeps its direction
REVERSAL_M = 5e-5         # how far back from its extreme a reversal is taken (10 counts of 5 um)


class EncoderObserver:
    """A full-observation starter run on the encoder position alone (see the module docstring)."""

    observation = "encoder"      # what it needs: obs[0], the position (any observation has it)

    def __init__(self, starter: Starter, config: PlantConfig, control_period_s: float = 1e-3,
                 name: str | None = None) -> None:
        if not 0.0 < control_period_s <= 0.02:
            raise ValueError(f"control_period_s must be in (0, 0.02] s, got {control_period_s}")
        self.starter = starter
        self.name = name or f"{starter.name}_encoder"
        si = config.si
        self.x_scale_m, self.i_max = si["tdc_amplitude"], si["current_limit"]
        self.full_scales = fields.obs_scales("full", si)
        self.dt = control_period_s
        self.lag = 1.0 - math.exp(-control_period_s / si["current_loop_time_constant"])
        self.gas = StrokeModel(config)          # geometry, port position, polytropic law
        self.reset()

    def reset(self) -> None:
        self.starter.reset()
        self._x: list[float] = []               # the last three positions, m, oldest first
        self._v_last = 0.0                      # the last non-zero velocity estimate, m/s
        self._i = 0.0                           # current estimate, A
        self._u = 0.0                           # last set point, A
        self._tp = 0.0                          # last turning point, m (0 before the first)
        self._m: dict[int, float | None] = {+1: None, -1: None}   # trapped gas, kg (None: open)
        self.estimate = np.zeros(fields.obs_size("full"))   # the rebuilt observation, SI

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        x = float(np.asarray(obs).reshape(-1)[_X]) * self.x_scale_m
        v = self._track(x)
        self._i += (self._u - self._i) * self.lag
        return self._act_on(x, v, self._i, len(self._x) == 1)

    def _track(self, x: float) -> float:
        """Take a new position sample: the velocity estimate, turning points updated."""
        self._x = (self._x + [x])[-3:]
        v = self._velocity()
        if v * self._v_last < 0.0:
            self._tp = self._vertex()
        if v != 0.0:
            self._v_last = v
        return v

    def _act_on(self, x: float, v: float, i: float, first: bool) -> np.ndarray:
        """The pressures at x, the rebuilt full observation, and the wrapped starter's action."""
        p1, p2 = self._pressure(x, +1, first), self._pressure(x, -1, first)
        values = {"position": x, "velocity": v, "current": i, "p1": p1, "p2": p2,
                  "last_turning_point": self._tp}
        self.estimate = np.array([values[f.name] for f in fields.OBSERVATIONS["full"]])
        full = (self.estimate / self.full_scales).astype(np.float32)
        action = self.starter.act(full, None)
        self._u = float(np.asarray(action).reshape(-1)[0]) * self.i_max
        return action

    def _velocity(self) -> float:
        x, h = self._x, self.dt
        if len(x) == 3:
            return (3.0 * x[2] - 4.0 * x[1] + x[0]) / (2.0 * h)
        if len(x) == 2:
            return (x[1] - x[0]) / h
        return 0.0

    def _vertex(self) -> float:
        """Extremum of the parabola through the last three positions (the middle one if the
        vertex falls outside them: the samples are not around a turning point)."""
        a, b, c = self._x
        curvature = a - 2.0 * b + c
        if curvature == 0.0:
            return b
        s = 0.5 * (a - c) / curvature          # vertex, in steps from the middle sample
        return b - 0.25 * (a - c) * s if abs(s) <= 1.0 else b

    def _pressure(self, x: float, side: int, first: bool) -> float:
        g = self.gas
        if not g.is_closed(x, side):
            self._m[side] = None
            return g.p_a
        if self._m[side] is None:   # closed since the start, or the port has just closed
            self._m[side] = g.rho_a * g.volume(x if first else side * g.x_port, side)
        return g.pressure(self._m[side], x, side)


class RigObserver(EncoderObserver):
    """A full-observation starter run on the rig's observation (see the module docstring)."""

    observation = "rig"

    def __init__(self, starter: Starter, config: PlantConfig, control_period_s: float = 1e-3,
                 delay_periods: int = 0, name: str | None = None,
                 predict: bool = False, identify: tuple[str, ...] | None = PARTS,
                 commutation: str = "six_step", reversal_m: float = REVERSAL_M) -> None:
        if delay_periods not in (0, 1, 2):
            raise ValueError(f"delay_periods must be 0, 1 or 2 control periods, "
                             f"got {delay_periods!r}")
        if not 0.0 <= reversal_m <= 1e-3:
            raise ValueError(f"reversal_m must be in [0, 1e-3] m, got {reversal_m}")
        self.delay = int(delay_periods)
        self.predict = bool(predict)
        self.reversal_m = float(reversal_m)
        self.identifier = (RigIdentifier(StrokeModel(config, commutation), control_period_s,
                                         parts=tuple(identify)) if identify else None)
        # A starter with a plant model of its own (energy shaping) plans with what the
        # identifier fits, in place of its own identification from the (estimated) pressures.
        self._adopts = self.identifier is not None and hasattr(starter, "model")
        if self._adopts:
            starter.estimator = None
            starter.gas_estimator = None
        super().__init__(starter, config, control_period_s, name or f"{starter.name}_rig")

    def reset(self) -> None:
        super().reset()
        self._sent: list[float] = []            # set points since the newest sample, A
        self._held = 0                          # the motion's direction as held (0 at rest)
        self._extreme = 0.0                     # farthest position along it, m
        if self.identifier is not None:
            self.identifier.reset()

    def _track(self, x: float) -> float:
        """As the encoder observer's, but a reversal is taken only once the position has come
        back ``reversal_m`` from its extreme, and until then the velocity keeps the motion's
        sign: a slow push from rest through a quantised, delayed encoder otherwise shows a
        backward velocity now and then, the starter reverses its push, and the two lock into a
        chatter that never starts the engine."""
        if self.reversal_m == 0.0:
            return super()._track(x)
        self._x = (self._x + [x])[-3:]
        v = self._velocity()
        d = self._held
        if d == 0:
            moving = int(motion_direction(v, 0))
            if moving != 0:
                self._held, self._extreme = moving, x
            return v
        if d * x > d * self._extreme:
            self._extreme = x
        if d * (self._extreme - x) > self.reversal_m:      # it came back: a turning point
            self._tp = self._extreme
            self._held, self._extreme = -d, x
            d = -d
        return d * max(d * v, HELD_SPEED_M_S)

    def _pressure(self, x: float, side: int, first: bool) -> float:
        if self.identifier is None:
            return super()._pressure(x, side, first)
        return self.identifier.pressure(x, side)

    def _act_on(self, x: float, v: float, i: float, first: bool) -> np.ndarray:
        if self._adopts:
            e, m = self.identifier.estimate, self.starter.model
            m.mass, m.friction, m.cog_peak = e.mass, e.friction, e.cogging_peak
            m.clearance, m.k = e.clearance, e.index
            m.x_port = self.identifier.port_position()
        return super()._act_on(x, v, i, first)

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float64).reshape(-1)
        if o.size != fields.obs_size("rig"):
            raise ValueError(f"RigObserver needs the 'rig' observation "
                             f"({fields.obs_size('rig')} values), got {o.size}")
        x_d, i_d = o[_RIG_X] * self.x_scale_m, o[_RIG_I] * self.i_max
        first = not self._x
        if self.identifier is not None:
            self.identifier.add(x_d, i_d)
        v_d = self._track(x_d)
        ahead = self.delay if self.predict else 0
        tau = ahead * self.dt
        a = self._acceleration()
        x = x_d + v_d * tau + 0.5 * a * tau * tau
        v = v_d + a * tau
        i = i_d
        for u in self._sent[-ahead:] if ahead else ():
            i += (u - i) * self.lag
        self._i = i
        action = self._act_on(x, v, i, first)
        self._sent = (self._sent + [self._u])[-max(self.delay, 1):]
        return action

    def _acceleration(self) -> float:
        x = self._x
        return (x[2] - 2.0 * x[1] + x[0]) / (self.dt * self.dt) if len(x) == 3 else 0.0


class PositionOnly:
    """A starter that sees the first observation value only (an encoder-only policy)."""

    observation = "encoder"

    def __init__(self, starter: Starter, name: str | None = None) -> None:
        self.starter = starter
        self.name = name or starter.name
        self.path = getattr(starter, "path", None)   # the policy file, for evaluate.py's record

    def reset(self) -> None:
        self.starter.reset()

    def act(self, obs: np.ndarray, info: dict[str, Any] | None = None) -> np.ndarray:
        return self.starter.act(np.asarray(obs, dtype=np.float32).reshape(-1)[:1], None)
