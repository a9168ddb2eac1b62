"""FreePistonStart-v0: start a free-piston linear engine-generator by mechanical resonance."""

from __future__ import annotations

import math
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lg_env.config import PlantConfig, load_plant_config
from lg_env.envs import fields
from lg_env.envs import task
from lg_env.envs.sensing import Sensors
from lg_env.plant import layout
from lg_env.plant.cylinder import gas_column
from lg_env.plant.integrator import reset_state
from lg_env.plant.observables import mechanical_energy
from lg_env.plant.model import pack, substeps_for

_env_step = task.env_step
_FAILURE_NAMES = task.FAILURE_NAMES
_single_info = fields.single_info
_TERMINAL = frozenset((task.SUCCESS, task.OVER_COMPRESSION, task.HEAD_STRIKE,
                       task.OVERCURRENT_TRIP))
_SUCCESS, _TRUNCATED = task.SUCCESS, task.TRUNCATED

_OPTIONS = {
    "drive": ("current", "voltage", "force"),
    "commutation": ("six_step", "square_wave"),
    "action_type": ("continuous", "discrete"),
    "observation": ("full", "encoder", "rig"),
}
# Sensing keywords: (low, high) in the keyword's unit.
SENSING_RANGES = {
    "encoder_resolution_um": (0.0, 100.0),
    "measurement_delay_periods": (0, 2),
    "current_noise_a": (0.0, 10.0),
    "current_offset_a": (-10.0, 10.0),
}


