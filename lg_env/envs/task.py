"""The starting task, compiled: what one control step means for observation, reward and ending.

Shared by the single environment and the batched one (one row of S, P and T per environment), so
that both give identical numbers. ``T`` holds the task settings (layout T_* below, packed by
:func:`pack_task`).

Task (FreePistonStart-v0):
  success          a turning point inside the TDC window (|x| in [low, high]) whose previous
                   turning point was inside it too, on the other side: both cylinders compressed,
                   each on a charge it trapped at port closing (not on the gas left in it at rest)
  over_compression a turning point past the window (|x| > high)
  head_strike      the translator reached a cylinder head
  overcurrent_trip voltage drive only: the phase current reached the limit and the bridge tripped
  truncation       simulated time reached the limit

Reward per step:  -time_penalty * dt  (+ success_bonus | - failure_penalty at the end)
                  + shaping * (gamma_s * Phi(s') - Phi(s)),  Phi = -|E - E*| / E_scale, 0 at the end
with E the mechanical energy (kinetic + gas springs + cogging) and E* its value at rest at the
window centre with ambient gas trapped at port closing (a potential-based shaping term, so the
optimal policy is unchanged; Ng, Harada & Russell 1999).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from lg_env.envs import fields
from lg_env.plant import layout
from lg_env.plant.borrowed import borrowed
from lg_env.plant.integrator import begin_period, end_period, substep
from lg_env.plant.observables import mechanical_energy

# --- task settings array ------------------------------------------------------------------------
(T_WIN_LO, T_WIN_HI, T_TIME_LIMIT, T_TIME_PENALTY, T_SUCCESS_BONUS, T_FAILURE_PENALTY, T_SHAPING,
 T_SHAPING_GAMMA, T_E_TARGET, T_E_SCALE, T_CMD_SCALE, T_OBS_MODE, T_V_SCALE, T_P_SCALE) = range(14)
N_TASK = 14

OBS_FULL = 0       # [x, v, i, p1, p2, last turning point] (Markov)
OBS_ENCODER = 1    # [x] only, as on the rig (a partially observed task)
OBS_SIZES = {OBS_FULL: fields.obs_size("full"), OBS_ENCODER: fields.obs_size("encoder")}
# Where observe() writes each field of the full observation (lg_env/envs/fields.py).
O_X, O_V, O_I, O_P1, O_P2, O_TP = (fields.obs_index("full", name) for name in (
    "position", "velocity", "current", "p1", "p2", "last_turning_point"))

# Rows of an info matrix M (N_INFO x number of envs, float64): the numeric info values in
# engineers' units, written by compiled code for the single env (one column) and the batched
# one. The fields and their order are declared in lg_env/envs/fields.py; numba reads these
# module-level ints as compile-time constants. Each row is looked up by its key, so a field
# moved in fields.py moves with its name.
_row = fields.INFO_ROW
I_TIME = _row["sim_time_s"]
I_X = _row["position_mm"]
I_V = _row["velocity_m_s"]
I_I = _row["current_a"]
I_PEAK_I = _row["peak_current_a"]
I_P = _row["pressure_bar"]
I_PEAK_P = _row["peak_pressure_bar"]
I_TP_LAST = _row["last_turning_point_mm"]
I_TP_COUNT = _row["turning_points"]
I_EBUS = _row["bus_energy_j"]
I_RMS_I = _row["rms_current_a"]
I_COST = _row["cost"]
I_R_TASK = _row["reward_task"]
I_R_SHAPING = _row["reward_shaping"]
N_INFO = fields.N_INFO

# Outcome codes of a step.
RUNNING, SUCCESS, OVER_COMPRESSION, HEAD_STRIKE, OVERCURRENT_TRIP, TRUNCATED = range(6)
FAILURE_NAMES = {OVER_COMPRESSION: "over_compression", HEAD_STRIKE: "head_strike",
                 OVERCURRENT_TRIP: "overcurrent_trip"}


@dataclass(frozen=True)
class TaskSettings:
    """What the task asks, in the environment keywords' units (FreePistonStart-v0's docstring)."""

    tdc_window_mm: tuple[float, float]   # |turning point| range that counts as compression
    time_limit_s: float                  # simulated time at which the episode is truncated
    time_penalty: float                  # reward per simulated second: -time_penalty
    success_bonus: float
    failure_penalty: float
    shaping: float                       # weight of the potential-based shaping term
    shaping_gamma: float


def pack_task(task: TaskSettings, *, e_target: float, e_scale: float, cmd_scale: float,
              obs_mode: int, v_scale: float = fields.VELOCITY_SCALE_M_S,
              p_scale: float = fields.PRESSURE_SCALE_PA) -> np.ndarray:
    """The task settings array T (SI) for the compiled step, with the plant-dependent values
    (reference energies, command scale) and the observation's scales."""
    T = np.zeros(N_TASK)
    T[T_WIN_LO], T[T_WIN_HI] = task.tdc_window_mm[0] * 1e-3, task.tdc_window_mm[1] * 1e-3
    T[T_TIME_LIMIT], T[T_TIME_PENALTY] = task.time_limit_s, task.time_penalty
    T[T_SUCCESS_BONUS], T[T_FAILURE_PENALTY] = task.success_bonus, task.failure_penalty
    T[T_SHAPING], T[T_SHAPING_GAMMA] = task.shaping, task.shaping_gamma
    T[T_E_TARGET], T[T_E_SCALE], T[T_CMD_SCALE] = e_target, e_scale, cmd_scale
    T[T_OBS_MODE], T[T_V_SCALE], T[T_P_SCALE] = obs_mode, v_scale, p_scale
    return T