class FreePistonStartEnv(gym.Env):
    """Start a free-piston linear engine-generator by mechanical resonance.

    ## Description
    One translator (two pistons, shaft and magnets, mass M) moves between two opposed cylinders;
    x = 0 is mid-stroke, the nominal TDCs are at +-34.5 mm. With no crankshaft it cannot be
    cranked; the linear motor (24.2 N/A x 34 A = 823 N) is far weaker than the ~5 kN
    compression force, so the agent must pump energy in by resonance, using the cylinders as air
    springs, until both cylinders reach compression, without over-compressing or striking a head
    (Zulkifli, Karsiti & Aziz, IEEE VPPC 2008). The plant: polytropic gas springs (k = 1.38)
    with exhaust-port timing and orifice blow-by, cogging, Coulomb friction with stiction, and a
    current-regulated, rectangularly commutated three-phase motor on a DC bus (lg_env.plant):
    per-phase currents of the wye winding, PWM-averaged leg voltages, the off leg's diodes
    clamping its phase until its current reaches zero at every commutation (drive.py).

    ## The 34 A limit, per phase
    The action sets the current of the sector's pattern (six-step: +i in one phase, -i in
    another); |i*| <= 34 A. Every *regulated* phase follows its set point with time constant
    tau_i and never exceeds 34 A (P + model feed-forward, no overshoot). During a commutation
    the outgoing phase freewheels through a diode with the current it had (at most 34 A) and
    decays to zero; its current is not regulated and does not rise. ``info["peak_current_a"]``
    is max_j |i_j| over the step. No protection acts in current drive: the limit holds by
    construction wherever the bus can drive the phases; past the bus (back-EMF above it) the
    reverse current through the bridge's diodes is not limited (as in a real bridge), and
    ``info["cost"]`` counts any step whose peak exceeds 34 A. In voltage drive the bridge trips
    off when any phase reaches 34 A (located to 1e-9 A).

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the phase-current set point as a fraction of the 34 A limit;
    the sign is the force direction, the drive commutates by encoder position. Values outside
    [-1, 1] are clipped; NaN, inf, None and any other shape than (1,) (a scalar is taken) raise
    ValueError. Options: ``action_type="discrete"`` (``Discrete(3)``: -I_max, 0, +I_max; a
    scalar); ``drive="voltage"`` (the action is the bridge duty,
    the drive trips at 34 A); ``drive="force"`` (ideal force source, action x 823 N, as the
    paper's Fig. 13 simulation); ``commutation="square_wave"`` (180-degree instead of six-step).

    ## Observation Space
    ``Box(float32, (6,))``: [x / x_tdc, v / (5 m/s), i / I_max, p1 / 20 bar, p2 / 20 bar,
    last turning point / x_tdc (0 before the first)] with absolute cylinder pressures; this is
    Markov for the task. x_tdc and I_max are the plant's own ``tdc_amplitude`` and
    ``current_limit`` (34.5 mm and 34 A for the paper's plant; a ``plant`` override moves them).
    ``observation="encoder"``: [x / x_tdc] only.
    ``observation="rig"``: what the real rig measures and nothing else, ``Box(float32, (3,))``:
    [encoder position / x_tdc, measured current / I_max, last command], the last command being
    the previous step's clipped action (0 at reset), which the controller knows as commanded.

    ## Sensing
    By default every observed value is exact and current. Realistic sensing (any observation
    mode; lg_env/envs/sensing.py has the equations): ``encoder_resolution_um`` (0-100 um; the
    position is quantised to this step, 0 = ideal), ``measurement_delay_periods`` (0, 1 or 2:
    the controller sees the measurements of that many control periods ago; the reset's
    measurement until then; the last command of ``"rig"`` is not delayed),
    ``current_noise_a`` (0-10 A, standard deviation of Gaussian noise on the measured current,
    drawn from the env's ``np_random`` once per measurement, so ``reset(seed)`` reproduces it),
    ``current_offset_a`` (-10 to 10 A, added to the measured current). The measured current is
    the drive's feedback along the sector's set-point pattern (``info["current_a"]``).
    ``info`` always holds the true values. Sensing moves no plant state: the same seed and
    actions give the same trajectory with any sensing.

    ## Rewards
    -1 per simulated second (-0.001 per 1 ms step), +1 on success, -1 on failure; so an
    unshaped return is ``bonus - time to the end (s)`` and compares across variants and control
    periods. ``shaping=w`` adds w (gamma_s Phi(s') - Phi(s)) with Phi = -|E - E*| / E_scale,
    E the mechanical energy and E* its value at rest in the TDC window: potential-based, so the
    optimal policy is unchanged. ``info["reward_task"]`` is always the unshaped part.

    ## Starting State
    At rest, with ambient gas in both cylinders, at a cogging rest position (-10, 0 or +10 mm)
    plus a uniform offset of +-0.5 mm, all drawn from the seeded ``np_random``. Starts lie within
    half the TDC amplitude of mid-stroke: a plant whose cogging period (+0.5 mm) is longer than
    that starts at the centre rest position only.

    ## Episode End
    Terminated on success (two consecutive turning points inside the TDC window 34.0-35.5 mm,
    one on each side, each compressing a charge its cylinder trapped when the piston covered
    the exhaust port; the gas left in a cylinder at rest is not a charge), on over-compression
    (a turning point past 35.5 mm), on a head strike (|x| = 38.5 mm) or on an overcurrent trip
    (voltage drive). Truncated at 2 s simulated.
    ``info["failure"]`` names the failure, ``info["is_success"]`` the success.

    ## Info
    Every key with its unit and meaning: ``lg_env.envs.fields.INFO_FIELDS`` (each id's page in
    docs/envs/).

    ## Arguments
    ``gym.make(env_id, **kwargs)`` with any of these (the defaults are the signature's; each
    entry is ``name`` [unit; valid range]: meaning; lg_env.envs.docs_page reads them):

    * ``plant`` [the plant file's units; each parameter's range in that file]: overrides of
      plant parameters, e.g. ``{"bus_voltage": 60}``, or a whole ``PlantConfig``.
    * ``drive`` [-; "current", "voltage" or "force"]: current-regulated drive, raw bridge duty
      with an overcurrent trip at the current limit, or an ideal force source.
    * ``commutation`` [-; "six_step" or "square_wave"]: 120-degree or 180-degree commutation.
    * ``action_type`` [-; "continuous" or "discrete"]: ``Box(-1, 1, (1,))`` or ``Discrete(3)``.
    * ``observation`` [-; "full", "encoder" or "rig"]: the observed fields (lg_env/envs/fields.py).
    * ``encoder_resolution_um`` [um; 0 to 100]: position quantisation step (0: ideal).
    * ``measurement_delay_periods`` [control periods; 0, 1 or 2]: measurement delay.
    * ``current_noise_a`` [A; 0 to 10]: standard deviation of the measured current's noise.
    * ``current_offset_a`` [A; -10 to 10]: offset added to the measured current.
    * ``control_period_ms`` [ms; 0.05 to 20]: time between actions (substeps of 200 us inside).
    * ``time_limit_s`` [s; 0.01 to 60]: simulated time at which an episode is truncated.
    * ``tdc_window_mm`` [mm; (low, high) with 10 <= low < high <= 60, high below the head]:
      the TDC window a turning point must land in.
    * ``time_penalty`` [reward per simulated second; 0 to 1e6]: the time cost.
    * ``success_bonus`` [reward; 0 to 1e6]: added on success.
    * ``failure_penalty`` [reward; 0 to 1e6]: subtracted on a failure.
    * ``shaping`` [-; 0 to 1e6]: weight w of the potential-based energy shaping (0: none).
    * ``shaping_gamma`` [-; 0 to 1]: gamma_s of the shaping term.
    * ``randomize`` [the plant file's units; (low, high) inside each parameter's range]: plant
      parameters drawn uniformly at every reset, name -> (low, high).
    * ``render_mode`` [-; None, "human" or "rgb_array"]: Gymnasium's render mode.
    * ``plant_file`` [path; a plant YAML of the same schema]: the plant file that ``plant``
      overrides (None: configs/plant/paper.yaml).

    ## Version History
    * v0: initial release (FreePistonStart 1.0.0)

    Each registered id's trajectories are frozen by its committed fingerprint
    (lg_env/envs/fingerprint.py); a change that moves one registers the next version of that
    id. What changed under v0 before 1.0.0: CHANGELOG.md.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(self, plant: Mapping[str, float] | PlantConfig | None = None,
                 drive: str = "current", commutation: str = "six_step",
                 action_type: str = "continuous", observation: str = "full",
                 encoder_resolution_um: float = 0.0, measurement_delay_periods: int = 0,
                 current_noise_a: float = 0.0, current_offset_a: float = 0.0,
                 control_period_ms: float = 1.0, time_limit_s: float = 2.0,
                 tdc_window_mm: tuple[float, float] = (34.0, 35.5), time_penalty: float = 1.0,
                 success_bonus: float = 1.0, failure_penalty: float = 1.0,
                 shaping: float = 0.0, shaping_gamma: float = 1.0,
                 randomize: Mapping[str, tuple[float, float]] | None = None,
                 render_mode: str | None = None, plant_file: str | None = None,
                 **unknown: Any) -> None:
        if unknown:
            raise ValueError(
                f"unknown FreePistonStart argument(s) {sorted(unknown)}; valid: plant, drive, "
                "commutation, action_type, observation, encoder_resolution_um, "
                "measurement_delay_periods, current_noise_a, current_offset_a, control_period_ms, time_limit_s, "
                "tdc_window_mm, time_penalty, success_bonus, failure_penalty, shaping, "
                "shaping_gamma, randomize, render_mode, plant_file")
        for name, value in (("drive", drive), ("commutation", commutation),
                            ("action_type", action_type), ("observation", observation)):
            if value not in _OPTIONS[name]:
                raise ValueError(f"{name} must be one of {_OPTIONS[name]}, got {value!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
        _check_range("control_period_ms", control_period_ms, 0.05, 20.0)
        _check_range("time_limit_s", time_limit_s, 0.01, 60.0)
        for name, value in (("time_penalty", time_penalty), ("success_bonus", success_bonus),
                            ("failure_penalty", failure_penalty), ("shaping", shaping)):
            _check_range(name, value, 0.0, 1e6)
        _check_range("shaping_gamma", shaping_gamma, 0.0, 1.0)
        lo, hi = _check_window(tdc_window_mm)
        sensing = _check_sensing(encoder_resolution_um, measurement_delay_periods,
                                 current_noise_a, current_offset_a)

        if isinstance(plant, PlantConfig):
            self.base_config = plant
        else:
            self.base_config = load_plant_config(plant_file, plant)
        x_head = self.base_config.values["tdc_amplitude"] + self.base_config.values["head_gap"]
        if not hi < x_head:
            raise ValueError(f"tdc_window_mm upper limit {hi} must be below the head strike "
                             f"position {x_head:g} mm (tdc_amplitude + head_gap)")
        self.randomize = _check_randomize(randomize, self.base_config)
        self.drive, self.commutation = drive, commutation
        self.action_type, self.observation = action_type, observation
        self.control_period_s = control_period_ms * 1e-3
        self.n_substeps = substeps_for(self.control_period_s, self.base_config.pack())
        self.task = task.TaskSettings((lo, hi), float(time_limit_s), float(time_penalty),
                                      float(success_bonus), float(failure_penalty),
                                      float(shaping), float(shaping_gamma))
        self.render_mode = render_mode
        self._human = render_mode == "human"          # step() is the hot path: no string tests
        self._continuous = action_type == "continuous"
        self._renderer = None

        obs_mode = task.OBS_FULL if observation == "full" else task.OBS_ENCODER
        x_max = x_head / self.base_config.values["tdc_amplitude"] * 1.01
        self.observation_space = spaces.Box(*fields.obs_bounds(observation, x_max),
                                            dtype=np.float32)
        # Sensing in engineers' units as given (for records), and its model (SI inside); None
        # when every observed value is exact and current (the compiled step's own observation).
        self.sensing = {"observation": observation, **sensing}
        ideal = observation != "rig" and not any(sensing.values())
        self._sensors = None if ideal else Sensors(
            observation, sensing["encoder_resolution_um"] * 1e-6,
            sensing["measurement_delay_periods"], sensing["current_noise_a"],
            sensing["current_offset_a"])
        self._rows = np.zeros(1, dtype=np.int64)
        if action_type == "continuous":
            self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        else:
            self.action_space = spaces.Discrete(3)
        self._raw = np.zeros(task.OBS_SIZES[obs_mode], dtype=np.float32)   # the compiled step's
        self._obs = self._raw if self._sensors is None else np.zeros(
            self.observation_space.shape, dtype=np.float32)
        self.S = np.zeros(layout.N_STATE)
        self._info_m = np.zeros((task.N_INFO, 1))      # written by the compiled step
        self._info_col = self._info_m[:, 0]
        self._configure(self.base_config)
        reset_state(self.S, self.P, 0.0)

    # --- configuration ---------------------------------------------------------------------------
    def _configure(self, config: PlantConfig) -> None:
        """Pack plant and task arrays for a (possibly randomised) plant."""
        self.config = config
        self.P = pack(config, self.drive, self.commutation)
        if self.drive == "current":
            cmd_scale = self.P[layout.P_IMAX]
        elif self.drive == "voltage":
            cmd_scale = 1.0
        else:
            cmd_scale = self.P[layout.P_FORCE_CONST] * self.P[layout.P_IMAX]
        e_rest, e_target = reference_energies(self.P, self.task.tdc_window_mm)
        obs_mode = task.OBS_FULL if self.observation == "full" else task.OBS_ENCODER
        self.T = task.pack_task(self.task, e_target=e_target, e_scale=e_target - e_rest,
                                cmd_scale=cmd_scale, obs_mode=obs_mode)

    @property
    def tdc_window_mm(self) -> tuple[float, float]:
        """The TDC window (low, high), mm, as given."""
        return self.task.tdc_window_mm

    @property
    def time_limit_s(self) -> float:
        """Simulated time at which an episode is truncated, s."""
        return self.task.time_limit_s

    # --- Gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.randomize:
            draws = {n: float(self.np_random.uniform(lo, hi)) for n, (lo, hi) in self.randomize.items()}
            self._configure(self.base_config.replace(**draws))
        x0 = start_position(self.np_random, self.P)
        if options and "x0_mm" in options:
            x0 = _check_range("options['x0_mm']", options["x0_mm"], -20.0, 20.0) * 1e-3
        reset_state(self.S, self.P, x0)
        task.observe(self.S, self.P, self.T, self._raw)
        if self._sensors is not None:
            self._sensors.reset_rows(self._rows, self._measure(), self._obs[None])
        task.write_info(self.S, self.P, task.RUNNING, 0.0, 0.0, self._info_m, 0)
        if self._human:
            self.render()
        return self._obs.copy(), self._info(task.RUNNING)

    def step(self, action):
        # Fast path for the common case (a finite float array of shape (1,)); everything else,
        # including every error, goes through _action_value, the one place of the rule.
        if self._continuous and type(action) is np.ndarray and action.shape == (1,):
            a = action.item()
            if type(a) is float and -math.inf < a < math.inf:   # NaN fails every comparison
                a = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
            else:
                a = self._action_value(action)
        else:
            a = self._action_value(action)
        outcome = _env_step(self.S, self.P, self.T, a, self.n_substeps, self._raw, self._info_m)
        if self._sensors is not None:
            self._sensors.step_rows(self._rows, self._measure(), np.float32(a), self._obs[None])
        if self._human:
            self.render()
        info = self._info(outcome)
        return (self._obs.copy(), info["reward_task"] + info["reward_shaping"],
                outcome in _TERMINAL, outcome == _TRUNCATED, info)

    def _measure(self) -> np.ndarray:
        return self._sensors.measure(self.S[None], self.P[None], self._raw[None],
                                     (self.np_random,), self._rows)

    def _action_value(self, action) -> float:
        """Action -> clipped command fraction in [-1, 1]; None, NaN/inf and bad shapes raise.

        The shape must be the action space's: (1,) for the Box, () for Discrete; a scalar is
        also taken for the Box, as Gymnasium's own continuous envs take one."""
        if self.action_type == "discrete":
            if action is None:
                raise ValueError("discrete action is None; expected 0, 1 or 2 (a scalar)")
            shape = np.shape(action)
            if shape != ():
                raise ValueError(f"discrete action must be a scalar (shape ()), got shape {shape}")
            try:
                k = int(action)
            except (TypeError, ValueError):
                raise ValueError(f"discrete action must be 0, 1 or 2, got {action!r}") from None
            if k not in (0, 1, 2) or float(np.asarray(action, dtype=np.float64)) != k:
                raise ValueError(f"discrete action must be 0, 1 or 2, got {action!r}")
            return float(k - 1)
        if action is None:
            raise ValueError("action is None; expected a number or an array of shape (1,)")
        try:
            arr = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be a number or an array of shape (1,), got {action!r}") from None
        if arr.shape != (1,) and arr.shape != ():
            raise ValueError(f"action must have shape (1,) or be a scalar, got shape {arr.shape}")
        a = float(arr.reshape(-1)[0])
        if not math.isfinite(a):
            raise ValueError(f"action must be finite, got {a}")
        return min(max(a, -1.0), 1.0)

    def _info(self, outcome: int) -> dict[str, Any]:
        """The info dict (lg_env/envs/fields.py) from the values the compiled step wrote."""
        return _single_info(self._info_col.tolist(), outcome == _SUCCESS,
                            _FAILURE_NAMES.get(outcome))

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' "
                            "or 'human' to gym.make")
            return None
        if self._renderer is None:
            from lg_env.envs.rendering import Renderer
            self._renderer = Renderer(self.render_mode, self.metadata["render_fps"])
        return self._renderer.draw(self)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


# --- helpers shared with the batched environment -------------------------------------------------
# Reset positions lie within this fraction of the TDC amplitude of mid-stroke: well inside the
# stroke (the heads are further out than the TDCs) and away from the TDC window.
START_BAND = 0.5
START_JITTER_M = 0.5e-3


def start_position(rng: np.random.Generator, P: np.ndarray) -> float:
    """A cogging rest position near mid-stroke (-1, 0, +1 periods) plus +-0.5 mm, m.

    A rest position one period off centre that would lie outside the start band
    (|x| <= START_BAND x tdc_amplitude: a cogging period long against the stroke) is replaced by
    the centre one, so that every start lies well inside the stroke with both gas volumes
    positive. The same random numbers are drawn either way.
    """
    k = int(rng.integers(-1, 2))
    period = float(P[layout.P_COG_PERIOD])
    if period + START_JITTER_M > START_BAND * float(P[layout.P_XTDC]):
        k = 0
    return k * period + float(rng.uniform(-START_JITTER_M, START_JITTER_M))


def reference_energies(P: np.ndarray, window_mm: tuple[float, float]) -> tuple[float, float]:
    """(E at rest mid-stroke, E at rest at the TDC-window centre with ambient gas trapped), J."""
    S = np.zeros(layout.N_STATE)
    reset_state(S, P, 0.0)
    e_rest = mechanical_energy(S, P)
    x = 0.5 * (window_mm[0] + window_mm[1]) * 1e-3
    S[layout.S_X] = x
    S[layout.S_M1] = P[layout.P_RHO_A] * P[layout.P_AREA] * gas_column(
        P[layout.P_XPORT], 1.0, P[layout.P_XTDC], P[layout.P_CLEAR])
    return e_rest, mechanical_energy(S, P)