@njit(cache=True, error_model="numpy")
def potential(S, P, T) -> float:
    """Shaping potential Phi(s) = -|E - E*| / E_scale."""
    return -abs(mechanical_energy(S, P) - T[T_E_TARGET]) / T[T_E_SCALE]


@njit(cache=True, error_model="numpy")
def observe(S, P, T, obs) -> None:
    """Write the normalised float32 observation of state S into obs."""
    xs = P[layout.P_XTDC]
    obs[O_X] = S[layout.S_X] / xs
    if int(T[T_OBS_MODE]) == OBS_ENCODER:
        return
    obs[O_V] = S[layout.S_V] / T[T_V_SCALE]
    obs[O_I] = S[layout.S_I] / P[layout.P_IMAX]
    obs[O_P1] = S[layout.S_P1] / T[T_P_SCALE]
    obs[O_P2] = S[layout.S_P2] / T[T_P_SCALE]
    tp = S[layout.S_TP_LAST]
    obs[O_TP] = 0.0 if math.isnan(tp) else tp / xs


@njit(cache=True, error_model="numpy")
def turning_point_outcome(S, T, tp_count_before: float) -> int:
    """SUCCESS, OVER_COMPRESSION or RUNNING from the turning points since tp_count_before.

    Called after every substep: a control period of up to 20 ms can hold two turning points,
    and the first decisive one counts (an over-compression is not undone by the next turning
    point landing in the window). A substep (at most 1 ms) holds at most one turning point at
    this plant's half-periods of 1-25 ms; should it hold two, the earlier one is checked too.
    """
    new = S[layout.S_TP_COUNT] - tp_count_before
    if new <= 0.0:
        return RUNNING
    last, prev = S[layout.S_TP_LAST], S[layout.S_TP_PREV]
    if abs(last) > T[T_WIN_HI] or (new >= 2.0 and abs(prev) > T[T_WIN_HI]):
        return OVER_COMPRESSION
    if (T[T_WIN_LO] <= abs(last) and T[T_WIN_LO] <= abs(prev) <= T[T_WIN_HI]
            and last * prev < 0.0
            and S[layout.S_TP_LAST_FRESH] > 0.5 and S[layout.S_TP_PREV_FRESH] > 0.5):
        return SUCCESS
    return RUNNING


@njit(cache=True, error_model="numpy")
def classify(S, T, turning_outcome: int) -> int:
    """Outcome after a step: the plant's flags, the period's turning-point outcome, the clock."""
    if S[layout.S_HEAD] > 0.5:
        return HEAD_STRIKE
    if S[layout.S_TRIPPED] > 0.5:
        return OVERCURRENT_TRIP
    if turning_outcome != RUNNING:
        return turning_outcome
    if S[layout.S_T] >= T[T_TIME_LIMIT] - 1e-12:
        return TRUNCATED
    return RUNNING