def _check_range(name: str, value: Any, low: float, high: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in [{low}, {high}], got {value!r}") from None
    if not math.isfinite(v) or not low <= v <= high:
        raise ValueError(f"{name} = {value!r} is outside its valid range [{low}, {high}]")
    return v


def _check_window(window: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(w) for w in window)
    except (TypeError, ValueError):
        raise ValueError(f"tdc_window_mm must be (low, high) in mm, got {window!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 10.0 <= lo < hi <= 60.0):
        raise ValueError(f"tdc_window_mm = {window!r} must satisfy 10 <= low < high <= 60 mm")
    return lo, hi


def _check_sensing(resolution_um: Any, delay: Any, noise_a: Any, offset_a: Any) -> dict[str, Any]:
    """The sensing keywords, checked against SENSING_RANGES (engineers' units)."""
    lo, hi = SENSING_RANGES["measurement_delay_periods"]
    if (isinstance(delay, bool) or not isinstance(delay, (int, np.integer))
            or not lo <= delay <= hi):
        raise ValueError(f"measurement_delay_periods must be an integer number of control "
                         f"periods in [{lo}, {hi}], got {delay!r}")
    out = {"encoder_resolution_um": resolution_um, "measurement_delay_periods": int(delay),
           "current_noise_a": noise_a, "current_offset_a": offset_a}
    units = {"encoder_resolution_um": " um", "current_noise_a": " A", "current_offset_a": " A"}
    for name, unit in units.items():
        low, high = SENSING_RANGES[name]
        try:
            v = float(out[name])
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a number in [{low}, {high}]{unit}, "
                             f"got {out[name]!r}") from None
        if not math.isfinite(v) or not low <= v <= high:
            raise ValueError(f"{name} = {out[name]!r} is outside its valid range "
                             f"[{low}, {high}]{unit}")
        out[name] = v
    return out


def _check_randomize(randomize, config: PlantConfig) -> dict[str, tuple[float, float]]:
    if not randomize:
        return {}
    ranges = config.ranges()
    out = {}
    for name, bounds in dict(randomize).items():
        if name not in ranges:
            raise ValueError(f"randomize: unknown plant parameter '{name}'; known: {sorted(ranges)}")
        try:
            lo, hi = (float(b) for b in bounds)
        except (TypeError, ValueError):
            raise ValueError(f"randomize['{name}'] must be (low, high), got {bounds!r}") from None
        vlo, vhi = ranges[name]
        if not (vlo <= lo <= hi <= vhi):
            raise ValueError(f"randomize['{name}'] = ({lo}, {hi}) must lie within the parameter's "
                             f"valid range [{vlo}, {vhi}] {config.parameters[name].unit}")
        out[name] = (lo, hi)
    return out