@njit(cache=True, error_model="numpy")
def advance_watching_turning_points(S, P, command: float, n_substeps: int, T) -> int:
    """integrator.advance, with the turning points classified after every substep.

    Returns the first decisive turning-point outcome of the period (RUNNING if none); the
    period is always completed, so the step's timing does not depend on where it fell.
    """
    begin_period(S, P)
    h = P[layout.P_H]
    outcome = RUNNING
    S0 = np.empty_like(S)               # substep's scratch row, once per period
    for _ in range(n_substeps):
        if S[layout.S_HEAD] > 0.5:      # a head strike ends the simulation: the state stays there
            break
        tp0 = S[layout.S_TP_COUNT]
        substep(S, P, command, h, S0)
        if outcome == RUNNING:
            outcome = turning_point_outcome(S, T, tp0)
    end_period(S, P)
    return outcome


@njit(cache=True, error_model="numpy")
def task_step(S, P, T, action: float, n_substeps: int, obs):
    """Apply a clipped action in [-1, 1] for one control period.

    Returns (outcome, task reward, shaping reward). Writes the new observation into obs.
    """
    S, P, T = borrowed(S), borrowed(P), borrowed(T)   # no reference counting in the hot loop
    phi0 = potential(S, P, T) if T[T_SHAPING] != 0.0 else 0.0
    t0 = S[layout.S_T]
    turning = advance_watching_turning_points(S, P, action * T[T_CMD_SCALE], n_substeps, T)
    outcome = classify(S, T, turning)
    r = -T[T_TIME_PENALTY] * (S[layout.S_T] - t0)
    if outcome == SUCCESS:
        r += T[T_SUCCESS_BONUS]
    elif outcome != RUNNING and outcome != TRUNCATED:
        r -= T[T_FAILURE_PENALTY]
    shaped = 0.0
    if T[T_SHAPING] != 0.0:
        terminal = outcome != RUNNING and outcome != TRUNCATED
        phi1 = 0.0 if terminal else potential(S, P, T)
        shaped = T[T_SHAPING] * (T[T_SHAPING_GAMMA] * phi1 - phi0)
    observe(S, P, T, obs)
    return outcome, r, shaped


@njit(cache=True, error_model="numpy")
def write_info(S, P, outcome: int, r_task: float, r_shaping: float, M, e: int) -> None:
    """The numeric info values of state S after a step with this outcome into column e of M."""
    M[I_TIME, e] = S[layout.S_T]
    M[I_X, e] = S[layout.S_X] * 1e3
    M[I_V, e] = S[layout.S_V]
    M[I_I, e] = S[layout.S_I]
    M[I_PEAK_I, e] = S[layout.S_PEAK_I]
    M[I_P, e] = S[layout.S_P1] * 1e-5
    M[I_P + 1, e] = S[layout.S_P2] * 1e-5
    M[I_PEAK_P, e] = max(S[layout.S_PEAK_P1], S[layout.S_PEAK_P2]) * 1e-5
    # 0.0 until the first turning point (see "turning_points"); NaN would break equality.
    M[I_TP_LAST, e] = S[layout.S_TP_LAST] * 1e3 if S[layout.S_TP_COUNT] > 0 else 0.0
    M[I_TP_COUNT, e] = S[layout.S_TP_COUNT]
    M[I_EBUS, e] = S[layout.S_EBUS]
    t = S[layout.S_T]
    M[I_RMS_I, e] = math.sqrt(S[layout.S_I2] / (3.0 * t)) if t > 0.0 else 0.0
    # Safety-Gymnasium style: 1 for a current above the limit, 1 for an over-compression.
    i_limit = P[layout.P_IMAX] * (1.0 + 1e-9)
    M[I_COST, e] = (1.0 if S[layout.S_PEAK_I] > i_limit else 0.0) + (
        1.0 if outcome == OVER_COMPRESSION else 0.0)
    M[I_R_TASK, e] = r_task
    M[I_R_SHAPING, e] = r_shaping


@njit(cache=True, error_model="numpy")
def env_step(S, P, T, action: float, n_substeps: int, obs, M) -> int:
    """task_step and its info values (column 0 of M) in one compiled call: the single env's step."""
    outcome, r_task, r_shaping = task_step(S, P, T, action, n_substeps, obs)
    write_info(S, P, outcome, r_task, r_shaping, M, 0)
    return outcome
